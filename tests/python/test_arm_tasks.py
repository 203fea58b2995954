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
    assert set(out) == {
        "trials",
        "success_rate",
        "skills",
        "trials_with_collisions",
        "trials_knocked_over",
        "median_plan_seconds",
    } and len(out["trials"]) == 2
    assert [s["name"] for s in out["skills"]] == arm.task_skills("workshop")
    for s in out["skills"]:
        done = [x for t in out["trials"] for x in t["skills"] if x["name"] == s["name"]]
        assert s["attempted"] == len(done) and s["succeeded"] == sum(x["success"] for x in done)
    assert out["trials_with_collisions"] == sum(t["collisions"] > 0 for t in out["trials"])
    times = sorted(t["plan_seconds"] for t in out["trials"])
    assert out["median_plan_seconds"] == pytest.approx(sum(times) / 2)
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


@pytest.fixture(scope="module")
def assembly_skills():
    return arm.learn("assembly")


def test_plan_skill_chains_the_workshop_from_end_to_start(workshop_skills):
    robot = arm.Robot.ur5()
    start = None
    for name in arm.task_skills("workshop"):
        p = arm.plan_skill("workshop", workshop_skills, name, 1003, start=start)
        assert set(p) == set(arm.PLAN_KEYS)
        n = p["q"].shape[0]
        assert p["q"].shape == (n, robot.dof) and p["ee"].shape == (n, 4, 4)
        assert p["objects"].shape == (n, 2, 4, 4) and p["gripper"].shape == (n,)
        assert p["success"], (name, p["rejected"])
        assert p["goal"] == {"APPROACH": "GRASP", "GRASP": "LIFT", "LIFT": None}[name]
        # The rollout's grasp frame is the robot's FK of its joints.
        for i in (0, n - 1):
            np.testing.assert_allclose(robot.fk(p["q"][i], "grasp_link"), p["ee"][i], atol=1e-9)
        if start is not None:
            # Each skill starts where the last ended.
            np.testing.assert_array_equal(p["q"][0], start["q"])
        start = p["end"]
    # LIFT ends holding the sander (object 0 in the grasp frame) above the vise.
    assert start["grasp"] is not None and start["gripper"]
    sander, vise = start["objects"][0], start["objects"][1]
    assert sander[2, 3] > vise[2, 3] + 0.05
    with pytest.raises(ValueError, match="not one of workshop's skills"):
        arm.plan_skill("workshop", workshop_skills, "PLACE", 1003)
    with pytest.raises(ValueError, match="start must be the 'end' of a plan"):
        arm.plan_skill("workshop", workshop_skills, "GRASP", 1003, start={"q": [0.0]})
    with pytest.raises(ValueError, match="unknown planner setting"):
        arm.plan_skill("workshop", workshop_skills, "GRASP", 1003, iterations=3)
    with pytest.raises(ValueError, match="alpha must be in"):
        arm.plan_skill("workshop", workshop_skills, "GRASP", 1003, alpha=1.5)


@pytest.mark.parametrize("task", ["workshop", "assembly"])
def test_the_cost_falls_over_the_papers_thirty_iterations_for_every_skill(task, assembly_skills):
    skills = assembly_skills if task == "assembly" else arm.learn("workshop")
    r = arm.run_task(task, skills, 1000, **arm.FIGURE_PLANNER)
    assert r["success"]
    assert [s["name"] for s in r["skills"]] == arm.task_skills(task)
    for s in r["skills"]:
        c = np.asarray(s["costs"])
        assert c.shape == (30,) and np.all(np.isfinite(c)), s["name"]
        # Lower at the end than at the start, and within 2% of the whole fall of the lowest
        # (the curve settles; later iterations do not climb back).
        assert c[-1] < c[0], (s["name"], c)
        assert c[-1] - c.min() <= 0.02 * (c[0] - c.min()), (s["name"], c)


def test_without_the_goal_term_fewer_workshop_trials_succeed():
    # From the hand-computed start, as the paper's ablation: the goal term carries where the
    # next skill begins. (From the learned start the workshop ties without it, 10/10: the
    # demonstrated ends already say where each skill stops; see the README's ablations.)
    full = arm.trials("workshop", 10, seed=1000, search_start="hint")
    blind = arm.trials("workshop", 10, seed=1000, beta=0.0, search_start="hint")
    ok = lambda r: sum(t["success"] for t in r["trials"])  # noqa: E731
    assert ok(full) >= 9
    assert ok(blind) < ok(full), (ok(blind), ok(full))


