"""Job kinds: what a job's parameters are, what it shares with other jobs, and how it runs.

A kind turns a job's parameters into an outcome in three steps, split so that what jobs
share is built once:

- :meth:`JobKind.check` fills the defaults and checks every value (before anything runs);
  what reads the user's files (a skills file, a data folder, a level file, a task spec) is
  read here, on the machine that submits the sweep, so worker nodes never need those files;
- :meth:`JobKind.recipe` names what the job needs built (the skills, and for the arm the
  recordings); jobs with the same recipe share one build;
- :meth:`JobKind.build` makes it (on a worker; a payload that can be pickled), and
  :meth:`JobKind.run` runs the job with it, returning ``(outcome, timings)``: the outcome is
  what the seeds determine (bit for bit), the timings what they do not.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import inspect
import json
import math
import os
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

Checker = Callable[[Any], Any]


@dataclasses.dataclass(frozen=True)
class Param:
    """A parameter of a job kind: its default and its check (raises ``ValueError`` with
    what is wrong, or returns the value as the job uses it)."""

    default: Any
    check: Checker
    doc: str


class _Bad(ValueError):
    pass


def _int(lo: int = 0) -> Checker:
    def check(v: Any) -> int:
        if isinstance(v, bool) or not isinstance(v, int) or v < lo:
            raise _Bad(f"expected an int >= {lo}")
        return int(v)

    return check


def _opt(check: Checker) -> Checker:
    return lambda v: None if v is None else check(v)


def _float(lo: float, hi: float = math.inf, lo_open: bool = False) -> Checker:
    def check(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise _Bad("expected a number")
        v = float(v)
        if not (math.isfinite(v) and (v > lo if lo_open else v >= lo) and v <= hi):
            raise _Bad(f"expected a number in {'(' if lo_open else '['}{lo:g}, {hi:g}]")
        return v

    return check


def _bool(v: Any) -> bool:
    if not isinstance(v, bool):
        raise _Bad("expected true or false")
    return v


def _choice(*values: str) -> Checker:
    def check(v: Any) -> str:
        if v not in values:
            raise _Bad(f"expected one of {', '.join(values)}")
        return v

    return check


def _str(v: Any) -> str:
    if not isinstance(v, str) or not v:
        raise _Bad("expected a non-empty string")
    return v


def _levels_list(v: Any) -> Optional[List[int]]:
    """Level numbers: a list of ints or a string as the CLI takes it (``0-11``, ``0,3,5``)."""
    if v is None:
        return None
    if isinstance(v, str):
        from .._text import parse_levels

        return parse_levels(v)
    if isinstance(v, list) and all(isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in v):
        return list(v)
    raise _Bad("expected level numbers: a list of ints >= 0 or a string such as '0-11'")


class JobKind:
    """A kind of job. Subclasses give :attr:`params` and :attr:`rates`, and :meth:`run`."""

    #: The kind's name in a sweep file.
    name: str = ""
    #: The parameters a job of this kind takes (``None``: any, unchecked).
    params: Optional[Dict[str, Param]] = None
    #: Rates the report gives with Wilson intervals: ``(label, successes field, trials field)``.
    rates: Sequence[Tuple[str, str, str]] = ()
    #: Outcome fields that get a column of their own in the records, with their types.
    columns: Dict[str, str] = {}
    #: Keys :meth:`resolve` adds that :meth:`run` reads (the others feed the recipe only).
    run_keys: Tuple[str, ...] = ()

    def check_keys(self, keys: Sequence[str], origin: str) -> None:
        if self.params is None:
            return
        for k in keys:
            if k not in self.params:
                raise ValueError(
                    f"{origin}: {k}: not a parameter of {self.name} jobs (they take "
                    f"{', '.join(self.params)})"
                )

    def check(self, params: Mapping[str, Any], origin: str, base: str, job: str) -> Dict[str, Any]:
        """The job's parameters as it runs them; ``ValueError`` names the key and value."""
        self.check_keys(list(params), origin)
        if self.params is None:
            return dict(params)
        out: Dict[str, Any] = {}
        for k, p in self.params.items():
            v = params.get(k, p.default)
            try:
                out[k] = p.check(v)
            except ValueError as e:
                raise ValueError(f"{origin}: {k} = {json.dumps(v)} (job {job}): {e}") from None
        try:
            self.resolve(out, base)
        except (ValueError, OSError) as e:
            raise ValueError(f"{origin}: job {job}: {e}") from None
        return out

    def resolve(self, params: Dict[str, Any], base: str) -> None:
        """Reads what the job needs of the user's files into ``params`` (in place)."""

    def recipe(self, params: Mapping[str, Any]) -> Optional[Dict[str, Any]]:
        """What the job needs built (shared by the jobs with an equal recipe), or None."""
        return None

    def recipe_key(self, params: Mapping[str, Any]) -> str:
        """What makes two jobs' recipes equal (default: the recipe's canonical JSON)."""
        r = self.recipe(params)
        if r is None:
            return ""
        try:
            return canonical(r)
        except TypeError:  # bytes (recorded files): by their hash
            import hashlib
            import pickle

            return hashlib.sha256(pickle.dumps(r)).hexdigest()

    def job_params(self, params: Mapping[str, Any]) -> Dict[str, Any]:
        """``params`` without what only the recipe needs (``_``-keys other than
        :attr:`run_keys`): what travels with each job."""
        return {k: v for k, v in params.items() if not k.startswith("_") or k in self.run_keys}

    def build(self, recipe: Mapping[str, Any]) -> Any:
        raise NotImplementedError

    def run(self, params: Mapping[str, Any], payload: Any) -> Tuple[Dict[str, Any], Dict[str, Any]]:
        raise NotImplementedError


