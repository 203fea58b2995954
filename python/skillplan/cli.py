"""The ``skillplan`` command line (``python -m skillplan`` too).

Commands (see the design notes; their JSON is a contract)::

    skillplan needle replay LEVEL TRIAL... [--json]
    skillplan needle show LEVEL [TRIAL...] -o OUT.png

Bad input (a malformed or missing file) exits with status 2 and one line on stderr,
``skillplan: <message>``, naming the file and line; never a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Dict, List, Optional, Sequence

from . import __version__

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
    rp.add_argument("level", metavar="LEVEL", help="level file (environment_<L>.txt)")
    rp.add_argument("trials", metavar="TRIAL", nargs="+", help="trial files (trial_<L>_<ms>.csv)")
    rp.add_argument("--json", action="store_true", help="print a JSON list, one object per trial")
    rp.set_defaults(func=_needle_replay)

    sh = sub.add_parser(
        "show",
        help="draw a level and trajectories",
        description="Draw a level and the tip paths of trials, as PNG or SVG (by extension).",
    )
    sh.add_argument("level", metavar="LEVEL", help="level file (environment_<L>.txt)")
    sh.add_argument("trials", metavar="TRIAL", nargs="*", help="trial files to draw")
    sh.add_argument("-o", "--output", metavar="OUT", required=True, help="OUT.png or OUT.svg")
    sh.set_defaults(func=_needle_show)
    return parser


def _help(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 0


def _replay_records(level_path: str, trials: Sequence[str]) -> List[Dict[str, Any]]:
    from . import needle

    level = needle.load_level(level_path)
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

    level = needle.load_level(args.level)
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
