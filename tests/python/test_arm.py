"""skillplan.arm: our kinematics against Pinocchio on the shipped URDF files, IK round trips,
bad input, and smoke tests of the collision queries and of execution.

Pinocchio (PyPI ``pin``, imported as ``pinocchio``) reads the same URDF files. Its joint
order is its own, so our ``q`` is mapped onto Pinocchio's by joint name. Both robots have a
mimic joint (the right finger follows the left one): Pinocchio 4 models it when the model
is built with ``mimic=True`` (then ``nq`` equals our ``dof``); with ``mimic=False`` the
mimic joint is an independent joint, and we set it to ``multiplier * q[j] + offset``
ourselves. Both builds are compared on every link frame.
"""

from __future__ import annotations

import copy
import math
import os
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from skillplan import arm

pin = pytest.importorskip("pinocchio")

ROBOTS = ("ur5", "wam7")
N_RANDOM = 1000
TOL = 1e-9


def urdf_path(name: str) -> str:
    return os.path.join(arm.robots_dir(), f"{name}.urdf")


def load(name: str) -> arm.Robot:
    return arm.Robot.ur5() if name == "ur5" else arm.Robot.wam7()


def random_qs(robot: arm.Robot, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.where(np.isfinite(robot.lower), robot.lower, -math.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, math.pi)
    return lo + (hi - lo) * rng.random((n, robot.dof))


class PinModel:
    """A Pinocchio model of one URDF file with our ``q`` mapped onto its own."""

    def __init__(self, robot: arm.Robot, path: str, mimic: bool):
        self.model = pin.buildModelFromUrdf(path, mimic=mimic)
        self.data = self.model.createData()
        m = self.model
        # Our link names -> Pinocchio body frames.
        self.frames = [m.getFrameId(name, pin.FrameType.BODY) for name in robot.link_names]
        assert all(f < m.nframes for f in self.frames), "a link without a Pinocchio frame"
        ours = {n: i for i, n in enumerate(robot.q_names)}
        # Mimic parameters read from the URDF itself (not from our model).
        mimics = {}
        for j in ET.parse(path).getroot().iter("joint"):
            mm = j.find("mimic")
            if mm is not None:
                mimics[j.get("name")] = (
                    mm.get("joint"),
                    float(mm.get("multiplier", 1.0)),
                    float(mm.get("offset", 0.0)),
                )
        # Each Pinocchio configuration entry from ours: (pin idx_q, our index, mult, offset);
        # and the velocity map M (nv x dof) with dq_pin = M dq_ours.
        self.assign = []
        self.M = np.zeros((m.nv, robot.dof))
        for jid in range(1, m.njoints):
            name = m.names[jid]
            j = m.joints[jid]
            if mimic and name in mimics:
                continue  # Pinocchio drives it from the joint it follows
            assert j.nq == 1 and j.nv == 1, f"{name}: only 1-dof joints are mapped"
            if name in ours:
                k, mult, off = ours[name], 1.0, 0.0
            else:
                src, mult, off = mimics[name]
                k = ours[src]
            self.assign.append((j.idx_q, k, mult, off))
            self.M[j.idx_v, k] += mult
        if mimic:
            assert m.nq == robot.dof
        self.nq = m.nq

    def q(self, q: np.ndarray) -> np.ndarray:
        qp = np.zeros(self.nq)
        for iq, k, mult, off in self.assign:
            qp[iq] = mult * q[k] + off
        return qp

    def frames_at(self, q: np.ndarray) -> np.ndarray:
        qp = self.q(q)
        pin.forwardKinematics(self.model, self.data, qp)
        pin.updateFramePlacements(self.model, self.data)
        return np.array([self.data.oMf[f].homogeneous for f in self.frames])

    def jacobian(self, q: np.ndarray, link: int) -> np.ndarray:
        j = pin.computeFrameJacobian(
            self.model, self.data, self.q(q), self.frames[link], pin.LOCAL_WORLD_ALIGNED
        )
        return j @ self.M


@pytest.fixture(scope="module", params=ROBOTS)
def robot_name(request):
    return request.param


@pytest.fixture(scope="module")
def robot(robot_name):
    return load(robot_name)


# --- the model ----------------------------------------------------------------------------


def test_shipped_robots():
    ur5, wam = arm.Robot.ur5(), arm.Robot.wam7()
    assert (ur5.name, ur5.dof, ur5.n_links) == ("ur5", 7, 15)
    assert wam.dof == 8
    assert ur5.q_names[:6] == [
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    ]
    assert ur5.joint_names == ur5.q_names
    assert ur5.mimics == {"right_finger_joint": ("left_finger_joint", 1.0, 0.0)}
    for r in (ur5, wam):
        assert "grasp_link" in r.link_names
        assert r.lower.shape == r.upper.shape == (r.dof,)
        assert np.all(r.lower <= r.upper)
        assert not r.lower.flags.writeable
        assert r.parents[0] is None
        assert all(p < i for i, p in enumerate(r.parents) if p is not None)
    assert np.allclose(ur5.upper[:6], [2 * math.pi] * 2 + [math.pi] + [2 * math.pi] * 3)


def test_ur5_check_values():
    """robots.md's values for tool0 at q = 0 and at q = (0, -pi/2, 0, -pi/2, 0, 0)."""
    r = arm.Robot.ur5()
    t = r.fk(np.zeros(r.dof), "tool0")
    assert np.allclose(t[:3, 3], [0.81725, 0.19145, -0.005491], atol=1e-12)
    assert np.allclose(t[:3, :3], [[-1, 0, 0], [0, 0, 1], [0, 1, 0]], atol=1e-12)
    q = np.array([0, -math.pi / 2, 0, -math.pi / 2, 0, 0, 0])
    assert np.allclose(r.fk(q, "tool0")[:3, 3], [0, 0.19145, 1.00106], atol=1e-12)


# --- against Pinocchio ------------------------------------------------------------------------


@pytest.mark.parametrize("mimic", [True, False], ids=["pin-mimic", "pin-no-mimic"])
def test_fk_matches_pinocchio(robot_name, robot, mimic):
    """Every link frame of 1000 random configurations within the limits, within 1e-9."""
    p = PinModel(robot, urdf_path(robot_name), mimic=mimic)
    worst = 0.0
    for q in random_qs(robot, N_RANDOM, seed=1):
        ours = robot.fk(q)
        assert ours.shape == (robot.n_links, 4, 4)
        worst = max(worst, float(np.abs(ours - p.frames_at(q)).max()))
    print(f"{robot_name} (mimic={mimic}): max |FK - Pinocchio| over {N_RANDOM} x "
          f"{robot.n_links} frames = {worst:.2e}")
    assert worst < TOL


def test_jacobian_matches_pinocchio(robot_name, robot):
    """The end effector's Jacobian (and every other link's, on fewer configurations)
    against computeFrameJacobian(..., LOCAL_WORLD_ALIGNED)."""
    p = PinModel(robot, urdf_path(robot_name), mimic=False)
    ee = robot.link_index("grasp_link")
    worst = 0.0
    for q in random_qs(robot, N_RANDOM, seed=2):
        j = robot.jacobian(q, "grasp_link")
        assert j.shape == (6, robot.dof)
        worst = max(worst, float(np.abs(j - p.jacobian(q, ee)).max()))
    worst_all = 0.0
    for q in random_qs(robot, 50, seed=3):
        for link in range(robot.n_links):
            worst_all = max(worst_all, float(np.abs(robot.jacobian(q, link) - p.jacobian(q, link)).max()))
    print(f"{robot_name}: max |J_ee - Pinocchio| = {worst:.2e}; all links {worst_all:.2e}")
    assert worst < TOL
    assert worst_all < TOL


def test_jacobian_matches_finite_differences(robot):
    """The Jacobian of a point of the link: linear rows against central differences."""
    point = np.array([0.01, -0.02, 0.03])
    for q in random_qs(robot, 5, seed=4):
        j = robot.jacobian(q, "grasp_link", point=point)
        h = 1e-6
        for k in range(robot.dof):
            dq = np.zeros(robot.dof)
            dq[k] = h
            tp, tm = robot.fk(q + dq, "grasp_link"), robot.fk(q - dq, "grasp_link")
            v = (tp[:3, :3] @ point + tp[:3, 3] - tm[:3, :3] @ point - tm[:3, 3]) / (2 * h)
            assert np.allclose(j[:3, k], v, atol=1e-7)


def test_fk_batch(robot_name, robot):
    qs = random_qs(robot, 500, seed=5)
    b = robot.fk_batch(qs, "grasp_link")
    assert b.shape == (500, 4, 4)
    single = np.array([robot.fk(q, "grasp_link") for q in qs])
    assert np.array_equal(b, single)  # the same code path per row: the same bits
    all_links = np.array([robot.fk(q)[robot.link_index("grasp_link")] for q in qs])
    assert np.abs(b - all_links).max() < 1e-12
    p = PinModel(robot, urdf_path(robot_name), mimic=True)
    ee = robot.link_index("grasp_link")
    assert max(np.abs(b[i] - p.frames_at(q)[ee]).max() for i, q in enumerate(qs[:50])) < TOL
    assert robot.fk_batch(np.zeros((0, robot.dof)), 0).shape == (0, 4, 4)
    # Strided and list input are converted.
    wide = np.zeros((3, 2 * robot.dof))
    assert robot.fk_batch(wide[:, ::2], "tool0" if robot.name == "ur5" else "flange").shape == (3, 4, 4)


# --- IK ---------------------------------------------------------------------------------------


def rotation_angle(a: np.ndarray, b: np.ndarray) -> float:
    c = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2
    return math.acos(max(-1.0, min(1.0, c)))


def test_ik_round_trip(robot):
    qs = random_qs(robot, 20, seed=6)
    for i, q in enumerate(qs):
        target = robot.fk(q, "grasp_link")
        sol = robot.ik("grasp_link", target, seed=i)
        assert set(sol) == {"q", "position_error", "angle_error", "iterations", "restarts"}
        assert sol["position_error"] < 1e-6 and sol["angle_error"] < 1e-6
        reached = robot.fk(sol["q"], "grasp_link")
        assert np.linalg.norm(reached[:3, 3] - target[:3, 3]) < 1e-6
        assert rotation_angle(reached, target) < 1e-6
        assert np.all(sol["q"] >= robot.lower) and np.all(sol["q"] <= robot.upper)


def test_ik_from_q0_and_point():
    r = arm.Robot.ur5()
    q = np.array([0.2, -1.0, 1.2, -1.5, -1.57, 0.3, 0.02])
    target = r.fk(q, "tool0")
    sol = r.ik("tool0", target, q0=q + 0.05, restarts=0)
    assert sol["restarts"] == 0
    assert np.allclose(r.fk(sol["q"], "tool0"), target, atol=1e-6)
    point = (0.0, 0.0, 0.1)
    t = r.fk(q, "tool0")
    t[:3, 3] = t[:3, :3] @ np.array(point) + t[:3, 3]
    sol = r.ik("tool0", t, q0=q, point=point)
    got = r.fk(sol["q"], "tool0")
    assert np.allclose(got[:3, :3] @ np.array(point) + got[:3, 3], t[:3, 3], atol=1e-6)


def test_ik_unreachable_raises():
    r = arm.Robot.ur5()
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.5]
    with pytest.raises(ValueError, match="did not converge"):
        r.ik("grasp_link", far, restarts=2)


