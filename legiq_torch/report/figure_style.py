"""The figures' shared style: each algorithm's colour, a figure on its own Agg canvas,
how it is saved, a legend beside the axes and error bars from a summary. The report's,
the scaling study's and the DQN run's figures are drawn with them.

No matplotlib backend is set: each figure is a :class:`matplotlib.figure.Figure`
on its own Agg canvas (pyplot is never loaded).

Examples:
    >>> errors({"mean": 0.5, "ci95": [0.25, 1.0]})
    (0.5, 0.25, 0.5)
"""

from __future__ import annotations

import math
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from legiq_torch.report.verdicts import finite

ALGORITHMS = ("original", "modified")
COLORS = {"original": "#1f77b4", "modified": "#ff7f0e"}
DPI = 110


def figure(width: float, height: float, rows: int = 1, cols: int = 1, **kwargs):
    """A figure on its own Agg canvas and its ``[rows, cols]`` axes."""
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False, **kwargs)
    return fig, axes


def save(fig: Figure, out_dir, name: str) -> Path:
    """Writes ``fig`` as ``out_dir/name`` (PNG at :data:`DPI`, no software tag); returns the path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / name
    fig.savefig(path, dpi=DPI, bbox_inches="tight", metadata={"Software": None})
    return path


def errors(summary: dict) -> tuple[float, float, float]:
    """``(mean, lower error, upper error)`` of a summary (zeros where undefined)."""
    mean = summary.get("mean", math.nan)
    lo, hi = summary.get("ci95", [math.nan, math.nan])
    if not finite(mean):
        return math.nan, 0.0, 0.0
    return mean, max(mean - lo, 0.0) if finite(lo) else 0.0, max(hi - mean, 0.0) if finite(hi) else 0.0


def difference_errors(item: dict) -> tuple[float, float, float]:
    """``(difference, lower error, upper error)`` of a comparison."""
    return errors({"mean": item.get("difference", math.nan), "ci95": item.get("ci95", [math.nan, math.nan])})


def legend_outside(ax) -> None:
    """The legend of ``ax`` to the right of its axes, top-aligned."""
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
