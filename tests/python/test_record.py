"""MCAP logs decoded with readers we did not write (``mcap``, ``mcap-ros2-support``), field
values checked against what was logged; round trips, damaged files, logging that does not
change a plan."""

from __future__ import annotations

import math
import os
import warnings
from collections import defaultdict

import numpy as np
import pytest

mcap_reader = pytest.importorskip("mcap.reader")
ros2_decoder = pytest.importorskip("mcap_ros2.decoder")

from skillplan import cli, needle, record  # noqa: E402

ACTIONS = {"APPROACH", "PASS", "CONNECT", "EXIT", "DONE"}


def decode_all(path):
    """Every message of the file, decoded by mcap_ros2, by topic; plus the channels."""
    by_topic = defaultdict(list)
    with open(path, "rb") as f:
        r = mcap_reader.make_reader(f, decoder_factories=[ros2_decoder.DecoderFactory()])
        header = r.get_header()
        summary = r.get_summary()
        for schema, channel, message, msg in r.iter_decoded_messages(log_time_order=False):
            by_topic[channel.topic].append((message.log_time, msg))
    assert header.profile == "ros2"
    channels = list(summary.channels.values())
    for c in channels:
        s = summary.schemas[c.schema_id]
        assert c.message_encoding == "cdr"
        assert s.encoding == "ros2msg"
        assert "offered_qos_profiles" in c.metadata
        assert "reliability: 1" in c.metadata["offered_qos_profiles"]
    n = sum(len(v) for v in by_topic.values())
    assert n == summary.statistics.message_count
    return by_topic, {c.topic: (c, summary.schemas[c.schema_id]) for c in channels}


@pytest.fixture(scope="module")
def human(needle_data):
    level = needle.load_level(needle_data / "environment_3.txt")
    path = sorted(needle_data.glob("trial_3_*.csv"))[0]
    return level, needle.load_trial(path)


def test_needle_trial_every_message_decodes_to_what_was_logged(human, tmp_path):
    level, trial = human
    p = tmp_path / "t.mcap"
    stats = record.write_needle_trial(p, level, trial)
    n = len(trial)
    assert stats["steps"] == n
    topics, channels = decode_all(p)
    assert stats["messages"] == sum(len(v) for v in topics.values())
    assert set(topics) == {
        "/needle/level", "/needle/step", "/tf", "/tf_static", "/scene", "/needle/path",
        "/skill", "/features",
    }  # fmt: skip
    assert channels["/needle/step"][0].metadata["steps"] == str(n)
    assert "durability: 1" in channels["/tf_static"][0].metadata["offered_qos_profiles"]
    assert "durability: 2" in channels["/tf"][0].metadata["offered_qos_profiles"]
    assert channels["/scene"][1].name == "visualization_msgs/msg/MarkerArray"
    # The level text and the exact rows.
    assert topics["/needle/level"][0][1].data == level.to_text()
    steps = topics["/needle/step"]
    assert len(steps) == n
    for k, (t, s) in enumerate(steps):
        row = trial[k]
        assert s.index == k
        assert s.t_ms == int(row[0]) and t == int(row[0]) * 1_000_000
        got = np.array([s.x, s.y, s.w, s.movement, s.rotation])
        assert np.array_equal(got.view(np.uint64), row[1:].view(np.uint64))
    # The tip in metres, y up, yaw = pi - w.
    H = level.height
    for k, (_, tf) in enumerate(topics["/tf"]):
        (ts,) = tf.transforms
        assert ts.header.frame_id == "map" and ts.child_frame_id == "needle_tip"
        x, y, w = trial[k, 1:4]
        assert ts.transform.translation.x == pytest.approx(x * 0.001, abs=1e-12)
        assert ts.transform.translation.y == pytest.approx((H - y) * 0.001, abs=1e-12)
        q = ts.transform.rotation
        yaw = 2 * math.atan2(q.z, q.w)
        assert math.cos(yaw - (math.pi - w)) == pytest.approx(1.0, abs=1e-12)
    # Static frames: a gate frame per gate.
    (_, st), = topics["/tf_static"]
    names = [t.child_frame_id for t in st.transforms]
    assert names[: len(level.gates)] == [f"gate_{i}" for i in range(len(level.gates))]
    # The scene: screen, tissue, gates with bars; gates coloured by status.
    first = topics["/scene"][0][1]
    ns = [m.ns for m in first.markers]
    assert ns.count("gates") == len(level.gates) and ns.count("gate_bars") == len(level.gates)
    assert ns.count("tissue") + ns.count("deep_tissue") == len(level.surfaces)
    gate0 = next(m for m in first.markers if m.ns == "gates" and m.id == 0)
    assert gate0.type == 4 and len(gate0.points) == 5  # a closed LINE_STRIP
    assert (gate0.color.r, gate0.color.g) == pytest.approx((1.0, 0.85))  # next: yellow
    bars = next(m for m in first.markers if m.ns == "gate_bars")
    assert bars.type == 11 and len(bars.points) == 12
    cx = np.mean([p.x for p in gate0.points[:4]])
    assert cx == pytest.approx(np.mean(level.gates[0].corners[:, 0]) * 0.001)
    last = topics["/scene"][-1][1]
    colours = {(round(m.color.r, 2), round(m.color.g, 2)) for m in last.markers if m.ns == "gates"}
    assert colours <= {(0.1, 0.8), (1.0, 0.1), (0.0, 0.7), (1.0, 0.85), (0.6, 0.6)}
    # The path so far.
    for k, (_, m) in enumerate(topics["/needle/path"]):
        assert m.type == 4 and len(m.points) == k + 1
    assert topics["/needle/path"][-1][1].points[-1].x == pytest.approx(trial[-1, 1] * 0.001)
    # Skills and features.
    skills = [s.data for _, s in topics["/skill"]]
    assert set(skills) <= ACTIONS and skills[0] == "APPROACH"
    seg = needle.segment(level, trial)
    for sgm in seg:
        if sgm["start"] < n:
            assert skills[sgm["start"]] == sgm["action"]
    for (_, f), a in zip(topics["/features"], skills):
        assert f.action == a
        assert tuple(f.names) == needle.FEATURE_NAMES[a]
        assert len(f.values) == len(f.names)
    # And our own reader gives the rows bit for bit.
    (d,) = record.read_demonstrations(p)
    assert d["kind"] == "needle" and d["warning"] is None
    assert np.array_equal(d["trial"].view(np.uint64), trial.view(np.uint64))
    assert d["level"].to_text() == level.to_text()
    assert d["labels"] == skills


