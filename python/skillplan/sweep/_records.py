"""A sweep's records: one Parquet file per finished job, written whole or not at all.

``DIR/records/`` is a Parquet dataset (``pandas.read_parquet(DIR / "records")``, pyarrow,
polars and DuckDB read it): each finished job adds one file ``<job id>.parquet`` with one
row, written to a hidden temporary file (readers skip names starting with ``.``), flushed
to disk, then renamed into place, so a driver killed at any moment leaves whole records
only. Every file of a sweep has the same columns (:func:`schema`), so the dataset reads as
one table. ``DIR/sweep.json`` holds the spec the records were made from.
"""

from __future__ import annotations

import datetime
import json
import math
import os
import platform
import socket
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from ._spec import Sweep, canonical

#: Fields that differ between runs of the same job: when and how long.
TIMING_FIELDS = ("seconds", "timings", "started", "finished")
#: Fields that say where a job ran (and a failed job's traceback, which names the files of
#: that machine's installation).
MACHINE_FIELDS = ("host", "cpu", "simd", "python", "version", "backend", "pid", "traceback")

RECORDS = "records"
SPEC_FILE = "sweep.json"


def _pa():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise ImportError(
            "sweep records are Parquet files: install pyarrow (pip install 'skillplan[sweep]')"
        ) from None
    return pa, pq


def _param_type(values: Sequence[Any]) -> str:
    """The column type of a parameter from every value it takes in the sweep."""
    vals = [v for v in values if v is not None]
    if vals and all(isinstance(v, bool) for v in vals):
        return "bool"
    if vals and all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
        return "int"
    if vals and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
        return "float"
    if all(isinstance(v, str) for v in vals):
        return "str"
    return "json"


def schema(sweep: Sweep):
    """The columns of the sweep's records (the same in every file)."""
    pa, _ = _pa()
    types = {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64(), "str": pa.string(),
             "json": pa.string()}  # fmt: skip
    fields = [
        pa.field("sweep", pa.string()), pa.field("kind", pa.string()),
        pa.field("job", pa.string()), pa.field("job_id", pa.string()),
        pa.field("params", pa.string()),
    ]  # fmt: skip
    for k, t in param_types(sweep).items():
        fields.append(pa.field(f"param.{k}", types[t]))
    fields += [pa.field("status", pa.string()), pa.field("error", pa.string()),
               pa.field("outcome", pa.string())]  # fmt: skip
    for k, t in sweep.job_kind.columns.items():
        fields.append(pa.field(f"outcome.{k}", types[t]))
    fields += [
        pa.field("seconds", pa.float64()), pa.field("timings", pa.string()),
        pa.field("started", pa.string()), pa.field("finished", pa.string()),
    ]  # fmt: skip
    fields += [pa.field(k, pa.int64() if k == "pid" else pa.string()) for k in MACHINE_FIELDS]
    return pa.schema(fields)


def param_types(sweep: Sweep) -> Dict[str, str]:
    """Per parameter of the sweep (fixed or in a grid) its column type."""
    out = {k: _param_type([v]) for k, v in sweep.fixed.items()}
    for k in sweep.grid_keys:
        out[k] = _param_type([v for g in sweep.grids for v in g.get(k, [])])
    return out


def machine(backend: str) -> Dict[str, Any]:
    """Where this process runs: host, CPU model, SIMD level, Python, package version."""
    from .._native import SIMD, __version__

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {
        "host": socket.gethostname(), "cpu": cpu, "simd": SIMD,
        "python": platform.python_version(), "version": __version__, "backend": backend,
        "pid": os.getpid(),
    }  # fmt: skip


def now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="milliseconds")


def _json(v: Any) -> str:
    """JSON that keeps every float's bits (repr) and writes NaN as null."""
    return json.dumps(_finite(v), sort_keys=True, separators=(",", ":"))


