"""The ``skillplan needle learn|plan|table`` commands: JSON contract, replay, bad input."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from skillplan import SkillLibrary, needle
from skillplan.cli import main, parse_levels

OUTCOME = list(needle.OUTCOME_FIELDS)
PLAN_KEYS = OUTCOME + ["method", "seed", "level", "actions", "failure", "attempts", "tries",
                       "seconds"]  # fmt: skip
TOTALS = ["gates_entered", "gates_cleared", "gates_broken", "levels_finished", "deep_tissue",
          "mean_score"]  # fmt: skip


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "skillplan", *map(str, args)], capture_output=True, text=True
    )


@pytest.fixture(scope="module")
def skills_file(tmp_path_factory):
    p = tmp_path_factory.mktemp("skills") / "skills.json"
    out = run("needle", "learn", "builtin", "-o", p)
    assert out.returncode == 0, out.stderr
    for a in needle.ACTIONS:
        assert a in out.stdout
    return p


def test_learn_prints_steps_and_k(skills_file, tmp_path):
    p = tmp_path / "s.json"
    out = run("needle", "learn", "builtin", "--builtin-levels", 3, "-k", "bic", "--seed", 1, "-o", p)
    assert out.returncode == 0, out.stderr
    lines = {ln.split()[0]: ln.split()[1:] for ln in out.stdout.splitlines() if ln.split()}
    lib = SkillLibrary.load(p)
    for a in needle.ACTIONS:
        steps, k = map(int, lines[a])
        assert steps > 0 and k == lib[a].gmm.n_components


def test_learn_builtin_size_is_what_was_asked(tmp_path):
    p = tmp_path / "s.json"
    out = run("needle", "learn", "builtin", "--builtin-levels", 3, "--builtin-trials", 2, "-o", p)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("learned from 6 trials of built-in demonstrations (3 levels, 2 trial(s) each)")
    # The same data as the Python call with the same size and seed: the same models.
    ref = needle.learn(builtin=True, builtin_levels=3, per_level=2)
    lib = SkillLibrary.load(p)
    for a in needle.ACTIONS:
        np.testing.assert_array_equal(lib[a].gmm.means_, ref[a].gmm.means_)


def test_builtin_default_is_forty_levels_of_one_trial():
    demos = needle.builtin_demonstrations()
    assert [len(t) for _, t in demos] == [1] * 40
    # Level i has 1 + i % 3 gates (every action gets data).
    assert [len(lv.gates) for lv, _ in demos[:6]] == [1, 2, 3, 1, 2, 3]


def test_learn_from_shared_levels(needle_data, tmp_path):
    p = tmp_path / "human.json"
    out = run("needle", "learn", needle_data, "--levels", "0-11", "-k", "2", "-o", p)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("learned from 39 trials")  # levels 0-11 hold 39 of the 40
    assert list(SkillLibrary.load(p)) == list(needle.ACTIONS)


def test_parse_levels():
    assert parse_levels("0-3") == [0, 1, 2, 3]
    assert parse_levels("0,2,5-7") == [0, 2, 5, 6, 7]
    for bad in ("a", "3-1", "1-", ""):
        with pytest.raises(ValueError, match="--levels"):
            parse_levels(bad)


def test_plan_json_and_trial_replays_to_the_same_outcome(skills_file, tmp_path):
    trial, png = tmp_path / "plan.csv", tmp_path / "plan.png"
    out = run("needle", "plan", "random:0", "--skills", skills_file, "--json",
              "--trial", trial, "--png", png)  # fmt: skip
    assert out.returncode == 0, out.stderr
    rec = json.loads(out.stdout)
    assert list(rec) == PLAN_KEYS
    assert (rec["gates_cleared"], rec["gates_broken"], rec["finished"]) == (2, 0, True)
    assert (rec["method"], rec["seed"], rec["level"], rec["failure"]) == ("full", 0, "random:0", None)
    assert [a["name"] for a in rec["actions"]] == ["APPROACH", "PASS", "CONNECT", "PASS", "EXIT"]
    assert all(list(a) == ["name", "ticks", "costs", "rejected"] for a in rec["actions"])
    assert list(rec["tries"]) == ["planned", "pass_tried", "pass_entered"]
    assert rec["tries"]["planned"] >= len(rec["actions"]) and rec["tries"]["pass_tried"][0] >= 2
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    level = tmp_path / "environment_r0.txt"
    needle.random_level(0).save(level)
    rep = run("needle", "replay", level, trial, "--json")
    assert rep.returncode == 0, rep.stderr
    (r,) = json.loads(rep.stdout)
    assert r["steps"] == sum(a["ticks"] for a in rec["actions"])
    assert {k: r[k] for k in OUTCOME} == {k: rec[k] for k in OUTCOME}
    # the level file with --random-start plans the same
    again = run("needle", "plan", level, "--skills", skills_file, "--random-start", "--json")
    assert {k: json.loads(again.stdout)[k] for k in OUTCOME} == {k: rec[k] for k in OUTCOME}


@pytest.mark.parametrize("method", ["no-goals", "naive"])
def test_plan_other_methods_replay_exactly(skills_file, tmp_path, method):
    trial = tmp_path / "t.csv"
    out = run("needle", "plan", "random:3:2", "--skills", skills_file, "--method", method,
              "--seed", 3, "--json", "--trial", trial)  # fmt: skip
    assert out.returncode == 0, out.stderr
    rec = json.loads(out.stdout)
    level = needle.random_level(3, n_obstacles=2)
    rep = needle.replay(level, trial)
    assert {k: rep[k] for k in OUTCOME} == {k: rec[k] for k in OUTCOME}


def test_plan_text_output(skills_file, capsys):
    assert main(["needle", "plan", "random:1", "--skills", str(skills_file)]) == 0
    out = capsys.readouterr().out
    assert "cleared" in out and "APPROACH" in out
    tries = re.search(r"attempt\(s\), (\d+) actions planned for (\d+) played", out)
    planned, played = map(int, tries.groups())
    assert played == sum(" ticks  " in line for line in out.splitlines()) and planned >= played


def test_table_json_totals_are_sums(skills_file):
    out = run("needle", "table", "--skills", skills_file, "--levels", 3, "--json")
    assert out.returncode == 0, out.stderr
    assert out.stderr == ""  # no progress bar with --json
    t = json.loads(out.stdout)
    assert t["seeds"] == [0, 1, 2] and t["skills"] == str(skills_file)
    for m in ("full", "no-goals", "naive"):
        assert list(t[m])[:6] == TOTALS
        levels = t[m]["levels"]
        assert [r["seed"] for r in levels] == t["seeds"]
        for r in levels:
            assert set(OUTCOME) <= set(r)
        for k in ("gates_entered", "gates_cleared", "gates_broken"):
            assert t[m][k] == sum(r[k] for r in levels)
        assert t[m]["levels_finished"] == sum(r["finished"] for r in levels)
        assert t[m]["deep_tissue"] == sum(r["deep_tissue"] for r in levels)
        assert t[m]["mean_score"] == pytest.approx(sum(r["score"] for r in levels) / 3)
    assert t["full"]["gates_cleared"] >= t["naive"]["gates_cleared"]


def test_table_text_builtin_and_plots(tmp_path):
    plots = tmp_path / "plots"
    out = run("needle", "table", "--levels", 2, "--obstacles", 1, "--seed", 4,
              "--methods", "naive,full", "--plots", plots)  # fmt: skip
    assert out.returncode == 0, out.stderr
    text = out.stdout
    assert "gates entered" in text and "levels finished" in text and "deep-tissue" in text
    assert "| Naive" in text and "| Full" in text and "No Goals" not in text
    assert "seeds: 4, 5" in text and "time:" in text
    names = sorted(p.name for p in plots.iterdir())
    assert names == ["costs_4_full.png", "costs_5_full.png", "level_4_full.png",
                     "level_4_naive.png", "level_5_full.png", "level_5_naive.png"]  # fmt: skip


# --- bad input -------------------------------------------------------------------------


def test_skills_missing_an_action(skills_file, tmp_path):
    doc = json.loads(skills_file.read_text())
    doc["skills"] = [s for s in doc["skills"] if s["action"] != "PASS"]
    bad = tmp_path / "no_pass.json"
    bad.write_text(json.dumps(doc))
    for cmd in (["plan", "random:0"], ["table", "--levels", 1]):
        out = run("needle", *cmd, "--skills", bad)
        assert out.returncode == 2
        line = out.stderr.strip()
        assert line.startswith("skillplan: ") and "\n" not in line
        assert "PASS" in line and str(bad) in line


def test_damaged_skills_file_names_file_and_line(skills_file, tmp_path):
    text = skills_file.read_text().splitlines()
    bad = tmp_path / "damaged.json"
    bad.write_text("\n".join(text[:5] + ["  }}oops"] + text[5:]))
    out = run("needle", "plan", "random:0", "--skills", bad)
    assert out.returncode == 2
    line = out.stderr.strip()
    assert line.startswith("skillplan: ") and "\n" not in line
    assert str(bad) in line and "line 6" in line


def test_level_without_gates_is_planned(skills_file, tmp_path):
    lv = tmp_path / "environment_empty.txt"
    lv.write_text("Dimensions: 1920,1080\nGates: 0\nSurfaces: 0\n")
    for m in ("full", "naive"):
        out = run("needle", "plan", lv, "--skills", skills_file, "--method", m, "--json")
        assert out.returncode == 0, out.stderr
        r = json.loads(out.stdout)
        assert [a["name"] for a in r["actions"]] == ["EXIT"] and r["failure"] is None
        if m == "full":
            assert r["finished"]


def test_wrong_method_and_bad_level_specs(skills_file):
    out = run("needle", "plan", "random:0", "--skills", skills_file, "--method", "greedy")
    assert out.returncode == 2 and "invalid choice" in out.stderr
    out = run("needle", "table", "--methods", "full,best")
    assert out.returncode == 2 and "--methods" in out.stderr
    for spec in ("random:x", "random:1:2:3:4", "random:-1"):
        out = run("needle", "plan", spec, "--skills", skills_file)
        assert out.returncode == 2
        assert out.stderr.startswith("skillplan: ") and "random:SEED" in out.stderr
    out = run("needle", "plan", "/nonexistent/environment_0.txt", "--skills", skills_file)
    assert out.returncode == 2 and "/nonexistent/environment_0.txt" in out.stderr
    out = run("needle", "learn", "/nonexistent", "-o", "/tmp/never.json")
    assert out.returncode == 2 and "/nonexistent" in out.stderr
    out = run("needle", "learn", "builtin", "-k", "many", "-o", "/tmp/never.json")
    assert out.returncode == 2 and "-k" in out.stderr
    out = run("needle", "table", "--skills", skills_file, "--data", "/x")
    assert out.returncode == 2 and "not allowed" in out.stderr


WALLED = """\
Dimensions: 1920,1080
Gates: 1
GatePos: 0.5,0.5,1.5707963267948966
GateX: 1024.8,1024.8,895.2,895.2
GateY: 648.0,432.0,432.0,648.0
TopX: 1024.8,1024.8,895.2,895.2
TopY: 648.0,628.0,628.0,648.0
BottomX: 1024.8,1024.8,895.2,895.2
BottomY: 432.0,452.0,452.0,432.0
Surfaces: 1
IsDeepTissue: true
SurfaceX: 700.0,750.0,750.0,700.0
SurfaceY: -20000.0,-20000.0,20000.0,20000.0
"""


def test_unreachable_gate_is_an_honest_failure(skills_file, tmp_path):
    lv = tmp_path / "environment_walled.txt"
    # A deep-tissue wall before the gate, far taller than the screen: the game lets the needle
    # leave through the top or bottom, and a wall the screen's height is flown around above it.
    lv.write_text(WALLED)
    out = run("needle", "plan", lv, "--skills", skills_file, "--json")
    assert out.returncode == 0, out.stderr
    rec = json.loads(out.stdout)
    assert rec["gates_cleared"] == 0 and not rec["finished"]
    # The failure names the gate; the level was planned twice (the default one re-plan).
    assert "gate 0 not reached" in rec["failure"] and rec["attempts"] == 2
    naive = json.loads(run("needle", "plan", lv, "--skills", skills_file, "--method", "naive",
                           "--json").stdout)  # fmt: skip
    assert naive["gates_cleared"] == 0 and not naive["finished"]


def test_replay_accepts_a_random_level_spec(tmp_path):
    """The README's round trip: plan random:7:2, then replay the written trial on random:7:2."""
    import json as _json

    from skillplan.cli import main as _main

    skills = tmp_path / "s.json"
    trial = tmp_path / "p.csv"
    assert _main(["needle", "learn", "builtin", "--builtin-levels", "6", "-o", str(skills)]) == 0
    assert _main(["needle", "plan", "random:7:2", "--skills", str(skills), "--trial", str(trial)]) == 0
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert _main(["needle", "replay", "random:7:2", str(trial), "--json"]) == 0
    rec = _json.loads(buf.getvalue())[0]
    assert rec["steps"] > 0 and rec["max_deviation_px"] == 0.0
