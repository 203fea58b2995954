"""A task on a robot that is not ours, known only by its spec file and a short demonstrator:
the Franka Panda of ``example-robot-data`` stacks cube ``a`` on cube ``b``
(``examples/panda_stack``: ``task.toml``, ``demo.py``).

The spec loads on the third-party URDF, the demonstrator's recordings segment into exactly
the chain and agree with the robot's kinematics, skills are learned from them, and the chain
is planned from the spec alone with every skill done and ``a`` resting on ``b``. The full run
on seeds 1000-1019 is ``python examples/panda_stack/demo.py``.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from skillplan import arm

try:
    importlib.metadata.distribution("example-robot-data")
except importlib.metadata.PackageNotFoundError:
    pytest.skip("example-robot-data (the Panda URDF) is not installed", allow_module_level=True)

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "panda_stack"
_spec = importlib.util.spec_from_file_location("panda_stack_demo", EXAMPLE / "demo.py")
demo = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(demo)

CHAIN = ["APPROACH", "GRASP", "CARRY", "PLACE", "RELEASE", "RETREAT"]


@pytest.fixture(scope="module")
def task():
    return demo.load_task()


@pytest.fixture(scope="module")
def robot(task):
    return demo.load_robot(task)


@pytest.fixture(scope="module")
def recordings(task):
    return demo.demonstrations(task, n=4, seed=0)


@pytest.fixture(scope="module")
def skills(task, recordings):
    return arm.learn(task, recordings)


def yaw_error(a: np.ndarray, b: np.ndarray) -> float:
    """How far a's yaw is from b's, modulo the cube's quarter turns."""
    return abs(demo.wrap(demo.yaw_of(a) - demo.yaw_of(b), math.pi / 2))


def test_spec_loads_on_the_panda(task, robot):
    assert task.name == "panda_stack"
    assert task.chain == CHAIN
    assert task.objects == ["a", "b"]
    assert task.feature_names("PLACE")[:4] == ["time", "gripper", "b_dx", "b_dy"]
    assert task.feature_names("GRASP")[2] == "a_dx"
    assert robot.dof == 8 and robot.q_names[-1] == "panda_finger_joint1"
    # joint2 follows joint1: one command drives both fingers.
    assert robot.mimics["panda_finger_joint2"][0] == "panda_finger_joint1"
    # The end frame sits between the finger pads (the pads' centres 45.25 mm down the
    # fingers), wherever the arm is.
    rng = np.random.default_rng(1)
    for _ in range(5):
        q = rng.uniform(robot.lower, robot.upper)
        tcp = robot.fk(q, demo.END_FRAME)
        pads = [robot.fk(q, f) @ np.array([0.0, 0.0, 0.04525, 1.0])
                for f in ("panda_leftfinger", "panda_rightfinger")]
        mid = 0.5 * (pads[0] + pads[1])[:3]
        assert np.linalg.norm(mid - tcp[:3, 3]) < 5e-4
        gap = np.linalg.norm(pads[0][:3] - pads[1][:3])
        assert gap == pytest.approx(2 * q[7], abs=1e-9)
    # The file's robot is a placeholder that only the loader fills in.
    with pytest.raises(ValueError, match=r"task\.toml: robot\.urdf"):
        arm.Task.load(demo.TASK_FILE)


def test_demonstrations_segment_into_the_chain(task, robot, recordings):
    assert len(recordings) == 4
    starts = set()
    for rec in recordings:
        segs = rec.segments
        assert [s["name"] for s in segs] == CHAIN
        assert segs[0]["start"] == 0 and segs[-1]["end"] == len(rec)
        for s, t in zip(segs, segs[1:]):
            assert s["end"] == t["start"]
        # The recorded end frame is the Panda's FK of the recorded joints.
        for i in range(0, len(rec), 7):
            np.testing.assert_allclose(rec.ee[i], robot.fk(rec.q[i], demo.END_FRAME), atol=1e-12)
        seg = {s["name"]: s for s in segs}
        # Held from the step the jaw is closed on a until it opens, and only then.
        held = np.array([h == "a" for h in rec.held])
        closed = np.asarray(rec.gripper)
        assert not held[~closed].any()
        assert held[seg["CARRY"]["start"]:seg["PLACE"]["end"]].all()
        # Grasped at a's middle, a's faces between the fingers.
        g = seg["GRASP"]["end"] - 1
        a = rec.objects[g, 0]
        assert np.linalg.norm(rec.ee[g][:3, 3] - a[:3, 3]) < 0.006
        assert yaw_error(rec.ee[g], a) < 0.08
        # At the end a rests on b, square on it; b never moved.
        a, b = rec.objects[-1]
        assert a[2, 3] - b[2, 3] == pytest.approx(demo.CUBE, abs=1e-9)
        assert np.linalg.norm(a[:2, 3] - b[:2, 3]) < 0.006
        assert yaw_error(a, b) < 0.05
        assert (rec.objects[:, 1] == b).all()
        starts.add(tuple(np.round(rec.objects[0, :, :2, 3].ravel(), 3)))
    assert len(starts) == 4  # four different scenes