def _finite(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, Mapping):
        return {str(k): _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if hasattr(v, "item") and callable(v.item):  # numpy scalars
        return _finite(v.item())
    return v


def make_record(sweep: Sweep, job, result: Mapping[str, Any]) -> Dict[str, Any]:
    """The row of one finished job from what the worker returned (:func:`execute`)."""
    rec: Dict[str, Any] = {
        "sweep": sweep.name, "kind": sweep.kind, "job": job.name, "job_id": job.id,
        "params": canonical(job.params),
    }  # fmt: skip
    types = param_types(sweep)
    for k, t in types.items():
        v = job.params.get(k)
        rec[f"param.{k}"] = canonical(v) if t == "json" else (float(v) if t == "float" and v is not None else v)
    outcome = result.get("outcome")
    rec["status"] = result["status"]
    rec["error"] = result.get("error")
    rec["outcome"] = None if outcome is None else _json(outcome)
    for k, t in sweep.job_kind.columns.items():
        v = None if outcome is None else outcome.get(k)
        if v is not None:
            v = {"int": int, "float": float, "bool": bool, "str": str}[t](v)
        rec[f"outcome.{k}"] = v
    rec["seconds"] = result["seconds"]
    rec["timings"] = _json(result.get("timings", {}))
    rec["started"] = result["started"]
    rec["finished"] = result["finished"]
    for k in MACHINE_FIELDS:
        rec[k] = result.get("traceback") if k == "traceback" else result["machine"].get(k)
    return rec


def write_record(folder: str, sweep: Sweep, rec: Mapping[str, Any]) -> str:
    """Writes one record atomically to ``folder/records/<job id>.parquet``."""
    pa, pq = _pa()
    d = os.path.join(folder, RECORDS)
    os.makedirs(d, exist_ok=True)
    final = os.path.join(d, f"{rec['job_id']}.parquet")
    tmp = os.path.join(d, f".{rec['job_id']}.{os.getpid()}.tmp")
    table = pa.Table.from_pylist([dict(rec)], schema=schema(sweep))
    with open(tmp, "wb") as f:
        pq.write_table(table, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, final)
    return final


def clean_partial(folder: str) -> int:
    """Removes temporary files a killed driver left in ``folder/records``; their count."""
    d = os.path.join(folder, RECORDS)
    n = 0
    if os.path.isdir(d):
        for f in os.listdir(d):
            if f.startswith(".") and f.endswith(".tmp"):
                os.remove(os.path.join(d, f))
                n += 1
    return n


def read_records(folder: str) -> List[Dict[str, Any]]:
    """Every whole record in ``folder/records`` as dicts, ordered by job id; a file that is
    not a readable Parquet file (damaged by something other than us) raises ``ValueError``
    naming it."""
    _, pq = _pa()
    d = os.path.join(os.fspath(folder), RECORDS)
    if not os.path.isdir(d):
        return []
    out = []
    for f in sorted(os.listdir(d)):
        if f.startswith(".") or not f.endswith(".parquet"):
            continue
        p = os.path.join(d, f)
        try:
            rows = pq.read_table(p).to_pylist()
        except Exception as e:  # pyarrow raises ArrowInvalid / OSError kinds
            raise ValueError(f"{p}: not a readable record ({e})") from None
        out.extend(rows)
    return out


def write_spec(folder: str, sweep: Sweep) -> None:
    """Writes ``sweep.json``; refuses a folder that holds another sweep's records."""
    os.makedirs(folder, exist_ok=True)
    p = os.path.join(folder, SPEC_FILE)
    if os.path.exists(p):
        old = read_spec(folder)
        if old.get("kind") != sweep.kind or old.get("name") != sweep.name:
            raise ValueError(
                f"{folder}: holds the records of sweep {old.get('name')!r} ({old.get('kind')}); "
                f"choose another output folder for {sweep.name!r} ({sweep.kind})"
            )
    data = sweep.to_dict()
    data["origin"] = sweep.origin
    data["base"] = sweep.base
    tmp = p + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=2)
    os.replace(tmp, p)


def read_spec(folder: str) -> Dict[str, Any]:
    p = os.path.join(os.fspath(folder), SPEC_FILE)
    try:
        with open(p, encoding="utf-8") as f:
            return json.load(f)
    except FileNotFoundError:
        raise FileNotFoundError(f"{folder}: no sweep here ({SPEC_FILE} is missing)") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{p}: {e}") from None


def comparable(rec: Mapping[str, Any]) -> Dict[str, Any]:
    """``rec`` without its timing and machine fields: what must agree bit for bit between
    any two runs of the same job."""
    return {k: v for k, v in rec.items() if k not in TIMING_FIELDS and k not in MACHINE_FIELDS}


def wilson(k: int, n: int, z: float = 1.959963984540054) -> Tuple[float, float]:
    """The Wilson score interval of ``k`` successes in ``n`` trials (95% by default).

    >>> lo, hi = wilson(411, 446)
    >>> round(100 * lo, 1), round(100 * hi, 1)
    (89.3, 94.3)
    """
    if n <= 0:
        return (0.0, 1.0)
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z / den * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarize(records: Sequence[Mapping[str, Any]], by: Sequence[str], rates,
              defaults: Optional[Mapping[str, Any]] = None) -> List[Dict[str, Any]]:  # fmt: skip
    """Per group of equal ``by`` parameters (in the order first seen; a parameter a job
    does not set counts as its ``defaults`` value): the jobs, how many failed, and per rate
    ``(label, successes field, trials field)`` the totals with the Wilson interval; for a
    kind without rates, the mean of each numeric outcome field."""
    defaults = defaults or {}
    groups: Dict[str, List[Mapping[str, Any]]] = {}
    keys: Dict[str, Dict[str, Any]] = {}
    for r in records:
        params = json.loads(r["params"])
        g = {k: params.get(k, defaults.get(k)) for k in by}
        c = canonical(g)
        groups.setdefault(c, []).append(r)
        keys[c] = g
    rows = []
    for c, rs in groups.items():
        ok = [json.loads(r["outcome"]) for r in rs if r["status"] == "ok"]
        row: Dict[str, Any] = {"group": keys[c], "jobs": len(rs), "failed": len(rs) - len(ok)}
        if rates:
            row["rates"] = {}
            for label, kf, nf in rates:
                k = sum(int(o[kf]) for o in ok)
                n = sum(int(o[nf]) for o in ok)
                lo, hi = wilson(k, n)
                row["rates"][label] = {"k": k, "n": n, "rate": k / n if n else None, "lo": lo, "hi": hi}
        else:
            means = {}
            for o in ok:
                for f, v in o.items():
                    if isinstance(v, (int, float)) and not isinstance(v, bool):
                        means.setdefault(f, []).append(float(v))
            row["means"] = {f: sum(v) / len(v) for f, v in means.items()}
        rows.append(row)
    return rows
