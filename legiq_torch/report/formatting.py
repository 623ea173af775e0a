"""The report's numbers as text: a value, a p-value, a difference with its 95% interval.

Examples:
    >>> fmt_effect({"difference": 0.4, "ci95": [0.35, 0.45]}, 2)
    '+0.40 [+0.35, +0.45]'
"""

from __future__ import annotations

import math

from legiq_torch.report.verdicts import finite


def fmt(x, digits: int = 3, signed: bool = False) -> str:
    """``x`` with ``digits`` decimals (``+`` kept when ``signed``); ``n/a`` for NaN/None.

    A value that rounds to zero keeps its sign (``-0.00`` for -0.0014), so an
    interval's printed bound never crosses zero; an exact zero prints unsigned
    or ``+``.

    Examples:
        >>> fmt(-0.0014, 2, True), fmt(0.0, 2, True), fmt(-0.0, 2), fmt(3.14159)
        ('-0.00', '+0.00', '0.00', '3.142')
    """
    if not finite(x):
        return "n/a"
    if abs(x) >= 1e4:
        return f"{x:+.2e}" if signed else f"{x:.2e}"
    if x == 0.0:
        x = 0.0  # no "-0.00" for a negative zero
    return f"{x:+.{digits}f}" if signed else f"{x:.{digits}f}"


def fmt_p(p) -> str:
    """A p-value: three significant digits, ``<1e-4`` below."""
    if not finite(p):
        return "n/a"
    return "<1e-4" if p < 1e-4 else f"{p:.3g}"


def fmt_effect(item: dict, digits: int = 3, relative: bool = False) -> str:
    """``+d [lo, hi]`` (percentages when ``relative``)."""
    if relative:
        m, (lo, hi) = item.get("relative", math.nan), item.get("relative_ci95", [math.nan, math.nan])
        if not finite(m):
            return "n/a"
        return f"{fmt(100 * m, 0, True)}% [{fmt(100 * lo, 0, True)}%, {fmt(100 * hi, 0, True)}%]"
    d, (lo, hi) = item.get("difference", math.nan), item.get("ci95", [math.nan, math.nan])
    if not finite(d):
        return "n/a"
    return f"{fmt(d, digits, True)} [{fmt(lo, digits, True)}, {fmt(hi, digits, True)}]"
