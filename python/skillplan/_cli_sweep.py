"""The ``skillplan sweep`` commands: run a sweep file, report its records, list its jobs."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, List

#: Exit status of a sweep stopped by Ctrl-C (the shell's 128 + SIGINT).
EXIT_INTERRUPTED = 130


def add_parser(commands: Any, pos_int) -> None:
    sw = commands.add_parser(
        "sweep",
        help="sweeps: many jobs over a grid of seeds and settings, locally or on Ray",
        description=(
            "Sweeps (skillplan.sweep): a TOML file names a job kind, a grid of parameters "
            "and an output folder; every job is run once (locally on worker processes, or "
            "on a Ray cluster) and recorded as a row of a Parquet dataset in the folder, so "
            "an interrupted sweep resumes where it stopped."
        ),
    )
    sw.set_defaults(func=lambda args: (sw.print_help(), 0)[1])
    sub = sw.add_subparsers(dest="sweep_command", metavar="COMMAND")

    rn = sub.add_parser(
        "run",
        help="run the jobs of a sweep file that have no record yet",
        description=(
            "Run every job of SWEEP.toml that has no record in its output folder (finished "
            "jobs are not run again), recording each as it finishes. The file is checked "
            "whole first: an unknown kind or key, an empty grid, a bad value or an "
            "unreachable Ray address stop it before any job runs."
        ),
    )
    rn.add_argument("spec", metavar="SWEEP.toml", help="the sweep file")
    rn.add_argument(
        "--ray", metavar="auto|ADDRESS", default=None,
        help="run on a Ray cluster: auto (the cluster this machine is part of) or the head's "
        "HOST:PORT (pip install 'skillplan[ray]'); default: worker processes here",
    )  # fmt: skip
    rn.add_argument(
        "--workers", type=pos_int, default=None, metavar="N",
        help="local: worker processes (default one per core); Ray: at most N jobs in flight",
    )  # fmt: skip
    rn.add_argument("--output", metavar="DIR", help="records folder (default: the file's output)")
    rn.add_argument("--retry-failed", action="store_true", help="also run the jobs recorded as failed again")
    rn.add_argument("--json", action="store_true", help="print the run's totals as JSON")
    rn.set_defaults(func=_run)

    rp = sub.add_parser(
        "report",
        help="summarise a sweep's records: rates with Wilson intervals, and plots",
        description=(
            "The records of the sweep in DIR grouped by parameters (default: the spec's "
            "report.by, else every grid key without 'seed' in its name): jobs, failures and "
            "each rate with its 95%% Wilson interval; one PNG per rate in DIR/report."
        ),
    )
    rp.add_argument("folder", metavar="DIR", help="the sweep's output folder")
    rp.add_argument("--by", metavar="KEYS", help="comma-separated parameters to group by")
    rp.add_argument("--no-plots", action="store_true", help="do not draw the PNGs")
    rp.add_argument("--json", action="store_true", help="print the summary as JSON")
    rp.set_defaults(func=_report)

    jb = sub.add_parser(
        "jobs",
        help="list a sweep file's jobs and whether each is recorded",
        description="Check SWEEP.toml and list its jobs: id, name, and record status.",
    )
    jb.add_argument("spec", metavar="SWEEP.toml", help="the sweep file")
    jb.add_argument("--json", action="store_true", help="print the jobs as JSON")
    jb.set_defaults(func=_jobs)

    kd = sub.add_parser("kinds", help="the built-in job kinds and their parameters")
    kd.set_defaults(func=_kinds)


def _run(args: argparse.Namespace) -> int:
    from . import sweep

    backend = "local" if args.ray is None else "ray"
    spec = sweep.load(args.spec, output=args.output)
    try:
        r = sweep.run(
            spec, backend=backend, address=args.ray, workers=args.workers,
            retry_failed=args.retry_failed, progress=(not args.json) and sys.stderr.isatty(),
        )  # fmt: skip
    except KeyboardInterrupt:
        done = len(sweep.read_records(spec.output))
        print(
            f"skillplan: interrupted; {done} of {len(spec.jobs())} jobs are recorded in "
            f"{spec.output}; run the same command again to resume",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    if args.json:
        print(json.dumps({k: v for k, v in r.items() if k != "records"}, indent=2))
        return 0
    print(
        f"sweep {spec.name}: {r['jobs']} jobs; ran {r['ran']} ({r['failed']} failed), "
        f"{r['skipped']} recorded before; {r['seconds']:.1f} s on "
        f"{'Ray' if backend == 'ray' else 'this machine'}"
    )
    for rec in r["records"]:
        if rec["status"] != "ok":
            print(f"  failed: {rec['job']}: {rec['error'].splitlines()[0]}")
    print(f"records in {r['folder']} ('skillplan sweep report {r['folder']}' summarises them)")
    return 0


def _report(args: argparse.Namespace) -> int:
    from . import sweep

    by: Any = None
    if args.by is not None:
        by = [k.strip() for k in args.by.split(",") if k.strip()]
    s = sweep.report(args.folder, by=by, plots=not args.no_plots)
    if args.json:
        print(json.dumps(s, indent=2))
        return 0
    print(sweep.format_report(s))
    for p in s["plots"]:
        print(f"wrote {p}")
    return 0


def _jobs(args: argparse.Namespace) -> int:
    from . import sweep

    spec = sweep.load(args.spec)
    have = {r["job_id"]: r["status"] for r in sweep.read_records(spec.output)}
    jobs: List[Any] = spec.jobs()
    if args.json:
        print(json.dumps([{"id": j.id, "name": j.name, "params": j.params, "status": have.get(j.id)}
                          for j in jobs], indent=2))  # fmt: skip
        return 0
    print(f"sweep {spec.name} ({spec.kind}): {len(jobs)} jobs, {len(have)} recorded in {spec.output}")
    for j in jobs:
        print(f"  {j.id}  {have.get(j.id, '-'):<6}  {j.name}")
    return 0


def _kinds(args: argparse.Namespace) -> int:
    from . import sweep

    for name, kind in sweep.KINDS.items():
        print(f"{name}: {' '.join((kind.__doc__ or '').split())}")
        for k, p in (kind.params or {}).items():
            print(f"  {k:<16} default {json.dumps(p.default):<10} {p.doc}")
    print("module:function: a function of yours taking the job's parameters (a dict) and "
          "returning its outcome (skillplan.sweep.job_kind declares its parameters)")  # fmt: skip
    return 0
