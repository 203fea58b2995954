"""The terminal progress bar long runs show (tqdm on standard error)."""

from __future__ import annotations

import sys


def progress_bar(total: int, enabled: bool, unit: str):
    """A tqdm bar over ``total`` items of ``unit``, or None when disabled or unavailable."""
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(total=total, file=sys.stderr, unit=unit, leave=False, dynamic_ncols=True)