@pytest.fixture(scope="module")
def skills():
    return needle.learn(builtin=True, builtin_levels=6, per_level=2)


def test_plan_log_traces_every_iteration_and_logging_does_not_change_the_plan(skills, tmp_path):
    level = needle.random_level(3, 2, 2)
    start = needle.random_start(level.width, level.height)
    plain = needle.plan(level, skills, seed=5, start=start)
    p = tmp_path / "plan.mcap"
    logged = needle.plan(level, skills, seed=5, start=start, mcap=p)
    assert np.array_equal(plain["trial"], logged["trial"])
    assert plain["outcome"] == logged["outcome"] and plain["labels"] == logged["labels"]
    assert [a["costs"] for a in plain["actions"]] == [a["costs"] for a in logged["actions"]]
    topics, _ = decode_all(p)
    its = [m for _, m in topics["/planner/iteration"]]
    costs = [a["costs"] for a in logged["actions"]]
    assert len(its) == sum(len(c) for c in costs)
    k = 0
    for ai, (a, c) in enumerate(zip(logged["actions"], costs)):
        for i, cost in enumerate(c):
            m = its[k]
            assert (m.action, m.action_index, m.iteration) == (a["name"], ai, i)
            assert m.cost == cost
            assert m.rejected == sum(m.rejected_counts)
            k += 1
    rejected = defaultdict(int)
    for m in its:
        for reason, count in zip(m.rejected_reasons, m.rejected_counts):
            rejected[(m.action_index, reason)] += count
    for ai, a in enumerate(logged["actions"]):
        for reason, count in a["rejected"].items():
            assert rejected[(ai, reason)] == count
    samples = [m for _, m in topics["/planner/samples"]]
    assert len(samples) == len(its)
    for s, it in zip(samples, its):
        n = len(s.accepted)
        assert len(s.params) == n * s.dim and len(s.log_weights) == n == len(s.reasons)
        assert sum(s.accepted) == it.accepted
        assert sum(not a for a in s.accepted) == it.rejected
        for acc, lw, why in zip(s.accepted, s.log_weights, s.reasons):
            assert acc == (why == "") and acc == (not math.isnan(lw))
        assert len(it.mean) == s.dim
        best = max(lw for lw in s.log_weights if not math.isnan(lw))
        assert best == it.best_log_weight
    # The trajectory of the plan is there too, bit for bit.
    (d,) = record.read_demonstrations(p)
    assert np.array_equal(d["trial"], logged["trial"]) and d["labels"] == logged["labels"]


