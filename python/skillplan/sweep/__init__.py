"""Sweeps: many jobs (tables, plans, arm trials) over a grid of seeds and settings, run on
this machine's cores or on a Ray cluster, recorded so that they resume, compare and plot.

A sweep is a TOML file (or the same as a dict)::

    name = "demo-seeds"
    kind = "needle-table"          # or needle-plan, arm-task, or module:function of yours
    output = "runs/demo-seeds"     # relative to the file's folder

    [fixed]                        # every job's values
    levels = 10

    [grid]                         # the Cartesian product of these
    demo_seed = {start = 0, stop = 16}
    obstacles = [0, 2]
    method = ["full", "no-goals"]

    [resources]                    # per job, for Ray (default num_cpus = 1)
    num_cpus = 1

Every job is deterministic by its seeds and named by its grid values; :func:`run` writes one
record per job (``DIR/records``, a Parquet dataset: parameters, outcome, timings, machine,
package version) as jobs finish, runs only the jobs without a record (so an interrupted
sweep resumes), and :func:`report` summarises the records with Wilson intervals and draws
them. The jobs of a kind share what they can: the skills of equal sources are learned once
per sweep (on Ray, once into the object store) and handed to every job that needs them.

The job kinds and their parameters: :data:`KINDS` (``skillplan sweep kinds`` prints them).
"""

from __future__ import annotations

import os
import time
from typing import Any, Dict, List, Mapping, Optional, Sequence

from ._kinds import KINDS, JobKind, Param, job_kind
from ._records import (
    MACHINE_FIELDS,
    TIMING_FIELDS,
    clean_partial,
    comparable,
    make_record,
    read_records,
    read_spec,
    summarize,
    wilson,
    write_record,
    write_spec,
)
from ._run import Plan, run_local, run_ray
from ._spec import Job, Sweep, check_params, load

__all__ = [
    "KINDS",
    "MACHINE_FIELDS",
    "TIMING_FIELDS",
    "Job",
    "JobKind",
    "Param",
    "Sweep",
    "comparable",
    "format_report",
    "job_kind",
    "load",
    "read_records",
    "report",
    "run",
    "wilson",
]

BACKENDS = ("local", "ray")


def run(
    spec: Any,
    backend: str = "local",
    address: Optional[str] = None,
    workers: Optional[int] = None,
    *,
    output: Optional[str] = None,
    retry_failed: bool = False,
    progress: bool = False,
) -> Dict[str, Any]:
    """Runs the jobs of ``spec`` (a TOML file's path, a dict or a :class:`Sweep`) that have
    no record in its output folder yet, writing a record per job as it finishes.

    Parameters
    ----------
    spec : path, dict or Sweep
        The sweep (checked whole before anything runs; see :func:`load`).
    backend : {"local", "ray"}, default "local"
        Worker processes of this machine, or a Ray cluster (``pip install skillplan[ray]``).
    address : str, optional
        With ``backend="ray"``: ``"auto"`` (the cluster this machine belongs to), the head's
        ``HOST:PORT``, or None (``RAY_ADDRESS``, else a Ray started for this run only).
    workers : int, optional
        Local: worker processes (default: one per core; each runs rayon on its share of
        the cores, one thread when there are as many workers as cores). Ray: at most this
        many jobs in flight (default: all; Ray schedules them by their resources).
    output : path, optional
        The records' folder instead of the spec's ``output``.
    retry_failed : bool, default False
        Also run again the jobs recorded as failed (their new record replaces the old).
    progress : bool, default False
        Show a progress bar on stderr.

    Returns
    -------
    dict
        ``folder``, ``jobs`` (in the sweep), ``ran``, ``skipped`` (recorded before),
        ``failed`` (of those that ran), ``seconds`` and ``records`` (the sweep's records,
        one per job, in job order).

    Raises
    ------
    ValueError
        A bad sweep (naming the file and key), a bad backend or worker count, an output
        folder holding another sweep.
    ConnectionError
        A Ray address nothing answers at.
    """
    sweep = load(spec, output=output)
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ValueError(f"workers must be an int >= 1, got {workers!r}")
    if backend == "local" and address is not None:
        raise ValueError("address is for backend='ray'")
    folder = sweep.output
    if backend == "ray":
        from ._run import check_address

        if address is not None:
            check_address(address)
    write_spec(folder, sweep)
    clean_partial(folder)
    jobs = sweep.jobs()
    have = {r["job_id"]: r for r in read_records(folder)}
    todo = [j for j in jobs if j.id not in have or (retry_failed and have[j.id]["status"] != "ok")]
    kind = sweep.job_kind
    plan = Plan(kind, check_params(sweep, todo))

    from .._progress import progress_bar

    bar = progress_bar(len(todo), progress and bool(todo), "job")
    counts = {"ran": 0, "failed": 0}

    def on_result(job, result) -> None:
        write_record(folder, sweep, make_record(sweep, job, result))
        counts["ran"] += 1
        counts["failed"] += result["status"] != "ok"
        if bar is not None:
            bar.update(1)
            bar.set_postfix(failed=counts["failed"])

    t0 = time.perf_counter()
    try:
        if todo:
            if backend == "local":
                n = workers or os.cpu_count() or 1
                run_local(sweep.kind, plan, min(n, len(todo)), sweep.max_retries, on_result)
            else:
                run_ray(sweep.kind, plan, address, sweep.resources, sweep.max_retries, on_result,
                        max_in_flight=workers)  # fmt: skip
    finally:
        if bar is not None:
            bar.close()
    by_id = {r["job_id"]: r for r in read_records(folder)}
    return {
        "folder": folder,
        "jobs": len(jobs),
        "ran": counts["ran"],
        "skipped": len(jobs) - len(todo),
        "failed": counts["failed"],
        "seconds": time.perf_counter() - t0,
        "records": [by_id[j.id] for j in jobs if j.id in by_id],
    }


