"""The ``skillplan`` command line (``python -m skillplan`` too).

Commands (see the design notes; their JSON is a contract)::

    skillplan needle replay LEVEL TRIAL... [--json]
    skillplan needle show LEVEL [TRIAL...] -o OUT.png
    skillplan needle learn DATA_DIR|builtin [--levels 0-11] [-k 3|bic] [--seed N] -o SKILLS.json
    skillplan needle plan LEVEL --skills SKILLS.json [--method full|no-goals|naive] [--seed N]
                          [--random-start] [--json] [--trial OUT.csv] [--png OUT.png]
                          [--mcap OUT.mcap]
    skillplan needle table [--skills SKILLS.json | --data DATA_DIR] [--levels 10]
                           [--obstacles 2] [--seed N] [--methods ...] [--json] [--plots DIR]
    skillplan arm run TASK [--demos DIR] [--trials N] [--seed N] [--beta B] [--samples N]
                      [--broad] [--no-effects] [--retries N] [--open-loop] [--json]
                      [--plots DIR] [--mcap DIR]
    skillplan arm assembly [OPTIONS]      the same as: skillplan arm run assembly [OPTIONS]
    skillplan arm workshop [OPTIONS]      the same as: skillplan arm run workshop [OPTIONS]
    skillplan record convert IN OUT [--level LEVEL_FILE]     trial CSV <-> MCAP
    skillplan record arm-demos TASK OUT_DIR [-n N] [--seed N]

``LEVEL`` is a level file or ``random:SEED[:OBSTACLES[:GATES]]`` (a generated level, planned
from the random start).

Bad input (a malformed or missing file) exits with status 2 and one line on stderr,
``skillplan: <message>``, naming the file and line; never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Dict, List, Optional, Sequence

from . import __version__, _native
from ._text import markdown_table, parse_levels  # noqa: F401 (parse_levels: public here)

__all__ = ["build_parser", "main"]

#: Exit status for bad input (as argparse's own usage errors).
EXIT_BAD_INPUT = 2
#: Exit status when an optional dependency is missing.
EXIT_MISSING_DEPENDENCY = 3


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``skillplan`` command."""
    parser = argparse.ArgumentParser(
        prog="skillplan",
        description="Learning-from-demonstration planning with skill models.",
    )
    parser.add_argument("--version", action="version", version=f"skillplan {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")

    needle = commands.add_parser(
        "needle", help="the Needle Master game", description="The Needle Master game."
    )
    needle.set_defaults(func=lambda args: _help(needle))
    sub = needle.add_subparsers(dest="needle_command", metavar="COMMAND")

    rp = sub.add_parser(
        "replay",
        help="replay trials in the simulator",
        description=(
            "Replay trials in the simulator: per trial, the steps, the largest deviation "
            "from the file's states (px) and the outcome."
        ),
    )
    rp.add_argument("level", metavar="LEVEL", help="level file (environment_<L>.txt), or random:SEED[:OBSTACLES[:GATES]]")
    rp.add_argument("trials", metavar="TRIAL", nargs="+", help="trial files (trial_<L>_<ms>.csv)")
    rp.add_argument("--json", action="store_true", help="print a JSON list, one object per trial")
    rp.set_defaults(func=_needle_replay)

    sh = sub.add_parser(
        "show",
        help="draw a level and trajectories",
        description="Draw a level and the tip paths of trials, as PNG or SVG (by extension).",
    )
    sh.add_argument("level", metavar="LEVEL", help="level file (environment_<L>.txt), or random:SEED[:OBSTACLES[:GATES]]")
    sh.add_argument("trials", metavar="TRIAL", nargs="*", help="trial files to draw")
    sh.add_argument("-o", "--output", metavar="OUT", required=True, help="OUT.png or OUT.svg")
    sh.set_defaults(func=_needle_show)

    ln = sub.add_parser(
        "learn",
        help="learn one skill per action from trials",
        description=(
            "Learn one skill model per action (APPROACH, PASS, CONNECT, EXIT, DONE) from the "
            "trial files of DATA_DIR, or from the scripted demonstrator's built-in data when "
            "DATA_DIR is the word 'builtin'."
        ),
    )
    ln.add_argument(
        "data_dir", metavar="DATA_DIR",
        help="folder of environment_<L>.txt and trial_<L>_<ms>.csv (and/or .mcap logs), or 'builtin'",
    )  # fmt: skip
    ln.add_argument(
        "--levels", metavar="LIST", default=None,
        help="level numbers to learn from, e.g. 0-11 or 0,2,5-7 (default: all; ignored for builtin)",
    )  # fmt: skip
    ln.add_argument(
        "-k", "--components", metavar="K|bic", default="3",
        help="mixture components per skill, or 'bic' to pick 1..3 by BIC (default 3)",
    )  # fmt: skip
    ln.add_argument("--seed", type=_nonneg_int, default=0, help="seed of EM (and of builtin data)")
    ln.add_argument(
        "--builtin-levels", type=_pos_int, default=_native.NEEDLE_BUILTIN_LEVELS, metavar="N",
        help=f"random training levels of the built-in data (default {_native.NEEDLE_BUILTIN_LEVELS})",
    )  # fmt: skip
    ln.add_argument(
        "--builtin-trials", type=_pos_int, default=_native.NEEDLE_BUILTIN_TRIALS_PER_LEVEL, metavar="N",
        help=f"demonstrations per built-in level (default {_native.NEEDLE_BUILTIN_TRIALS_PER_LEVEL})",
    )  # fmt: skip
    ln.add_argument(
        "--deltas", action="store_true",
        help="also learn the change of each state variable over a tick (the paper's "
        "'change in the above variables'; off by default, see the README's ablation)",
    )  # fmt: skip
    ln.add_argument("-o", "--output", metavar="SKILLS.json", required=True, help="skill library to write")
    ln.set_defaults(func=_needle_learn)

    pl = sub.add_parser(
        "plan",
        help="plan a level with learned skills",
        description=(
            "Plan a level with learned skills and play the plan in the simulator: the outcome, "
            "per action its ticks, CEM costs and rejections."
        ),
    )
    pl.add_argument("level", metavar="LEVEL", help="level file, or random:SEED[:OBSTACLES[:GATES]]")
    pl.add_argument("--skills", metavar="SKILLS.json", required=True, help="skill library")
    pl.add_argument("--method", choices=_METHODS, default="full", help="planner (default full)")
    pl.add_argument("--seed", type=_nonneg_int, default=0, help="plan seed (default 0)")
    pl.add_argument(
        "--random-start", action="store_true",
        help="start from the random levels' start state (always so for random: levels)",
    )  # fmt: skip
    pl.add_argument("--json", action="store_true", help="print the result as JSON")
    pl.add_argument("--trial", metavar="OUT.csv", help="write the played commands as a trial file")
    pl.add_argument("--png", metavar="OUT.png", help="draw the level and the path coloured by action")
    pl.add_argument(
        "--mcap", metavar="OUT.mcap",
        help="write the plan and the planner's trace (every sample) as an MCAP log",
    )  # fmt: skip
    pl.add_argument(
        "--bar-contact", choices=("reject", "score"), default="reject",
        help=(
            "a sample whose tip touches a gate's bar: rejected as a collision (default, "
            "ours) or kept and scored as a broken gate (the paper's protocol)"
        ),
    )  # fmt: skip
    _retries_options(pl)
    pl.set_defaults(func=_needle_plan)

    tb = sub.add_parser(
        "table",
        help="the paper's Table I on random levels",
        description=(
            "The paper's experiment: random 2-gate levels (level i has seed SEED + i), each "
            "planned by every method; prints a table shaped like Table I."
        ),
    )
    src = tb.add_mutually_exclusive_group()
    src.add_argument("--skills", metavar="SKILLS.json", help="skill library (default: learn from built-in data)")
    src.add_argument("--data", metavar="DATA_DIR", help="learn the skills from this folder's trials")
    tb.add_argument(
        "--data-levels", metavar="LIST", default=None,
        help="with --data: level numbers to learn from (default: all)",
    )  # fmt: skip
    tb.add_argument("--levels", type=_pos_int, default=10, metavar="N", help="random levels (default 10)")
    tb.add_argument("--obstacles", type=_nonneg_int, default=2, metavar="N", help="deep-tissue blobs per level (default 2)")
    tb.add_argument("--seed", type=_nonneg_int, default=0, help="seed of the first level (default 0)")
    tb.add_argument(
        "--methods", type=_method_list, default=list(_METHODS), metavar="LIST",
        help="comma-separated methods (default full,no-goals,naive)",
    )  # fmt: skip
    tb.add_argument("--json", action="store_true", help="print the result as JSON")
    tb.add_argument("--plots", metavar="DIR", help="write a picture per level and method, and cost curves")
    tb.add_argument(
        "--mcap", metavar="DIR",
        help="write an MCAP log per level and method (level_<seed>_<method>.mcap) to DIR",
    )  # fmt: skip
    tb.add_argument(
        "--bar-contact", choices=("reject", "score"), default="reject",
        help=(
            "a sample whose tip touches a gate's bar: rejected as a collision (default, "
            "ours) or kept and scored as a broken gate (the paper's protocol)"
        ),
    )  # fmt: skip
    tb.add_argument(
        "--solvable-by-demo", action="store_true",
        help="keep only random levels the scripted demonstrator solves (the old filter)",
    )  # fmt: skip
    _retries_options(tb)
    tb.set_defaults(func=_needle_table)

    arm = commands.add_parser(
        "arm",
        help="the arm tasks: trials of a task spec (assembly, workshop or yours)",
        description=(
            "The arm tasks from their spec: learn the skills from demonstrations, then plan "
            "and run trials on novel scenes in rapier. 'arm assembly ...' and 'arm workshop "
            "...' are the same as 'arm run assembly ...' and 'arm run workshop ...'."
        ),
    )
    arm.set_defaults(func=lambda args: _help(arm))
    arm_sub = arm.add_subparsers(dest="arm_command", metavar="COMMAND")
    ar = arm_sub.add_parser(
        "run",
        help="trials of a task from its spec file (or a shipped task), run in rapier",
        description=(
            "Trials of TASK (a task spec, TOML or JSON, or a shipped task: assembly, "
            "workshop): the skills learned from the demonstrations, then each trial's skills "
            "planned one after the other and run in rapier, each from where the physics left "
            "the previous one (trial i has seed SEED + i)."
        ),
    )
    ar.add_argument("task", metavar="TASK", help="a task spec file, or assembly / workshop")
    _arm_run_options(ar)
    for task, what in (
        ("assembly", "link onto node with the WAM"),
        ("workshop", "sander over the vise with the UR5"),
    ):
        tp = arm_sub.add_parser(
            task,
            help=f"the shipped {task} task ({what}): 'arm run {task}'",
            description=(
                f"The shipped {task} task ({what}): the same as 'skillplan arm run {task}' "
                "with the same options. Skills learned from the demonstrations (default: 4 "
                "scripted ones, seed 11), then N trials on novel scenes, each skill planned "
                "and run in rapier from where the physics left the previous one (trial i "
                "has seed SEED + i)."
            ),
        )
        _arm_run_options(tp)
        tp.set_defaults(task=task)

    record = commands.add_parser(
        "record",
        help="MCAP logs: convert trials, save demonstrations",
        description="MCAP logs with ROS 2 messages (Foxglove, ros2 bag).",
    )
    record.set_defaults(func=lambda args: _help(record))
    record_sub = record.add_subparsers(dest="record_command", metavar="COMMAND")
    cv = record_sub.add_parser(
        "convert",
        help="trial CSV <-> MCAP",
        description=(
            "Convert a trial between the game's CSV and MCAP, by the extensions: .csv -> "
            ".mcap needs --level (the trial's level file); .mcap -> .csv writes the rows bit "
            "for bit and, with --level, the level stored in the log to that file."
        ),
    )
    cv.add_argument("input", metavar="IN", help="trial_<L>_<ms>.csv or .mcap")
    cv.add_argument("output", metavar="OUT", help=".mcap or .csv")
    cv.add_argument("--level", metavar="LEVEL_FILE", help="the level file (read for .csv -> .mcap, written for .mcap -> .csv)")
    cv.set_defaults(func=_record_convert)
    ad = record_sub.add_parser(
        "arm-demos",
        help="save a shipped arm task's scripted demonstrations as MCAP recordings",
        description=(
            "The scripted demonstrations of a shipped arm task (skillplan.arm.demonstrations), "
            "each written as a ROS 2 MCAP recording (Recording.to_mcap: /joint_states, "
            "objects on /tf, /gripper/command) to OUT_DIR/<task>_<seed>_<i>.mcap; "
            "'skillplan arm run TASK --demos OUT_DIR' learns from them. The defaults are "
            "the demonstrations 'arm run' uses without --demos."
        ),
    )
    from .arm import BUILTIN_DEMONSTRATIONS as demos

    ad.add_argument("task", choices=("assembly", "workshop"), metavar="TASK", help="assembly or workshop")
    ad.add_argument("output", metavar="OUT_DIR", help="folder to write")
    ad.add_argument(
        "-n", type=_pos_int, default=demos[0], metavar="N",
        help=f"demonstrations (default {demos[0]})",
    )  # fmt: skip
    ad.add_argument(
        "--seed", type=_nonneg_int, default=demos[1],
        help=f"seed of the demonstrations (default {demos[1]})",
    )  # fmt: skip
    ad.set_defaults(func=_record_arm_demos)

    from . import _cli_sweep

    _cli_sweep.add_parser(commands, _pos_int)
    return parser


