"""A sweep's spec: the file (TOML) or dict, checked whole before anything runs, and its jobs.

A job is the kind's parameters: the sweep's ``fixed`` values with one value of every
``grid`` key (the grid is the Cartesian product, in the order the keys are written; an array
of grids, ``[[grid]]`` in TOML, is the union of their products, as an ablation's settings
are). A job is named by its grid values (``method=full,obstacles=2``) and identified by a hash of all
its parameters as written, so moving a sweep's folder or re-running it finds the same jobs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import math
import os
import sys
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from ._kinds import JobKind, canonical, resolve_kind

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python < 3.11 only
    import tomli as tomllib

#: The top-level keys of a sweep.
SPEC_KEYS = ("name", "kind", "output", "fixed", "grid", "resources", "max_retries", "report")
#: The Ray resources a job may declare (``[resources]``).
RESOURCE_KEYS = ("num_cpus", "memory")


@dataclasses.dataclass(frozen=True)
class Job:
    """One job of a sweep: its parameters (fixed and grid values, as written), its name
    (the grid values) and its id (a hash of every parameter)."""

    id: str
    name: str
    params: Dict[str, Any]


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A checked sweep (see :func:`load`)."""

    #: The sweep's name (default: the file's stem).
    name: str
    #: The job kind's name as written (``needle-table``, ``module:function``, ...).
    kind: str
    #: The folder its records go to.
    output: str
    #: Values every job shares.
    fixed: Dict[str, Any]
    #: The grids (one, or the union of several): per key its values, in the order written.
    grids: List[Dict[str, List[Any]]]
    #: Ray resources per job (``num_cpus``, ``memory`` in bytes).
    resources: Dict[str, Any]
    #: How often a job whose worker died is run again.
    max_retries: int
    #: Grid keys the report groups by (default: every grid key whose name has no "seed").
    report_by: List[str]
    #: The folder relative paths in parameters are taken from.
    base: str
    #: Where the spec came from (a path, or ``<dict>``): every error names it.
    origin: str
    #: Whether every job's values and files were checked (``load(check=True)``).
    checked: bool = dataclasses.field(default=True, repr=False, compare=False)

    @property
    def job_kind(self) -> JobKind:
        return resolve_kind(self.kind, self.origin)

    @property
    def grid_keys(self) -> List[str]:
        """Every key of the grids, in the order first written."""
        keys: List[str] = []
        for g in self.grids:
            keys += [k for k in g if k not in keys]
        return keys

    def jobs(self) -> List[Job]:
        """Every job, grid after grid, in each the product's order (the last key varies
        fastest)."""
        out = []
        for grid in self.grids:
            keys = list(grid)
            for values in itertools.product(*(grid[k] for k in keys)):
                params = dict(self.fixed)
                params.update(zip(keys, values))
                name = ",".join(f"{k}={_short(v)}" for k, v in zip(keys, values))
                out.append(Job(id=job_id(self.kind, params), name=name, params=params))
        return out

    def to_dict(self) -> Dict[str, Any]:
        """The spec as a dict :func:`load` takes (paths as written)."""
        return {
            "name": self.name,
            "kind": self.kind,
            "output": self.output,
            "fixed": dict(self.fixed),
            "grid": ([{k: list(v) for k, v in g.items()} for g in self.grids]
                     if len(self.grids) > 1 else {k: list(v) for k, v in self.grids[0].items()}),  # fmt: skip
            "resources": dict(self.resources),
            "max_retries": self.max_retries,
            "report": {"by": list(self.report_by)},
        }


def job_id(kind: str, params: Mapping[str, Any]) -> str:
    """16 hex digits of the SHA-256 of the kind and the parameters' canonical JSON."""
    text = canonical({"kind": kind, "params": dict(params)})
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _short(v: Any) -> str:
    return v if isinstance(v, str) else canonical(v)


def _err(origin: str, where: str, what: str) -> ValueError:
    return ValueError(f"{origin}: {where}: {what}")


