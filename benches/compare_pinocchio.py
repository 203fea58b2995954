"""Forward kinematics from Python: skillplan.arm against Pinocchio on the same URDF files.

Run: ``python benches/compare_pinocchio.py [--calls N] [--batch M] [--cargo]``
(needs ``pip install pin``; ``--cargo`` also runs ``cargo bench --bench arm`` and prints its
Rust-side per-call figures).

How the comparison is made (printed with the results):
- Both libraries load the same file (``assets/robots/ur5.urdf``, ``wam7.urdf``); Pinocchio is
  built with ``mimic=True`` so that both have the same number of configuration entries.
- Single calls, like with like, each in a tight Python loop over the same pre-drawn random
  configurations (float64 numpy arrays, converted before the clock starts):
  * FK of all link frames: Pinocchio ``forwardKinematics(model, data, q)`` followed by
    ``updateFramePlacements(model, data)`` (poses stay in ``data``; no array is returned), and
    Pinocchio's one call for the same, ``framesForwardKinematics(model, data, q)``; ours
    the native ``fk_into(q, out)`` (fills a preallocated ``(n_links, 4, 4)`` array), the
    public ``robot.fk(q, out=buf)`` (the same through the package's argument checks) and
    ``robot.fk(q)`` (returns a new array);
  * FK + end-effector Jacobian: Pinocchio the two calls above plus
    ``computeFrameJacobian(model, data, q, frame, LOCAL_WORLD_ALIGNED)`` (returns a 6 x nv
    array), ours ``robot.fk(q)`` plus ``robot.jacobian(q, link)``.
  The time per call is the best of ``--repeats`` runs of ``--calls`` calls (loop overhead
  included for both).
- Batch: the end effector's pose for ``--batch`` configurations. Ours ``robot.fk_batch(qs,
  link)`` (one call, Rust with rayon, GIL released, returns ``(m, 4, 4)``); Pinocchio a Python
  loop of ``forwardKinematics`` + ``updateFramePlacement(model, data, frame)`` per row, copying
  each pose into a preallocated ``(m, 4, 4)`` array.
- Ratios are Pinocchio time / our time: above 1 means we are faster.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import subprocess
import sys
import time

import numpy as np
from _machine import machine_line

from skillplan import arm

try:
    import pinocchio as pin
except ImportError:  # pragma: no cover
    sys.exit("compare_pinocchio.py needs Pinocchio: pip install pin")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EE = "grasp_link"


def best_per_call(fn, qs, repeats: int) -> float:
    """Best over `repeats` of the mean time per call (s) of fn(q) for q in qs."""
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        for q in qs:
            fn(q)
        best = min(best, (time.perf_counter() - t) / len(qs))
    return best


def random_qs(robot: arm.Robot, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    return lo + (hi - lo) * rng.random((n, robot.dof))


def pin_q_map(robot: arm.Robot, model) -> np.ndarray:
    """Index into our q for each entry of Pinocchio's q (mimic=True model)."""
    idx = np.zeros(model.nq, dtype=int)
    for k, name in enumerate(robot.q_names):
        j = model.joints[model.getJointId(name)]
        idx[j.idx_q] = k
    return idx


