"""The shipped arm tasks on the spec path: scripted demonstrations as recordings, learning,
trials in the physics with one ``PlannerConfig``, the ablations' known answers on
development seeds (3000..), totals, and ``skillplan arm assembly|workshop`` as shorthands of
``skillplan arm run``."""

from __future__ import annotations

import dataclasses
import json
import os
import statistics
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
def workshop():
    task = arm.Task.builtin("workshop")
    recs = arm.demonstrations(task)
    return task, recs, arm.learn(task, recs)


@pytest.fixture(scope="module")
def assembly():
    task = arm.Task.builtin("assembly")
    recs = arm.demonstrations(task)
    return task, recs, arm.learn(task, recs)


def test_demonstrations_are_seeded_recordings_of_the_spec():
    task = arm.Task.builtin("workshop")
    three = arm.demonstrations(task, n=3, seed=5)
    assert len(three) == 3 and all(r.task is task for r in three)
    for r in three:
        n = len(r)
        assert r.q.shape == (n, arm.Robot.ur5().dof) and r.objects.shape == (n, 2, 4, 4)
        assert r.gripper.dtype == bool and r.gripper.shape == (n,)
        assert [s["name"] for s in r.segments] == task.chain
        assert r.held[0] is None and r.held[-1] == "sander"
    # Demonstration i of a seed does not depend on how many were asked for; another seed
    # gives other demonstrations.
    (first,) = arm.demonstrations("workshop", n=1, seed=5)
    np.testing.assert_array_equal(first.q, three[0].q)
    np.testing.assert_array_equal(first.objects, three[0].objects)
    assert not np.array_equal(three[0].q[-1], three[1].q[-1])
    other = arm.demonstrations(task, n=1, seed=6)[0]
    assert len(other) != len(first) or not np.array_equal(other.q, first.q)
    # The defaults are the command line's.
    assert len(arm.demonstrations(task)) == arm.BUILTIN_DEMONSTRATIONS[0] == 4


def test_learn_gives_a_skill_library_per_skill_of_the_chain(workshop, assembly):
    task, recs, skills = workshop
    assert isinstance(skills, SkillLibrary)
    assert list(skills) == task.chain == ["APPROACH", "GRASP", "LIFT"]
    assert list(skills["GRASP"].feature_names) == task.feature_names("GRASP")
    assert list(assembly[2])[-1] == "DISENGAGE"
    # The same recordings and seed: the same models, bit for bit.
    assert arm.learn(task, recs).to_json() == skills.to_json()
    two = arm.learn(task, recs, n_components=2)
    assert all(two[s].gmm.n_components == 2 for s in two)


def test_bad_arguments_are_value_errors_naming_the_argument(workshop):
    task, recs, skills = workshop
    with pytest.raises(ValueError, match="kitchen"):
        arm.demonstrations("kitchen")
    with pytest.raises(ValueError, match="n must be an int >= 1"):
        arm.demonstrations(task, n=0)
    with pytest.raises(ValueError, match="seed must be below 2\\*\\*64"):
        arm.demonstrations(task, seed=2**64)
    with pytest.raises(ValueError, match="skills must be a SkillLibrary"):
        arm.run(task, {}, recs, 3000)
    with pytest.raises(ValueError, match="recordings must be a list of Recording"):
        arm.run(task, skills, recs[0], 3000)
    with pytest.raises(ValueError, match="recordings: none given"):
        arm.learn(task, [])
    with pytest.raises(ValueError, match="n_components must be an int >= 1"):
        arm.learn(task, recs, n_components=0)
    with pytest.raises(ValueError, match="seed must be an int >= 0"):
        arm.run(task, skills, recs, -1)
    with pytest.raises(ValueError, match="retries must be an int >= 0"):
        arm.run(task, skills, recs, 3000, retries=-1)
    with pytest.raises(ValueError, match="retries must be below 2"):
        arm.run(task, skills, recs, 3000, retries=2**70)
    with pytest.raises(ValueError, match="n_samples must be below 2"):
        arm.PlannerConfig(n_samples=2**64)
    with pytest.raises(ValueError, match='skill "LIFT" not found'):
        arm.run(task, arm.learn("assembly", arm.demonstrations("assembly", n=1)), recs, 3000)
    with pytest.raises(ValueError, match="closed_loop must be True or False"):
        arm.run(task, skills, recs, 3000, closed_loop="yes")
    with pytest.raises(ValueError, match="config must be a PlannerConfig"):
        arm.run(task, skills, recs, 3000, config={"beta": 0.0})
    with pytest.raises(ValueError, match="seeds must be a sequence"):
        arm.trials(task, skills, recs, 3000)
    with pytest.raises(ValueError, match="seeds: none given"):
        arm.trials(task, skills, recs, [])
    with pytest.raises(ValueError, match=r"seeds\[1\] must be an int >= 0"):
        arm.trials(task, skills, recs, [3000, -2])
    with pytest.raises(ValueError, match="progress must be True or False"):
        arm.trials(task, skills, recs, [3000], progress="bar")
    with pytest.raises(ValueError, match="trials: none given"):
        arm.summarize([])
    with pytest.raises(ValueError, match=r"trials\[0\] must be a TrialResult"):
        arm.summarize([{"success": True}])