def _plain(value: Any, origin: str, where: str) -> Any:
    """``value`` as JSON-able data; a NaN or infinity, or a value of another type, is an error."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise _err(origin, where, f"{value} is not a finite number")
        return float(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v, origin, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, Mapping):
        return {str(k): _plain(v, origin, f"{where}.{k}") for k, v in value.items()}
    try:
        import numpy as np

        if isinstance(value, np.generic):
            return _plain(value.item(), origin, where)
    except ImportError:  # pragma: no cover - numpy is a dependency
        pass
    raise _err(origin, where, f"{value!r} ({type(value).__name__}) is not a number, string, bool or list")


def _grid_values(value: Any, origin: str, where: str) -> List[Any]:
    """A grid key's values: a list, or a range ``{start, stop[, step]}`` (stop exclusive)."""
    if isinstance(value, Mapping):
        extra = set(value) - {"start", "stop", "step"}
        if extra or "stop" not in value:
            raise _err(origin, where, "a range is {start = A, stop = B, step = C} (stop exclusive)")
        parts = [value.get("start", 0), value["stop"], value.get("step", 1)]
        if not all(isinstance(p, int) and not isinstance(p, bool) for p in parts) or parts[2] == 0:
            raise _err(origin, where, f"a range needs int start, stop and a nonzero step, got {dict(value)}")
        values = list(range(*parts))
    elif isinstance(value, (list, tuple)):
        values = list(value)
    else:
        raise _err(origin, where, f"expected a list of values or a range {{start, stop}}, got {value!r}")
    if not values:
        raise _err(origin, where, "no values: the grid would have no job")
    values = [_plain(v, origin, f"{where}[{i}]") for i, v in enumerate(values)]
    seen = set()
    for i, v in enumerate(values):
        c = canonical(v)
        if c in seen:
            raise _err(origin, f"{where}[{i}]", f"{_short(v)} appears twice (the job would run twice)")
        seen.add(c)
    return values


