"""Needle Master skills and planning: segmentation, features, learning, the planner, Table I.

Re-exported by :mod:`skillplan.needle`; see its docstring for the conventions (screen
pixels, y down, trials as ``(n, 6)`` arrays). Builds on ``skillplan._needle_game`` and never
imports :mod:`skillplan.needle` (which imports this module).
"""

from __future__ import annotations

import os
import time
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._checks import as_float_array, check_flag, check_int
from ._progress import progress_bar
from ._skill import SkillLibrary
from ._needle_game import (
    OUTCOME_FIELDS,
    Level,
    PathLike,
    _as_level,
    _as_rows,
    _as_trial,
    _import_matplotlib,
    random_level,
    random_start,
    render,
)

__all__ = [
    "ACTIONS",
    "BAR_CONTACT",
    "REPAIR",
    "SEARCH_START",
    "FEATURE_NAMES",
    "DELTA_FEATURE_NAMES",
    "METHODS",
    "TABLE_FIELDS",
    "builtin_demonstrations",
    "chain",
    "check_skills",
    "features",
    "learn",
    "load_demonstrations",
    "plan",
    "plot_costs",
    "segment",
    "table",
    "training_steps",
]

#: The five actions, in chain order.
ACTIONS: Tuple[str, ...] = tuple(_native.needle_actions())

#: Feature names of each action, in column order.
FEATURE_NAMES: Dict[str, Tuple[str, ...]] = {
    a: tuple(_native.needle_feature_names(a)) for a in ACTIONS
}

#: Feature names of each action with the deltas (``learn(..., deltas=True)``): the
#: states, then ``delta_<name>`` for the change over the tick of each state variable (the
#: in-tissue flag, the gate and exit features; time and the commands have none).
DELTA_FEATURE_NAMES: Dict[str, Tuple[str, ...]] = {
    a: tuple(_native.needle_feature_names(a, deltas=True)) for a in ACTIONS
}

#: The planners: CEM with the goal term, CEM without it, and the naive baseline.
METHODS: Tuple[str, ...] = ("full", "no-goals", "naive")

#: The totals of a method in :func:`table`, in the order Table I shows them.
TABLE_FIELDS: Tuple[str, ...] = (
    "gates_entered",
    "gates_cleared",
    "gates_broken",
    "levels_finished",
    "deep_tissue",
    "mean_score",
)

Demonstrations = List[Tuple[Level, List[np.ndarray]]]


def _check_min_len(min_len: int) -> int:
    return check_int(min_len, "min_len", 0)


def chain(n_gates: int) -> List[Dict[str, Any]]:
    """The action chain of a level with ``n_gates`` gates.

    Parameters
    ----------
    n_gates : int
        Number of gates.

    Returns
    -------
    list of dict
        ``{"action", "next", "prev"}`` per action: APPROACH, PASS, (CONNECT, PASS)*, EXIT,
        with the gate each heads for and the one behind it (``None`` where there is none).
    """
    n_gates = check_int(n_gates, "n_gates", 0)
    return [{"action": a, "next": n, "prev": p} for a, n, p in _native.needle_chain(n_gates)]


def segment(
    level: Union[Level, PathLike], trial: Any, *, min_len: int = 2
) -> List[Dict[str, Any]]:
    """Splits a trial into action segments by the predicates of its replay.

    Parameters
    ----------
    level : Level or path
        The level the trial was played on.
    trial : array_like of shape (n, 6) or path
        The trial rows (columns :data:`~skillplan.needle.TRIAL_COLUMNS`) or a trial file.
    min_len : int, default 2
        Runs shorter than this are dropped (DONE excepted: a recording reaches it only at
        its very end).

    Returns
    -------
    list of dict
        ``{"action", "next", "prev", "start", "end"}`` in order: the action name, the gate
        it heads for and the one behind it (``None`` if none), and the half-open range
        ``[start, end)`` of replayed steps. Step ``i < n`` is the pre-move state of row
        ``i``; step ``n`` is the state after the last row (where DONE usually lies).
    """
    lv = _as_level(level)
    return list(_native.needle_segment(lv.native, _as_trial(trial), _check_min_len(min_len)))