def test_ik_path_is_ik_step_by_step():
    """Each step of ik_path is bit for bit ik from the last step's solution, on a path of
    small steps (where the kept Jacobian is reused) and across a jump."""
    for r, link in [(arm.Robot.ur5(), "tool0"), (arm.Robot.wam7(), "grasp_link")]:
        a, b = random_qs(r, 2, seed=8)
        steps = [a + t * (b - a) for t in np.linspace(0.0, 0.05, 30)]
        steps += [a + t * (b - a) for t in np.linspace(0.15, 0.17, 10)]
        targets = np.stack([r.fk(q, link) for q in steps])
        settings = dict(restarts=0, max_iterations=50, position_tolerance=1e-4,
                        angle_tolerance=1e-3)
        path = r.ik_path(link, targets, q0=a, **settings)
        assert path["q"].shape == (40, r.dof)
        q = a
        for i, t in enumerate(targets):
            sol = r.ik(link, t, q0=q, **settings)
            assert np.array_equal(path["q"][i], sol["q"]), (r.name, i)
            for key in ("position_error", "angle_error", "iterations", "restarts"):
                assert path[key][i] == sol[key], (r.name, i, key)
            q = sol["q"]
        assert np.all(path["position_error"] < 1e-4)


def test_ik_path_names_the_failing_target_and_checks_its_arguments():
    r = arm.Robot.ur5()
    good = r.fk(np.zeros(r.dof), "tool0")
    far = good.copy()
    far[:3, 3] = [3.0, 0.0, 0.5]
    with pytest.raises(ValueError, match=r"targets\[2\].*did not converge"):
        r.ik_path("tool0", np.stack([good, good, far, good]), restarts=1)
    bad = good.copy()
    bad[:3, :3] *= 2
    with pytest.raises(ValueError, match=r"targets\[1\].*orthonormal"):
        r.ik_path("tool0", np.stack([good, bad]))
    with pytest.raises(ValueError, match=r"\(n, 4, 4\)"):
        r.ik_path("tool0", good)
    with pytest.raises(ValueError, match=r"\(n, 4, 4\)"):
        r.ik_path("tool0", np.zeros((2, 3, 4)))
    nan = np.stack([good, good])
    nan[1, 0, 3] = np.nan
    with pytest.raises(ValueError, match="targets"):
        r.ik_path("tool0", nan)
    with pytest.raises(ValueError, match="unknown IK setting"):
        r.ik_path("tool0", np.stack([good]), tolerance=1)
    empty = r.ik_path("tool0", np.zeros((0, 4, 4)))
    assert empty["q"].shape == (0, r.dof)


