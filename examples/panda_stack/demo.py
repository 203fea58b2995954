"""Panda stack: a scripted demonstrator for ``task.toml`` and the planning run on new scenes.

The task (a Franka Panda stacks cube ``a`` on cube ``b``) is known to the library only
through ``task.toml`` and the recordings this script makes, as a user's own task would be:
per step the time, the joint values, the gripper command and the object poses, turned into
``arm.Recording.from_arrays``. The demonstrator moves the TCP along noisy minimum-jerk
segments (tracked by IK from the previous configuration) through APPROACH, GRASP, CARRY,
PLACE, RELEASE and RETREAT on random scenes drawn from the spec's placement ranges.

    python examples/panda_stack/demo.py            # learn from 4 demos, plan seeds 1000-1019
    python examples/panda_stack/demo.py 3000 20    # another block of seeds

Needs the PyPI package ``example-robot-data`` (the Panda's URDF).
"""

from __future__ import annotations

import importlib.metadata
import math
import sys
import time
import tomllib
from pathlib import Path
from typing import Dict, List, Tuple

import numpy as np

from skillplan import arm

TASK_FILE = Path(__file__).with_name("task.toml")
END_FRAME = "panda_hand_tcp"
DT = 0.05  # s per recorded step (the planner's step too)
CUBE = 0.05  # edge (m), as in task.toml
FINGER_OPEN = 0.04
# The finger joint when closed on a cube: the pads' inner faces sit at the joint value, so
# half the cube's width, a quarter millimetre in (the rubber gives).
FINGER_ON_CUBE = 0.5 * CUBE - 0.00025
FINGER_SPEED = 0.2  # m/s, the URDF's velocity limit


def panda_paths() -> Tuple[Path, Path]:
    """The Panda URDF of ``example-robot-data`` and the folder ``package://example-robot-data``
    resolves against. Raises ``ModuleNotFoundError`` when the package is missing."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        msg = "the Panda URDF comes with: pip install example-robot-data"
        raise ModuleNotFoundError(msg) from None
    robots = Path(dist.locate_file("cmeel.prefix/share/example-robot-data/robots"))
    return robots / "panda_description" / "urdf" / "panda.urdf", robots.parent.parent


def task_dict(path: Path = TASK_FILE) -> Dict:
    """``task.toml`` as data with its robot placeholders filled in (the file cannot name a
    machine's folder)."""
    doc = tomllib.loads(path.read_text())
    urdf, root = panda_paths()
    doc["robot"]["urdf"] = str(urdf)
    doc["robot"]["package_root"] = str(root)
    return doc


def load_task(path: Path = TASK_FILE) -> arm.Task:
    """The task of ``task.toml`` on this machine's Panda URDF."""
    return arm.Task.from_dict(task_dict(path), origin=str(path))


def load_robot(task: arm.Task) -> arm.Robot:
    """The task's robot (the URDF its spec names)."""
    r = task.to_dict()["robot"]
    return arm.Robot.from_urdf(r["urdf"], package_root=r["package_root"])


# --- rotations: 3x3 matrices, quaternions [x, y, z, w] for slerp --------------------------


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp = math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return rot_z(y) @ ry @ rx


DOWN = rot_rpy(math.pi, 0.0, 0.0)  # the TCP pointing down, its x along base x


def quat(m: np.ndarray) -> np.ndarray:
    t = np.trace(m)
    if t > 0:
        s = 2.0 * math.sqrt(1.0 + t)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0] * 4
        q[i] = 0.25 * s
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
        q[3] = (m[k, j] - m[j, k]) / s
    return np.array(q)