def features(
    level: Union[Level, PathLike],
    trial: Any,
    *,
    min_len: int = 2,
    names: bool = False,
    deltas: bool = False,
):
    """The per-action features of a trial, as learning sees them.

    Parameters
    ----------
    level : Level or path
        The level the trial was played on.
    trial : array_like of shape (n, 6) or path
        The trial rows or a trial file.
    min_len : int, default 2
        Minimum segment length, as in :func:`segment`.
    names : bool, default False
        Also return the feature names.
    deltas : bool, default False
        Add the change of each state variable over the tick (the paper's "change in the
        above variables"), as ``learn(..., deltas=True)`` does.

    Returns
    -------
    X : dict
        Action name -> float64 array ``(n_steps, n_features)`` (every action of
        :data:`ACTIONS` present, possibly with 0 rows), the columns named by
        :data:`FEATURE_NAMES` (:data:`DELTA_FEATURE_NAMES` with ``deltas``). Segments
        lacking a gate their action's features are about are left out.
    feature_names : dict
        Action name -> tuple of feature names; only if ``names`` is true.
    """
    lv = _as_level(level)
    deltas = check_flag(deltas, "deltas")
    X = dict(
        _native.needle_features(
            lv.native, _as_trial(trial), _check_min_len(min_len), deltas=deltas
        )
    )
    if names:
        return X, dict(DELTA_FEATURE_NAMES if deltas else FEATURE_NAMES)
    return X


def _wrap_demos(native_demos) -> Demonstrations:
    return [(Level(lv), list(trials)) for lv, trials in native_demos]


def _parse_levels(levels: Optional[Iterable[int]]) -> Optional[List[int]]:
    if levels is None:
        return None
    return [check_int(v, "level", 0) for v in levels]


def load_demonstrations(
    data_dir: PathLike, levels: Optional[Iterable[int]] = None
) -> Demonstrations:
    """Reads the level and trial files of a data folder.

    Parameters
    ----------
    data_dir : path
        A folder of ``environment_<L>.txt`` and ``trial_<L>_<ms>.csv`` files.
    levels : iterable of int, optional
        Only these level numbers; all by default.

    Returns
    -------
    list of (Level, list of ndarray)
        Per level (in level order) the level and its trials as ``(n, 6)`` arrays.

    Raises
    ------
    ValueError
        When the folder holds no trial of the levels asked, or a file is malformed (naming
        the file and line).
    FileNotFoundError
        When the folder or a level file is missing.
    """
    return _wrap_demos(
        _native.needle_load_demonstrations(os.fspath(data_dir), _parse_levels(levels))
    )


def builtin_demonstrations(
    n_levels: int = _native.NEEDLE_BUILTIN_LEVELS,
    per_level: int = _native.NEEDLE_BUILTIN_TRIALS_PER_LEVEL,
    seed: int = 0,
) -> Demonstrations:
    """The built-in demonstrations: the scripted demonstrator on random training levels.

    Parameters
    ----------
    n_levels : int, default 40
        Random training levels (1 to 3 gates, 0 to 2 deep-tissue blobs, cycled).
    per_level : int, default 1
        Trials per level. The default is as many trials as the shared human data has,
        each on a level of its own, so that they cover many gate placements.
    seed : int, default 0
        Seed of the levels and the trials.

    Returns
    -------
    list of (Level, list of ndarray)
        As :func:`load_demonstrations`.
    """
    return _wrap_demos(
        _native.needle_builtin_demonstrations(
            check_int(n_levels, "n_levels", 1),
            check_int(per_level, "per_level", 1),
            check_int(seed, "seed", 0),
        )
    )


def _as_demos(demonstrations) -> List[Tuple[Any, List[np.ndarray]]]:
    out = []
    for i, item in enumerate(demonstrations):
        try:
            level, trials = item
        except (TypeError, ValueError) as e:
            raise ValueError("demonstrations must be (level, [trial, ...]) pairs") from e
        if isinstance(trials, np.ndarray) and trials.ndim == 2:
            trials = [trials]
        out.append(
            (
                _as_level(level).native,
                [_as_trial(t, f"demonstrations[{i}] trial {j}") for j, t in enumerate(trials)],
            )
        )
    return out