def _path(base: str, p: str) -> str:
    return p if os.path.isabs(p) else os.path.normpath(os.path.join(base, p))


def canonical(value: Any) -> str:
    """The canonical JSON text of ``value`` (sorted keys, no spaces): what ids and recipe
    keys hash."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _stamp(folder: str) -> Tuple[Tuple[str, int, int], ...]:
    """The folder's files with their modification times and sizes: a changed file is
    read again."""
    return tuple(sorted((e.name, e.stat().st_mtime_ns, e.stat().st_size)
                        for e in os.scandir(folder) if e.is_file()))  # fmt: skip


@functools.lru_cache(maxsize=8)
def _read_demos(folder: str, levels: Optional[Tuple[int, ...]], stamp) -> Tuple[list, str]:
    """A data folder's levels and trials as plain data, with their hash; read once for all
    the jobs of a sweep that name it."""
    import hashlib

    from ..needle import load_demonstrations

    demos = load_demonstrations(folder, None if levels is None else list(levels))
    data = [(lv.to_text(), [t.tolist() for t in trials]) for lv, trials in demos]
    return data, hashlib.sha256(canonical(data).encode()).hexdigest()


# ---------------------------------------------------------------------------------------
# Needle Master


_SKILL_PARAMS = {
    "skills": Param(
        "builtin", _str,
        "'builtin' (learned from the scripted demonstrator's trials), a skill library "
        "(.json) or a folder of level and trial files to learn from",
    ),
    "data_levels": Param(None, _levels_list, "with a data folder: the level numbers to learn from"),
    "demo_seed": Param(0, _int(0), "seed of the built-in demonstrations"),
    "em_seed": Param(0, _int(0), "seed of EM's initialisation"),
    "k": Param(3, _int(1), "mixture components per skill"),
    "deltas": Param(False, _bool, "learn the delta features too"),
}  # fmt: skip


def _planner_params() -> Dict[str, Param]:
    from ..needle import BAR_CONTACT, METHODS, REPAIR, SEARCH_START

    return {
        "method": Param("full", _choice(*METHODS), "planner"),
        "bar_contact": Param("reject", _choice(*BAR_CONTACT), "bar contact rejected or scored"),
        "retries": Param(None, _opt(_int(0)), "level re-plans (default: the planner's)"),
        "gate_retries": Param(None, _opt(_int(0)), "in-plan gate retries (default: the planner's)"),
        "repair": Param("backtrack", _choice(*REPAIR), "how a missed gate is planned again"),
        "search_start": Param(
            "straight", _choice(*SEARCH_START), "where an APPROACH's or CONNECT's search starts"
        ),
    }


class _NeedleKind(JobKind):
    def resolve(self, params: Dict[str, Any], base: str) -> None:
        s = params["skills"]
        if s == "builtin":
            if params["data_levels"] is not None:
                raise ValueError("data_levels: only with skills learned from a data folder")
            return
        path = _path(base, s)
        if os.path.isdir(path):
            # Read here, so that the nodes need no data files; learned on a worker.
            levels = params["data_levels"]
            params["_demos"], params["_digest"] = _read_demos(
                path, None if levels is None else tuple(levels), _stamp(path)
            )
        elif os.path.isfile(path):
            if params["data_levels"] is not None:
                raise ValueError("data_levels: only with skills learned from a data folder")
            from .._skill import SkillLibrary

            with open(path, encoding="utf-8") as f:
                text = f.read()
            try:
                SkillLibrary.from_json(text)
            except ValueError as e:
                raise ValueError(f"{path}: {e}") from None
            params["_library"] = text
        else:
            raise FileNotFoundError(f"skills: {path}: no such skill library or data folder")

    def recipe_key(self, params: Mapping[str, Any]) -> str:
        if "_digest" in params:  # the trials by their hash: a data folder is megabytes
            return canonical({k: params[k] for k in ("_digest", "em_seed", "k", "deltas")})
        return super().recipe_key(params)

    def recipe(self, params: Mapping[str, Any]) -> Dict[str, Any]:
        if "_library" in params:
            return {"library": params["_library"]}
        r = {k: params[k] for k in ("em_seed", "k", "deltas")}
        if "_demos" in params:
            r["demos"] = params["_demos"]
        else:
            r["demo_seed"] = params["demo_seed"]
        return r

    def build(self, recipe: Mapping[str, Any]) -> Any:
        from .._skill import SkillLibrary
        from ..needle import Level, builtin_demonstrations, learn

        if "library" in recipe:
            return SkillLibrary.from_json(recipe["library"])
        if "demos" in recipe:
            import numpy as np

            demos = [(Level.from_text(lv), [np.array(t, dtype=np.float64) for t in trials])
                     for lv, trials in recipe["demos"]]  # fmt: skip
        else:
            demos = builtin_demonstrations(seed=recipe["demo_seed"])
        return learn(demonstrations=demos, n_components=recipe["k"], seed=recipe["em_seed"],
                     deltas=recipe["deltas"])  # fmt: skip


_LEVEL_FIELDS = ("gates_entered", "gates_cleared", "gates_broken", "finished", "deep_tissue",
                 "damage", "score", "attempts", "failure")  # fmt: skip


class NeedleTable(_NeedleKind):
    """The paper's Table I for one method: ``levels`` random 2-gate levels
    with ``obstacles`` deep-tissue blobs from level seed ``level_seed``
    (:func:`skillplan.needle.table`)."""

    name = "needle-table"
    rates = (
        ("gates cleared", "gates_cleared", "n_gates"),
        ("gates broken", "gates_broken", "n_gates"),
        ("levels finished", "levels_finished", "n_levels"),
        ("deep tissue", "deep_tissue", "n_levels"),
    )
    columns = {
        "gates_entered": "int", "gates_cleared": "int", "gates_broken": "int",
        "levels_finished": "int", "deep_tissue": "int", "mean_score": "float",
        "n_levels": "int", "n_gates": "int",
    }  # fmt: skip

    @property
    def params(self) -> Dict[str, Param]:  # type: ignore[override]
        return {
            **_SKILL_PARAMS,
            "levels": Param(10, _int(1), "random levels"),
            "obstacles": Param(2, _int(0), "deep-tissue blobs per level"),
            "level_seed": Param(0, _int(0), "seed of the first level"),
            **_planner_params(),
            "solvable_by_demo": Param(False, _bool, "keep only levels the demonstrator solves"),
        }

    def run(self, params: Mapping[str, Any], payload: Any):
        from ..needle import table

        m = params["method"]
        r = table(
            payload, n_levels=params["levels"], n_obstacles=params["obstacles"],
            seed=params["level_seed"], methods=[m], bar_contact=params["bar_contact"],
            solvable_by_demo=params["solvable_by_demo"], retries=params["retries"],
            gate_retries=params["gate_retries"], repair=params["repair"],
            search_start=params["search_start"],
        )  # fmt: skip
        t = r[m]
        outcome = {k: t[k] for k in self.columns if k in t}
        outcome.update(n_levels=params["levels"], n_gates=2 * params["levels"])
        outcome["levels"] = [{"seed": lv["seed"], **{k: lv[k] for k in _LEVEL_FIELDS}} for lv in t["levels"]]
        timings = {"plan_seconds": t["seconds"], "level_seconds": [lv["seconds"] for lv in t["levels"]]}
        return outcome, timings


class NeedlePlan(_NeedleKind):
    """One level planned and played (:func:`skillplan.needle.plan`): a
    level file, or a random level of the paper's distribution (``random``: ``gates`` gates,
    ``obstacles`` blobs) or of the harder one (``tissue``) drawn from ``level_seed``."""

    name = "needle-plan"
    run_keys = ("_level",)
    rates = (
        ("gates cleared", "gates_cleared", "n_gates"),
        ("gates broken", "gates_broken", "n_gates"),
        ("levels finished", "finished", "n_levels"),
        ("deep tissue", "deep_tissue", "n_levels"),
    )
    columns = {
        "gates_entered": "int", "gates_cleared": "int", "gates_broken": "int", "finished": "bool",
        "deep_tissue": "bool", "damage": "float", "score": "float", "attempts": "int",
        "n_gates": "int", "n_levels": "int",
    }  # fmt: skip

    @property
    def params(self) -> Dict[str, Param]:  # type: ignore[override]
        return {
            **_SKILL_PARAMS,
            "level": Param("random", _str, "'random', 'tissue' or a level file"),
            "level_seed": Param(0, _int(0), "seed of a random or tissue level"),
            "gates": Param(2, _int(1), "gates of a random level"),
            "obstacles": Param(2, _int(0), "deep-tissue blobs of a random level"),
            "seed": Param(None, _opt(_int(0)), "plan seed (default: level_seed)"),
            "start": Param(None, _opt(_choice("random", "level")),
                           "the needle's start (default: random for random levels, else the level's)"),
            **_planner_params(),
        }  # fmt: skip

    def resolve(self, params: Dict[str, Any], base: str) -> None:
        super().resolve(params, base)
        if params["level"] not in ("random", "tissue"):
            from ..needle import Level

            path = _path(base, params["level"])
            with open(path, encoding="utf-8") as f:
                text = f.read()
            Level.from_text(text, path)  # a malformed level fails here, naming the line
            params["_level"] = (text, path)

    def run(self, params: Mapping[str, Any], payload: Any):
        from ..needle import Level, plan, random_level, tissue_level

        if "_level" in params:
            level = Level.from_text(*params["_level"])
        elif params["level"] == "random":
            level = random_level(params["level_seed"], params["gates"], params["obstacles"])
        else:
            level = tissue_level(params["level_seed"])
        start = params["start"] or ("level" if "_level" in params else "random")
        seed = params["seed"] if params["seed"] is not None else params["level_seed"]
        r = plan(
            level, payload, method=params["method"], seed=seed,
            start="random" if start == "random" else None, bar_contact=params["bar_contact"],
            retries=params["retries"], gate_retries=params["gate_retries"],
            repair=params["repair"], search_start=params["search_start"],
        )  # fmt: skip
        outcome = dict(r["outcome"])
        outcome.update(
            attempts=r["attempts"], failure=r["failure"], n_gates=len(level.gates), n_levels=1,
            actions=[{"name": a["name"], "ticks": a["ticks"]} for a in r["actions"]],
        )  # fmt: skip
        return outcome, {"plan_seconds": r["seconds"]}


# ---------------------------------------------------------------------------------------
# The arm


class ArmTask(JobKind):
    """``trials`` trials of an arm task from seed ``seed`` in rapier
    (:func:`skillplan.arm.trials`), the skills learned from ``demos`` scripted
    demonstrations (seed ``demo_seed``) or from the MCAP recordings in ``demos_dir``."""

    name = "arm-task"
    rates = (
        ("task success", "successes", "n"),
        ("trials with collisions", "trials_with_collisions", "n"),
        ("knocked over", "trials_knocked_over", "n"),
    )
    columns = {"n": "int", "successes": "int", "success_rate": "float",
               "trials_with_collisions": "int", "trials_knocked_over": "int"}  # fmt: skip

    @property
    def params(self) -> Dict[str, Param]:  # type: ignore[override]
        from ..arm import BUILTIN_DEMONSTRATIONS, SEARCH_STARTS

        n_demos, demo_seed = BUILTIN_DEMONSTRATIONS
        return {
            "task": Param("assembly", _str, "a shipped task (assembly, workshop) or a task spec file"),
            "demos": Param(n_demos, _int(1), "scripted demonstrations"),
            "demo_seed": Param(demo_seed, _int(0), "seed of the scripted demonstrations"),
            "demos_dir": Param(None, _opt(_str), "a folder of MCAP recordings instead"),
            "k": Param(3, _int(1), "mixture components per skill"),
            "skill_seed": Param(0, _int(0), "seed of EM"),
            "trials": Param(10, _int(1), "trials"),
            "seed": Param(1000, _int(0), "seed of the first trial"),
            "beta": Param(1.0, _float(0.0), "goal weight"),
            "effects": Param(True, _bool, "reject samples missing declared effects"),
            "start": Param("learned", _choice(*SEARCH_STARTS), "where each skill's search starts"),
            "retries": Param(0, _int(0), "re-plans of a skill whose plan misses its done literals"),
            "closed_loop": Param(True, _bool, "plan each skill from what the physics shows"),
            "n_samples": Param(None, _opt(_int(2)), "samples per iteration"),
            "n_iter": Param(None, _opt(_int(1)), "iterations per skill"),
            "alpha": Param(None, _opt(_float(0.0, 1.0, lo_open=True)), "step size"),
            "plan_seed": Param(0, _int(0), "seed of the planner's streams"),
        }  # fmt: skip

    def resolve(self, params: Dict[str, Any], base: str) -> None:
        from ..arm import TASKS, Task

        if params["task"] in Task.builtin_names():
            task = Task.builtin(params["task"])
            params["_task"] = ("builtin", params["task"])
        else:
            path = _path(base, params["task"])
            task = Task.load(path)
            params["_task"] = ("spec", task.to_dict(), path)
        if params["demos_dir"] is not None:
            folder = _path(base, params["demos_dir"])
            if not os.path.isdir(folder):
                raise FileNotFoundError(f"demos_dir: {folder}: no such folder of .mcap recordings")
            blobs = _read_mcaps(folder, _stamp(folder))
            if not blobs:
                raise FileNotFoundError(f"demos_dir: {folder}: no .mcap recordings")
            params["_recordings"] = ("mcap", blobs)
        elif task.name not in TASKS:
            raise ValueError(
                f"task {params['task']}: the scripted demonstrator knows {', '.join(TASKS)}; "
                "give demos_dir (MCAP recordings)"
            )
        else:
            params["_recordings"] = ("scripted", params["demos"], params["demo_seed"])

    def recipe(self, params: Mapping[str, Any]) -> Dict[str, Any]:
        return {"task": params["_task"], "recordings": params["_recordings"],
                "k": params["k"], "skill_seed": params["skill_seed"]}  # fmt: skip

    def build(self, recipe: Mapping[str, Any]) -> Any:
        from ..arm import learn

        task, recs = _arm_inputs(recipe["task"], recipe["recordings"])
        skills = learn(task, recs, seed=recipe["skill_seed"], n_components=recipe["k"])
        # The recordings travel as their recipe (small, exact); each worker makes them once.
        return {"skills": skills, "task": recipe["task"], "recordings": recipe["recordings"]}

    def run(self, params: Mapping[str, Any], payload: Any):
        from ..arm import PlannerConfig, summarize, trials

        task, recs = _arm_inputs(payload["task"], payload["recordings"])
        config = PlannerConfig(
            n_samples=params["n_samples"], n_iter=params["n_iter"], alpha=params["alpha"],
            beta=params["beta"], plan_seed=params["plan_seed"], search_start=params["start"],
            effects=params["effects"],
        )  # fmt: skip
        seeds = range(params["seed"], params["seed"] + params["trials"])
        ts = trials(task, payload["skills"], recs, seeds, config=config, retries=params["retries"],
                    closed_loop=params["closed_loop"])  # fmt: skip
        s = summarize(ts, task)
        outcome = {k: s[k] for k in self.columns}
        outcome["skills"] = [{"name": x["name"], "attempted": x["attempted"], "done": x["done"]}
                             for x in s["skills"]]  # fmt: skip
        outcome["per_trial"] = [
            {"seed": t.seed, "success": bool(t.success), "collisions": int(t.collisions),
             "knocked_over": bool(t.knocked_over), "failure": t.failure}
            for t in ts
        ]  # fmt: skip
        timings = {k: s[k] for k in ("median_plan_seconds", "median_skill_plan_seconds",
                                     "p90_skill_plan_seconds")}  # fmt: skip
        return outcome, timings


@functools.lru_cache(maxsize=8)
def _read_mcaps(folder: str, stamp) -> List[Tuple[str, bytes]]:
    """The bytes of a folder's ``.mcap`` files, by name; read once for all the jobs."""
    out = []
    for name in sorted(f for f in os.listdir(folder) if f.endswith(".mcap")):
        with open(os.path.join(folder, name), "rb") as fh:
            out.append((name, fh.read()))
    return out