def test_planner_config_is_checked_frozen_and_is_what_the_planner_gets(workshop):
    task, recs, skills = workshop
    cfg = arm.PlannerConfig(n_iter=3, beta=0)
    assert cfg.beta == 0.0 and isinstance(cfg.beta, float)
    assert cfg.as_dict() == {"n_iter": 3, "beta": 0.0, "plan_seed": 0,
                             "search_start": "learned", "effects": True}  # fmt: skip
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.beta = 1.0  # type: ignore[misc]
    for bad, match in (
        (dict(search_start="hint"), "search_start must be one of"),
        (dict(alpha=1.5), "alpha must be in"),
        (dict(beta=float("inf")), "beta must be finite"),
        (dict(n_samples=1), "n_samples must be an int >= 2"),
        (dict(n_iter=0), "n_iter must be an int >= 1"),
        (dict(plan_seed=-1), "plan_seed must be an int >= 0"),
        (dict(effects=0), "effects must be True or False"),
    ):
        with pytest.raises(ValueError, match=match):
            arm.PlannerConfig(**bad)
    # The config reaches the planner: 3 iterations per skill, and the same config the same
    # trial; another planner seed another one.
    a = arm.run(task, skills, recs, 3001, config=cfg)
    assert all(s.costs.shape == (3,) for s in a.skills)
    b = arm.run(task, skills, recs, 3001, config=arm.PlannerConfig(n_iter=3, beta=0.0))
    np.testing.assert_array_equal(a.q, b.q)
    c = arm.run(task, skills, recs, 3001, config=dataclasses.replace(cfg, plan_seed=1))
    assert not np.array_equal(a.q, c.q)
    # No config is the default config.
    d = arm.run(task, skills, recs, 3001)
    e = arm.run(task, skills, recs, 3001, config=arm.PlannerConfig())
    np.testing.assert_array_equal(d.q, e.q)
    assert all(s.costs.shape == (8,) for s in d.skills)


def test_the_broad_start_fails_where_the_learned_start_succeeds(workshop, assembly):
    # On the development seeds 3000-3001 of both tasks: every learned trial succeeds, every
    # broad one runs out of the rejection budget on its first skill (the README's 0/20).
    broad = arm.PlannerConfig(search_start="broad")
    for task, recs, skills in (workshop, assembly):
        learned = arm.trials(task, skills, recs, [3000, 3001])
        assert [t.success for t in learned] == [True, True], [t.failure for t in learned]
        for t in arm.trials(task, skills, recs, [3000, 3001], config=broad):
            assert not t.success and len(t.skills) == 1, t.failure
            (s,) = t.skills
            assert s.name == "APPROACH" and not s.planned and "infeasible" in s.failure
            assert sum(s.rejected.values()) >= 3000


def test_without_the_goal_term_and_the_declared_effects_fewer_trials_succeed(workshop):
    # Workshop, development seeds 3000-3005: 6/6 with the paper's planner, 4/6 with beta 0
    # and the declared effects off (APPROACH then ends beside the grasp on 3000 and 3003).
    task, recs, skills = workshop
    seeds = range(3000, 3006)
    full = arm.trials(task, skills, recs, seeds)
    blind = arm.trials(task, skills, recs, seeds, config=arm.PlannerConfig(beta=0.0, effects=False))
    assert [t.success for t in full] == [True] * 6, [t.failure for t in full]
    assert [t.success for t in blind] == [False, True, True, False, True, True]
    for t in blind:
        if not t.success:
            assert [s.name for s in t.skills] == ["APPROACH"]
            assert "effects (near) does not hold in the physics" in t.failure
    totals = arm.summarize(blind, task)
    assert (totals["n"], totals["successes"]) == (6, 4)
    assert totals["success_rate"] == pytest.approx(4 / 6)
    by = {s["name"]: s for s in totals["skills"]}
    assert (by["APPROACH"]["attempted"], by["APPROACH"]["done"]) == (6, 4)
    assert (by["LIFT"]["attempted"], by["LIFT"]["done"]) == (4, 4)