def bench_robot(name: str, calls: int, batch: int, repeats: int):
    robot = arm.Robot.ur5() if name == "ur5" else arm.Robot.wam7()
    path = os.path.join(arm.robots_dir(), f"{name}.urdf")
    model = pin.buildModelFromUrdf(path, mimic=True)
    data = model.createData()
    assert model.nq == robot.dof
    frame = model.getFrameId(EE, pin.FrameType.BODY)
    qs = random_qs(robot, calls, seed=1)
    idx = pin_q_map(robot, model)
    pqs = [np.ascontiguousarray(q[idx]) for q in qs]
    oqs = [np.ascontiguousarray(q) for q in qs]

    # Sanity: same end-effector pose.
    pin.forwardKinematics(model, data, pqs[0])
    pin.updateFramePlacements(model, data)
    diff = np.abs(data.oMf[frame].homogeneous - robot.fk(oqs[0], EE)).max()
    assert diff < 1e-9, diff

    fk_, upd, jac = pin.forwardKinematics, pin.updateFramePlacements, pin.computeFrameJacobian
    lwa = pin.LOCAL_WORLD_ALIGNED

    def pin_fk(q):
        fk_(model, data, q)
        upd(model, data)

    def pin_fk_jac(q):
        fk_(model, data, q)
        upd(model, data)
        jac(model, data, q, frame, lwa)

    ours_fk = robot.fk
    ours_jac = robot.jacobian

    def our_fk_jac(q):
        fk_into(q, buf)
        ours_jac(q, EE)

    # Like with like: Pinocchio fills its Data in place; `fk_into` fills a preallocated
    # array in place (the native call, as Pinocchio's functions are called directly).
    buf = np.empty((robot.n_links, 4, 4))
    fk_into = robot._native.fk_into

    def our_fk_into(q):
        fk_into(q, buf)

    ffk = pin.framesForwardKinematics

    def pin_frames_fk(q):
        ffk(model, data, q)

    rows = []
    t_p = best_per_call(pin_fk, pqs, repeats)
    t_o = best_per_call(our_fk_into, oqs, repeats)
    rows.append(("FK, all frames, in place (single calls)", t_p, t_o))
    # What a Pinocchio user calls for every frame's pose: one function.
    t_pf = best_per_call(pin_frames_fk, pqs, repeats)
    rows.append(("FK, all frames: framesForwardKinematics", t_pf, t_o))

    # The public call that allocates nothing: robot.fk(q, out=buf), checks included.
    def our_fk_out(q):
        ours_fk(q, out=buf)

    t_oo = best_per_call(our_fk_out, oqs, repeats)
    rows.append(("  ... ours: public robot.fk(q, out=)", t_pf, t_oo))
    t_o = best_per_call(ours_fk, oqs, repeats)
    rows.append(("FK, all frames, new array (single calls)", t_p, t_o))
    t_p = best_per_call(pin_fk_jac, pqs, repeats)
    t_o = best_per_call(our_fk_jac, oqs, repeats)
    rows.append(("FK + ee Jacobian (single calls)", t_p, t_o))

    # Batch.
    bqs = random_qs(robot, batch, seed=2)
    bp = np.ascontiguousarray(bqs[:, idx])
    upd1 = pin.updateFramePlacement

    def pin_batch():
        out = np.empty((batch, 4, 4))
        for i in range(batch):
            fk_(model, data, bp[i])
            out[i] = upd1(model, data, frame).homogeneous
        return out

    def our_batch():
        return robot.fk_batch(bqs, EE)

    a, b = pin_batch(), our_batch()
    assert np.abs(a - b).max() < 1e-9
    best_p = min(_timed(pin_batch) for _ in range(repeats))
    best_o = min(_timed(our_batch) for _ in range(repeats))
    rows.append((f"ee pose, batch of {batch} (per row)", best_p / batch, best_o / batch))
    return robot, rows


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def cargo_figures() -> str:
    """Runs `cargo bench --bench arm` and returns its quick per-call lines."""
    try:
        p = subprocess.run(
            ["cargo", "bench", "--bench", "arm", "--", "--warm-up-time", "0.5",
             "--measurement-time", "1"],
            cwd=ROOT, capture_output=True, text=True, timeout=900,
        )
    except (OSError, subprocess.TimeoutExpired) as e:
        return f"(cargo bench failed: {e})"
    lines = [l for l in p.stdout.splitlines() if re.search(r"ns/call", l)]
    crit = [l.strip() for l in p.stdout.splitlines() if l.strip().startswith(("arm_", "time:"))]
    return "\n".join(lines + crit[:40]) or f"(no figures; exit {p.returncode})\n{p.stderr[-2000:]}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--calls", type=int, default=20000, help="single calls per timing run")
    ap.add_argument("--batch", type=int, default=10000, help="rows of the batch comparison")
    ap.add_argument("--repeats", type=int, default=5, help="timing runs (the best is kept)")
    ap.add_argument("--cargo", action="store_true", help="also run cargo bench --bench arm")
    args = ap.parse_args(argv)

    print("How the comparison is made" + __doc__.split("How the comparison is made")[1])
    print(f"Python {platform.python_version()}, numpy {np.__version__}, Pinocchio {pin.__version__}, "
          f"{platform.machine()}, {os.cpu_count()} CPUs; calls {args.calls}, batch {args.batch}, "
          f"best of {args.repeats}\n")
    header = f"{'robot':<22} {'measure':<36} {'Pinocchio':>11} {'skillplan':>11} {'ratio':>7}"
    print(machine_line())
    print(header)
    print("-" * len(header))
    for name in ("ur5", "wam7"):
        robot, rows = bench_robot(name, args.calls, args.batch, args.repeats)
        label = f"{robot.name} ({robot.n_links} links, {robot.dof} dof)"
        for what, tp, to in rows:
            print(f"{label:<22} {what:<36} {tp * 1e6:>8.3f} us {to * 1e6:>8.3f} us {tp / to:>6.2f}x")
            label = ""
    print("\nratio = Pinocchio time / skillplan time (above 1: skillplan faster).")
    if args.cargo:
        print("\nRust side (cargo bench --bench arm; no Python in the loop):")
        print(cargo_figures())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
