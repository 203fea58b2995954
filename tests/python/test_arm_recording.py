"""Demonstrations as data (``arm.Recording``): from numpy arrays and from MCAP logs as ROS 2
records them, segmented by the task spec's predicates; errors naming the argument; learning
from recordings."""

from __future__ import annotations

import numpy as np
import pytest

from skillplan import SkillLibrary, arm, record


@pytest.fixture(scope="module")
def workshop():
    task = arm.Task.builtin("workshop")
    return task, arm.demonstrations(task, n=2, seed=3)


def _arrays(d):
    """A recording's arrays, as a user would give them (copies, writeable)."""
    return d.time.copy(), d.q.copy(), d.gripper.copy(), d.objects.copy()


def _close(a, b, slack=2):
    """Same labels in order, bounds within ``slack`` steps."""
    assert [s["name"] for s in a] == [s["name"] for s in b], (a, b)
    for x, y in zip(a, b):
        assert abs(x["start"] - y["start"]) <= slack and abs(x["end"] - y["end"]) <= slack, (a, b)


def test_from_arrays_segments_as_the_demonstrator(workshop):
    # The demonstrations came through from_arrays: their arrays given again are the same
    # recording, bit for bit; the end frame is the robot's FK.
    task, demos = workshop
    robot = arm.Robot.ur5()
    for d in demos:
        rec = arm.Recording.from_arrays(task, *_arrays(d))
        assert len(rec) == len(d)
        assert rec.segments == d.segments
        assert [s["name"] for s in rec.segments] == task.chain
        np.testing.assert_array_equal(rec.q, d.q)
        np.testing.assert_array_equal(rec.ee, d.ee)
        for i in (0, len(rec) // 2, len(rec) - 1):
            np.testing.assert_allclose(rec.ee[i], robot.fk(rec.q[i], "grasp_link"), atol=1e-9)
        np.testing.assert_allclose(rec.objects, d.objects, atol=1e-12)
        assert rec.held == d.held and rec.mated == d.mated
        # The sander is held from the grasp to the end; the vise never.
        held = rec.held
        assert held[0] is None and held[-1] == "sander"
        assert set(held) == {None, "sander"}
        assert np.isnan(rec.held_pose[0]).all() and np.isfinite(rec.held_pose[-1]).all()
        assert rec.mated == [[] for _ in held]
        assert rec.labels is None


def test_labels_take_precedence(workshop):
    task, demos = workshop
    d = demos[0]
    n = len(d)
    labels = ["GRASP"] * (n // 2) + ["LIFT"] * (n - n // 2)
    rec = arm.Recording.from_arrays(task, *_arrays(d), labels=labels)
    assert rec.labels == labels
    assert rec.segments == [
        {"name": "GRASP", "start": 0, "end": n // 2},
        {"name": "LIFT", "start": n // 2, "end": n},
    ]


def test_mcap_round_trip_and_the_jaw(workshop, tmp_path):
    task, demos = workshop
    rec = arm.Recording.from_arrays(task, *_arrays(demos[0]))
    path = tmp_path / "user.mcap"
    rec.to_mcap(path)
    topics = {c[0] for c in record.channels(path)["channels"]}
    assert {"/joint_states", "/tf", "/tf_static", "/gripper/command", "/robot_description"} <= topics
    back = arm.Recording.from_mcap("workshop", path)
    np.testing.assert_array_equal(back.q, rec.q)
    np.testing.assert_array_equal(back.objects, rec.objects)
    np.testing.assert_array_equal(back.gripper, rec.gripper)
    np.testing.assert_allclose(back.time, rec.time, atol=1e-9)
    assert back.held == rec.held and back.segments == rec.segments
    # Without the command topic, the command comes from the jaw's motion.
    rec.to_mcap(path, gripper_command=False, robot_links=False)
    derived = arm.Recording.from_mcap(task, path)
    assert np.mean(derived.gripper == rec.gripper) > 0.99
    _close(derived.segments, rec.segments)
    # The user's labels on a log.
    n = len(rec)
    labelled = arm.Recording.from_mcap(task, path, labels=["LIFT"] * n)
    assert labelled.segments == [{"name": "LIFT", "start": 0, "end": n}]


def test_the_clis_demonstration_logs_read_back_as_the_demonstrations(tmp_path, capsys):
    """``skillplan record arm-demos`` writes arm.demonstrations as ROS 2 recordings; they read
    back as the same recordings, and not as needle logs."""
    from skillplan.cli import main

    assert main(["record", "arm-demos", "workshop", str(tmp_path), "-n", "2", "--seed", "7"]) == 0
    out = capsys.readouterr().out
    files = sorted(tmp_path.glob("*.mcap"))
    assert [f.name for f in files] == ["workshop_7_0.mcap", "workshop_7_1.mcap"]
    assert out.count("wrote ") == 2
    for f, d in zip(files, arm.demonstrations("workshop", n=2, seed=7)):
        rec = arm.Recording.from_mcap("workshop", f)
        np.testing.assert_array_equal(rec.q, d.q)
        np.testing.assert_array_equal(rec.objects, d.objects)
        np.testing.assert_array_equal(rec.gripper, d.gripper)
        assert rec.segments == d.segments
        assert [s["name"] for s in rec.segments] == ["APPROACH", "GRASP", "LIFT"]
    with pytest.raises(ValueError, match=r"workshop_7_0\.mcap: an arm recording .*Recording\.from_mcap"):
        record.read_demonstrations(files[0])
    with pytest.raises(SystemExit) as e:
        main(["record", "arm-demos", "kitchen", str(tmp_path)])
    assert e.value.code == 2


def test_mcap_errors_name_file_and_topic(needle_data, tmp_path):
    from skillplan import needle

    path = tmp_path / "trial.mcap"
    level = needle.load_level(needle_data / "environment_3.txt")
    trial = needle.load_trial(sorted(needle_data.glob("trial_3_*.csv"))[0])
    record.write_needle_trial(path, level, trial)
    with pytest.raises(ValueError, match=r"trial\.mcap: no channel '/joint_states'"):
        arm.Recording.from_mcap("workshop", path)
    with pytest.raises(FileNotFoundError):
        arm.Recording.from_mcap("workshop", tmp_path / "none.mcap")
    # A log of the other task's robot: joints the UR5 does not have.
    demo = tmp_path / "assembly.mcap"
    arm.demonstrations("assembly", n=1, seed=7)[0].to_mcap(demo)
    with pytest.raises(ValueError, match="which robot 'ur5' does not have"):
        arm.Recording.from_mcap("workshop", demo)


def test_bad_arrays_raise_value_errors_naming_the_argument(workshop):
    task, demos = workshop
    t, q, g, o = _arrays(demos[0])
    n = len(t)
    with pytest.raises(ValueError, match="q must have shape"):
        arm.Recording.from_arrays(task, t, q[:, :, None], g, o)
    with pytest.raises(ValueError, match="q has .* rows"):
        arm.Recording.from_arrays(task, t, q[:-1], g, o)
    with pytest.raises(ValueError, match="recording: q: "):
        arm.Recording.from_arrays(task, t, q[:, :-1], g, o)
    with pytest.raises(ValueError, match="gripper must be a bool array"):
        arm.Recording.from_arrays(task, t, q, g.astype(float), o)
    with pytest.raises(ValueError, match="objects must have shape"):
        arm.Recording.from_arrays(task, t, q, g, o[:, :1])
    with pytest.raises(ValueError, match="time must be a float array"):
        arm.Recording.from_arrays(task, t.astype(str), q, g, o)
    bad = q.copy()
    bad[5, 2] = np.nan
    with pytest.raises(ValueError, match=r"q\[5, 2\] is not finite"):
        arm.Recording.from_arrays(task, t, bad, g, o)
    bad = t.copy()
    bad[9] = bad[8]
    with pytest.raises(ValueError, match="time at step 9: .* does not increase"):
        arm.Recording.from_arrays(task, bad, q, g, o)
    bad = o.copy()
    bad[4, 1, :3, :3] *= 1.1
    with pytest.raises(ValueError, match=r"objects\[4, 1\]: the rotation block must be orthonormal"):
        arm.Recording.from_arrays(task, t, q, g, bad)
    with pytest.raises(ValueError, match="labels at step 0: 'PLACE' is not a skill"):
        arm.Recording.from_arrays(task, t, q, g, o, labels=["PLACE"] * n)
    with pytest.raises(ValueError, match="labels: 3 labels"):
        arm.Recording.from_arrays(task, t, q, g, o, labels=["LIFT"] * 3)


def test_learn_from_recordings(workshop):
    task, demos = workshop
    recs = [arm.Recording.from_arrays(task, *_arrays(d)) for d in demos]
    lib = arm.learn(task, recs)
    assert isinstance(lib, SkillLibrary)
    assert sorted(lib) == sorted(task.chain)
    assert list(lib["LIFT"].feature_names) == task.feature_names("LIFT")
    # The recordings rebuilt from the demonstrations' arrays learn the same models (the
    # object poses passed through 4 x 4 matrices, a rounding apart).
    same = arm.learn(task, demos)
    for s in task.chain:
        a, b = lib[s].gmm, same[s].gmm
        np.testing.assert_allclose(a.weights_, b.weights_, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(a.means_, b.means_, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(a.covariances_, b.covariances_, rtol=1e-6, atol=1e-12)
    assert not hasattr(arm, "learn_recordings")
    with pytest.raises(ValueError, match="not of 'assembly'"):
        arm.learn("assembly", recs)
    with pytest.raises(ValueError, match="none given"):
        arm.learn(task, [])


def test_ros_layout_decodes_with_ros2_humbles_own_definitions(workshop, tmp_path):
    """The layout we expect a user to record is standard ROS 2: rosbags' Humble definitions
    decode every message of it (std_msgs/Bool included) and serialise it back to our bytes."""
    typesys = pytest.importorskip("rosbags.typesys")
    mcap_reader = pytest.importorskip("mcap.reader")
    task, demos = workshop
    path = tmp_path / "user.mcap"
    arm.Recording.from_arrays(task, *_arrays(demos[0])).to_mcap(path)
    store = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
    seen = set()
    with open(path, "rb") as f:
        for schema, channel, message in mcap_reader.make_reader(f).iter_messages():
            msg = store.deserialize_cdr(message.data, schema.name)
            assert bytes(store.serialize_cdr(msg, schema.name)) == message.data, channel.topic
            seen.add(schema.name)
    # What a reader needs; a viewer's extras (the scene's markers) are standard types too.
    assert {"std_msgs/msg/String", "std_msgs/msg/Bool", "sensor_msgs/msg/JointState",
            "tf2_msgs/msg/TFMessage"} <= seen
    assert seen <= {"std_msgs/msg/String", "std_msgs/msg/Bool", "sensor_msgs/msg/JointState",
                    "tf2_msgs/msg/TFMessage", "visualization_msgs/msg/MarkerArray"}