def load(spec: Any, *, output: Optional[str] = None, base: Optional[str] = None,
         check: bool = True) -> Sweep:
    """A :class:`Sweep` from a TOML file's path or a dict, checked whole: the job kind
    exists, every key is one the kind takes and every value one it accepts (for every
    job), the grid is not empty. ``output`` overrides the spec's output folder. Raises
    ``ValueError`` naming the file (and the line of a TOML syntax error) and the key,
    ``FileNotFoundError`` for a missing file.
    """
    if isinstance(spec, Sweep) and spec.checked and output is None and base is None:
        return spec  # checked when it was made
    base_arg = base
    if isinstance(spec, Sweep):
        data, origin, base = spec.to_dict(), spec.origin, spec.base
        default_name = spec.name
    elif isinstance(spec, Mapping):
        data, origin, base = dict(spec), "<dict>", os.getcwd()
        default_name = None
    elif isinstance(spec, (str, os.PathLike)):
        path = os.fspath(spec)
        origin = path
        with open(path, "rb") as f:
            raw = f.read()
        try:
            data = tomllib.loads(raw.decode("utf-8"))
        except UnicodeDecodeError as e:
            raise ValueError(f"{path}: not UTF-8 text ({e})") from None
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"{path}: {e}") from None
        base = os.path.dirname(os.path.abspath(path))
        default_name = os.path.splitext(os.path.basename(path))[0]
    else:
        raise ValueError(f"a sweep is a TOML file's path or a dict, got {type(spec).__name__}")
    if base_arg is not None:
        base = os.fspath(base_arg)

    unknown = [k for k in data if k not in SPEC_KEYS]
    if unknown:
        raise _err(origin, unknown[0], f"not a sweep key (the keys are {', '.join(SPEC_KEYS)})")
    kind = data.get("kind")
    if not isinstance(kind, str) or not kind:
        raise _err(origin, "kind", "missing: a job kind (needle-table, needle-plan, arm-task or module:function)")
    job_kind = resolve_kind(kind, origin)

    name = data.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise _err(origin, "name", "missing: a dict sweep needs a name")
    out = output if output is not None else data.get("output")
    if not isinstance(out, (str, os.PathLike)) or not os.fspath(out):
        raise _err(origin, "output", "missing: the folder the records go to")
    out = os.fspath(out)
    if output is None and not os.path.isabs(out):
        out = os.path.normpath(os.path.join(base, out))

    fixed_raw = data.get("fixed", {})
    if not isinstance(fixed_raw, Mapping):
        raise _err(origin, "fixed", "expected a table of values")
    fixed = {str(k): _plain(v, origin, f"fixed.{k}") for k, v in fixed_raw.items()}
    grid_raw = data.get("grid")
    blocks = grid_raw if isinstance(grid_raw, list) else [grid_raw]
    if not blocks:
        raise _err(origin, "grid", "empty: a sweep needs at least one grid key with values")
    grids = []
    for i, g in enumerate(blocks):
        where = "grid" if len(blocks) == 1 and not isinstance(grid_raw, list) else f"grid[{i}]"
        if not isinstance(g, Mapping) or not g:
            raise _err(origin, where, "empty: a sweep needs at least one grid key with values")
        grid = {str(k): _grid_values(v, origin, f"{where}.{k}") for k, v in g.items()}
        both = set(fixed) & set(grid)
        if both:
            raise _err(origin, f"{where}.{sorted(both)[0]}", "also in fixed: a key is fixed or swept, not both")
        grids.append(grid)

    resources = data.get("resources", {"num_cpus": 1})
    if not isinstance(resources, Mapping):
        raise _err(origin, "resources", "expected a table (num_cpus, memory)")
    for k, v in resources.items():
        if k not in RESOURCE_KEYS:
            raise _err(origin, f"resources.{k}", f"not a job resource (they are {', '.join(RESOURCE_KEYS)})")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > 0:
            raise _err(origin, f"resources.{k}", f"expected a positive number, got {v!r}")
    retries = data.get("max_retries", 3)
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise _err(origin, "max_retries", f"expected an int >= 0, got {retries!r}")

    report = data.get("report", {})
    if not isinstance(report, Mapping) or set(report) - {"by"}:
        raise _err(origin, "report", "expected a table with the key 'by' (grid keys to group by)")
    keys = [k for g in grids for k in g]
    keys = [k for i, k in enumerate(keys) if k not in keys[:i]]
    by = report.get("by")
    if by is None:
        by = [k for k in keys if "seed" not in k]
    if not isinstance(by, list) or not all(isinstance(k, str) for k in by):
        raise _err(origin, "report.by", f"expected a list of grid keys, got {by!r}")
    for k in by:
        if k not in keys:
            raise _err(origin, "report.by", f"{k!r} is not a grid key ({', '.join(keys)})")

    sweep = Sweep(
        name=name, kind=kind, output=out, fixed=fixed, grids=grids, resources=dict(resources),
        max_retries=retries, report_by=list(by), base=base, origin=origin, checked=check,
    )  # fmt: skip
    job_kind.check_keys(list(fixed) + keys, origin)
    seen: Dict[str, str] = {}
    for job in sweep.jobs():
        if job.id in seen:
            raise _err(origin, "grid", f"the job {job.name} is in two grids (as {seen[job.id]})")
        seen[job.id] = job.name
    if check:
        for job in sweep.jobs():
            job_kind.check(job.params, origin, base, job.name)
    return sweep


def check_params(sweep: Sweep, jobs: Sequence[Job]) -> List[Tuple[Job, Dict[str, Any]]]:
    """Each job with its parameters as the kind runs them (defaults filled, paths resolved)."""
    kind = sweep.job_kind
    return [(j, kind.check(j.params, sweep.origin, sweep.base, j.name)) for j in jobs]
