"""The ``skillplan needle`` commands: replay (table and JSON contract), show, bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from skillplan import needle
from skillplan.cli import main

from test_needle import OWN_LEVEL, PNG_SIGNATURE, straight_trial

CONTRACT_KEYS = [
    "trial", "steps", "max_deviation_px", "gates_entered", "gates_cleared", "gates_broken",
    "finished", "deep_tissue", "damage", "score",
]  # fmt: skip


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "skillplan", *map(str, args)], capture_output=True, text=True
    )


@pytest.fixture
def own_files(tmp_path):
    lv = tmp_path / "environment_own.txt"
    lv.write_text(OWN_LEVEL)
    trials = []
    for i, y in enumerate((540.0, 640.0)):
        t = tmp_path / f"trial_own_{i}.csv"
        needle.save_trial(t, straight_trial(y=y))
        trials.append(t)
    return lv, trials


def test_replay_json_matches_the_api_shared(needle_data):
    trials = [sorted(needle_data.glob(f"trial_{k}_*.csv"))[0] for k in (0, 5, 11)]
    for t in trials:
        level = needle_data / f"environment_{needle.trial_level_of(t)}.txt"
        out = run("needle", "replay", level, t, "--json")
        assert out.returncode == 0, out.stderr
        (rec,) = json.loads(out.stdout)
        assert list(rec) == CONTRACT_KEYS
        want = needle.replay(level, t)
        assert rec["trial"] == str(t)
        for k in CONTRACT_KEYS[1:]:
            assert rec[k] == want[k], k
        assert rec["max_deviation_px"] < 1e-3


def test_replay_json_several_trials(own_files, capsys):
    lv, trials = own_files
    assert main(["needle", "replay", str(lv), *map(str, trials), "--json"]) == 0
    recs = json.loads(capsys.readouterr().out)
    assert [r["trial"] for r in recs] == list(map(str, trials))
    assert [(r["gates_cleared"], r["gates_broken"]) for r in recs] == [(1, 0), (0, 1)]
    for r in recs:
        assert list(r) == CONTRACT_KEYS
        assert isinstance(r["finished"], bool) and isinstance(r["steps"], int)
        api = needle.replay(lv, r["trial"])
        assert {k: api[k] for k in CONTRACT_KEYS[1:]} == {k: r[k] for k in CONTRACT_KEYS[1:]}


def test_replay_table(own_files, capsys):
    lv, trials = own_files
    assert main(["needle", "replay", str(lv), *map(str, trials)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:3] == ["trial", "steps", "max"]
    assert len(lines) == 2 + len(trials)
    assert lines[2].startswith(str(trials[0])) and " 120 " in lines[2]


def test_bad_level_exits_2_with_file_and_line(tmp_path, own_files):
    _, trials = own_files
    bad = tmp_path / "environment_bad.txt"
    bad.write_text("Dimensions: 1920,1080\nGates: 1\nGatePos: 0.5,0.5,1.57\nGateX: 1,2,x,4\n")
    out = run("needle", "replay", bad, trials[0])
    assert out.returncode == 2
    assert out.stdout == ""
    assert out.stderr.startswith(f"skillplan: {bad}:4: ")
    assert "not a number" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr


def test_bad_trial_exits_2(own_files, tmp_path, capsys):
    lv, _ = own_files
    bad = tmp_path / "trial_0_1.csv"
    bad.write_text("973,96.0,108.0,3.14,-2.9,0.03\n994,1,2,3\n")
    assert main(["needle", "replay", str(lv), str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"skillplan: {bad}:2: expected 6 fields")
    empty = tmp_path / "trial_0_2.csv"
    empty.write_text("")
    assert main(["needle", "show", str(lv), str(empty), "-o", str(tmp_path / "x.png")]) == 2
    assert capsys.readouterr().err.startswith(f"skillplan: {empty}: the trial has no rows")
    assert not (tmp_path / "x.png").exists()


def test_missing_file_exits_2(tmp_path, capsys):
    missing = tmp_path / "environment_9.txt"
    assert main(["needle", "replay", str(missing), str(tmp_path / "t.csv")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"skillplan: {missing}: ") and len(err.splitlines()) == 1


def test_usage_errors_exit_2():
    assert run("needle", "replay").returncode == 2
    out = run("needle", "show", "level.txt")  # no -o
    assert out.returncode == 2 and "-o" in out.stderr


def test_show_png_and_svg(own_files, tmp_path):
    pytest.importorskip("matplotlib")
    lv, trials = own_files
    png = tmp_path / "out.png"
    out = run("needle", "show", lv, *trials, "-o", png)
    assert out.returncode == 0, out.stderr
    data = png.read_bytes()
    assert data[:8] == PNG_SIGNATURE and len(data) > 5000
    svg = tmp_path / "out.svg"
    assert run("needle", "show", lv, "-o", svg).returncode == 0
    assert "<svg" in svg.read_text()
    bad = run("needle", "show", lv, "-o", tmp_path / "out.gif")
    assert bad.returncode == 2 and bad.stderr.startswith("skillplan: ") and "out.gif" in bad.stderr


def test_show_shared_level(needle_data, tmp_path):
    pytest.importorskip("matplotlib")
    trials = sorted(needle_data.glob("trial_12_*.csv"))
    png = tmp_path / "l12.png"
    assert main(["needle", "show", str(needle_data / "environment_12.txt"), *map(str, trials), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == PNG_SIGNATURE


def test_needle_help(capsys):
    assert main(["needle"]) == 0
    out = capsys.readouterr().out
    assert "replay" in out and "show" in out


@pytest.mark.parametrize(
    ("flag", "key", "value", "default", "bogus"),
    [("--bar-contact", "bar_contact", "score", "reject", "ignore"),
     ("--repair", "repair", "in-place", "backtrack", "rewind"),
     ("--search-start", "search_start", "aimed", "straight", "sideways")],
)  # fmt: skip
def test_table_takes_the_protocol_switches(capsys, flag, key, value, default, bogus):
    table = ["needle", "table", "--levels", "1", "--methods", "full", "--json"]
    assert main([*table, flag, value]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out[key] == value and out["full"]["gates_cleared"] == 2
    assert main(table) == 0
    assert json.loads(capsys.readouterr().out)[key] == default
    r = run("needle", "table", "--levels", "1", flag, bogus)
    assert r.returncode == 2 and flag in r.stderr


def test_table_takes_prefer_entered(capsys):
    table = ["needle", "table", "--levels", "1", "--methods", "full", "--json"]
    assert main([*table, "--no-prefer-entered"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["prefer_entered"] is False and out["full"]["gates_cleared"] == 2
    for on in ([], ["--prefer-entered"]):
        assert main([*table, *on]) == 0
        assert json.loads(capsys.readouterr().out)["prefer_entered"] is True
    # The printed table names the departure.
    for flag, words in (
        ([], "PASS plays: a sample that entered"),
        (["--no-prefer-entered"], "PASS plays: the likeliest"),
    ):
        assert main([*table[:-1], *flag]) == 0
        assert words in capsys.readouterr().out.splitlines()[0]


def test_table_retries_zero_plays_each_level_once(capsys):
    assert main(["needle", "table", "--levels", "1", "--methods", "no-goals",
                 "--retries", "0", "--json"]) == 0  # fmt: skip
    once = json.loads(capsys.readouterr().out)
    assert all(lv["attempts"] == 1 for lv in once["no-goals"]["levels"])
