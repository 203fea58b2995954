"""Sweeps (skillplan.sweep): specs checked before anything runs, records that are the
library's own results, bit-identical on 1 and 2 workers and on a Ray cluster, resumed
after a killed driver, a killed worker costing a retry, failures recorded."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from skillplan import arm, needle, sweep

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # the test job kinds (sweep_jobs)


def _spec(tmp_path, **over):
    s = {
        "name": "t", "kind": "sweep_jobs:square", "output": str(tmp_path / "out"),
        "grid": {"x": [0, 1, 2, 3]},
    }  # fmt: skip
    s.update(over)
    return s


def _toml(tmp_path, text: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


# ---------------------------------------------------------------------------------------
# Bad sweeps are refused before anything runs, naming the file and the key.


@pytest.mark.parametrize(
    "text, message",
    [
        ('kind = "needle-tabel"\noutput = "o"\n[grid]\nmethod = ["full"]\n', "unknown job kind 'needle-tabel'"),
        ('kind = "needle-table"\noutput = "o"\n[grid]\nmethods = ["full"]\n', "methods: not a parameter of needle-table jobs"),
        ('kind = "needle-table"\noutput = "o"\n[grid]\n', "grid: empty"),
        ('kind = "needle-table"\noutput = "o"\n[grid]\nmethod = []\n', "grid.method: no values"),
        ('kind = "needle-table"\noutput = "o"\n[grid]\nmethod = ["full", "fulll"]\n',
         'method = "fulll" (job method=fulll): expected one of full, no-goals, naive'),
        ('kind = "needle-table"\noutput = "o"\n[grid]\nmethod = ["full", "full"]\n', "appears twice"),
        ('kind = "needle-table"\noutput = "o"\n[fixed]\nlevels = 0\n[grid]\nmethod = ["full"]\n',
         "levels = 0 (job method=full): expected an int >= 1"),
        ('kind = "needle-table"\noutput = "o"\n[fixed]\nskills = "nope.json"\n[grid]\nmethod = ["full"]\n',
         "nope.json: no such skill library or data folder"),
        ('kind = "needle-table"\noutput = "o"\nworkers = 2\n[grid]\nmethod = ["full"]\n', "workers: not a sweep key"),
        ('kind = "needle-table"\noutput = "o"\n[grid]\nmethod = = ["full"]\n', "at line 4, column 10"),
        ('kind = "needle-table"\noutput = "o"\n[grid]\nlevel_seed = {start = 0}\n', "a range is"),
        ('kind = "needle-table"\noutput = "o"\n[fixed]\nmethod = "full"\n[grid]\nmethod = ["full"]\n', "also in fixed"),
        ('kind = "needle-table"\noutput = "o"\n[grid]\nmethod = ["full"]\n[report]\nby = ["x"]\n', "'x' is not a grid key"),
        ('kind = "nosuchmodule_xyz:f"\noutput = "o"\n[grid]\nx = [1]\n', "cannot import 'nosuchmodule_xyz'"),
        ('kind = "sweep_jobs:square"\noutput = "o"\n[grid]\ny = [1]\n', "y: not a parameter of sweep_jobs:square jobs"),
        ('kind = "arm-task"\noutput = "o"\n[grid]\nstart = ["learned", "wide"]\n', "expected one of learned, broad"),
    ],
)
def test_bad_sweep_files_are_refused_before_anything_runs(tmp_path, text, message):
    p = _toml(tmp_path, text)
    with pytest.raises(ValueError) as e:
        sweep.run(p)
    assert str(p) in str(e.value)
    assert message in str(e.value)
    assert not (tmp_path / "o").exists()


def test_an_unreachable_ray_address_is_refused_before_anything_runs(tmp_path):
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    spec = _spec(tmp_path)
    # Our probe's message, not Ray's: refused before Ray is asked (Ray would wait).
    with pytest.raises(ConnectionError, match=f"127.0.0.1:{port}: no Ray head answers"):
        sweep.run(spec, backend="ray", address=f"127.0.0.1:{port}")
    assert not (tmp_path / "out").exists()
    r = _cli("sweep", "run", str(_toml(tmp_path, _square_toml(tmp_path))), "--ray", f"127.0.0.1:{port}")
    assert r.returncode == 2 and "no Ray head answers" in r.stderr and "Traceback" not in r.stderr


def test_a_folder_of_another_sweep_is_refused(tmp_path):
    sweep.run(_spec(tmp_path, grid={"x": [1]}), workers=1)
    with pytest.raises(ValueError, match="holds the records of sweep 't'"):
        sweep.run(_spec(tmp_path, name="other", grid={"x": [1]}), workers=1)


def test_jobs_are_the_grid_product_named_by_their_values(tmp_path):
    p = _toml(tmp_path, 'kind = "needle-table"\noutput = "o"\n[fixed]\nlevels = 3\n'
                        '[grid]\nlevel_seed = {start = 10, stop = 16, step = 3}\nmethod = ["full", "naive"]\n')  # fmt: skip
    jobs = sweep.jobs(p)
    assert [j.name for j in jobs] == [
        "level_seed=10,method=full", "level_seed=10,method=naive",
        "level_seed=13,method=full", "level_seed=13,method=naive",
    ]  # fmt: skip
    assert jobs[0].params == {"levels": 3, "level_seed": 10, "method": "full"}
    assert len({j.id for j in jobs}) == 4
    # The id hashes every parameter: a changed fixed value is another job.
    p2 = _toml(tmp_path, p.read_text().replace("levels = 3", "levels = 4"))
    assert sweep.jobs(p2)[0].id != jobs[0].id
    assert sweep.load(p).output == str(tmp_path / "o")  # relative to the file's folder


# ---------------------------------------------------------------------------------------
# Records: the library's own results, bit for bit, on any number of workers.

NEEDLE = {
    "name": "needle", "kind": "needle-table",
    "fixed": {"levels": 2, "level_seed": 40},
    "grid": {"obstacles": [0, 2], "method": ["full", "naive"]},
}  # fmt: skip


def _comparable(records):
    return [sweep.comparable(r) for r in records]


def test_needle_records_are_the_tables_and_identical_on_one_and_two_workers(tmp_path):
    one = sweep.run({**NEEDLE, "output": str(tmp_path / "one")}, workers=1)
    two = sweep.run({**NEEDLE, "output": str(tmp_path / "two")}, workers=2)
    assert one["ran"] == two["ran"] == 4 and one["failed"] == 0
    assert _comparable(one["records"]) == _comparable(two["records"])
    assert {r["pid"] for r in two["records"]} != {os.getpid()}

    lib = needle.learn(builtin=True)  # the sweep's skills: builtin, demo seed 0, k 3
    for rec in one["records"]:
        p = json.loads(rec["params"])
        t = needle.table(lib, n_levels=2, n_obstacles=p["obstacles"], seed=40, methods=[p["method"]])
        want = t[p["method"]]
        got = json.loads(rec["outcome"])
        for k in needle.TABLE_FIELDS:
            assert got[k] == want[k], (rec["job"], k)
            assert rec[f"outcome.{k}"] == want[k]
        assert [lv["score"] for lv in got["levels"]] == [lv["score"] for lv in want["levels"]]
        assert got["n_gates"] == 4 and rec["param.obstacles"] == p["obstacles"]
        assert rec["status"] == "ok" and rec["error"] is None
        assert rec["version"] and rec["cpu"] and rec["backend"] == "local"


def test_records_are_one_parquet_dataset(tmp_path):
    import pyarrow.dataset as ds

    r = sweep.run(_spec(tmp_path, fixed={"fail_on": 1}), workers=2)
    (Path(r["folder"]) / "records" / ".partial.1.tmp").write_bytes(b"PAR1")
    # Any Parquet reader takes the folder as one table (hidden partial files skipped),
    # failed jobs' rows included.
    t = ds.dataset(Path(r["folder"]) / "records", format="parquet").to_table()
    assert t.num_rows == 4
    assert sorted(t.column("param.x").to_pylist()) == [0, 1, 2, 3]
    assert sorted(t.column("status").to_pylist()) == ["failed", "ok", "ok", "ok"]
    assert sorted(json.loads(o)["square"] for o in t.column("outcome").to_pylist() if o) == [0, 4, 9]


def test_an_arm_sweep_gives_the_trials_result(tmp_path):
    spec = {
        "name": "arm", "kind": "arm-task", "output": str(tmp_path / "arm"),
        "fixed": {"task": "workshop", "trials": 1, "seed": 1000},
        "grid": {"beta": [0.0, 1.0]},
    }  # fmt: skip
    r = sweep.run(spec, workers=2)
    assert r["failed"] == 0, [x["error"] for x in r["records"]]
    recs = arm.demonstrations("workshop")
    skills = arm.learn("workshop", recs)
    for rec in r["records"]:
        beta = json.loads(rec["params"])["beta"]
        ts = arm.trials("workshop", skills, recs, [1000], config=arm.PlannerConfig(beta=beta))
        s = arm.summarize(ts, "workshop")
        got = json.loads(rec["outcome"])
        assert got["successes"] == s["successes"] and got["n"] == 1
        assert got["per_trial"][0]["success"] == bool(ts[0].success)
        assert got["per_trial"][0]["collisions"] == ts[0].collisions


# ---------------------------------------------------------------------------------------
# Faults: failing jobs, killed workers, killed drivers.


def test_a_job_that_raises_is_recorded_as_failed_and_the_sweep_goes_on(tmp_path):
    r = sweep.run(_spec(tmp_path, fixed={"fail_on": 2}), workers=2)
    assert r["ran"] == 4 and r["failed"] == 1
    by = {json.loads(x["params"])["x"]: x for x in r["records"]}
    assert by[2]["status"] == "failed" and by[2]["error"] == "RuntimeError: x = 2 fails on purpose"
    assert "sweep_jobs.py" in by[2]["traceback"] and by[0]["traceback"] is None
    assert by[2]["outcome"] is None
    assert [json.loads(by[x]["outcome"])["square"] for x in (0, 1, 3)] == [0, 1, 9]
    # Failed jobs are finished: not run again unless asked.
    assert sweep.run(_spec(tmp_path, fixed={"fail_on": 2}), workers=1)["ran"] == 0
    again = sweep.run(_spec(tmp_path, fixed={"fail_on": 2}), workers=1, retry_failed=True)
    assert again["ran"] == 1 and len(again["records"]) == 4


def _wait_for(path: Path, seconds: float = 120) -> None:
    deadline = time.monotonic() + seconds
    while not path.exists():
        assert time.monotonic() < deadline, f"{path} did not appear"
        time.sleep(0.05)


def test_a_killed_worker_costs_its_job_a_retry_not_a_record(tmp_path):
    hold = tmp_path / "hold"
    hold.mkdir()
    spec = _spec(tmp_path, fixed={"hold": str(hold)})
    out = {}
    th = threading.Thread(target=lambda: out.update(r=sweep.run(spec, workers=2)))
    th.start()
    _wait_for(hold / "pid")
    killed = int((hold / "pid").read_text())
    assert killed != os.getpid()
    os.kill(killed, signal.SIGKILL)
    th.join(300)
    r = out["r"]
    assert r["failed"] == 0 and len(r["records"]) == 4
    assert len({x["job_id"] for x in sweep.read_records(r["folder"])}) == 4
    retried = [int(x) for x in (hold / "retried").read_text().split()]
    assert len(retried) == 1 and retried[0] != killed
    by = {json.loads(x["params"])["x"]: x for x in r["records"]}
    assert by[0]["pid"] == retried[0] and json.loads(by[0]["outcome"])["square"] == 0


def _square_toml(tmp_path, sleep: float = 0.0, n: int = 4) -> str:
    return (f'name = "sq"\nkind = "sweep_jobs:square"\noutput = "{tmp_path / "sq"}"\n'
            f"[fixed]\nsleep = {sleep}\n[grid]\nx = {{start = 0, stop = {n}}}\n")  # fmt: skip


def _cli(*args, **kw):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "skillplan", *args], capture_output=True,
                          text=True, env=env, timeout=600, **kw)  # fmt: skip


def _start_cli(*args):
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    # A shell starts a background command (`scripts/test &`) with SIGINT ignored, and a child
    # inherits an ignored signal: with a handler here for the fork (reset to the default in
    # the child), the CLI under test takes Ctrl-C as from a terminal all the same.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen([sys.executable, "-m", "skillplan", *args], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=env, start_new_session=True)  # fmt: skip
    finally:
        signal.signal(signal.SIGINT, previous)


def _wait_records(folder: Path, n: int, proc) -> None:
    deadline = time.monotonic() + 120
    while len(list((folder / "records").glob("*.parquet"))) < n if (folder / "records").exists() else True:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.05)


def test_a_killed_driver_resumes_without_losing_or_repeating_a_job(tmp_path):
    spec = _toml(tmp_path, _square_toml(tmp_path, sleep=0.3, n=10))
    folder = tmp_path / "sq"
    proc = _start_cli("sweep", "run", str(spec), "--workers", "1")
    _wait_records(folder, 3, proc)
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and its worker, mid-job
    proc.wait()
    first = sweep.read_records(folder)
    assert 3 <= len(first) < 10
    # What a driver killed while writing leaves: a hidden partial file, never read.
    (folder / "records" / ".deadbeef.123.tmp").write_bytes(b"PAR1 half a record")
    r = _cli("sweep", "run", str(spec), "--workers", "2")
    assert r.returncode == 0, r.stderr
    assert f"ran {10 - len(first)} (0 failed), {len(first)} recorded before" in r.stdout
    assert not (folder / "records" / ".deadbeef.123.tmp").exists()
    recs = sweep.read_records(folder)
    assert len(recs) == len({x["job_id"] for x in recs}) == 10
    assert sorted(json.loads(x["outcome"])["square"] for x in recs) == [x * x for x in range(10)]
    # The first run's records are kept as they were.
    kept = {x["job_id"]: x for x in recs}
    assert all(kept[x["job_id"]] == x for x in first)


def test_ctrl_c_stops_the_sweep_with_its_records_kept(tmp_path):
    spec = _toml(tmp_path, _square_toml(tmp_path, sleep=0.3, n=12))
    folder = tmp_path / "sq"
    proc = _start_cli("sweep", "run", str(spec), "--workers", "1")
    _wait_records(folder, 2, proc)
    assert proc.poll() is None, "the sweep ended before the Ctrl-C"
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C sends
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted;" in err and "run the same command again to resume" in err
    n = len(sweep.read_records(folder))
    assert 2 <= n < 12
    r = sweep.run(spec, workers=2)
    assert r["ran"] == 12 - n and len(r["records"]) == 12


def test_a_resumed_sweep_runs_only_the_missing_jobs(tmp_path):
    spec = _spec(tmp_path)
    first = sweep.run(spec, workers=2)
    gone = first["records"][1]
    os.remove(Path(first["folder"]) / "records" / f"{gone['job_id']}.parquet")
    again = sweep.run(spec, workers=1)
    assert again["ran"] == 1 and again["skipped"] == 3
    assert _comparable(again["records"]) == _comparable(first["records"])
    # A grid that grows runs its new jobs only.
    grown = sweep.run(_spec(tmp_path, grid={"x": [0, 1, 2, 3, 4, 5]}), workers=2)
    assert grown["ran"] == 2 and len(grown["records"]) == 6


# ---------------------------------------------------------------------------------------
# The report.


def test_wilson_intervals_match_the_closed_form():
    z = 1.959963984540054
    lo, hi = sweep.wilson(0, 20)
    assert lo == 0.0 and hi == pytest.approx(z * z / (20 + z * z))
    lo, hi = sweep.wilson(20, 20)
    assert hi == 1.0 and lo == pytest.approx(20 / (20 + z * z))
    lo, hi = sweep.wilson(411, 446)  # the README's tissue interval
    assert (round(100 * lo, 1), round(100 * hi, 1)) == (89.3, 94.3)


def test_the_report_groups_counts_and_draws(tmp_path):
    sweep.run(_spec(tmp_path, grid={"x": [0, 1, 2, 3, 4], "sleep": [0.0, 0.01]}), workers=2)
    folder = tmp_path / "out"
    s = sweep.report(folder)
    assert s["by"] == ["x", "sleep"] and s["recorded"] == 10 and s["failed"] == 0
    s = sweep.report(folder, by=["sleep"])
    assert [r["group"] for r in s["rows"]] == [{"sleep": 0.0}, {"sleep": 0.01}]
    even = s["rows"][0]["rates"]["even"]
    assert (even["k"], even["n"]) == (3, 5) and (even["lo"], even["hi"]) == sweep.wilson(3, 5)
    assert [Path(p).name for p in s["plots"]] == ["even.png"]
    assert Path(s["plots"][0]).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = sweep.format_report(s)
    assert "| sleep=0.0  |    5 |      0 | 60.0% [" in text and "(3/5) |" in text
    r = _cli("sweep", "report", str(folder), "--by", "sleep", "--json", "--no-plots")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["rows"][1]["rates"]["even"]["k"] == 3
    with pytest.raises(ValueError, match="'nope' is not a parameter"):
        sweep.report(folder, by=["nope"])


def test_the_cli_runs_lists_and_reports(tmp_path):
    spec = _toml(tmp_path, _square_toml(tmp_path))
    r = _cli("sweep", "jobs", str(spec))
    assert r.returncode == 0 and "4 jobs, 0 recorded" in r.stdout and "x=3" in r.stdout
    r = _cli("sweep", "run", str(spec), "--workers", "2")
    assert r.returncode == 0, r.stderr
    assert "sweep sq: 4 jobs; ran 4 (0 failed), 0 recorded before" in r.stdout
    # What the jobs print goes to stderr; stdout stays the driver's (JSON with --json).
    assert "square of 3" in r.stderr and "square of" not in r.stdout
    r = _cli("sweep", "run", str(spec), "--json", "--retry-failed")
    assert json.loads(r.stdout)["skipped"] == 4
    r = _cli("sweep", "jobs", str(spec), "--json")
    assert [j["status"] for j in json.loads(r.stdout)] == ["ok"] * 4
    r = _cli("sweep", "report", str(tmp_path / "sq"))
    assert r.returncode == 0 and "4 of 4 jobs recorded, 0 failed" in r.stdout


# ---------------------------------------------------------------------------------------
# Ray: a head and a second node on loopback, in a network namespace of the test's own.


def test_a_ray_cluster_gives_the_local_records_and_retries_a_killed_worker(tmp_path):
    pytest.importorskip("ray")
    for tool in ("unshare", "ip"):
        assert shutil.which(tool), f"{tool} is needed to run Ray on loopback only"
    hold = tmp_path / "hold"
    hold.mkdir()
    needle_spec = {**NEEDLE, "output": str(tmp_path / "ray-needle")}
    square = _spec(tmp_path, output=str(tmp_path / "ray-sq"), fixed={"hold": str(hold), "fail_on": 3},
                   grid={"x": [0, 1, 2, 3, 4]})  # fmt: skip
    cfg = tmp_path / "in.json"
    cfg.write_text(json.dumps({"folder": str(tmp_path), "needle": needle_spec, "square": square}))
    out = tmp_path / "out.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])}
    env.pop("RAY_ADDRESS", None)
    r = subprocess.run(
        ["unshare", "--net", "--kill-child", sys.executable, str(HERE / "ray_sweep_check.py"), str(cfg), str(out)],
        capture_output=True, text=True, env=env, timeout=900,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-5000:]
    o = json.loads(out.read_text())
    # Every Ray process was stopped by its pid.
    assert len(o["stopped"]) >= 6 and o["alive_after"] == []
    assert o["auth_token_path"].startswith(str(tmp_path))
    # Bit-identical to the local run of the same sweep.
    local = sweep.run({**NEEDLE, "output": str(tmp_path / "local-needle")}, workers=2)
    assert o["needle_ran"] == 4
    assert _comparable(o["needle"]) == _comparable(local["records"])
    assert {x["backend"] for x in o["needle"]} == {"ray"}
    # The killed worker's job was retried once, elsewhere; the failing job recorded.
    assert o["square_error"] is None
    by = {json.loads(x["params"])["x"]: x for x in o["square"]}
    assert sorted(by) == [0, 1, 2, 3, 4]
    assert by[3]["status"] == "failed" and "fails on purpose" in by[3]["error"]
    assert all(json.loads(by[x]["outcome"])["square"] == x * x for x in (0, 1, 2, 4))
    assert o["retried_pids"] == [by[0]["pid"]] and by[0]["pid"] != o["killed"]


def test_a_driver_without_a_main_guard_or_file_runs_its_sweep_once(tmp_path):
    # Workers are fresh interpreters: the driver's __main__ (here code read from stdin,
    # which multiprocessing's spawn would try to run again) is never re-run.
    code = (
        "import sys, json\n"
        f"sys.path.insert(0, {str(HERE)!r})\n"
        "from skillplan import sweep\n"
        "print('driver ran')\n"
        f"r = sweep.run({_spec(tmp_path)!r}, workers=2)\n"
        "print(json.dumps([r['ran'], r['failed']]))\n"
    )
    r = subprocess.run([sys.executable, "-"], input=code, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("driver ran") == 1 and r.stdout.splitlines()[-1] == "[4, 0]"


def test_an_array_of_grids_is_the_union_of_their_products(tmp_path):
    text = ('name = "abl"\nkind = "arm-task"\noutput = "o"\n[fixed]\ntrials = 2\n'
            '[[grid]]\ntask = ["assembly", "workshop"]\nbeta = [0.0, 1.0]\n'
            '[[grid]]\ntask = ["assembly", "workshop"]\nstart = ["broad"]\n')  # fmt: skip
    jobs = sweep.jobs(_toml(tmp_path, text))
    assert [j.name for j in jobs] == [
        "task=assembly,beta=0.0", "task=assembly,beta=1.0", "task=workshop,beta=0.0",
        "task=workshop,beta=1.0", "task=assembly,start=broad", "task=workshop,start=broad",
    ]  # fmt: skip
    assert sweep.load(_toml(tmp_path, text)).report_by == ["task", "beta", "start"]
    dup = text.replace('start = ["broad"]', 'beta = [1.0]')
    with pytest.raises(ValueError, match="the job task=assembly,beta=1.0 is in two grids"):
        sweep.jobs(_toml(tmp_path, dup))
    # A key a grid leaves out is grouped as its default.
    spec = _spec(tmp_path, grid=[{"x": [0, 1]}, {"x": [2, 3], "sleep": [0.01]}])
    sweep.run(spec, workers=2)
    s = sweep.report(tmp_path / "out", by=["sleep"], plots=False)
    assert [(r["group"], r["jobs"]) for r in s["rows"]] == [({"sleep": 0.0}, 2), ({"sleep": 0.01}, 2)]


def test_skills_from_a_data_folder_or_a_file_and_a_level_file_are_read_by_the_driver(tmp_path, needle_data):
    # The driver reads the human trials, the library file and the level file and ships
    # their content: the workers' skills and plans are those of the files themselves.
    lib = needle.learn(needle_data, levels=range(12))
    lib.save(tmp_path / "human.json")
    level = needle_data / "environment_9.txt"
    spec = {
        "name": "human", "kind": "needle-plan", "output": str(tmp_path / "out"),
        "fixed": {"level": str(level), "data_levels": "0-11"},
        "grid": {"skills": [str(needle_data), str(tmp_path / "human.json")]},
    }  # fmt: skip
    with pytest.raises(ValueError, match="data_levels: only with skills learned from a data folder"):
        sweep.run(spec)
    spec["fixed"] = {"level": str(level)}
    spec["grid"] = [{"skills": [str(needle_data)], "data_levels": ["0-11"]},
                    {"skills": [str(tmp_path / "human.json")]}]  # fmt: skip
    r = sweep.run(spec, workers=2)
    assert r["failed"] == 0 and len(r["records"]) == 2, [x["error"] for x in r["records"]]
    want = needle.plan(needle.load_level(level), lib, seed=0)
    for rec in r["records"]:
        got = json.loads(rec["outcome"])
        assert {k: got[k] for k in needle.OUTCOME_FIELDS} == want["outcome"]
        assert got["attempts"] == want["attempts"] and got["n_gates"] == 2


def test_an_arm_sweep_learns_from_recordings_in_a_folder(tmp_path):
    # MCAP recordings read by the driver, shipped as bytes, read back on the workers: the
    # trials are those of arm.trials with the recordings read from the same files.
    demos = tmp_path / "demos"
    demos.mkdir()
    for i, rec in enumerate(arm.demonstrations("workshop")):
        rec.to_mcap(demos / f"workshop_{i}.mcap")
    spec = {
        "name": "arm-mcap", "kind": "arm-task", "output": str(tmp_path / "out"),
        "fixed": {"task": "workshop", "trials": 1, "demos_dir": str(demos)},
        "grid": {"seed": [1000, 1001]},
    }  # fmt: skip
    r = sweep.run(spec, workers=2)
    assert r["failed"] == 0, [x["error"] for x in r["records"]]
    recs = [arm.Recording.from_mcap("workshop", f) for f in sorted(demos.glob("*.mcap"))]
    skills = arm.learn("workshop", recs)
    for rec in r["records"]:
        seed = json.loads(rec["params"])["seed"]
        t = arm.trials("workshop", skills, recs, [seed])[0]
        got = json.loads(rec["outcome"])["per_trial"][0]
        assert (got["seed"], got["success"], got["collisions"]) == (seed, bool(t.success), t.collisions)
    (demos / "workshop_0.mcap").write_bytes(b"not an mcap file")
    bad = sweep.run({**spec, "output": str(tmp_path / "bad")}, workers=1)
    assert bad["failed"] == 2 and "building the skills failed" in bad["records"][0]["error"]
    assert "workshop_0.mcap" in bad["records"][0]["error"]