_ARM_INPUTS: Dict[str, Any] = {}


def _arm_inputs(task_ref: Sequence[Any], recs_ref: Sequence[Any]):
    """The task and recordings a job names, made once per worker process (both are
    deterministic: the scripted demonstrator by its seed, MCAP files by their bytes)."""
    import hashlib
    import pickle
    import tempfile

    from ..arm import Recording, Task, demonstrations

    key = hashlib.sha256(pickle.dumps((task_ref, recs_ref))).hexdigest()
    hit = _ARM_INPUTS.get(key)
    if hit is not None:
        return hit
    task = Task.builtin(task_ref[1]) if task_ref[0] == "builtin" else Task.from_dict(task_ref[1], task_ref[2])
    if recs_ref[0] == "scripted":
        recs = demonstrations(task, n=recs_ref[1], seed=recs_ref[2])
    else:
        recs = []
        with tempfile.TemporaryDirectory() as d:
            for name, blob in recs_ref[1]:
                p = os.path.join(d, name)
                with open(p, "wb") as f:
                    f.write(blob)
                recs.append(Recording.from_mcap(task, p))
    _ARM_INPUTS.clear()  # one task's inputs at a time: a worker runs one sweep
    _ARM_INPUTS[key] = (task, recs)
    return task, recs


# ---------------------------------------------------------------------------------------
# A user's function