def test_ik_bad_arguments():
    r = arm.Robot.ur5()
    good = r.fk(np.zeros(r.dof), "tool0")
    bad = good.copy()
    bad[:3, :3] *= 2
    with pytest.raises(ValueError, match="orthonormal"):
        r.ik("tool0", bad)
    with pytest.raises(ValueError, match="last row"):
        b = good.copy()
        b[3, 0] = 1
        r.ik("tool0", b)
    with pytest.raises(ValueError, match=r"\(4, 4\)"):
        r.ik("tool0", np.eye(3))
    with pytest.raises(ValueError, match="unknown IK setting"):
        r.ik("tool0", good, tolerance=1e-3)
    with pytest.raises(ValueError, match="q0"):
        r.ik("tool0", good, q0=np.zeros(3))
    with pytest.raises(ValueError, match="damping"):
        r.ik("tool0", good, damping=-1)


# --- bad input --------------------------------------------------------------------------------


def test_wrong_q_length(robot):
    with pytest.raises(ValueError, match=f"must have {robot.dof} entries"):
        robot.fk(np.zeros(robot.dof + 1))
    with pytest.raises(ValueError, match=f"must have {robot.dof} entries"):
        robot.jacobian(np.zeros(3), "grasp_link")
    with pytest.raises(ValueError, match=f"must have {robot.dof} entries"):
        robot.fk([0.0] * (robot.dof - 1), "grasp_link")
    with pytest.raises(ValueError, match="shape"):
        robot.fk_batch(np.zeros((4, robot.dof + 2)), "grasp_link")
    with pytest.raises(ValueError, match="1-D"):
        robot.fk(np.zeros((2, robot.dof)))


