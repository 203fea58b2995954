"""``arm.Scene`` from a task's spec (poses, ``(x, y, yaw)`` placements on the table, a dict of
either, the seeded random scene, the table alone) and ``arm.execute`` in it: a scripted grasp
and lift of the link, a place of the link against a node face that mates it, and a fast
sweep that knocks a node over, all in rapier with the spec's physics and hand (the UR5's,
through a spec of the assembly's objects on the workshop's robot)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from skillplan import arm

DT = 0.01
LINK_Z = 0.028  # the link's centre resting on its end discs
NODE_Z = 0.028  # the cube's centre
UR5_SEED = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0, 0.0425])


def assembly_on_ur5() -> arm.Task:
    """The assembly task's table and objects with the workshop's robot (the UR5 and its
    gripper)."""
    spec = arm.Task.builtin("assembly").to_dict()
    spec["robot"] = arm.Task.builtin("workshop").to_dict()["robot"]
    spec["name"] = "assembly_ur5"
    return arm.Task.from_dict(spec)


@pytest.fixture(scope="module")
def ur5_task():
    return assembly_on_ur5()


@pytest.fixture(scope="module")
def ur5():
    return arm.Robot.ur5()


def yaw_pose(x: float, y: float, z: float, yaw: float) -> np.ndarray:
    t = np.eye(4)
    c, s = math.cos(yaw), math.sin(yaw)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:3, 3] = [x, y, z]
    return t


# --- scenes -------------------------------------------------------------------------------


def test_placements_poses_and_dicts_give_the_same_scene():
    by_rows = arm.Scene.from_task("assembly", [(0.45, 0.1, 0.3), (0.4, -0.2, -1.0)])
    by_name = arm.Scene.from_task("assembly", {"node": (0.4, -0.2, -1.0), "link": (0.45, 0.1, 0.3)})
    poses = np.stack([yaw_pose(0.45, 0.1, LINK_Z, 0.3), yaw_pose(0.4, -0.2, NODE_Z, -1.0)])
    by_pose = arm.Scene.from_task(arm.Task.builtin("assembly"), poses)
    mixed = arm.Scene.from_task("assembly", [poses[0], (0.4, -0.2, -1.0)])
    mixed_dict = arm.Scene.from_task("assembly", {"link": poses[0], "node": np.array([0.4, -0.2, -1.0])})
    again = arm.Scene.from_task("assembly", by_rows)  # a Scene's poses
    for s in (by_rows, by_name, by_pose, mixed, mixed_dict, again):
        assert s.task == "assembly" and s.object_names == ["link", "node"]
        assert s.obstacle_names == ["table", "link", "node"]
        for i, (_, _, p) in enumerate(s.objects):
            np.testing.assert_allclose(p, poses[i], atol=1e-12)
    assert [k for _, k, _ in by_rows.objects] == ["beam", "cube"]
    assert not by_rows.pose("link").flags.writeable
    assert repr(by_rows) == "Scene('assembly', objects=['link', 'node'])"


def test_the_table_alone_and_the_tables_of_tasks():
    empty = arm.Scene.empty()
    assert empty.task is None and empty.objects == [] and empty.object_names == []
    assert empty.obstacle_names == ["table"]
    pose, size = empty.table
    assert size == (1.2, 1.0, 0.04)
    np.testing.assert_allclose(pose[:3, 3], [0.35, 0.0, -0.02])
    # A task's table is its spec's.
    spec = arm.Task.builtin("workshop").to_dict()
    spec["scene"]["table_top"] = 0.1
    spec["scene"]["table_size"] = [1.0, 0.8, 0.05]
    raised = arm.Scene.from_task(arm.Task.from_dict(spec), [(0.45, -0.15, 0.0), (0.45, 0.2, 0.0)])
    pose, size = raised.table
    assert size == (1.0, 0.8, 0.05)
    np.testing.assert_allclose(pose[:3, 3], [0.35, 0.0, 0.075])
    # Resting on it: the vise's box (0.12 high) centred 0.06 above the top.
    assert raised.pose("vise")[2, 3] == pytest.approx(0.16)


def test_scene_errors_name_the_problem():
    with pytest.raises(ValueError, match=r"\(2, 4, 4\) poses or \(2, 3\) \(x, y, yaw\) placements"):
        arm.Scene.from_task("assembly", [(0.4, 0.0, 0.0)])
    with pytest.raises(ValueError, match=r"\(2, 4, 4\)"):
        arm.Scene.from_task("assembly", np.stack([np.eye(4)] * 3))
    with pytest.raises(ValueError, match="missing \\['node'\\]"):
        arm.Scene.from_task("assembly", {"link": (0.4, 0.0, 0.0)})
    with pytest.raises(ValueError, match="the pose of 'node' must be a \\(4, 4\\) pose or \\(x, y, yaw\\)"):
        arm.Scene.from_task("assembly", {"link": (0.4, 0.0, 0.0), "node": (0.4, 0.2)})
    with pytest.raises(ValueError, match="the placement of 'link' must be finite"):
        arm.Scene.from_task("assembly", [(math.nan, 0.0, 0.0), (0.4, 0.2, 0.0)])
    bad = yaw_pose(0.4, 0.0, LINK_Z, 0.0)
    bad[0, 0] = 2.0
    with pytest.raises(ValueError, match="the pose of 'link'.*orthonormal"):
        arm.Scene.from_task("assembly", [bad, (0.4, 0.2, 0.0)])
    with pytest.raises(ValueError, match="poses must be"):
        arm.Scene.from_task("assembly", None)
    spec = arm.Task.builtin("assembly").to_dict()
    del spec["objects"][0]["placement"]
    with pytest.raises(ValueError, match="no placement"):
        arm.Scene.random(arm.Task.from_dict(spec), seed=1)
    with pytest.raises(ValueError, match="seed"):
        arm.Scene.random("assembly", seed=-1)
    with pytest.raises(TypeError, match="Scene.from_task, Scene.random or Scene.empty"):
        arm.Scene(object())


# --- execution in rapier ------------------------------------------------------------------


def down(p, along) -> np.ndarray:
    """The grasp frame at ``p`` pointing down (z to -z) with the finger axis (y) along the
    horizontal ``along``."""
    y = np.asarray(along, dtype=float) / np.linalg.norm(along)
    z = np.array([0.0, 0.0, -1.0])
    t = np.eye(4)
    t[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    t[:3, 3] = p
    return t


class Script:
    """A scripted trajectory: straight-line moves of the grasp frame by IK, gripper commands."""

    def __init__(self, robot: arm.Robot, start: np.ndarray):
        self.robot = robot
        self.q = robot.ik("grasp_link", start, q0=UR5_SEED)["q"]
        self.pose = start
        self.rows, self.grip, self.close = [], [], False

    def push(self):
        self.rows.append(self.q.copy())
        self.grip.append(self.close)

    def move_to(self, target: np.ndarray, seconds: float):
        # Every move here keeps the orientation: the position is interpolated.
        np.testing.assert_allclose(target[:3, :3], self.pose[:3, :3], atol=1e-12)
        n = max(round(seconds / DT), 1)
        a = self.pose
        for i in range(1, n + 1):
            p = a.copy()
            p[:3, 3] = a[:3, 3] + (target[:3, 3] - a[:3, 3]) * i / n
            self.q = self.robot.ik("grasp_link", p, q0=self.q)["q"]
            self.push()
        self.pose = target

    def hold(self, close: bool, seconds: float):
        self.close = close
        for _ in range(round(seconds / DT)):
            self.push()

    def turn(self, k: int, delta: float, seconds: float):
        n = max(round(seconds / DT), 1)
        q0 = self.q[k]
        for i in range(1, n + 1):
            self.q[k] = q0 + delta * i / n
            self.push()
        self.pose = self.robot.fk(self.q, "grasp_link")

    def run(self, scene: arm.Scene, **config):
        return arm.execute(self.robot, scene, np.array(self.rows), self.grip, DT, **config)


ACROSS = (1.0, 0.0, 0.0)  # the beam runs along y at yaw 0: the fingers close along x


def test_grasp_and_lift_the_link(ur5_task, ur5):
    scene = arm.Scene.from_task(ur5_task, {"link": (0.45, 0.15, 0.0), "node": (0.45, -0.25, 0.0)})
    s = Script(ur5, down([0.45, 0.15, 0.20], ACROSS))
    s.hold(False, 0.3)
    s.move_to(down([0.45, 0.15, LINK_Z], ACROSS), 1.0)
    s.hold(True, 0.5)
    s.move_to(down([0.45, 0.15, 0.25], ACROSS), 1.0)
    s.hold(True, 0.5)
    rep = s.run(scene)
    assert rep["grasped"] == "link" and rep["ever_grasped"] == ["link"]
    assert rep["final_poses"][0, 2, 3] - LINK_Z > 0.10
    assert rep["max_height"][0] - LINK_Z > 0.10
    assert rep["mated"] == [] and not rep["knocked_over"]
    assert rep["contacts"] == [] and rep["collisions"] == 0
    # The link follows the grasp frame (within about 1 cm, the hand top down on it).
    held = ur5.fk(s.rows[-1], "grasp_link")
    assert np.linalg.norm(held[:3, 3] - rep["final_poses"][0, :3, 3]) < 0.01
    # The node stays where it was.
    np.testing.assert_allclose(rep["final_poses"][1], scene.pose("node"), atol=5e-3)


def test_place_the_link_on_a_node_face_mates_it(ur5_task, ur5):
    scene = arm.Scene.from_task(ur5_task, {"link": (0.45, 0.15, 0.0), "node": (0.45, -0.2, 0.0)})
    # The node's +y face is at y = -0.2 + 0.028; the link's -y end 0.122 from its centre.
    mate_y = -0.2 + 0.028 + 0.122
    s = Script(ur5, down([0.45, 0.15, 0.20], ACROSS))
    s.hold(False, 0.3)
    s.move_to(down([0.45, 0.15, LINK_Z], ACROSS), 1.0)
    s.hold(True, 0.5)
    s.move_to(down([0.45, 0.15, 0.10], ACROSS), 0.7)
    s.move_to(down([0.45, mate_y + 0.01, 0.10], ACROSS), 1.0)
    s.move_to(down([0.45, mate_y + 0.01, LINK_Z + 0.001], ACROSS), 0.7)
    s.move_to(down([0.45, mate_y - 0.001, LINK_Z + 0.001], ACROSS), 0.6)
    s.hold(False, 0.5)
    s.move_to(down([0.45, mate_y, 0.2], ACROSS), 0.7)
    s.hold(False, 0.5)
    rep = s.run(scene)
    assert rep["mated"] == [("link", "node")]
    assert rep["grasped"] is None and rep["ever_grasped"] == ["link"]
    # Link and node end face to face, 0.150 centre to centre.
    d = rep["final_poses"][0, :3, 3] - rep["final_poses"][1, :3, 3]
    assert abs(np.linalg.norm(d) - 0.150) < 0.005, d
    assert not rep["knocked_over"] and rep["contacts"] == []


def test_a_fast_sweep_knocks_a_node_over(ur5_task, ur5):
    start = np.array([0.45, 0.25, 0.04])
    r = math.hypot(start[0], start[1])
    # The node on the sweep's arc; the link behind where the sweep starts, out of its way.
    scene = arm.Scene.from_task(ur5_task, {"link": (0.25, 0.35, 0.0), "node": (r, 0.0, 0.0)})
    theta = math.atan2(start[1], start[0])
    s = Script(ur5, down(start, (math.sin(theta), -math.cos(theta), 0.0)))  # a finger leads
    s.hold(False, 0.2)
    s.turn(0, -1.0, 0.25)  # 4 rad/s about the base
    s.hold(False, 1.5)
    rep = s.run(scene)
    assert rep["knocked_over"]
    assert "node" in rep["displaced"] or "node" in rep["tipped"]
    assert "link" not in rep["displaced"] and "link" not in rep["tipped"]
    assert any(c["other"] == "node" for c in rep["contacts"]), rep["contacts"]
    assert rep["contact_links"] and rep["ever_grasped"] == []
    # The spec's failure thresholds decide what counts; the keywords override them.
    lenient = s.run(scene, displacement_threshold=10.0, tip_threshold=math.pi)
    assert not lenient["knocked_over"] and lenient["displaced"] == [] and lenient["tipped"] == []