def test_skills_are_learned_for_the_chain(task, skills):
    assert sorted(skills) == sorted(CHAIN)
    for name in CHAIN:
        assert skills[name].feature_names == task.feature_names(name)


def test_a_plan_completes_with_every_skill_done(task, robot, skills, recordings):
    out = arm.plan(task, skills, recordings, 1000)
    assert out["completed"] and out["failure"] is None
    assert [s["name"] for s in out["skills"]] == CHAIN
    assert demo.all_done(out)
    vmax = robot.velocity_limits[:7] * demo.DT
    prev = None
    for s in out["skills"]:
        q = s["q"]
        if prev is not None:
            np.testing.assert_allclose(q[0], prev, atol=1e-12)  # starts where the last ended
        assert (q >= robot.lower - 1e-9).all() and (q <= robot.upper + 1e-9).all()
        assert (np.abs(np.diff(q[:, :7], axis=0)) <= vmax + 1e-9).all()
        for i in range(0, len(q), 5):
            np.testing.assert_allclose(s["ee"][i], robot.fk(q[i], demo.END_FRAME), atol=1e-9)
        prev = q[-1]
    held = {s["name"]: s["held"] for s in out["skills"]}
    assert held == {"APPROACH": None, "GRASP": "a", "CARRY": "a", "PLACE": "a",
                    "RELEASE": None, "RETREAT": None}


def pinned(a, b):
    """The task with both cubes at fixed places ``(x, y, yaw)``: a scene whose poses the
    test knows (``arm.plan`` returns no object poses)."""
    d = demo.task_dict()
    for o, (x, y, yaw) in zip(d["objects"], (a, b)):
        o["placement"] = {"x": [x, x], "y": [y, y], "yaw": [yaw, yaw]}
    return arm.Task.from_dict(d, origin=str(demo.TASK_FILE))


def test_the_plan_stacks_a_on_b(skills, recordings):
    a0, b0 = (0.5, -0.15, 0.4), (0.42, 0.12, -1.0)
    task = pinned(a0, b0)
    # Recordings belong to one spec: the same arrays, read against the pinned one.
    recs = [arm.Recording.from_arrays(task, r.time, r.q, r.gripper, r.objects) for r in recordings]
    out = arm.plan(task, skills, recs, 1)
    assert demo.all_done(out)
    scene = [demo.pose(demo.rot_z(yaw), [x, y, 0.5 * demo.CUBE]) for x, y, yaw in (a0, b0)]
    rec = demo.plan_recording(task, out, scene)
    a, b = rec.objects[-1]
    assert np.linalg.norm(a[:3, 3] - scene[0][:3, 3]) > 0.25  # a was carried over
    # a's bottom on b's top (the planner keeps it within 2 mm of b), centred and square.
    assert a[2, 3] - b[2, 3] == pytest.approx(demo.CUBE, abs=0.003)
    assert np.linalg.norm(a[:2, 3] - b[:2, 3]) < 0.008
    assert yaw_error(a, b) < 0.05
    # The plan read back as a recording: a is held from the grasp until released on b.
    names = [s["name"] for s in rec.segments]
    assert names[-1] == "RETREAT" and "CARRY" in names and "PLACE" in names
    assert rec.held[-1] is None
    carry = next(s for s in rec.segments if s["name"] == "CARRY")
    assert all(h == "a" for h in rec.held[carry["start"]:carry["end"]])