def test_nan_in_q(robot):
    q = np.zeros(robot.dof)
    q[2] = np.nan
    with pytest.raises(ValueError, match="finite: entry 2 is NaN"):
        robot.fk(q)
    with pytest.raises(ValueError, match="finite"):
        robot.fk(q, "grasp_link")
    with pytest.raises(ValueError, match="finite"):
        robot.jacobian(q, "grasp_link")
    qs = np.zeros((5, robot.dof))
    qs[3, 1] = np.inf
    with pytest.raises(ValueError, match="row 3, entry 1 is inf"):
        robot.fk_batch(qs, "grasp_link")
    with pytest.raises(ValueError, match="finite"):
        arm.in_collision(robot, q, arm.Scene.empty())


def test_unknown_link(robot):
    q = np.zeros(robot.dof)
    with pytest.raises(ValueError, match="has no link 'no_such_link'"):
        robot.fk(q, "no_such_link")
    with pytest.raises(ValueError, match="has no link 'no_such_link'"):
        robot.jacobian(q, "no_such_link")
    with pytest.raises(ValueError, match="has no link 'no_such_link'"):
        robot.ik("no_such_link", np.eye(4))
    with pytest.raises(ValueError, match="has no link 'no_such_link'"):
        robot.fk_batch(np.zeros((2, robot.dof)), "no_such_link")
    with pytest.raises(ValueError, match="has no link 'no_such_link'"):
        robot.link_index("no_such_link")
    with pytest.raises(ValueError, match="has no link #999"):
        robot.fk(q, 999)
    with pytest.raises(ValueError, match=">= 0"):
        robot.fk(q, -1)
    assert np.array_equal(robot.fk(q, 3), robot.fk(q, robot.link_names[3]))