def test_cli_plan_with_mcap_prints_the_same_outcome(skills, tmp_path, capsys):
    sk = tmp_path / "skills.json"
    skills.save(sk)
    args = ["needle", "plan", "random:4:2", "--skills", str(sk), "--seed", "2", "--json"]
    assert cli.main(args) == 0
    import json

    a = json.loads(capsys.readouterr().out)
    out = tmp_path / "p.mcap"
    assert cli.main(args + ["--mcap", str(out)]) == 0
    b = json.loads(capsys.readouterr().out)
    for key in needle.OUTCOME_FIELDS:
        assert a[key] == b[key]
    assert [x["costs"] for x in a["actions"]] == [x["costs"] for x in b["actions"]]
    assert out.stat().st_size > 0
    topics, _ = decode_all(out)
    assert len(topics["/needle/step"]) == sum(x["ticks"] for x in b["actions"])


def _arm_recording(seed=7):
    from skillplan import arm

    return arm.demonstrations("workshop", n=1, seed=seed)[0]


def test_an_arm_recording_every_message_decodes_to_what_was_logged(tmp_path):
    """``Recording.to_mcap`` of a demonstration, decoded by mcap_ros2: the joint states, the
    objects on /tf and the gripper command are the recording's, exactly."""
    from skillplan import arm

    rec = _arm_recording()
    p = tmp_path / "arm.mcap"
    rec.to_mcap(p)
    topics, channels = decode_all(p)
    assert {"/robot_description", "/tf_static", "/joint_states", "/tf", "/gripper/command"} <= set(topics)
    assert "/needle/step" not in topics and "/skill" not in topics  # no labels given
    robot = arm.Robot.ur5()
    desc = topics["/robot_description"][0][1].data
    assert "<robot" in desc and f'name="{robot.name}"' in desc
    assert "durability: 1" in channels["/robot_description"][0].metadata["offered_qos_profiles"]
    n = len(rec)
    js = topics["/joint_states"]
    assert len(js) == n
    t0 = js[0][0]
    for k, (t, m) in enumerate(js):
        assert list(m.name) == robot.q_names
        assert np.array_equal(np.array(m.position), rec.q[k])
        assert t - t0 == round((rec.time[k] - rec.time[0]) * 1e9)
    # /tf: every object in the base frame at each step (and the robot's links in their
    # parents, as robot_state_publisher would).
    names = rec.task.objects
    for k, (_, tf) in enumerate(topics["/tf"]):
        by_child = {t.child_frame_id: t for t in tf.transforms}
        assert set(names) <= set(by_child) and set(robot.link_names[1:]) <= set(by_child)
        for o, name in enumerate(names):
            tr = by_child[name]
            assert tr.header.frame_id == robot.link_names[0]
            xyz = [tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z]
            assert xyz == pytest.approx(rec.objects[k, o, :3, 3], abs=1e-12)
    (_, static), = topics["/tf_static"]
    assert (static.transforms[0].header.frame_id, static.transforms[0].child_frame_id) == ("world", robot.link_names[0])
    # The gripper command at the start and at each change.
    g = rec.gripper
    changes = [0] + [k for k in range(1, n) if g[k] != g[k - 1]]
    cmd = topics["/gripper/command"]
    assert [m.data for _, m in cmd] == [bool(g[k]) for k in changes]
    assert [t - t0 for t, _ in cmd] == [round((rec.time[k] - rec.time[0]) * 1e9) for k in changes]


