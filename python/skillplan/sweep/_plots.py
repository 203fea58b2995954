"""Pictures of a sweep's summary: each rate per group, with its Wilson interval."""

from __future__ import annotations

import os
from typing import Any, Dict, List, Sequence


def _label(group: Dict[str, Any], keys: Sequence[str]) -> str:
    return "\n".join(f"{k}={group[k]}" for k in keys) or "all"


def plot_rates(rows: List[Dict[str, Any]], by: Sequence[str], rates: Sequence[str], folder: str,
               title: str = "") -> List[str]:  # fmt: skip
    """One PNG per rate in ``folder``: bars grouped on the x axis by every ``by`` key but
    the last, one colour per value of the last (e.g. the method), 95% Wilson intervals as
    error bars. Returns the paths written."""
    from ..needle import _import_matplotlib

    Figure, FigureCanvasAgg = _import_matplotlib()
    os.makedirs(folder, exist_ok=True)
    hue_key = by[-1] if by else None
    x_keys = list(by[:-1])
    xs: List[str] = []
    hues: List[Any] = []
    for r in rows:
        x = _label(r["group"], x_keys)
        if x not in xs:
            xs.append(x)
        h = r["group"].get(hue_key) if hue_key else None
        if h not in hues:
            hues.append(h)
    paths = []
    for rate in rates:
        fig = Figure(figsize=(max(4.0, 1.1 * len(xs) * max(1, len(hues)) ** 0.5 + 3.0), 3.6), dpi=110)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        width = 0.8 / max(1, len(hues))
        for hi, h in enumerate(hues):
            pos, val, err_lo, err_hi = [], [], [], []
            for r in rows:
                if (r["group"].get(hue_key) if hue_key else None) != h:
                    continue
                x = r["rates"][rate]
                if x["n"] == 0:
                    continue
                pos.append(xs.index(_label(r["group"], x_keys)) + (hi - (len(hues) - 1) / 2) * width)
                val.append(100 * x["rate"])
                err_lo.append(100 * (x["rate"] - x["lo"]))
                err_hi.append(100 * (x["hi"] - x["rate"]))
            label = f"{hue_key}={h}" if hue_key else None
            ax.bar(pos, val, width * 0.92, yerr=[err_lo, err_hi], capsize=3, label=label)
        ax.set_xticks(range(len(xs)))
        ax.set_xticklabels(xs, fontsize=8)
        ax.set_ylim(0, 105)
        ax.set_ylabel(f"{rate} (%)")
        ax.set_title(f"{title}: {rate} (95% Wilson intervals)" if title else rate, fontsize=10)
        if hue_key and len(hues) > 1:
            ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
        ax.grid(axis="y", alpha=0.3)
        fig.tight_layout()
        p = os.path.join(folder, rate.replace(" ", "_") + ".png")
        fig.savefig(p)
        paths.append(p)
    return paths