TWO_LINKS = """<robot name="two">
  <link name="a"/>
  <link name="b"/>
  <joint name="j" type="revolute">
    <parent link="{parent}"/><child link="b"/>
    <axis xyz="0 0 1"/>{limit}
  </joint>
</robot>"""


@pytest.mark.parametrize(
    "xml, message",
    [
        ("", "invalid URDF"),
        ("<robot name='x'><link name='a'>", "invalid URDF"),
        ("not xml at all", "invalid URDF"),
        (TWO_LINKS.format(parent="nowhere", limit='<limit lower="-1" upper="1" effort="1" velocity="1"/>'),
         "joint 'j' names unknown parent link 'nowhere'"),
        (TWO_LINKS.format(parent="a", limit='<limit lower="1" upper="-1" effort="1" velocity="1"/>'),
         "lower limit 1 above upper limit -1"),
        ("<robot name='x'><link name='a'/><link name='a'/></robot>", "duplicate link name 'a'"),
        ("<robot name='x'><link name='a'/><link name='b'/></robot>", "several root links"),
    ],
)
def test_malformed_urdf_string(xml, message):
    with pytest.raises(ValueError, match=message) as e:
        arm.Robot.from_urdf_string(xml)
    assert "<string>" in str(e.value) or "URDF" in str(e.value)


def test_tolerated_urdf_warns():
    """A revolute joint without <limit> loads as unbounded, with a warning naming it (more
    cases in test_arm_thirdparty.py)."""
    with pytest.warns(UserWarning, match="<string>: revolute joint 'j' has no <limit>"):
        r = arm.Robot.from_urdf_string(TWO_LINKS.format(parent="a", limit=""))
    assert (r.lower[0], r.upper[0]) == (-math.inf, math.inf)
    assert len(r.warnings) == 1 and "unbounded" in r.warnings[0]
    assert arm.Robot.ur5().warnings == []


def test_malformed_urdf_file(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='broken'><link name='a'><visual></robot>")
    with pytest.raises(ValueError, match="broken.urdf: invalid URDF"):
        arm.Robot.from_urdf(path)
    mesh = tmp_path / "mesh.urdf"
    mesh.write_text(
        "<robot name='m'><link name='a'><collision><geometry>"
        "<mesh filename='package://pkg/missing.stl'/></geometry></collision></link></robot>"
    )
    with pytest.raises(ValueError, match="package root"):
        arm.Robot.from_urdf(mesh)
    with pytest.raises(ValueError, match="missing.stl"):
        arm.Robot.from_urdf(mesh, package_root=tmp_path)


def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError) as e:
        arm.Robot.from_urdf(tmp_path / "nope.urdf")
    assert "nope.urdf" in str(e.value)


def test_urdf_string_round_trip():
    with open(urdf_path("ur5")) as f:
        r = arm.Robot.from_urdf_string(f.read())
    assert r.source == "<string>"
    q = random_qs(r, 1, 9)[0]
    assert np.array_equal(r.fk(q), arm.Robot.ur5().fk(q))


# --- collision ----------------------------------------------------------------------------------


def ur5_down(r: arm.Robot, x: float, y: float, z: float) -> np.ndarray:
    """A UR5 configuration with the grasp frame at (x, y, z) pointing down, jaw open."""
    t = np.diag([1.0, -1.0, -1.0, 1.0])
    t[:3, 3] = [x, y, z]
    q0 = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0, 0.0425])
    return r.ik("grasp_link", t, q0=q0)["q"]


def test_collision_known_cases():
    r = arm.Robot.ur5()
    table = arm.Scene.empty()
    assert table.obstacle_names == ["table"]
    up = ur5_down(r, 0.45, 0.1, 0.2)
    assert not arm.in_collision(r, up, table)
    assert arm.colliding_pairs(r, up, table) == []
    d, pair = arm.distance(r, up, table, which="scene")
    # The workcell's table also lies under the base: the closest moving link is the
    # shoulder (its cylinder's bottom 14 mm above the top), not the pads (0.175 above).
    assert 0.01 < d < 0.175
    assert pair["other"] == "table" and pair["other_kind"] == "obstacle"
    assert pair["points"].shape == (2, 3)
    assert abs(pair["points"][1, 2]) < 1e-6  # on the table top
    assert pair["points"][0, 2] - pair["points"][1, 2] == pytest.approx(d, abs=1e-6)
    down = ur5_down(r, 0.45, 0.1, 0.0)
    assert arm.in_collision(r, down, table)
    pairs = arm.colliding_pairs(r, down, table)
    assert ("left_finger", "table", "obstacle") in pairs
    assert ("right_finger", "table", "obstacle") in pairs
    d, pair = arm.distance(r, down, table)
    assert d == pytest.approx(-0.025, abs=1e-4)
    # Self-collision only.
    assert not arm.in_collision(r, up)
    assert arm.distance(r, up, which="self")[0] > 0
    assert ("base_link", "forearm_link") in r.self_collision_pairs()


