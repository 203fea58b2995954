"""The ``skillplan`` command line (``python -m skillplan`` too).

Subcommands are added as the simulator and planner land; see the design notes.
"""

from __future__ import annotations

import argparse
from typing import Optional, Sequence

from . import __version__

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``skillplan`` command."""
    parser = argparse.ArgumentParser(
        prog="skillplan",
        description="Learning-from-demonstration planning with skill models.",
    )
    parser.add_argument("--version", action="version", version=f"skillplan {__version__}")
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Runs the command line; returns the exit status."""
    parser = build_parser()
    parser.parse_args(argv)
    parser.print_help()
    return 0
