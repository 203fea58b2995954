"""skillplan.arm on third-party URDF files: every robot of the ``example-robot-data`` package
(PyPI, the collection Pinocchio's own examples use) against Pinocchio.

For each URDF file that Pinocchio loads (``pin.buildModelFromUrdf``, its default build, which
reads no ``<mimic>``: every mimic joint is an independent joint there), ours must load too,
and every link frame must agree with Pinocchio's within 1e-9 on a few random configurations.
Our ``q`` is mapped onto Pinocchio's by joint name, as in ``test_arm.py``: a continuous joint
is ``(cos, sin)`` in Pinocchio (``nq = 2``), a mimic joint gets ``multiplier * q[j] + offset``
from the joint it follows (read from the URDF itself). What ours tolerated is in
``Robot.warnings``; a file Pinocchio refuses must be refused by ours as well.
"""

from __future__ import annotations

import importlib.metadata
import math
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from skillplan import arm

pin = pytest.importorskip("pinocchio")

TOL = 1e-9
N_RANDOM = 5


def _robots_dir() -> Path:
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        pytest.skip("example-robot-data is not installed", allow_module_level=True)
    d = Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))
    if not d.is_dir():
        pytest.skip(f"example-robot-data has no robots folder at {d}", allow_module_level=True)
    return d


ROBOTS = _robots_dir()
# package://example-robot-data/robots/... resolves against the share folder.
PACKAGE_ROOT = ROBOTS.parent.parent
FILES = sorted(ROBOTS.rglob("*.urdf"))


def pin_model(path: Path):
    """Pinocchio's model of the file, or None where Pinocchio refuses it."""
    try:
        return pin.buildModelFromUrdf(str(path))
    except Exception:  # Pinocchio raises RuntimeError or ValueError, by version
        return None


def load_ours(path: Path) -> arm.Robot:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # listed in robot.warnings, checked below
        return arm.Robot.from_urdf(path, package_root=PACKAGE_ROOT)


def urdf_mimics(path: Path) -> dict:
    """``{joint: (followed joint, multiplier, offset)}`` as the file writes them."""
    out = {}
    for j in ET.parse(path).getroot().iter("joint"):
        m = j.find("mimic")
        if m is not None:
            out[j.get("name")] = (
                m.get("joint"),
                float(m.get("multiplier", 1.0)),
                float(m.get("offset", 0.0)),
            )
    return out


class PinFrames:
    """Pinocchio's model with our ``q`` mapped onto its configuration by joint name."""

    def __init__(self, robot: arm.Robot, model, path: Path):
        self.model, self.data = model, model.createData()
        self.frames = [model.getFrameId(n, pin.FrameType.BODY) for n in robot.link_names]
        missing = [n for n, f in zip(robot.link_names, self.frames) if f >= model.nframes]
        assert not missing, f"links without a Pinocchio body frame: {missing}"
        ours = {n: i for i, n in enumerate(robot.q_names)}
        mimics = urdf_mimics(path)
        # (Pinocchio idx_q, nq of the joint, our index, multiplier, offset)
        self.assign = []
        for jid in range(1, model.njoints):
            name, j = model.names[jid], model.joints[jid]
            assert j.nv == 1, f"{name}: only 1-dof joints are mapped (nv = {j.nv})"
            if name in ours:
                k, mult, off = ours[name], 1.0, 0.0
            else:
                src, mult, off = mimics[name]
                k = ours[src]
            self.assign.append((j.idx_q, j.nq, k, mult, off))

    def q(self, q: np.ndarray) -> np.ndarray:
        qp = np.zeros(self.model.nq)
        for iq, nq, k, mult, off in self.assign:
            v = mult * q[k] + off
            if nq == 2:  # continuous (revolute unbounded): (cos, sin)
                qp[iq : iq + 2] = (math.cos(v), math.sin(v))
            else:
                qp[iq] = v
        return qp

    def frames_at(self, q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(self.model, self.data, self.q(q))
        return np.array([self.data.oMf[f].homogeneous for f in self.frames])


def random_qs(robot: arm.Robot, n: int, seed: int) -> np.ndarray:
    """Within the limits; +-pi where a limit is infinite, and a zero range stays at it."""
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.lower), robot.lower, -math.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, math.pi)
    return lo + (hi - lo) * rng.random((n, robot.dof))


def _id(path: Path) -> str:
    return str(path.relative_to(ROBOTS))


@pytest.mark.parametrize("path", FILES, ids=_id)
def test_fk_matches_pinocchio(path: Path):
    model = pin_model(path)
    if model is None:
        with pytest.raises(ValueError):
            load_ours(path)
        return
    robot = load_ours(path)
    p = PinFrames(robot, model, path)
    worst = 0.0
    for q in random_qs(robot, N_RANDOM, seed=7):
        worst = max(worst, float(np.abs(robot.fk(q) - p.frames_at(q)).max()))
    assert worst < TOL, f"{_id(path)}: max |FK - Pinocchio| = {worst:.2e}"


def test_the_collection_loads():
    """The numbers the README gives: how many files there are, how many Pinocchio and ours
    load, and how far apart the frames are at worst."""
    n_pin = n_ours = 0
    worst = 0.0
    for path in FILES:
        model = pin_model(path)
        if model is None:
            continue
        n_pin += 1
        robot = load_ours(path)
        n_ours += 1
        p = PinFrames(robot, model, path)
        for q in random_qs(robot, N_RANDOM, seed=8):
            worst = max(worst, float(np.abs(robot.fk(q) - p.frames_at(q)).max()))
    print(f"example-robot-data: {len(FILES)} URDF files, Pinocchio loads {n_pin}, ours {n_ours}; "
          f"max |FK - Pinocchio| = {worst:.1e}")
    assert n_ours == n_pin >= len(FILES) - 1
    assert worst < TOL


def test_tolerated_cases_are_warned():
    """The files that bend the format load with a warning naming what was tolerated, and
    ``from_urdf`` issues it as a ``UserWarning``."""
    cases = {
        "double_pendulum_description/urdf/double_pendulum.urdf": "unbounded",
        "alex_description/urdf/alex_psyonic_hands.urdf": "mimics 'index_q1'",
        "talos_data/robots/talos_full_v2.urdf": "three slashes",
        "icub_description/robots/icub.urdf": "<texture>",
    }
    for rel, needle in cases.items():
        path = ROBOTS / rel
        if not path.exists():
            continue  # another version of the package
        with pytest.warns(UserWarning, match="") as caught:
            robot = arm.Robot.from_urdf(path, package_root=PACKAGE_ROOT)
        assert any(needle in w for w in robot.warnings), (rel, robot.warnings)
        assert len(caught) == len(robot.warnings)
        assert all(str(path) in str(w.message) for w in caught)
    quiet = ROBOTS / "ur_description/urdf/ur5_robot.urdf"
    if quiet.exists():
        assert arm.Robot.from_urdf(quiet, package_root=PACKAGE_ROOT).warnings == []
