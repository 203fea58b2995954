"""The arm tasks: demonstrations, learning and trials from Python, and ``skillplan arm``."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from skillplan import SkillLibrary, arm
from skillplan.cli import main


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "skillplan", *map(str, args)], capture_output=True, text=True
    )


@pytest.fixture(scope="module")
def workshop_demos():
    return arm.demonstrate("workshop", n=3, seed=5)


@pytest.fixture(scope="module")
def workshop_skills(workshop_demos):
    return arm.learn("workshop", workshop_demos, seed=0)


def test_demonstrations_are_plain_data_and_seeded(workshop_demos):
    assert workshop_demos.task == "workshop" and len(workshop_demos) == 3
    keys = {"index", "attempts", "time", "q", "ee", "gripper", "objects", "object_kinds",
            "segments"}  # fmt: skip
    for i, d in enumerate(workshop_demos):
        assert set(d) == keys and d["index"] == i
        n = d["time"].shape[0]
        assert d["q"].shape == (n, arm.Robot.ur5().dof)
        assert d["ee"].shape == (n, 4, 4) and d["gripper"].shape == (n,)
        assert d["objects"].shape[0] == n and d["objects"].shape[2:] == (4, 4)
        names = [s["name"] for s in d["segments"]]
        assert set(names) >= set(arm.task_skills("workshop"))
        assert all(0 <= s["start"] < s["end"] <= n for s in d["segments"])
    again = arm.demonstrate("workshop", n=1, seed=5)
    np.testing.assert_array_equal(again[0]["q"], workshop_demos[0]["q"])


def test_learn_gives_a_skill_library_per_skill(workshop_skills):
    assert isinstance(workshop_skills, SkillLibrary)
    assert list(workshop_skills) == arm.task_skills("workshop") == ["APPROACH", "GRASP", "LIFT"]
    assert arm.task_skills("assembly")[-1] == "DISENGAGE"


def test_run_task_returns_the_documented_keys(workshop_skills):
    r = arm.run_task("workshop", workshop_skills, 1000)
    assert set(r) == set(arm.TRIAL_KEYS)
    assert r["task"] == "workshop" and r["seed"] == 1000
    assert isinstance(r["success"], bool) and isinstance(r["knocked_over"], bool)
    assert isinstance(r["collisions"], int) and r["plan_seconds"] > 0
    assert 1 <= len(r["skills"]) <= 3
    for s in r["skills"]:
        assert set(s) == set(arm.SKILL_KEYS)
        assert s["plan_seconds"] >= 0 and all(np.isfinite(s["costs"]))
        if s["planned"]:
            assert s["position_error"] >= 0 and s["angle_error"] >= 0 and s["costs"]
    again = arm.run_task("workshop", workshop_skills, 1000)
    strip = lambda t: [(s["name"], s["success"], s["costs"]) for s in t["skills"]]  # noqa: E731
    assert strip(again) == strip(r)


def test_run_task_distances_per_step(workshop_skills):
    r = arm.run_task("workshop", workshop_skills, 1001, distances=True)
    for s in r["skills"]:
        assert len(s["distance"]) == s["steps"]
        assert all(d >= 0 for d in s["distance"])


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown task"):
        arm.demonstrate("kitchen")
    with pytest.raises(ValueError, match="n must be an int >= 1"):
        arm.demonstrate("workshop", n=0)
    with pytest.raises(ValueError, match="SkillLibrary"):
        arm.run_task("workshop", {}, 0)


def test_cli_workshop_json_contract():
    p = run("arm", "workshop", "--trials", 2, "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert set(out) == {"trials", "success_rate"} and len(out["trials"]) == 2
    for t in out["trials"]:
        assert {"success", "collisions", "knocked_over", "skills"} <= set(t)
        for s in t["skills"]:
            assert {"name", "success", "position_error", "angle_error", "plan_seconds"} <= set(s)
    mean = sum(t["success"] for t in out["trials"]) / len(out["trials"])
    assert out["success_rate"] == pytest.approx(mean)


def test_cli_table_and_plots(tmp_path, capsys):
    assert main(["arm", "workshop", "--trials", "1", "--plots", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    for name in arm.task_skills("workshop"):
        assert name in text
    assert "task success:" in text
    for f in ("workshop_costs.png", "workshop_distance.png"):
        assert (tmp_path / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("bad", ["0", "-1", "x"])
def test_cli_bad_trials_exits_2(bad):
    p = run("arm", "workshop", "--trials", bad)
    assert p.returncode == 2
    assert "--trials" in p.stderr and "Traceback" not in p.stderr