def report(folder: Any, by: Optional[Sequence[str]] = None, *, plots: bool = True) -> Dict[str, Any]:
    """The summary of the records in ``folder``: per group of equal ``by`` parameters
    (default: the spec's ``report.by``, else every grid key without "seed" in its name)
    the jobs, how many failed and each rate of the kind with its 95% Wilson interval.
    With ``plots`` (needs matplotlib), one PNG per rate in ``folder/report``: the rate
    per group with its interval as an error bar.

    Returns ``{"sweep", "kind", "by", "jobs", "recorded", "failed", "rows", "plots"}``."""
    folder = os.fspath(folder)
    spec = read_spec(folder)
    sweep = load({k: spec[k] for k in spec if k not in ("origin", "base")}, output=folder,
                 base=spec.get("base"), check=False)
    by = list(sweep.report_by if by is None else by)
    for k in by:
        if k not in sweep.grid_keys and k not in sweep.fixed:
            raise ValueError(f"by: {k!r} is not a parameter of this sweep ({', '.join(sweep.grid_keys)})")
    order = {j.id: i for i, j in enumerate(sweep.jobs())}
    ids = set(order)
    records = sorted((r for r in read_records(folder) if r["job_id"] in ids), key=lambda r: order[r["job_id"]])
    kind = sweep.job_kind
    defaults = {k: p.default for k, p in (kind.params or {}).items()}
    rows = summarize(records, by, kind.rates, defaults)
    out: Dict[str, Any] = {
        "sweep": sweep.name, "kind": sweep.kind, "by": by, "jobs": len(ids),
        "recorded": len(records), "failed": sum(r["status"] != "ok" for r in records),
        "rows": rows, "plots": [],
    }  # fmt: skip
    if plots and rows and kind.rates:
        from ._plots import plot_rates

        out["plots"] = plot_rates(rows, by, [r[0] for r in kind.rates], os.path.join(folder, "report"),
                                  title=sweep.name)  # fmt: skip
    return out


def _group_label(group: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in group.items()) or "all"


def format_report(summary: Mapping[str, Any]) -> str:
    """The text table of a :func:`report`: a row per group, a column per rate
    (``percent [lo, hi] (k/n)``, 95% Wilson)."""
    rows = summary["rows"]
    lines = [
        f"sweep {summary['sweep']} ({summary['kind']}): {summary['recorded']} of "
        f"{summary['jobs']} jobs recorded, {summary['failed']} failed"
    ]
    if not rows:
        return "\n".join(lines)
    if "rates" in rows[0]:
        labels = list(rows[0]["rates"])

        def cell(x):
            if x["n"] == 0:
                return "-"
            return f"{100 * x['rate']:.1f}% [{100 * x['lo']:.1f}, {100 * x['hi']:.1f}] ({x['k']}/{x['n']})"

        table = [[_group_label(r["group"]), str(r["jobs"]), str(r["failed"])] + [cell(r["rates"][lab]) for lab in labels]
                 for r in rows]  # fmt: skip
        head = ["group", "jobs", "failed"] + labels
    else:
        fields = sorted({f for r in rows for f in r["means"]})
        table = [[_group_label(r["group"]), str(r["jobs"]), str(r["failed"])]
                 + [f"{r['means'][f]:.4g}" if f in r["means"] else "-" for f in fields] for r in rows]  # fmt: skip
        head = ["group", "jobs", "failed"] + [f"mean {f}" for f in fields]
    from .._text import markdown_table

    lines.append(markdown_table(head, table))
    return "\n".join(lines)


def jobs(spec: Any) -> List[Job]:
    """The jobs of ``spec`` (checked as :func:`run` checks them), in grid order."""
    return load(spec).jobs()


def kinds() -> Dict[str, JobKind]:
    """The built-in job kinds by name (:data:`KINDS`)."""
    return dict(KINDS)