def test_damaged_and_foreign_files_give_clear_errors_or_a_warning(human, tmp_path):
    level, trial = human
    p = tmp_path / "t.mcap"
    record.write_needle_trial(p, level, trial)
    b = p.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(b[: len(b) // 2])
    with pytest.warns(UserWarning, match=r"cut\.mcap: damaged at byte .* kept \d+ of %d steps" % len(trial)):
        (d,) = record.read_demonstrations(cut)
    k = len(d["trial"])
    assert 0 < k < len(trial)
    assert np.array_equal(d["trial"], trial[:k])
    # A learner folder with a cut-short log still learns, with the warning.
    folder = tmp_path / "demos"
    folder.mkdir()
    (folder / "trial_3_1.mcap").write_bytes(b)
    (folder / "trial_3_2.mcap").write_bytes(b[: len(b) // 2])
    with pytest.warns(UserWarning, match="trial_3_2.mcap: damaged"):
        demos = needle.load_demonstrations(folder)
    assert len(demos) == 1 and len(demos[0][1]) == 2
    # Not MCAP; no such channel.
    csv = tmp_path / "trial_3_1.csv"
    needle.save_trial(csv, trial)
    with pytest.raises(ValueError, match="trial_3_1.csv: MCAP: not an MCAP file"):
        record.read_demonstrations(csv)
    with pytest.raises(FileNotFoundError):
        record.read_demonstrations(tmp_path / "absent.mcap")
    arm = tmp_path / "arm.mcap"
    _arm_recording().to_mcap(arm)
    with pytest.raises(ValueError, match=r"arm\.mcap: no channel '/needle/step' \(skillplan_msgs/msg/NeedleStep\)"):
        needle.load_demonstrations(_only(tmp_path, arm))


def _only(tmp_path, f):
    d = tmp_path / "only"
    d.mkdir()
    os.replace(f, d / f.name)
    return d


def test_convert_round_trip_through_the_cli(human, tmp_path, needle_data, capsys):
    level, trial = human
    src = sorted(needle_data.glob("trial_3_*.csv"))[0]
    m = tmp_path / "t.mcap"
    assert cli.main(["record", "convert", str(src), str(m)]) == 2
    assert "--level" in capsys.readouterr().err
    assert cli.main(["record", "convert", str(src), str(m), "--level", str(needle_data / "environment_3.txt")]) == 0
    back = tmp_path / "back.csv"
    lv = tmp_path / "level.txt"
    assert cli.main(["record", "convert", str(m), str(back), "--level", str(lv)]) == 0
    assert np.array_equal(needle.load_trial(back).view(np.uint64), trial.view(np.uint64))
    assert needle.load_level(lv).to_text() == level.to_text()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        record.convert(m, tmp_path / "again.csv")


def test_cli_table_writes_a_log_per_level_and_method(skills, tmp_path, capsys):
    import json

    sk = tmp_path / "skills.json"
    skills.save(sk)
    args = ["needle", "table", "--skills", str(sk), "--levels", "1", "--methods", "full,naive", "--json"]
    assert cli.main(args) == 0
    a = json.loads(capsys.readouterr().out)
    logs = tmp_path / "logs"
    assert cli.main(args + ["--mcap", str(logs)]) == 0
    b = json.loads(capsys.readouterr().out)
    for m in ("full", "naive"):
        assert a[m]["levels"][0]["score"] == b[m]["levels"][0]["score"]
    assert sorted(os.listdir(logs)) == ["level_0_full.mcap", "level_0_naive.mcap"]
    full, _ = decode_all(logs / "level_0_full.mcap")
    naive, _ = decode_all(logs / "level_0_naive.mcap")
    assert "/planner/iteration" in full and "/planner/iteration" not in naive
    assert {s.data for _, s in naive["/skill"]} <= ACTIONS


@pytest.fixture(scope="module")
def workshop():
    from skillplan import arm

    task = arm.Task.builtin("workshop")
    recs = arm.demonstrations(task)
    return task, recs, arm.learn(task, recs)


def test_an_arm_trial_recording_decodes_and_logging_changes_nothing(workshop, tmp_path):
    from skillplan import arm

    task, recs, skills = workshop
    plain = arm.run(task, skills, recs, 3003)
    p = tmp_path / "run.mcap"
    logged = arm.run(task, skills, recs, 3003, mcap=p)
    drop = lambda t: {k: v for k, v in t.items() if k != "plan_seconds"}  # noqa: E731
    strip = lambda t: {**drop(t), "skills": [drop(s) for s in t["skills"]]}  # noqa: E731
    assert strip(plain.to_dict()) == strip(logged.to_dict()) and logged.success
    np.testing.assert_array_equal(plain.q, logged.q)
    topics, _ = decode_all(p)
    n = 1 + sum(s.steps for s in logged.skills)
    assert len(topics["/joint_states"]) == len(topics["/tf"]) == n == len(logged.q)
    for k, (_, m) in enumerate(topics["/joint_states"]):
        assert np.array_equal(np.array(m.position), logged.q[k])
    # /skill: the skill that planned each step, once per change, in the task's order.
    assert [m.data for _, m in topics["/skill"]] == task.chain
    starts = [t for t, _ in topics["/skill"]]
    stamps = [t for t, _ in topics["/joint_states"]]
    first = [logged.labels.index(name) for name in task.chain]
    assert starts == [stamps[i] for i in first]
    # The objects on /tf are rapier's: the sander where the physics left it.
    by_child = {t.child_frame_id: t for t in topics["/tf"][-1][1].transforms}
    x = by_child["sander"].transform.translation
    assert [x.x, x.y, x.z] == pytest.approx(logged.final_objects[0, :3, 3], abs=1e-9)


def test_cli_arm_with_mcap_writes_a_recording_per_trial(tmp_path, capsys):
    from skillplan import arm

    assert cli.main(["arm", "workshop", "--trials", "2", "--seed", "3001", "--mcap", str(tmp_path)]) == 0
    assert f"wrote MCAP recordings to {tmp_path}" in capsys.readouterr().out
    for seed in (3001, 3002):
        rec = arm.Recording.from_mcap("workshop", tmp_path / f"workshop_{seed}.mcap")
        assert rec.labels[-1] == "LIFT" and rec.held[-1] == "sander"


def _same(a, b, where):
    """``a`` (rosbags, from ROS 2's own definitions) equals ``b`` (mcap_ros2, from the file's
    schema), field by field."""
    import dataclasses

    if dataclasses.is_dataclass(a):
        for f in dataclasses.fields(a):
            if f.name == "__msgtype__" or f.name.isupper():  # ROS constants are UPPER_CASE
                continue
            _same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, np.ndarray) or isinstance(a, (list, tuple)):
        a_list, b_list = list(a), list(b)
        assert len(a_list) == len(b_list), where
        for i, (x, y) in enumerate(zip(a_list, b_list)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and math.isnan(a):
        assert math.isnan(b), where
    else:
        assert a == b, (where, a, b)


def test_standard_messages_decode_with_ros2_humbles_own_definitions(human, skills, workshop, tmp_path):
    """The standard types (std_msgs, sensor_msgs, tf2_msgs, visualization_msgs) decode with
    ROS 2 Humble's definitions as shipped by rosbags, not our schema text, to the same values;
    our own types' schema text parses as ROS 2 .msg and decodes the same way."""
    typesys = pytest.importorskip("rosbags.typesys")
    from skillplan import arm

    store = typesys.get_typestore(typesys.Stores.ROS2_HUMBLE)
    level, trial = human
    files = [tmp_path / n for n in ("trial.mcap", "plan.mcap", "arm.mcap", "run.mcap")]
    record.write_needle_trial(files[0], level, trial)
    lv = needle.random_level(3, 2, 2)
    needle.plan(lv, skills, seed=5, start=needle.random_start(lv.width, lv.height), mcap=files[1])
    _arm_recording().to_mcap(files[2])
    task, recs, lib = workshop
    arm.run(task, lib, recs, 3003, mcap=files[3])
    standard = {"std_msgs/msg/String", "std_msgs/msg/Bool", "sensor_msgs/msg/JointState",
                "tf2_msgs/msg/TFMessage", "visualization_msgs/msg/MarkerArray",
                "visualization_msgs/msg/Marker"}
    seen = set()
    for path in files:
        ours = typesys.get_typestore(typesys.Stores.EMPTY)
        with open(path, "rb") as f:
            r = mcap_reader.make_reader(f, decoder_factories=[ros2_decoder.DecoderFactory()])
            for schema, channel, message, decoded in r.iter_decoded_messages(log_time_order=False):
                if schema.name in standard:
                    msg = store.deserialize_cdr(message.data, schema.name)
                    # And back: ROS 2's serialisation of it is our bytes.
                    assert bytes(store.serialize_cdr(msg, schema.name)) == message.data, channel.topic
                else:
                    if schema.name not in ours.types:
                        ours.register(typesys.get_types_from_msg(schema.data.decode().split("\n====")[0], schema.name))
                    msg = ours.deserialize_cdr(message.data, schema.name)
                _same(msg, decoded, f"{path.name}:{channel.topic}")
                seen.add(schema.name)
    assert standard <= seen | {"visualization_msgs/msg/Marker"}
    assert {"skillplan_msgs/msg/NeedleStep", "skillplan_msgs/msg/Features",
            "skillplan_msgs/msg/PlannerIteration", "skillplan_msgs/msg/PlannerSamples"} <= seen