def training_steps(demonstrations, *, min_len: int = 2) -> Dict[str, int]:
    """Training steps per action in ``demonstrations`` (``(level, [trial, ...])`` pairs)."""
    counts = {a: 0 for a in ACTIONS}
    for level, trials in _as_demos(demonstrations):
        lv = Level(level)
        for t in trials:
            for a, X in features(lv, t, min_len=min_len).items():
                counts[a] += X.shape[0]
    return counts


def learn(
    data_dir: Optional[PathLike] = None,
    *,
    demonstrations=None,
    builtin: bool = False,
    levels: Optional[Iterable[int]] = None,
    n_components: Union[int, str, None] = 3,
    seed: int = 0,
    builtin_levels: int = _native.NEEDLE_BUILTIN_LEVELS,
    per_level: int = _native.NEEDLE_BUILTIN_TRIALS_PER_LEVEL,
    n_init: int = 3,
    reg_covar: float = 1e-5,
    min_len: int = 2,
    deltas: bool = False,
) -> SkillLibrary:
    """Learns one skill model per action from demonstrations.

    Exactly one source is given: ``data_dir``, ``demonstrations`` or ``builtin=True``.

    Parameters
    ----------
    data_dir : path, optional
        A folder of level and trial files (see :func:`load_demonstrations`).
    demonstrations : iterable of (level, trials), optional
        Levels (:class:`Level` or paths) with their trials (arrays or paths).
    builtin : bool, default False
        Use :func:`builtin_demonstrations` (``builtin_levels`` levels, ``per_level``
        trials each, seeded by ``seed``).
    levels : iterable of int, optional
        With ``data_dir``: only these level numbers.
    n_components : int, "bic" or None, default 3
        Mixture components per skill; ``"bic"`` (or ``None``) picks k in 1..3 by BIC.
    seed : int, default 0
        Seed of EM's initialisation (and of the built-in data).
    builtin_levels, per_level : int, default 40 and 1
        Size of the built-in data.
    n_init : int, default 3
        EM restarts.
    reg_covar : float, default 1e-5
        Covariance floor in standardised units.
    min_len : int, default 2
        Minimum segment length.
    deltas : bool, default False
        Also learn the change of each state variable over a tick (the paper's "change in
        the above variables": :data:`DELTA_FEATURE_NAMES`). The planner computes whichever
        feature set a library was learned with. Off by default: see the README's ablation.

    Returns
    -------
    SkillLibrary
        The skills APPROACH, PASS, CONNECT, EXIT and DONE.

    Raises
    ------
    ValueError
        When an action has no training step (naming it), or a file is malformed.
    """
    given = sum([data_dir is not None, demonstrations is not None, bool(builtin)])
    if given != 1:
        raise ValueError("give exactly one of data_dir, demonstrations or builtin=True")
    seed = check_int(seed, "seed", 0)
    if isinstance(n_components, str):
        if n_components.lower() != "bic":
            raise ValueError(f"n_components must be an int >= 1 or 'bic', got {n_components!r}")
        k = None
    elif n_components is None:
        k = None
    else:
        k = check_int(n_components, "n_components", 1)
    if builtin:
        demos = builtin_demonstrations(builtin_levels, per_level, seed)
    elif data_dir is not None:
        demos = load_demonstrations(data_dir, levels)
    else:
        demos = demonstrations
    native = _native.needle_learn(
        _as_demos(demos),
        n_components=k,
        n_init=check_int(n_init, "n_init", 1),
        reg_covar=float(reg_covar),
        min_len=_check_min_len(min_len),
        seed=seed,
        deltas=check_flag(deltas, "deltas"),
    )
    return SkillLibrary._wrap(native)


def _as_skills(skills) -> SkillLibrary:
    if isinstance(skills, SkillLibrary):
        return skills
    if isinstance(skills, (str, os.PathLike)):
        return SkillLibrary.load(skills)
    raise TypeError(f"skills must be a SkillLibrary or a path, got {type(skills).__name__}")