def test_collision_with_objects():
    r = arm.Robot.ur5()
    # The assembly task's objects resting on its table (any robot checks against a scene).
    scene = arm.Scene.from_task("assembly", {"link": (0.45, 0.1, 0.0), "node": (0.45, -0.2, 0.0)})
    assert scene.obstacle_names == ["table", "link", "node"]
    # Grasp frame at the beam's centre height: the fingers straddle the beam, the palm or
    # fingers touch it.
    at = ur5_down(r, 0.45, 0.1, 0.03)
    names = {o for _, o, _ in arm.colliding_pairs(r, at, scene)}
    assert "link" in names, names
    clear = ur5_down(r, 0.45, 0.1, 0.25)
    assert not arm.in_collision(r, clear, scene)
    d, pair = arm.distance(r, clear, scene)
    assert d > 0 and pair["other"] in scene.obstacle_names


def test_scene_random_is_seeded():
    a, b = arm.Scene.random("assembly", seed=3), arm.Scene.random("assembly", seed=3)
    c = arm.Scene.random(arm.Task.builtin("assembly"), seed=4)
    assert a.object_names == ["link", "node"] and a.task == "assembly"
    assert all(np.array_equal(pa, pb) for (_, _, pa), (_, _, pb) in zip(a.objects, b.objects))
    assert not np.array_equal(a.pose("link"), c.pose("link"))
    w = arm.Scene.random("workshop", seed=1)
    assert w.object_names == ["sander", "vise"]
    assert [kind for _, kind, _ in w.objects] == ["tool", "fixture"]  # the spec classes
    for _, kind, pose in w.objects:
        assert pose[2, 3] > 0  # resting on the table
    # Two nodes drawn from the same ranges: a spec of its own (the assembly's, a second node).
    spec = arm.Task.builtin("assembly").to_dict()
    node = spec["objects"][1]
    node["placement"] = {"x": [0.3, 0.5], "y": [-0.2, 0.2], "yaw": [0.0, 0.0]}
    spec["objects"].append({**copy.deepcopy(node), "name": "node2"})
    s = arm.Scene.random(arm.Task.from_dict(spec), seed=2)
    assert s.object_names == ["link", "node", "node2"]
    p, p2 = s.pose("node"), s.pose("node2")
    for q in (p, p2):
        assert 0.3 <= q[0, 3] <= 0.5 and -0.2 <= q[1, 3] <= 0.2
        assert q[2, 3] == pytest.approx(0.028)  # the cube's centre on the table
        np.testing.assert_allclose(q[:3, :3], np.eye(3), atol=1e-12)  # yaw 0
    # Footprints (the cube's half diagonal) apart by the scene's clearance.
    assert np.hypot(*(p[:2, 3] - p2[:2, 3])) >= 2 * 0.028 * math.sqrt(2) + 0.02 - 1e-9
    with pytest.raises(ValueError, match="no shipped task 'kitchen'"):
        arm.Scene.random("kitchen")
    with pytest.raises(ValueError, match=r"unknown \['chair'\]"):
        arm.Scene.from_task(
            "assembly", {"link": (0.4, 0.0, 0.0), "node": (0.4, 0.2, 0.0), "chair": (0.4, -0.2, 0.0)}
        )
    with pytest.raises(ValueError, match="no object"):
        w.pose("link")


# --- execution ----------------------------------------------------------------------------------


def assembly_on_ur5() -> arm.Task:
    """The assembly task's table and objects with the workshop's robot (the UR5 and its
    gripper): a spec of its own, since execution takes the hand from the scene's spec."""
    spec = arm.Task.builtin("assembly").to_dict()
    spec["robot"] = arm.Task.builtin("workshop").to_dict()["robot"]
    spec["name"] = "assembly_ur5"
    return arm.Task.from_dict(spec)