def test_a_placement_in_collision_fails_that_trial_only(assembly_skills):
    through = arm.Scene.assembly((0.45, 0.0, 0.0), (0.45, 0.05, 0.0))
    r = arm.run_task("assembly", assembly_skills, 0, scene=through)
    assert not r["success"] and len(r["skills"]) == 1
    assert r["skills"][0]["failure"].startswith("placement: the link and the node overlap")
    far = arm.Scene.assembly((1.5, 0.0, 0.0), (0.45, 0.3, 0.0))
    r = arm.run_task("assembly", assembly_skills, 0, scene=far)
    assert not r["success"] and "off the table" in r["skills"][0]["failure"]
    with pytest.raises(ValueError, match="needs a"):
        arm.run_task("assembly", assembly_skills, 0, scene=arm.Scene.workshop((0.4, 0, 0), (0.5, 0.3, 0)))


_THREADS_SCRIPT = """
import hashlib, json
from skillplan import arm
lib = arm.learn("assembly")
r = arm.run_task("assembly", lib, 1000)
for s in r["skills"]:
    s.pop("plan_seconds")
r.pop("plan_seconds")
print(hashlib.sha256((lib.to_json() + json.dumps(r, sort_keys=True)).encode()).hexdigest())
"""


def test_learning_and_an_assembly_run_do_not_depend_on_the_thread_count():
    import os

    digests = set()
    for threads in ("1", "2"):
        env = {**os.environ, "RAYON_NUM_THREADS": threads}
        out = subprocess.run(
            [sys.executable, "-c", _THREADS_SCRIPT], env=env, capture_output=True, text=True, check=True
        )
        digests.add(out.stdout.strip())
    assert len(digests) == 1, digests


def test_retries_replan_a_skill_that_misses_its_job(capsys):
    from skillplan.cli import main as cli_main

    # From the hint start, workshop seed 1038's APPROACH ends beside the grasp (from the
    # learned start it does not: APPROACH's declared effect rejects such samples).
    skills = arm.learn("workshop")
    once = arm.run_task("workshop", skills, 1038, search_start="hint")
    assert not once["success"] and once["skills"][0]["failure"] is None  # planned, not near
    again = arm.run_task("workshop", skills, 1038, retries=2, search_start="hint")
    assert again["success"]
    assert arm.run_task("workshop", skills, 1038)["success"]
    with pytest.raises(ValueError, match="retries must be an int >= 0"):
        arm.run_task("workshop", skills, 1038, retries=-1)
    with pytest.raises(ValueError, match="search_start must be one of"):
        arm.run_task("workshop", skills, 1038, search_start="hints")
    argv = ["arm", "workshop", "--trials", "1", "--seed", "1038", "--retries", "2"]
    assert cli_main(argv + ["--start", "hint"]) == 0
    out = capsys.readouterr().out
    assert "up to 2 retries per skill" in out and "task success: 1/1" in out


def test_planner_config_is_the_keywords(workshop_skills):
    cfg = arm.PlannerConfig(n_iter=3, beta=0.0, search_start="hint")
    assert cfg.as_dict() == {"n_iter": 3, "beta": 0.0, "search_start": "hint"}
    a = arm.run_task("workshop", workshop_skills, 1003, config=cfg)
    b = arm.run_task("workshop", workshop_skills, 1003, n_iter=3, beta=0.0, search_start="hint")
    strip = lambda t: [(s["name"], s["success"], s["costs"]) for s in t["skills"]]  # noqa: E731
    assert strip(a) == strip(b)
    with pytest.raises(ValueError, match="both in config and as keywords"):
        arm.run_task("workshop", workshop_skills, 1003, config=cfg, beta=1.0)
    with pytest.raises(ValueError, match="search_start must be one of"):
        arm.PlannerConfig(search_start="nowhere")
    with pytest.raises(ValueError, match="config must be a PlannerConfig"):
        arm.run_task("workshop", workshop_skills, 1003, config={"beta": 0.0})