def _as_start(level: Level, start) -> Tuple[float, float, float]:
    if start is None:
        return tuple(level.start)  # type: ignore[return-value]
    if isinstance(start, str):
        if start == "random":
            return random_start(level.width, level.height)
        raise ValueError(f"start must be (x, y, w), a trial, 'random' or None, got {start!r}")
    a = as_float_array(start, "start", (1, 2), finite=False)
    if a.ndim == 2:
        a = _as_rows(a, "start")
        if a.shape[0] == 0:
            raise ValueError("start: the trial has no rows")
        a = a[0, 1:4]
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"start must be 3 finite numbers (x, y, w), got {start!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


def check_skills(skills, n_gates: int) -> bool:
    """Raises ``ValueError`` naming the first action a level with ``n_gates`` gates needs
    that ``skills`` lacks (or has with other feature names than this build's, or with
    deltas where the others have none). Returns whether the skills have the deltas."""
    return _native.needle_check_library(
        _as_skills(skills)._native, check_int(n_gates, "n_gates", 0)
    )


#: What a sample whose tip touches a gate's bar is (``bar_contact=``): ``reject`` (a
#: collision, as deep tissue; our default) or ``score`` (an outcome, "gates broken", as the
#: paper scores it).
BAR_CONTACT: Tuple[str, ...] = ("reject", "score")

#: How a plan repairs a missed gate within its ``gate_retries`` (``repair=``): ``backtrack``
#: (the default: the PASS planned again with the CONNECT before it, then one lap) or
#: ``in-place`` (the repair before: first the PASS alone from the same state, then with the
#: CONNECT, then up to ``gate_retries`` laps).
REPAIR: Tuple[str, ...] = ("backtrack", "in-place")


#: Where the search of an APPROACH or CONNECT starts (``search_start=``): ``straight`` (the
#: default: straight ahead at 9 px a tick, hand-made) or ``aimed`` (on the two arcs to where
#: the next skill, a PASS, expects to begin: its model's mean at its first tick, learned).
SEARCH_START: Tuple[str, ...] = ("straight", "aimed")


def _check_rules(**given: str) -> None:
    """Raises ``ValueError`` naming the first planner rule (``repair="..."`` and the like)
    whose value is not one of its choices."""
    choices = {"bar_contact": BAR_CONTACT, "repair": REPAIR, "search_start": SEARCH_START}
    for name, value in given.items():
        if value not in choices[name]:
            raise ValueError(f"{name} must be one of {', '.join(choices[name])}, got {value!r}")