class FunctionKind(JobKind):
    """A user's job: an importable function ``module:function`` taking the job's parameters
    as a dict and returning its outcome (a dict of JSON-able values). It may declare its
    parameters and their defaults as ``function.sweep_params`` (a dict; :func:`job_kind`
    does it), so that a sweep naming any other key is refused before it runs."""

    def __init__(self, ref: str, fn: Callable[[Dict[str, Any]], Mapping[str, Any]]):
        self.name = ref
        self.fn = fn
        declared = getattr(fn, "sweep_params", None)
        self.defaults = dict(declared) if declared is not None else None
        self.params = (
            None if declared is None else {k: Param(v, lambda x: x, "") for k, v in declared.items()}
        )
        self.rates = tuple(getattr(fn, "sweep_rates", ()))

    def check(self, params: Mapping[str, Any], origin: str, base: str, job: str) -> Dict[str, Any]:
        self.check_keys(list(params), origin)
        return {**(self.defaults or {}), **params}

    def run(self, params: Mapping[str, Any], payload: Any):
        out = self.fn(dict(params))
        if not isinstance(out, Mapping):
            raise TypeError(f"{self.name} returned {type(out).__name__}, not a dict")
        out = dict(out)
        timings = out.pop("timings", {})
        return out, timings


def job_kind(params: Optional[Mapping[str, Any]] = None, rates: Sequence[Tuple[str, str, str]] = ()):
    """Declares a function as a sweep job kind: the parameters it takes, with their defaults
    (a sweep naming another key is refused before it runs), and the rates the report gives
    with Wilson intervals, ``(label, successes field, trials field)`` of its outcome.

    >>> from skillplan.sweep import job_kind
    >>> @job_kind(params={"x": 0, "n": 10}, rates=[("hits", "hits", "n")])
    ... def throw(job):
    ...     return {"hits": job["x"] % (job["n"] + 1), "n": job["n"]}
    >>> throw.sweep_params
    {'x': 0, 'n': 10}
    """

    def wrap(fn):
        fn.sweep_params = dict(params) if params is not None else None
        fn.sweep_rates = [tuple(r) for r in rates]
        return fn

    return wrap


#: The built-in job kinds by name.
KINDS: Dict[str, JobKind] = {k.name: k for k in (NeedleTable(), NeedlePlan(), ArmTask())}


def resolve_kind(ref: str, origin: str = "<dict>") -> JobKind:
    """The job kind ``ref`` names: a built-in kind (:data:`KINDS`) or ``module:function``."""
    if ref in KINDS:
        return KINDS[ref]
    if ":" not in ref:
        raise ValueError(
            f"{origin}: kind: unknown job kind {ref!r} (the kinds are {', '.join(KINDS)}, "
            "or module:function for a function of yours)"
        )
    mod_name, _, fn_name = ref.partition(":")
    try:
        mod = importlib.import_module(mod_name)
    except ImportError as e:
        raise ValueError(f"{origin}: kind: cannot import {mod_name!r} ({e})") from None
    fn = getattr(mod, fn_name, None)
    if not callable(fn):
        raise ValueError(f"{origin}: kind: {mod_name} has no function {fn_name!r}")
    try:
        inspect.signature(fn).bind({})
    except TypeError:
        raise ValueError(f"{origin}: kind: {ref} must take one argument (the job's parameters)") from None
    return FunctionKind(ref, fn)