def test_retries_replan_a_skill_that_misses_its_job(workshop, capsys):
    # Declared effects off, development seed 3010: APPROACH's plan ends beside the grasp;
    # planned again once on fresh streams, the trial succeeds.
    task, recs, skills = workshop
    cfg = arm.PlannerConfig(effects=False)
    once = arm.run(task, skills, recs, 3010, config=cfg)
    assert not once.success and [s.name for s in once.skills] == ["APPROACH"]
    (s,) = once.skills
    assert s.planned and not s.planned_done and not s.done and s.attempt == (0, 0)
    again = arm.run(task, skills, recs, 3010, config=cfg, retries=1)
    assert again.success, again.failure
    assert [s.attempt for s in again.skills] == [(1, 0), (0, 0), (0, 0)]
    argv = ["arm", "workshop", "--trials", "1", "--seed", "3010", "--no-effects"]
    assert main(argv + ["--retries", "1"]) == 0
    out = capsys.readouterr().out
    assert "up to 1 retries per skill" in out and "declared effects off" in out
    assert "task success: 1/1" in out


@pytest.mark.parametrize("which", ["workshop", "assembly"])
def test_the_cost_falls_over_the_papers_thirty_iterations_for_every_skill(which, workshop, assembly):
    task, recs, skills = workshop if which == "workshop" else assembly
    assert arm.FIGURE_PLANNER == arm.PlannerConfig(n_iter=30, alpha=0.75)
    t = arm.run(task, skills, recs, 1000, config=arm.FIGURE_PLANNER)
    assert t.success, t.failure
    assert [s.name for s in t.skills] == task.chain
    for s in t.skills:
        c = s.costs
        assert c.shape == (30,) and np.all(np.isfinite(c)), s.name
        # Lower at the end than at the start, and within 2% of the whole fall of the lowest
        # (the curve settles; later iterations do not climb back).
        assert c[-1] < c[0], (s.name, c)
        assert c[-1] - c.min() <= 0.02 * (c[0] - c.min()), (s.name, c)


def test_trials_are_runs_and_summarize_totals_them(workshop, tmp_path):
    task, recs, skills = workshop
    seen = []
    ts = arm.trials(task, skills, recs, range(3001, 3003), progress=seen.append, mcap=tmp_path / "logs")
    assert [t.seed for t in ts] == [3001, 3002] and seen == ts
    # Each is the run of its seed.
    for t in ts:
        np.testing.assert_array_equal(t.q, arm.run(task, skills, recs, t.seed).q)
    assert sorted(os.listdir(tmp_path / "logs")) == ["workshop_3001.mcap", "workshop_3002.mcap"]
    back = arm.Recording.from_mcap(task, tmp_path / "logs" / "workshop_3002.mcap")
    assert back.labels == ts[1].labels
    s = arm.summarize(ts, task)
    per_skill = [k.plan_seconds for t in ts for k in t.skills]
    assert s["n"] == 2 and s["successes"] == sum(t.success for t in ts) == 2
    assert s["success_rate"] == 1.0
    assert s["trials_with_collisions"] == 0 and s["trials_knocked_over"] == 0
    assert s["median_plan_seconds"] == pytest.approx(statistics.median(t.plan_seconds for t in ts))
    assert s["median_skill_plan_seconds"] == pytest.approx(statistics.median(per_skill))
    # 90th percentile by nearest rank: of 6 skill times, the 6th smallest.
    assert s["p90_skill_plan_seconds"] == max(per_skill)
    assert [k["name"] for k in s["skills"]] == task.chain
    for k in s["skills"]:
        mine = [x.plan_seconds for t in ts for x in t.skills if x.name == k["name"]]
        assert (k["attempted"], k["done"]) == (2, 2)
        assert k["median_plan_seconds"] == pytest.approx(statistics.median(mine))
        assert k["p90_plan_seconds"] == max(mine)
    json.dumps(s)
    # Without the task, skills in the order the trials ran them; a skill no trial reached
    # is listed with the task, with nothing measured.
    short = dataclasses.replace(ts[0], skills=ts[0].skills[:1])
    assert [k["name"] for k in arm.summarize([short])["skills"]] == ["APPROACH"]
    lift = arm.summarize([short], "workshop")["skills"][2]
    assert lift == {"name": "LIFT", "attempted": 0, "done": 0, "median_plan_seconds": None,
                    "p90_plan_seconds": None}  # fmt: skip


def _without_times(out):
    for t in out["trials"]:
        t.pop("plan_seconds")
        for s in t["skills"]:
            s.pop("plan_seconds")
    out.pop("median_skill_plan_seconds")
    return out