def plan(
    level: Union[Level, PathLike],
    skills,
    method: str = "full",
    seed: int = 0,
    start=None,
    mcap: Optional[PathLike] = None,
    bar_contact: str = "reject",
    retries: Optional[int] = None,
    gate_retries: Optional[int] = None,
    repair: str = "backtrack",
    search_start: str = "straight",
    prefer_entered: bool = True,
) -> Dict[str, Any]:
    """Plans a level with learned skills and plays the plan in the simulator.

    Parameters
    ----------
    level : Level or path
        The level.
    skills : SkillLibrary or path
        Skills with every action the level's chain needs (see :func:`learn`).
    method : {"full", "no-goals", "naive"}, default "full"
        CEM with the next action's model as goal term, CEM without it, or the naive
        one-step baseline.
    seed : int, default 0
        Seed of the plan; the same seed gives the same plan on any thread count.
    start : (x, y, w), array of shape (n, 6), "random" or None
        The needle's start (screen pixels, y down): given, the first row of a trial of
        this level, :func:`random_start` (what random levels are made for), or the
        level's own start (``None``).
    mcap : path, optional
        Also write the plan as an MCAP log (:mod:`skillplan.record`): the trajectory with
        its action labels and the planner's trace (per action and iteration the cost,
        mean and rejections, and every sample). Logging does not change the plan.
    bar_contact : {"reject", "score"}, default "reject"
        What a sample whose tip touches a gate's bar is: rejected as a collision (ours, so
        a plan never breaks a gate), or kept and scored as the paper scores it ("gates
        broken"): :data:`BAR_CONTACT`.
    retries : int, optional
        Plans of the level tried again with fresh streams when an action cannot be planned
        or the played plan misses a gate (default 1; the best play is kept). 0 plans once,
        as the paper does.
    gate_retries : int, optional
        Within one plan, a PASS that did not enter its gate, or an EXIT short of the edge,
        is planned again up to twice this many times, each search wider (default 3), as
        ``repair`` says. 0 is the paper's greedy chain.
    repair : {"backtrack", "in-place"}, default "backtrack"
        How: together with the action before it, then one lap heading for a gate still
        missed from where the play stands (``backtrack``); or first alone from the same
        state, then with the action before it, then up to ``gate_retries`` laps
        (``in-place``, the repair before): :data:`REPAIR`.
    search_start : {"straight", "aimed"}, default "straight"
        Where the search of an APPROACH or CONNECT starts: straight ahead (hand-made), or
        on the two arcs to where the PASS model expects to begin (learned):
        :data:`SEARCH_START`.
    prefer_entered : bool, default True
        A PASS plays the likeliest of its samples that entered the gate, when any did,
        rather than the likeliest of all (``False``, the paper's choice); the search
        itself is the same. A departure from the paper that gives the planner the PASS
        predicate (the README's "Longer chains" measures both).

    Returns
    -------
    dict
        ``outcome`` (dict of :data:`~skillplan.needle.OUTCOME_FIELDS`), ``trial`` (the
        played commands, ``(n, 6)`` rows in the game's trial format), ``labels`` (the
        action of every row), ``actions`` (per action ``name``, ``start_tick``, ``ticks``,
        ``costs`` (CEM cost per iteration, empty for naive), ``rejected`` (samples by
        reason)), ``failure`` (why planning stopped early, or ``None``), ``attempts``,
        ``tries`` (the planner's work over every plan tried: ``planned``, the actions
        planned and played, repairs included; ``pass_tried`` and ``pass_entered``, per
        search retry of a PASS (0 a gate's first try; a lap's PASS goes on counting from
        the lap before), how many were played and how many entered their gate),
        ``method``, ``seed``, ``bar_contact``, ``repair``, ``search_start``,
        ``prefer_entered`` and ``seconds``.

    Raises
    ------
    ValueError
        For an unknown method, skills missing an action, or a level the chain cannot be
        built for (no gate).
    """
    lv = _as_level(level)
    lib = _as_skills(skills)
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    seed = check_int(seed, "seed", 0)
    s = _as_start(lv, start)
    _check_rules(bar_contact=bar_contact, repair=repair, search_start=search_start)
    prefer_entered = check_flag(prefer_entered, "prefer_entered")
    t0 = time.perf_counter()
    r = _native.needle_plan(
        lv.native, lib._native, s, method=method, seed=seed,
        mcap=None if mcap is None else os.fspath(mcap), bar_contact=bar_contact,
        retries=None if retries is None else check_int(retries, "retries", 0),
        gate_retries=None if gate_retries is None else check_int(gate_retries, "gate_retries", 0),
        repair=repair, search_start=search_start, prefer_entered=prefer_entered,
    )  # fmt: skip
    seconds = time.perf_counter() - t0
    o = r["outcome"]
    return {
        "outcome": {k: o[k] for k in OUTCOME_FIELDS},
        "trial": r["trial"],
        "labels": list(r["labels"]),
        "actions": [
            {
                "name": a["action"],
                "start_tick": a["start_tick"],
                "ticks": a["ticks"],
                "costs": list(a["costs"]),
                "rejected": dict(a["rejected"]),
            }
            for a in r["actions"]
        ],
        "failure": r["failure"],
        "attempts": r["attempts"],
        "tries": {
            "planned": r["tries"]["planned"],
            "pass_tried": list(r["tries"]["pass_tried"]),
            "pass_entered": list(r["tries"]["pass_entered"]),
        },
        "method": method,
        "seed": seed,
        "bar_contact": bar_contact,
        "repair": repair,
        "search_start": search_start,
        "prefer_entered": prefer_entered,
        "seconds": seconds,
    }


