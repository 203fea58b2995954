"""skillplan.arm.Task: task specs from files and from plain data, and their errors.

The spec itself is checked against the library's workcells in the Rust tests
(``tests/arm_spec.rs``); here: the Python side of the contract (dicts in and out, errors as
``ValueError`` / ``FileNotFoundError`` naming the origin and key path, numpy values taken
as numbers, NaN refused with its key).
"""

from __future__ import annotations

import copy
import os

import numpy as np
import pytest

from skillplan import arm


def test_builtin_tasks():
    assert set(arm.Task.builtin_names()) == {"assembly", "workshop"}
    a = arm.Task.builtin("assembly")
    assert a.chain == ["APPROACH", "GRASP", "ALIGN", "PLACE", "RELEASE", "DISENGAGE"]
    assert a.objects == ["link", "node"]
    assert a.feature_names("PLACE")[2:4] == ["node_dx", "node_dy"]
    assert "mated" in a.predicates
    assert a.path == "<builtin:assembly>"


def test_dict_round_trip_and_numpy_values():
    d = arm.Task.builtin("workshop").to_dict()
    again = arm.Task.from_dict(copy.deepcopy(d))
    assert again.to_dict() == d
    assert again.path == "<dict>"
    # numpy numbers and arrays are plain numbers to the spec.
    d["robot"]["home"] = np.array(d["robot"]["home"])
    d["objects"][0]["mass"] = np.float64(1.5)
    t = arm.Task.from_dict(d)
    assert t.to_dict()["objects"][0]["mass"] == 1.5
    assert t.to_dict()["robot"]["home"] == again.to_dict()["robot"]["home"]


@pytest.mark.parametrize(
    "edit, key, fragment",
    [
        (lambda d: d["skills"][2].update(object="nod"), "skills[2].object", "unknown object 'nod'"),
        (lambda d: d["objects"][0].update(colour="red"), "objects[0].colour", "unknown field `colour`"),
        (lambda d: d["robot"]["home"].pop(), "robot.home", "6 values"),
        (
            lambda d: d["task"].update(chain=["LIFT"], segmentation=[{"skill": "LIFT"}]),
            "task.chain[0]",
            "cannot start",
        ),
    ],
)
def test_errors_name_origin_and_key(edit, key, fragment):
    d = arm.Task.builtin("workshop").to_dict()
    edit(d)
    with pytest.raises(ValueError) as e:
        arm.Task.from_dict(d, origin="mine")
    msg = str(e.value)
    assert msg.startswith(f"mine: {key}: "), msg
    assert fragment in msg, msg


def test_nan_is_refused_with_its_key():
    d = arm.Task.builtin("workshop").to_dict()
    d["objects"][1]["shapes"][0]["box"][1] = float("nan")
    with pytest.raises(ValueError, match=r"<dict>: objects\[1\]\.shapes\[0\]\.box\[1\]: NaN"):
        arm.Task.from_dict(d)
    with pytest.raises(ValueError, match="not task-spec data"):
        arm.Task.from_dict({"schema": 1, "name": object()})
    with pytest.raises(ValueError, match="a task is a dict"):
        arm.Task.from_dict([1, 2])


def test_files(tmp_path):
    text = arm.Task.builtin("workshop").to_dict()
    import json

    p = tmp_path / "w.json"
    p.write_text(json.dumps(text))
    t = arm.Task.load(p)
    assert t.path == os.fspath(p) and t.name == "workshop"
    with pytest.raises(FileNotFoundError):
        arm.Task.load(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text('schema = 1\nname = "x"\n[robot]\nurdf = 3\n')
    with pytest.raises(ValueError, match=r"bad\.toml: robot\.urdf: invalid type"):
        arm.Task.load(bad)


def test_a_task_is_planned_from_its_spec_and_recordings():
    # Recordings (arrays, as a user gives them), skills learned through the spec, and the
    # chain planned from the spec alone: every skill planned and done at its end.
    task = arm.Task.builtin("workshop")
    recs = []
    for d in arm.demonstrations(task, n=4, seed=11):
        recs.append(arm.Recording.from_arrays(task, d.time, d.q, d.gripper, d.objects))
    skills = arm.learn(task, recs)
    out = arm.plan(task, skills, recs, 3001)
    assert out["completed"] and out["failure"] is None
    # The same scene given as a Scene plans the same chain (to rounding: the poses pass
    # through 4 x 4 matrices).
    same = arm.plan(task, skills, recs, 0, scene=arm.Scene.random(task, 3001))
    for a, b in zip(same["skills"], out["skills"]):
        np.testing.assert_allclose(a["costs"], b["costs"], rtol=1e-9)
    with pytest.raises(ValueError, match="scene"):
        arm.plan(task, skills, recs, scene=np.zeros((3, 4, 4)))
    assert [s["name"] for s in out["skills"]] == task.chain
    for s in out["skills"]:
        assert s["done"], s["name"]
        n = len(s["gripper"])
        assert s["q"].shape == (n, 7) and s["ee"].shape == (n, 4, 4)
        assert len(s["costs"]) == 8
    assert out["skills"][-1]["held"] == "sander"
    # The config reaches the planner: 3 iterations; the broad start does not get past the
    # first skill (as in the physics).
    short = arm.plan(task, skills, recs, 3001, config=arm.PlannerConfig(n_iter=3))
    assert short["completed"] and all(len(s["costs"]) == 3 for s in short["skills"])
    broad = arm.plan(task, skills, recs, 3001, config=arm.PlannerConfig(search_start="broad"))
    assert not broad["completed"] and broad["failure"].startswith("APPROACH")
    with pytest.raises(ValueError, match="recordings"):
        arm.plan(task, skills, [], 3001)
    # beta reaches it too: without the goal term APPROACH's costs are its own likelihood's.
    no_goal = arm.plan(task, skills, recs, 3001, config=arm.PlannerConfig(beta=0.0))
    assert list(no_goal["skills"][0]["costs"]) != list(out["skills"][0]["costs"])