def mat(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def slerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    qa, qb = quat(a), quat(b)
    d = float(qa @ qb)
    if d < 0:
        qb, d = -qb, -d
    if d > 0.9995:
        return mat(qa + s * (qb - qa))
    th = math.acos(d)
    return mat((math.sin((1 - s) * th) * qa + math.sin(s * th) * qb) / math.sin(th))


def pose(r: np.ndarray, p) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = r
    t[:3, 3] = p
    return t


def yaw_of(t: np.ndarray) -> float:
    return math.atan2(t[1, 0], t[0, 0])


def wrap(a: float, period: float) -> float:
    """``a`` into ``[-period / 2, period / 2)``."""
    return (a + 0.5 * period) % period - 0.5 * period


# --- scenes -------------------------------------------------------------------------------


def random_scene(doc: Dict, rng: np.random.Generator) -> List[np.ndarray]:
    """Object poses drawn from the spec's placement ranges, resting upright on the table,
    footprints (the cubes' bounding discs plus the scene's clearance) apart."""
    top = doc["scene"]["table_top"]
    gap = doc["scene"]["clearance"]
    while True:
        poses = []
        for o in doc["objects"]:
            p = o["placement"]
            x, y, yaw = (rng.uniform(*p[k]) for k in ("x", "y", "yaw"))
            half = 0.5 * o["shapes"][0]["box"][2]
            poses.append(pose(rot_z(yaw), [x, y, top + half]))
        radius = math.sqrt(2.0) * 0.5 * CUBE
        if np.linalg.norm(poses[0][:2, 3] - poses[1][:2, 3]) > 2 * radius + gap:
            return poses


# --- the demonstrator ---------------------------------------------------------------------


class Demonstrator:
    """Records one demonstration: moves the TCP, tracks it by IK, keeps the objects."""

    def __init__(self, robot: arm.Robot, q0: np.ndarray, objects: List[np.ndarray], rng):
        self.robot = robot
        self.rng = rng
        self.q = q0.copy()
        self.finger = FINGER_OPEN
        self.closed = False
        self.objects = [o.copy() for o in objects]
        self.held_rel = None  # a in the TCP frame while held
        self.T = robot.fk(self.q, END_FRAME)
        self.rows: Dict[str, list] = {"q": [], "gripper": [], "objects": []}
        self.record()

    def record(self) -> None:
        self.rows["q"].append(self.q.copy())
        self.rows["gripper"].append(self.closed)
        self.rows["objects"].append(np.stack(self.objects))

    def track(self, target: np.ndarray) -> None:
        # IK from the previous configuration: the arm moves continuously.
        sol = self.robot.ik(END_FRAME, target, q0=self.q, restarts=0, max_iterations=200,
                            position_tolerance=1e-5, angle_tolerance=1e-4)
        self.q = np.array(sol["q"])
        self.q[7] = self.finger
        self.T = self.robot.fk(self.q, END_FRAME)
        if self.held_rel is not None:
            self.objects[0] = self.T @ self.held_rel

    def move(self, target: np.ndarray, duration: float, jitter: float = 2e-4) -> None:
        """A minimum-jerk move of the TCP to ``target`` over about ``duration`` s, with a
        tremor of ``jitter`` m per step."""
        start = self.T.copy()
        n = max(2, int(round(duration * self.rng.uniform(0.85, 1.15) / DT)))
        for i in range(1, n + 1):
            s = i / n
            s = 10 * s**3 - 15 * s**4 + 6 * s**5
            p = (1 - s) * start[:3, 3] + s * target[:3, 3]
            if i < n:
                p = p + self.rng.normal(0.0, jitter, 3)
            self.track(pose(slerp(start[:3, :3], target[:3, :3], s), p))
            self.record()

    def hold(self, duration: float) -> None:
        for _ in range(max(1, int(round(duration / DT)))):
            self.track(self.T)
            self.record()

    def grip(self, close: bool, on: float) -> None:
        """Close the jaw onto ``on`` (taking a) or open it, at the finger's speed."""
        self.closed = close
        goal = on if close else FINGER_OPEN
        if not close and self.held_rel is not None:
            # Let go: a settles onto what is below it (b's top).
            self.held_rel = None
            a = self.objects[0]
            a[2, 3] = self.objects[1][2, 3] + CUBE
            a[:3, :3] = rot_z(yaw_of(a))
        step = FINGER_SPEED * DT
        while abs(self.finger - goal) > 1e-9:
            self.finger += float(np.clip(goal - self.finger, -step, step))
            self.q[7] = self.finger
            self.record()
        if close:
            self.held_rel = np.linalg.inv(self.T) @ self.objects[0]

    def recording(self, task: arm.Task) -> arm.Recording:
        n = len(self.rows["q"])
        return arm.Recording.from_arrays(
            task,
            np.arange(n) * DT,
            np.array(self.rows["q"]),
            np.array(self.rows["gripper"], dtype=bool),
            np.array(self.rows["objects"]),
        )


def demonstrate(task: arm.Task, robot: arm.Robot, doc: Dict, rng) -> arm.Recording:
    """One noisy demonstration of the stack on a random scene."""
    a, b = random_scene(doc, rng)
    home = np.array(doc["robot"]["home"])
    s = doc["robot"]["start"]
    start = pose(rot_z(rng.normal(0.0, 0.1)) @ rot_rpy(*s["rpy"]),
                 np.array(s["xyz"]) + rng.uniform(-0.03, 0.03, 3))
    q0 = np.array(robot.ik(END_FRAME, start, q0=home, restarts=0, null_space_gain=0.0)["q"])
    q0[7] = FINGER_OPEN
    d = Demonstrator(robot, q0, [a, b], rng)

    # APPROACH: above a, the hand turned onto a's faces by the smallest turn.
    yaw = yaw_of(d.T)
    grasp_yaw = yaw + wrap(yaw_of(a) - yaw, math.pi / 2) + rng.normal(0.0, 0.02)
    r_grasp = rot_z(grasp_yaw) @ DOWN
    offset = r_grasp @ np.array([rng.normal(0.0, 0.002), rng.normal(0.0, 0.0005), 0.0])
    g = a[:3, 3] + offset + [0.0, 0.0, rng.normal(0.002, 0.001)]
    above = g + [0.0, 0.0, rng.uniform(0.07, 0.1)]
    d.move(pose(r_grasp, above), 1.8)
    # GRASP: down to the cube's middle, close.
    d.move(pose(r_grasp, g), 1.0)
    d.hold(0.1)
    d.grip(True, FINGER_ON_CUBE)
    d.hold(0.5)
    # CARRY: up, over b (a's faces turned onto b's), down to a few cm above it.
    d.move(pose(r_grasp, g + [0.0, 0.0, rng.uniform(0.08, 0.11)]), 0.8)
    a_in_hand = yaw_of(d.objects[0]) - yaw_of(d.T)
    hand = yaw_of(d.T)
    hand_yaw = hand + wrap(yaw_of(b) + rng.normal(0.0, 0.015) - a_in_hand - hand, math.pi / 2)
    r_place = rot_z(hand_yaw) @ DOWN
    # The TCP over b such that a's centre is over b's (a sits off the TCP by its grasp).
    a_off = d.held_rel[:3, 3]
    top = b[2, 3] + 0.5 * CUBE
    seat = np.array([*b[:2, 3], top + 0.5 * CUBE])
    seat += [*rng.normal(0.0, 0.0015, 2), rng.uniform(0.0005, 0.002)]  # a hair above b

    def tcp_at(centre):
        return centre - r_place @ a_off

    d.move(pose(r_place, tcp_at(seat + [0.0, 0.0, rng.uniform(0.06, 0.08)])), 1.5)
    # PLACE: down onto b (the segmentation starts it 3 cm above), hold a moment.
    d.move(pose(r_place, tcp_at(seat)), 1.2)
    d.hold(0.2)
    # RELEASE: open, wait, lift the hand clear of a's top.
    d.grip(False, FINGER_OPEN)
    d.hold(0.2)
    d.move(d.T @ pose(np.eye(3), [0.0, 0.0, -0.04]), 0.7)
    # RETREAT: up and back.
    back = d.T[:3, 3] + [rng.uniform(-0.1, 0.0), rng.uniform(-0.05, 0.05), rng.uniform(0.15, 0.2)]
    d.move(pose(d.T[:3, :3], back), 1.4)
    d.hold(0.1)
    return d.recording(task)


def demonstrations(task: arm.Task, n: int = 4, seed: int = 0) -> List[arm.Recording]:
    """``n`` noisy demonstrations of the stack on random scenes of ``seed``; every one
    segments into the task's chain (a draw that does not, or whose IK fails, is redrawn)."""
    doc = task.to_dict()
    robot = load_robot(task)
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        try:
            rec = demonstrate(task, robot, doc, rng)
        except ValueError:  # IK did not converge: another scene
            continue
        if [s["name"] for s in rec.segments] == task.chain:
            out.append(rec)
    return out


def plan_recording(task: arm.Task, result: Dict, objects: List[np.ndarray]) -> arm.Recording:
    """A completed plan of ``arm.plan`` as a recording, given the scene it was planned on
    (``objects``: a's and b's poses at the start; ``arm.plan`` does not return them): a
    rests until GRASP's end, follows the TCP rigidly while CARRY and PLACE hold it and stays
    where PLACE left it (the planner's kinematic world does not drop it)."""
    q, grip, ee, names = [], [], [], []
    for k, s in enumerate(result["skills"]):
        first = 0 if k == 0 else 1  # a skill's step 0 is the previous one's last
        q.append(s["q"][first:])
        grip.append(s["gripper"][first:])
        ee.append(s["ee"][first:])
        names += [s["name"]] * (len(s["gripper"]) - first)
    q, grip, ee = np.concatenate(q), np.concatenate(grip), np.concatenate(ee)
    a0, b = objects
    poses = np.empty((len(q), 2, 4, 4))
    poses[:, 1] = b
    rel = None
    end_of = {n: max(i for i, m in enumerate(names) if m == n) for n in set(names)}
    for i in range(len(q)):
        if rel is not None and names[i] in ("CARRY", "PLACE"):
            poses[i, 0] = ee[i] @ rel
        else:
            poses[i, 0] = poses[i - 1, 0] if i else a0
        if i == end_of["GRASP"]:
            rel = np.linalg.inv(ee[i]) @ poses[i, 0]
    return arm.Recording.from_arrays(task, np.arange(len(q)) * DT, q, grip.astype(bool), poses)


def all_done(result: Dict) -> bool:
    """The chain completed and every skill's ``done`` holds at its end."""
    return bool(result["completed"]) and all(s["done"] for s in result["skills"])


def main(argv: List[str]) -> int:
    """Trials on seeds FIRST.. (default 1000, 20 of them): planned and executed in rapier."""
    first = int(argv[1]) if len(argv) > 1 else 1000
    count = int(argv[2]) if len(argv) > 2 else 20
    task = load_task()
    recordings = demonstrations(task, n=4, seed=0)
    skills = arm.learn(task, recordings)
    runs = arm.trials(task, skills, recordings, range(first, first + count))
    for t in runs:
        print(f"seed {t.seed}: {'ok' if t.success else t.failure} ({t.plan_seconds:.2f} s)")
    s = arm.summarize(runs)
    print(f"{s['successes']}/{s['n']} trials succeeded in rapier; planning time per skill "
          f"median {s['median_skill_plan_seconds']:.2f} s, "
          f"90th percentile {s['p90_skill_plan_seconds']:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