def plot_costs(result: Dict[str, Any], path: Optional[PathLike] = None, *, title=None):
    """Draws the CEM cost per iteration of each action of a :func:`plan` result.

    One line per action (labelled by name and position in the chain), the planner's cost
    ``J_t`` per iteration on a symmetric log scale. Saved to ``path``
    (PNG or SVG) if given. Returns the matplotlib ``Figure``; needs matplotlib.
    """
    Figure, FigureCanvasAgg = _import_matplotlib()
    fig = Figure(figsize=(6.0, 4.0), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for i, a in enumerate(result["actions"]):
        c = a["costs"]
        if len(c):
            ax.plot(np.arange(1, len(c) + 1), c, marker="o", ms=3, label=f"{i + 1}. {a['name']}")
    ax.set_xlabel("CEM iteration")
    ax.set_ylabel("cost J_t")
    ax.set_yscale("symlog", linthresh=1.0)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(os.fspath(path))
    return fig


def _totals(levels: List[Dict[str, Any]]) -> Dict[str, Any]:
    n = len(levels)
    return {
        "gates_entered": sum(r["gates_entered"] for r in levels),
        "gates_cleared": sum(r["gates_cleared"] for r in levels),
        "gates_broken": sum(r["gates_broken"] for r in levels),
        "levels_finished": sum(bool(r["finished"]) for r in levels),
        "deep_tissue": sum(bool(r["deep_tissue"]) for r in levels),
        "mean_score": (sum(r["score"] for r in levels) / n) if n else 0.0,
    }


def table(
    skills=None,
    n_levels: int = 10,
    n_obstacles: int = 2,
    seed: int = 0,
    methods: Sequence[str] = METHODS,
    progress: bool = False,
    *,
    plots: Optional[PathLike] = None,
    skills_source: Optional[str] = None,
    mcap: Optional[PathLike] = None,
    bar_contact: str = "reject",
    solvable_by_demo: bool = False,
    retries: Optional[int] = None,
    gate_retries: Optional[int] = None,
    repair: str = "backtrack",
    search_start: str = "straight",
    prefer_entered: bool = True,
) -> Dict[str, Any]:
    """The paper's Table I: every method on random 2-gate levels.

    Level ``i`` is ``random_level(seed + i, 2, n_obstacles)``, planned from
    :func:`random_start` by each method with plan seed ``seed + i``.

    Parameters
    ----------
    skills : SkillLibrary or path, optional
        The skills; by default learned from the built-in demonstrations
        (``learn(builtin=True)``), so no shared data is needed.
    n_levels : int, default 10
        Number of random levels.
    n_obstacles : int, default 2
        Deep-tissue blobs per level.
    seed : int, default 0
        Seed of the first level.
    methods : sequence of str, default ("full", "no-goals", "naive")
        The methods to run, in order.
    progress : bool, default False
        Show a tqdm progress bar on stderr.
    plots : path, optional
        Folder for pictures: ``level_<seed>_<method>.png`` (the path coloured by action)
        for every level and method, ``costs_<seed>_<method>.png`` (cost per CEM iteration,
        one line per action) for the CEM methods. Needs matplotlib.
    mcap : path, optional
        Folder for MCAP logs: ``level_<seed>_<method>.mcap`` for every level and method
        (see :func:`plan`).
    skills_source : str, optional
        How to name the skills in the result (default: the path, or ``"builtin"``).
    bar_contact : {"reject", "score"}, default "reject"
        The protocol (:func:`plan`): bar contact rejected (ours) or scored (the paper's).
    retries : int, optional
        Re-plans of a level (:func:`plan`; default 1, 0 plans once as the paper).
    gate_retries : int, optional
        Re-plans of a missed gate within a plan (:func:`plan`; default 3, 0 as the paper).
    repair : {"backtrack", "in-place"}, default "backtrack"
        How a missed gate is planned again (:func:`plan`).
    search_start : {"straight", "aimed"}, default "straight"
        Where an APPROACH's or CONNECT's search starts (:func:`plan`).
    prefer_entered : bool, default True
        A PASS plays the likeliest sample that entered its gate, when any did (:func:`plan`).
    solvable_by_demo : bool, default False
        Keep only levels the scripted demonstrator solves (the old filter) instead of the
        placement rule (:func:`random_level`).

    Returns
    -------
    dict
        Per method the totals :data:`TABLE_FIELDS`, ``"seconds"`` and ``"levels"`` (per
        level ``seed``, the outcome fields, ``failure``, ``attempts``, ``seconds``); also
        ``"seeds"``, ``"skills"`` (the source), ``"n_obstacles"`` and ``"seconds"``.
    """
    n_levels = check_int(n_levels, "n_levels", 1)
    n_obstacles = check_int(n_obstacles, "n_obstacles", 0)
    seed = check_int(seed, "seed", 0)
    methods = list(methods)
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}; the methods are {', '.join(METHODS)}")
    if not methods or len(set(methods)) != len(methods):
        raise ValueError(f"methods must be distinct names among {', '.join(METHODS)}")
    _check_rules(bar_contact=bar_contact, repair=repair, search_start=search_start)
    prefer_entered = check_flag(prefer_entered, "prefer_entered")
    t_start = time.perf_counter()
    if skills is None:
        lib = learn(builtin=True)
        source = skills_source or "builtin"
    else:
        lib = _as_skills(skills)
        source = skills_source or (
            os.fspath(skills) if isinstance(skills, (str, os.PathLike)) else "SkillLibrary"
        )
    if plots is not None:
        os.makedirs(os.fspath(plots), exist_ok=True)
    if mcap is not None:
        os.makedirs(os.fspath(mcap), exist_ok=True)
    seeds = [seed + i for i in range(n_levels)]
    per: Dict[str, List[Dict[str, Any]]] = {m: [] for m in methods}
    secs = {m: 0.0 for m in methods}
    bar = progress_bar(n_levels * len(methods), progress, "plan")
    try:
        for s in seeds:
            lv = random_level(s, 2, n_obstacles, solvable_by_demo=solvable_by_demo)
            start = random_start(lv.width, lv.height)
            for m in methods:
                if bar is not None:
                    bar.set_description(f"level {s} {m}")
                log = None if mcap is None else os.path.join(os.fspath(mcap), f"level_{s}_{m}.mcap")
                r = plan(
                    lv, lib, method=m, seed=s, start=start, mcap=log, bar_contact=bar_contact,
                    retries=retries, gate_retries=gate_retries, repair=repair,
                    search_start=search_start, prefer_entered=prefer_entered,
                )  # fmt: skip
                secs[m] += r["seconds"]
                rec = {"seed": s, **r["outcome"]}
                rec.update(failure=r["failure"], attempts=r["attempts"], seconds=r["seconds"])
                per[m].append(rec)
                if plots is not None:
                    base = os.path.join(os.fspath(plots), f"{{}}_{s}_{m}.png")
                    o = r["outcome"]
                    render(
                        lv,
                        [r["trial"]],
                        labels=[r["labels"]],
                        path=base.format("level"),
                        title=(
                            f"level {s}, {m}: cleared {o['gates_cleared']}, broken "
                            f"{o['gates_broken']}, {'finished' if o['finished'] else 'not finished'}"
                        ),
                    )
                    if m != "naive":
                        plot_costs(r, base.format("costs"), title=f"level {s}, {m}: CEM cost")
                if bar is not None:
                    bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    out: Dict[str, Any] = {}
    for m in methods:
        out[m] = {**_totals(per[m]), "seconds": secs[m], "levels": per[m]}
    out["seeds"] = seeds
    out["skills"] = source
    out["n_obstacles"] = n_obstacles
    out["bar_contact"] = bar_contact
    out["repair"] = repair
    out["search_start"] = search_start
    out["prefer_entered"] = prefer_entered
    out["solvable_by_demo"] = bool(solvable_by_demo)
    out["seconds"] = time.perf_counter() - t_start
    return out