def _record_convert(args: argparse.Namespace) -> int:
    import warnings

    from . import record

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = record.convert(args.input, args.output, level=args.level)
    for w in caught:
        print(f"skillplan: warning: {w.message}", file=sys.stderr)
    print(f"wrote {args.output} ({r['steps']} steps)")
    if args.level and args.input.lower().endswith(".mcap"):
        print(f"wrote level {args.level}")
    return 0


def _record_arm_demos(args: argparse.Namespace) -> int:
    import os

    from . import arm

    recordings = arm.demonstrations(arm.Task.builtin(args.task), n=args.n, seed=args.seed)
    os.makedirs(args.output, exist_ok=True)
    for i, rec in enumerate(recordings):
        p = os.path.join(args.output, f"{args.task}_{args.seed}_{i}.mcap")
        rec.to_mcap(p)
        print(f"wrote {p} ({len(rec)} steps)")
    return 0


_METHODS = ("full", "no-goals", "naive")


def _int_at_least(lo: int):
    """An argparse type: an int >= ``lo``, else the error saying so."""

    def parse(s: str) -> int:
        try:
            v = int(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an int >= {lo}, got {s!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"expected an int >= {lo}, got {s!r}")
        return v

    return parse


_nonneg_int = _int_at_least(0)
_pos_int = _int_at_least(1)


def _nonneg_float(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {s!r}") from None
    if not (v >= 0.0 and v != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {s!r}")
    return v


def _method_list(s: str) -> List[str]:
    out = [m.strip() for m in s.split(",") if m.strip()]
    bad = [m for m in out if m not in _METHODS]
    if bad or not out or len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(
            f"expected distinct methods among {', '.join(_METHODS)}, got {s!r}"
        )
    return out


def _level_arg(text: str):
    """``(Level, is_random)`` for a level file or ``random:SEED[:OBSTACLES[:GATES]]``."""
    from . import needle

    if text.startswith("random:"):
        parts = text.split(":")[1:]
        try:
            if not 1 <= len(parts) <= 3:
                raise ValueError
            nums = [int(p) for p in parts]
            if any(v < 0 for v in nums):
                raise ValueError
        except ValueError:
            raise ValueError(
                f"{text}: a random level is random:SEED[:OBSTACLES[:GATES]] with ints >= 0"
            ) from None
        seed, obstacles, gates = (nums + [0, 2][len(nums) - 1 :])[:3]
        return needle.random_level(seed, n_gates=gates, n_obstacles=obstacles), True
    return needle.load_level(text), False


def _load_skills(path: str, n_gates: Optional[int] = None):
    """The library at ``path``, checked for a level with ``n_gates`` gates; errors name it."""
    from . import needle
    from ._skill import SkillLibrary

    lib = SkillLibrary.load(path)
    if n_gates is not None:
        try:
            needle.check_skills(lib, n_gates)
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None
    return lib


def _retries_options(p: argparse.ArgumentParser) -> None:
    """The re-plan and search switches of `needle plan` and `needle table`."""
    p.add_argument(
        "--retries", type=_nonneg_int, default=None, metavar="N",
        help="plan the level again up to N times when an action cannot be planned or the "
        "play misses a gate (default 1, the best play kept; 0 plans once, as the paper)",
    )  # fmt: skip
    p.add_argument(
        "--gate-retries", type=_nonneg_int, default=None, metavar="N",
        help="within a plan, re-plan a PASS that missed its gate (or an EXIT short of the "
        "edge) up to 2N times, as --repair says (default 3; 0 is the paper's greedy chain)",
    )  # fmt: skip
    # Each rule's first choice is its default.
    rules = (
        ("--repair", ("backtrack", "in-place"),
         "how: with the action before it, then one lap heading back to a gate still missed "
         "(backtrack, the default); or first alone from the same state, then with the "
         "action before it, then up to N laps (in-place, the repair before)"),
        ("--search-start", ("straight", "aimed"),
         "where an APPROACH's or CONNECT's search starts: straight ahead (the default, "
         "hand-made) or on the two arcs to where the PASS skill expects to begin (aimed, "
         "learned)"),
    )  # fmt: skip
    for flag, choices, text in rules:
        p.add_argument(flag, choices=choices, default=choices[0], help=text)
    p.add_argument(
        "--prefer-entered", action=argparse.BooleanOptionalAction, default=True,
        help="a PASS plays the likeliest of its samples that entered the gate, when any did "
        "(the default); --no-prefer-entered plays the likeliest of all, as the paper",
    )  # fmt: skip


def _needle_learn(args: argparse.Namespace) -> int:
    from . import needle

    k = args.components
    if k.lower() == "bic":
        n_components: Any = "bic"
    else:
        try:
            n_components = int(k)
        except ValueError:
            raise ValueError(f"-k: expected an int >= 1 or 'bic', got {k!r}") from None
        if n_components < 1:
            raise ValueError(f"-k: expected an int >= 1 or 'bic', got {k!r}")
    if args.data_dir == "builtin":
        demos = needle.builtin_demonstrations(args.builtin_levels, args.builtin_trials, args.seed)
        source = (
            f"built-in demonstrations ({args.builtin_levels} levels, "
            f"{args.builtin_trials} trial(s) each)"
        )
    else:
        levels = parse_levels(args.levels) if args.levels is not None else None
        demos = needle.load_demonstrations(args.data_dir, levels)
        source = f"{args.data_dir} ({len(demos)} levels)"
    lib = needle.learn(
        demonstrations=demos, n_components=n_components, seed=args.seed, deltas=args.deltas
    )
    lib.save(args.output)
    steps = needle.training_steps(demos)
    n_trials = sum(len(t) for _, t in demos)
    print(f"learned from {n_trials} trials of {source}")
    print(f"{'action':<9} {'steps':>6} {'k':>2}")
    for a in lib:
        print(f"{a:<9} {steps.get(a, 0):>6} {lib[a].gmm.n_components:>2}")
    print(f"wrote {args.output}")
    return 0


def _plan_json(args, level_name: str, r: Dict[str, Any]) -> Dict[str, Any]:
    out: Dict[str, Any] = dict(r["outcome"])
    out.update(
        method=r["method"],
        seed=r["seed"],
        level=level_name,
        actions=[
            {"name": a["name"], "ticks": a["ticks"], "costs": a["costs"], "rejected": a["rejected"]}
            for a in r["actions"]
        ],
        failure=r["failure"],
        attempts=r["attempts"],
        tries=r["tries"],
        seconds=r["seconds"],
    )
    return out


def _needle_plan(args: argparse.Namespace) -> int:
    from . import needle

    level, is_random = _level_arg(args.level)
    lib = _load_skills(args.skills, len(level.gates))
    start = "random" if (is_random or args.random_start) else None
    r = needle.plan(
        level, lib, method=args.method, seed=args.seed, start=start, mcap=args.mcap,
        bar_contact=args.bar_contact, retries=args.retries, gate_retries=args.gate_retries,
        repair=args.repair, search_start=args.search_start, prefer_entered=args.prefer_entered,
    )  # fmt: skip
    if args.trial:
        if len(r["trial"]) == 0:
            raise ValueError(f"{args.trial}: the plan played no tick; there is no trial to write")
        needle.save_trial(args.trial, r["trial"])
    if args.png:
        o = r["outcome"]
        needle.render(
            level,
            [r["trial"]],
            labels=[r["labels"]],
            path=args.png,
            title=(
                f"{args.level}, {args.method}: cleared {o['gates_cleared']}, "
                f"broken {o['gates_broken']}, {'finished' if o['finished'] else 'not finished'}"
            ),
        )
    if args.json:
        print(json.dumps(_plan_json(args, args.level, r), indent=2))
        return 0
    o = r["outcome"]
    print(
        f"{args.level} ({args.method}, seed {args.seed}): entered {o['gates_entered']}, "
        f"cleared {o['gates_cleared']}, broken {o['gates_broken']}, "
        f"{'finished' if o['finished'] else 'not finished'}, "
        f"deep tissue {'yes' if o['deep_tissue'] else 'no'}, damage {o['damage']:.2f}, "
        f"score {o['score']:.1f}"
    )
    for a in r["actions"]:
        cost = f"cost {a['costs'][-1]:.2f}" if a["costs"] else "no CEM"
        rej = sum(a["rejected"].values())
        print(f"  {a['name']:<9} {a['ticks']:>4} ticks  {cost}  rejected {rej}")
    if r["failure"]:
        print(f"  failure: {r['failure']}")
    # The repairs' work: every action planned, against the ones the play kept.
    print(
        f"  {r['attempts']} attempt(s), {r['tries']['planned']} actions planned "
        f"for {len(r['actions'])} played, {r['seconds']:.2f} s"
    )
    for what, p in (("trial", args.trial), ("picture", args.png), ("log", args.mcap)):
        if p:
            print(f"wrote {what} {p}")
    return 0


_TABLE_HEAD = ("method", "gates entered", "gates cleared", "gates broken", "levels finished",
               "deep-tissue hits", "mean score")  # fmt: skip
_METHOD_TITLE = {"naive": "Naive", "no-goals": "No Goals", "full": "Full"}


def format_table(result: Dict[str, Any]) -> str:
    """The text table of a :func:`skillplan.needle.table` result, shaped like Table I."""
    methods = [m for m in ("naive", "no-goals", "full") if m in result]
    rows = [
        (
            _METHOD_TITLE[m],
            str(result[m]["gates_entered"]),
            str(result[m]["gates_cleared"]),
            str(result[m]["gates_broken"]),
            str(result[m]["levels_finished"]),
            str(result[m]["deep_tissue"]),
            f"{result[m]['mean_score']:.1f}",
        )
        for m in methods
    ]
    return markdown_table(_TABLE_HEAD, rows)


def _needle_table(args: argparse.Namespace) -> int:
    from . import needle

    if args.data_levels is not None and args.data is None:
        raise ValueError("--data-levels needs --data")
    if args.skills is not None:
        skills: Any = _load_skills(args.skills, 2)
        source = args.skills
    elif args.data is not None:
        levels = parse_levels(args.data_levels) if args.data_levels is not None else None
        skills = needle.learn(args.data, levels=levels)
        source = f"learned from {args.data}"
    else:
        skills = None
        source = "builtin"
    progress = (not args.json) and sys.stderr.isatty()
    result = needle.table(
        skills,
        n_levels=args.levels,
        n_obstacles=args.obstacles,
        seed=args.seed,
        methods=args.methods,
        progress=progress,
        plots=args.plots,
        skills_source=source,
        mcap=args.mcap,
        bar_contact=args.bar_contact,
        solvable_by_demo=args.solvable_by_demo,
        retries=args.retries,
        gate_retries=args.gate_retries,
        repair=args.repair,
        search_start=args.search_start,
        prefer_entered=args.prefer_entered,
    )
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    n = args.levels
    print(
        f"Table I: {n} random 2-gate levels with {args.obstacles} deep-tissue blob(s), "
        f"{2 * n} gates in all; skills: {source}; bar contact: {args.bar_contact}; levels: "
        f"{'solvable by the demonstrator' if args.solvable_by_demo else 'placement rule'}; "
        f"PASS plays: {'a sample that entered' if args.prefer_entered else 'the likeliest'}"
    )
    print(format_table(result))
    print(f"seeds: {', '.join(map(str, result['seeds']))}")
    per = ", ".join(f"{m} {result[m]['seconds']:.1f} s" for m in args.methods)
    print(f"time: {result['seconds']:.1f} s in all (planning: {per})")
    if args.plots:
        print(f"wrote pictures to {args.plots}")
    if args.mcap:
        print(f"wrote MCAP logs to {args.mcap}")
    return 0


def _arm_run_options(p: argparse.ArgumentParser) -> None:
    """The options of ``arm run`` (and of its shorthands ``arm assembly|workshop``)."""
    from .arm import BUILTIN_DEMONSTRATIONS

    n_demos, demo_seed = BUILTIN_DEMONSTRATIONS
    p.add_argument(
        "--demos",
        metavar="DIR",
        help="the demonstrations: a folder of MCAP recordings (ROS 2: /joint_states, objects "
        f"on /tf); default for a shipped task: its {n_demos} scripted demonstrations (seed "
        f"{demo_seed}; 'skillplan record arm-demos' writes them)",
    )
    p.add_argument("--trials", type=_pos_int, default=10, metavar="N", help="trials (default 10)")
    p.add_argument("--seed", type=_nonneg_int, default=1000, help="seed of the first scene (default 1000)")
    p.add_argument(
        "--beta", type=_nonneg_float, default=1.0,
        help="weight of the goal term (default 1; 0 plans without the next skill's model)",
    )  # fmt: skip
    p.add_argument(
        "--samples", type=_int_at_least(2), default=None, metavar="N",
        help="accepted samples per CEM iteration (default 60; 30 plans about twice as fast, "
        "see the README's ablation)",
    )  # fmt: skip
    p.add_argument(
        "--broad", dest="start", action="store_const", const="broad", default="learned",
        help="start each skill's search broad (every waypoint at the skill's start pose, "
        "spread 0.15 m / 0.5 rad: the ablation) instead of where the demonstrations ended "
        "(the default, learned)",
    )  # fmt: skip
    p.add_argument(
        "--retries", type=_nonneg_int, default=0, metavar="N",
        help="plan a skill again (fresh random streams) up to N times when its plan misses "
        "its done literals (default 0, as in the paper)",
    )  # fmt: skip
    p.add_argument(
        "--no-effects", dest="effects", action="store_false",
        help="do not reject samples that miss a skill's declared effects",
    )  # fmt: skip
    p.add_argument(
        "--open-loop", dest="closed_loop", action="store_false",
        help="plan every skill in the planner's own world and run the whole trajectory at "
        "the end (default: each skill from the physics' state)",
    )  # fmt: skip
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument(
        "--plots", metavar="DIR",
        help="write a picture per trial (path from above, costs): DIR/<task>_<seed>.png",
    )  # fmt: skip
    p.add_argument(
        "--mcap", metavar="DIR",
        help="write each trial as an MCAP recording (opens in Foxglove): DIR/<task>_<seed>.mcap",
    )  # fmt: skip
    p.set_defaults(func=_arm_run)


def _fmt(v: Optional[float], spec: str) -> str:
    return "-" if v is None else format(v, spec)


def format_arm_table(summary: Dict[str, Any]) -> str:
    """The per-skill table of :func:`skillplan.arm.summarize`."""
    n = summary["n"]
    head = ("skill", "attempted", "done", "plan s median", "plan s 90%")
    rows = [
        (
            s["name"],
            str(s["attempted"]),
            f"{s['done']}/{n}",
            _fmt(s["median_plan_seconds"], ".2f"),
            _fmt(s["p90_plan_seconds"], ".2f"),
        )
        for s in summary["skills"]
    ]
    widths = [max(len(x) for x in col) for col in zip(head, *rows)]
    lines = []
    for i, row in enumerate([head, *rows]):
        cells = [row[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(row[1:], widths[1:])]
        lines.append("  ".join(cells).rstrip())
        if i == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def format_arm_trial(t) -> str:
    """One line per trial (:class:`skillplan.arm.TrialResult`): outcome, planning time, each
    skill done or not, and why it failed."""
    parts = [f"{s.name} {'ok' if s.done else 'FAIL'}" for s in t.skills]
    extra = []
    if t.collisions:
        extra.append(f"{t.collisions} collision(s)")
    if t.knocked_over:
        extra.append("knocked over")
    return (
        f"seed {t.seed}: {'success' if t.success else 'failure'} in {t.plan_seconds:.2f} s: "
        + ", ".join(parts)
        + ("" if t.success else f" ({t.failure})")
        + (f"; {', '.join(extra)}" if extra else "")
    )


def _arm_run_task(arg: str):
    """A shipped task by name, else a spec file."""
    from . import arm

    if arg in arm.Task.builtin_names():
        return arm.Task.builtin(arg)
    return arm.Task.load(arg)


def _arm_demos(task, folder: Optional[str]):
    from pathlib import Path

    from . import arm

    if folder is None:
        n, seed = arm.BUILTIN_DEMONSTRATIONS
        return arm.demonstrations(task, n=n, seed=seed), f"{n} scripted demonstrations (seed {seed})"
    if not Path(folder).is_dir():
        raise FileNotFoundError(f"{folder}: no such folder of .mcap recordings")
    files = sorted(Path(folder).glob("*.mcap"))
    if not files:
        raise FileNotFoundError(f"{folder}: no .mcap recordings")
    return [arm.Recording.from_mcap(task, f) for f in files], f"{len(files)} recordings in {folder}"


def _arm_run(args: argparse.Namespace) -> int:
    import os
    import time

    from . import arm
    from ._progress import progress_bar

    task = _arm_run_task(args.task)
    recordings, source = _arm_demos(task, args.demos)
    skills = arm.learn(task, recordings)
    config = arm.PlannerConfig(
        n_samples=args.samples, beta=args.beta, effects=args.effects, search_start=args.start
    )
    if args.plots:
        from .needle import _import_matplotlib

        _import_matplotlib()  # missing: exit 3 before any trial runs
        os.makedirs(args.plots, exist_ok=True)
    bar = progress_bar(args.trials, (not args.json) and sys.stderr.isatty(), "trial")
    done: List[Any] = []

    def progress(t) -> None:
        done.append(t)
        if args.plots:
            arm.plot_trial(t, os.path.join(args.plots, f"{task.name}_{t.seed}.png"))
        if bar is not None:
            bar.update(1)
            bar.set_postfix(success=sum(x.success for x in done))

    started = time.perf_counter()
    try:
        trials = arm.trials(
            task,
            skills,
            recordings,
            range(args.seed, args.seed + args.trials),
            config=config,
            retries=args.retries,
            closed_loop=args.closed_loop,
            progress=progress,
            mcap=args.mcap or None,
        )
    finally:
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - started
    summary = arm.summarize(trials, task)
    if args.json:
        print(
            json.dumps(
                {
                    "task": task.name,
                    "trials": [t.to_dict() for t in trials],
                    "success_rate": summary["success_rate"],
                    "median_skill_plan_seconds": summary["median_skill_plan_seconds"],
                },
                indent=2,
            )
        )
        return 0
    settings = (
        ("" if args.beta == 1.0 else f"; goal weight {args.beta:g}")
        + ("" if args.samples is None else f"; {args.samples} samples an iteration")
        + ("" if args.start == "learned" else f"; {args.start} search start")
        + ("" if args.effects else "; declared effects off")
        + (f"; up to {args.retries} retries per skill" if args.retries else "")
        + ("" if args.closed_loop else "; open loop")
    )
    print(
        f"{task.name}: {len(trials)} trial(s), seeds {args.seed}..{args.seed + len(trials) - 1}; "
        f"skills learned from {source}{settings}"
    )
    for t in trials:
        print(format_arm_trial(t))
    print(format_arm_table(summary))
    med = summary["median_skill_plan_seconds"]
    print(
        f"task success: {summary['successes']}/{summary['n']} "
        f"({100.0 * summary['success_rate']:.0f}%); trials with collisions: "
        f"{summary['trials_with_collisions']}; knocked over: {summary['trials_knocked_over']}; "
        f"per-skill planning median {float('nan') if med is None else med:.2f} s; "
        f"time {seconds:.1f} s"
    )
    for what, folder in (("pictures", args.plots), ("MCAP recordings", args.mcap)):
        if folder:
            print(f"wrote {what} to {folder}")
    return 0


def _help(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 0


def _replay_records(level_path: str, trials: Sequence[str]) -> List[Dict[str, Any]]:
    from . import needle

    level, _ = _level_arg(level_path)
    out = []
    for t in trials:
        r = needle.replay(level, needle.load_trial(t))
        rec: Dict[str, Any] = {
            "trial": t,
            "steps": r["steps"],
            "max_deviation_px": r["max_deviation_px"],
        }
        for k in needle.OUTCOME_FIELDS:
            rec[k] = r[k]
        out.append(rec)
    return out


def _needle_replay(args: argparse.Namespace) -> int:
    records = _replay_records(args.level, args.trials)
    if args.json:
        print(json.dumps(records, indent=2))
        return 0
    head = ("trial", "steps", "max dev px", "entered", "cleared", "broken", "finished",
            "deep", "damage", "score")  # fmt: skip
    rows = [
        (
            r["trial"],
            str(r["steps"]),
            f"{r['max_deviation_px']:.2e}",
            str(r["gates_entered"]),
            str(r["gates_cleared"]),
            str(r["gates_broken"]),
            "yes" if r["finished"] else "no",
            "yes" if r["deep_tissue"] else "no",
            f"{r['damage']:.2f}",
            f"{r['score']:.1f}",
        )
        for r in records
    ]
    widths = [max(len(x) for x in col) for col in zip(head, *rows)]
    for i, row in enumerate([head, *rows]):
        cells = [row[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(row[1:], widths[1:])]
        print("  ".join(cells).rstrip())
        if i == 0:
            print("  ".join("-" * w for w in widths))
    return 0


def _needle_show(args: argparse.Namespace) -> int:
    from . import needle

    level, _ = _level_arg(args.level)
    trajectories = [needle.load_trial(t) for t in args.trials]
    needle.render(level, trajectories, path=args.output)
    print(f"wrote {args.output}")
    return 0


def _message(e: BaseException) -> str:
    """One line naming the file (and line) for an error of bad input."""
    if isinstance(e, OSError) and e.strerror:
        msg = str(e.strerror)
        if e.filename is not None and str(e.filename) not in msg:
            msg = f"{e.filename}: {msg}"
    else:
        msg = str(e)
    return " ".join(msg.split()) or type(e).__name__


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Runs the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 0
    try:
        return int(func(args))
    except ImportError as e:
        print(f"skillplan: {_message(e)}", file=sys.stderr)
        return EXIT_MISSING_DEPENDENCY
    except (ValueError, OSError) as e:
        print(f"skillplan: {_message(e)}", file=sys.stderr)
        return EXIT_BAD_INPUT