def test_cli_workshop_is_arm_run_workshop_and_its_json_is_the_contract(capsys):
    argv = ["--trials", "2", "--seed", "3000", "--beta", "0", "--no-effects", "--json"]
    assert main(["arm", "workshop", *argv]) == 0
    short = json.loads(capsys.readouterr().out)
    assert main(["arm", "run", "workshop", *argv]) == 0
    long = json.loads(capsys.readouterr().out)
    assert set(short) == {"task", "trials", "success_rate", "median_skill_plan_seconds"}
    per_skill = [s["plan_seconds"] for t in short["trials"] for s in t["skills"]]
    assert short["median_skill_plan_seconds"] == pytest.approx(statistics.median(per_skill))
    assert short["task"] == "workshop" and [t["seed"] for t in short["trials"]] == [3000, 3001]
    # The ablation's known answers (see above): 3000 fails, 3001 succeeds.
    assert [t["success"] for t in short["trials"]] == [False, True]
    assert short["success_rate"] == 0.5
    assert _without_times(short) == _without_times(long)


def test_cli_recorded_demonstrations_give_the_default_run(tmp_path, capsys):
    # 'record arm-demos' writes the demonstrations 'arm run' uses by default; learning from
    # the MCAP files gives the same trial (the times passed through nanosecond stamps, a
    # rounding apart).
    assert main(["record", "arm-demos", "workshop", str(tmp_path)]) == 0
    assert len(list(tmp_path.glob("workshop_11_*.mcap"))) == 4
    capsys.readouterr()
    argv = ["arm", "workshop", "--trials", "1", "--seed", "3001", "--json"]
    assert main(argv) == 0
    default = json.loads(capsys.readouterr().out)["trials"][0]
    assert main(argv + ["--demos", str(tmp_path)]) == 0
    recorded = json.loads(capsys.readouterr().out)["trials"][0]
    assert default["success"] and recorded["success"]
    assert [s["name"] for s in recorded["skills"]] == [s["name"] for s in default["skills"]]
    for name, xyz in default["final_objects"].items():
        assert recorded["final_objects"][name] == pytest.approx(xyz, abs=1e-6)


def test_cli_text_has_a_line_per_trial_and_a_table_per_skill(capsys):
    assert main(["arm", "workshop", "--trials", "1", "--seed", "3000", "--broad"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("workshop: 1 trial(s), seeds 3000..3000; skills learned from 4 "
                           "scripted demonstrations (seed 11); broad search start")  # fmt: skip
    assert "seed 3000: failure" in text and "APPROACH FAIL" in text
    for name in ("APPROACH", "GRASP", "LIFT"):
        assert name in text
    assert "task success: 0/1 (0%)" in text


def test_cli_samples_is_the_planner_configs_n_samples(workshop, capsys):
    task, recs, skills = workshop
    argv = ["arm", "workshop", "--trials", "1", "--seed", "3001", "--json", "--samples", "30"]
    assert main(argv) == 0
    cli = _without_times(json.loads(capsys.readouterr().out))["trials"][0]

    def trial(config):
        d = json.loads(json.dumps(arm.run(task, skills, recs, 3001, config=config).to_dict()))
        return _without_times({"trials": [d], "median_skill_plan_seconds": 0})["trials"][0]

    assert cli == trial(arm.PlannerConfig(n_samples=30))
    # Not the default's plan (60 samples): the option reached the planner.
    assert cli["success"] and cli != trial(arm.PlannerConfig())


@pytest.mark.parametrize("bad", [["--trials", "0"], ["--trials", "x"], ["--start", "hint"],
                                 ["--beta", "-1"], ["--samples", "1"]])  # fmt: skip
def test_cli_bad_options_exit_2(bad):
    for cmd in (["arm", "workshop"], ["arm", "run", "assembly"]):
        p = run(*cmd, *bad)
        assert p.returncode == 2, p.stderr
        assert bad[0] in p.stderr and "Traceback" not in p.stderr


_THREADS_SCRIPT = """
import hashlib, json
from skillplan import arm
task = arm.Task.builtin("assembly")
recs = arm.demonstrations(task)
lib = arm.learn(task, recs)
t = arm.run(task, lib, recs, 1000)
d = t.to_dict()
d.pop("plan_seconds")
for s in d["skills"]:
    s.pop("plan_seconds")
h = hashlib.sha256((lib.to_json() + json.dumps(d, sort_keys=True)).encode())
h.update(t.q.tobytes())
print(t.success, h.hexdigest())
"""


def test_learning_and_an_assembly_trial_do_not_depend_on_the_thread_count():
    outs = set()
    for threads in ("1", "2"):
        env = {**os.environ, "RAYON_NUM_THREADS": threads}
        out = subprocess.run(
            [sys.executable, "-c", _THREADS_SCRIPT], env=env, capture_output=True, text=True, check=True
        )
        outs.add(out.stdout.strip())
    assert len(outs) == 1, outs
    assert outs.pop().startswith("True ")