def test_execute_smoke():
    r = arm.Robot.ur5()
    scene = arm.Scene.from_task(
        assembly_on_ur5(), {"link": (0.45, 0.1, 0.0), "node": (0.45, -0.2, 0.0)}
    )
    above = ur5_down(r, 0.45, 0.1, 0.25)
    steps = 30
    rep = arm.execute(r, scene, np.tile(above, (steps, 1)), "open", dt=0.01)
    assert rep["steps"] == steps
    assert rep["collisions"] == 0 and rep["contacts"] == []
    assert not rep["knocked_over"]
    assert rep["grasped"] is None and rep["mated"] == []
    assert rep["object_names"] == ["link", "node"]
    assert rep["final_poses"].shape == (2, 4, 4)
    # The objects rest where they were.
    assert np.allclose(rep["final_poses"][0][:3, 3], scene.pose("link")[:3, 3], atol=5e-3)
    # Down through the table top: the fingers touch it.
    down = ur5_down(r, 0.3, 0.3, -0.01)
    traj = np.array([above + (down - above) * t for t in np.linspace(0, 1, steps)])
    rep = arm.execute(r, scene, traj, [False] * steps, dt=0.01)
    assert any(c["other"] == "table" for c in rep["contacts"]), rep["contacts"]
    assert rep["collisions"] == len(rep["contacts"]) > 0


def test_execute_bad_arguments():
    r = arm.Robot.ur5()
    scene = arm.Scene.random("workshop", seed=1)  # the workshop's robot is the UR5
    traj = np.zeros((3, r.dof))
    with pytest.raises(ValueError, match="one command per trajectory step"):
        arm.execute(r, scene, traj, [True] * 2, dt=0.01)
    with pytest.raises(ValueError, match="dt"):
        arm.execute(r, scene, traj, "open", dt=0.0)
    with pytest.raises(ValueError, match="shape"):
        arm.execute(r, scene, np.zeros((3, 2)), "open", dt=0.01)
    with pytest.raises(ValueError, match="gripper step 1"):
        arm.execute(r, scene, traj, ["open", "grab", "open"], dt=0.01)
    with pytest.raises(ValueError, match="unknown execute setting"):
        arm.execute(r, scene, traj, "open", dt=0.01, substep=2)
    with pytest.raises(ValueError, match=r"rolling_damping comes from the task's spec \(objects\[\]\.angular_damping\)"):
        arm.execute(r, scene, traj, "open", dt=0.01, rolling_damping=10.0)
    with pytest.raises(ValueError, match="grasp_tolerance must be a finite number >= 0"):
        arm.execute(r, scene, traj, "open", dt=0.01, grasp_tolerance=-1.0)
    # The table alone has no task to take a hand from.
    with pytest.raises(ValueError, match=r"Scene\.empty\(\).*execute in a task's scene"):
        arm.execute(r, arm.Scene.empty(), traj, "open", dt=0.01)


def test_fk_into_a_preallocated_array_equals_fk():
    robot = arm.Robot.ur5()
    rng = np.random.default_rng(4)
    q = rng.uniform(robot.lower, robot.upper)
    out = np.empty((robot.n_links, 4, 4))
    assert robot.fk(q, out=out) is out
    np.testing.assert_array_equal(out, robot.fk(q))
    with pytest.raises(ValueError, match="shape"):
        robot.fk(q, out=np.empty((3, 4, 4)))
    with pytest.raises(ValueError, match="entries"):
        robot.fk(q[:3], out=out)
    # The native call takes no numpy borrow: it must still refuse what numpy would.
    read_only = np.empty_like(out)
    read_only.flags.writeable = False
    with pytest.raises(ValueError, match="writeable"):
        robot.fk(q, out=read_only)
    with pytest.raises(ValueError, match="C-contiguous"):
        robot.fk(q, out=np.empty((robot.n_links, 4, 8))[:, :, ::2])
    with pytest.raises(ValueError, match="q must be finite: entry 0 is NaN"):
        robot.fk(np.full(robot.dof, np.nan), out=out)
    # q may even live in out's memory: it is read before out is written.
    shared = np.zeros(robot.n_links * 16)
    shared[: robot.dof] = q
    robot.fk(shared[: robot.dof], out=shared.reshape(robot.n_links, 4, 4))
    np.testing.assert_array_equal(shared.reshape(robot.n_links, 4, 4), robot.fk(q))
