"""Text helpers of the CLI and the reports: level lists, tables."""

from __future__ import annotations

from typing import List, Sequence


def parse_levels(text: str) -> List[int]:
    """Level numbers from ``0-11`` or ``0,2,5-7``; ``ValueError`` naming the bad part."""
    out: List[int] = []
    for part in text.split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise ValueError(
                f"--levels: {part!r} is not a level number or range (like 0-11 or 0,2,5-7)"
            ) from None
        if a < 0 or b < a:
            raise ValueError(f"--levels: {part!r} is not an increasing range of levels >= 0")
        out.extend(x for x in range(a, b + 1) if x not in out)
    return out


def markdown_table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A Markdown table: the first column left-aligned, the others right-aligned.

    >>> print(markdown_table(("a", "n"), [("x", "10")]))
    | a |  n |
    |---|----|
    | x | 10 |
    """
    widths = [max(len(x) for x in col) for col in zip(head, *rows)]
    lines = []
    for i, row in enumerate([head, *rows]):
        cells = [row[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(row[1:], widths[1:])]
        lines.append("| " + " | ".join(cells) + " |")
        if i == 0:
            lines.append("|" + "|".join("-" * (w + 2) for w in widths) + "|")
    return "\n".join(lines)
