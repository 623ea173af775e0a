"""The statistics of the report: summaries over runs, two-group and paired
comparisons, equivalence tests, multiplicity control and survival estimates.

Everything here works on plain per-run values (``nan`` where a run has none)
and returns JSON-ready dicts; the field's libraries do the work (scipy.stats,
statsmodels), Holm's adjustment aside:

* :func:`summarize`: mean with a Student-t interval, median, quartiles;
* :func:`welch` (independent groups) and :func:`paired` (runs that share their
  seeds): the difference with its interval and p-value, and the relative
  difference ``mean(a) / mean(b) - 1`` with a delta-method interval;
* :func:`one_sample`: a mean against 0 (a per-run trend, say), and
  :func:`ratio_of_estimates`: the ratio of two (correlated) estimates, delta method;
* :func:`equivalence`: two one-sided tests (TOST) of ``|difference| < margin``;
* :func:`holm`: Holm's step-down adjustment of a family of p-values;
* :func:`survival` and :func:`compare_survival`: Kaplan-Meier curves of a
  right-censored time, their medians with intervals, the restricted mean (the
  mean of ``min(time, horizon)``), a log-rank and a Mann-Whitney test.

Examples:
    >>> s = summarize([1.0, 2.0, 3.0, float("nan")])
    >>> s["mean"], [round(v, 3) for v in s["ci95"]], s["n"], s["median"]
    (2.0, [-0.484, 4.484], 3, 2.0)
    >>> [round(p, 3) for p in holm([0.01, 0.04, 0.03])]
    [0.03, 0.06, 0.06]
"""

from __future__ import annotations

import functools
import math
import warnings
from typing import Sequence

import numpy as np
from scipy import stats

NAN = math.nan
Z95 = float(stats.norm.ppf(0.975))


def _finite(values) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    return values[~np.isnan(values)]


@functools.lru_cache(maxsize=1024)
def t_quantile(confidence: float, df: float) -> float:
    """The two-sided Student-t quantile ``t_{(1 + confidence) / 2, df}`` (scipy's, remembered: a
    report asks for the same few hundred times).

    Examples:
        >>> round(t_quantile(0.95, 9), 4)
        2.2622
    """
    return float(stats.t.ppf(0.5 + confidence / 2, df))


def _t_half(sd: float, n: int, confidence: float) -> float:
    return t_quantile(confidence, n - 1) * sd / math.sqrt(n)


def summarize(values: Sequence[float] | np.ndarray, confidence: float = 0.95) -> dict:
    """Mean with a Student-t interval, median and quartiles of per-run values.

    ``nan`` entries (runs without a value) are left out of the statistics but
    kept in ``values``, so summaries of run chunks can be merged by
    concatenating ``values`` and calling this again.

    Returns:
        ``{"mean", "ci95", "n", "median", "iqr", "values"}``; the mean is nan
        without a value, the interval with fewer than two.
    """
    values = np.asarray(values, dtype=np.float64)
    finite = _finite(values)
    n = int(finite.size)
    mean = float(finite.mean()) if n else NAN
    half = _t_half(float(finite.std(ddof=1)), n, confidence) if n >= 2 else NAN
    q1, median, q3 = (float(q) for q in np.percentile(finite, [25, 50, 75])) if n else (NAN, NAN, NAN)
    return {"mean": mean, "ci95": [mean - half, mean + half], "n": n, "median": median, "iqr": [q1, q3],
            "values": values.tolist()}


def _relative(ma: float, mb: float, var_a: float, var_b: float, cov: float = 0.0) -> tuple[float, list[float]]:
    """``ma / mb - 1`` and its delta-method 95% interval (``var_*``: variances of
    the means, ``cov`` their covariance), taken on the log of the ratio when both
    means are positive so the interval stays above -100%."""
    if not (math.isfinite(mb) and mb != 0.0 and math.isfinite(ma)):
        return NAN, [NAN, NAN]
    ratio = ma / mb
    if ma > 0 and mb > 0:
        # products, not ``**``: a float power raises OverflowError where a product gives inf
        half = Z95 * math.sqrt(max(var_a / (ma * ma) + var_b / (mb * mb) - 2 * cov / (ma * mb), 0.0))
        low, high = np.exp([-half, half])  # inf, not OverflowError, for a huge half-width
        return ratio - 1.0, [float(ratio * low - 1.0), float(ratio * high - 1.0)]
    half = Z95 * math.sqrt(max(var_a - 2 * ratio * cov + ratio * ratio * var_b, 0.0)) / abs(mb)
    return ratio - 1.0, [ratio - 1.0 - half, ratio - 1.0 + half]


def _comparison(diff: float, half: float, p: float, relative: tuple[float, list[float]], n: list[int],
                test: str) -> dict:
    lo, hi = diff - half, diff + half
    return {"difference": diff, "ci95": [lo, hi], "p": p, "excludes_zero": bool(lo > 0 or hi < 0),
            "relative": relative[0], "relative_ci95": relative[1], "n": n, "test": test}


def _empty(n: list[int], test: str) -> dict:
    return _comparison(NAN, NAN, NAN, (NAN, [NAN, NAN]), n, test)


def welch(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray, confidence: float = 0.95) -> dict:
    """``mean(a) - mean(b)`` of independent groups: Welch interval and p-value.

    Two groups without spread give an exact difference (zero-width interval;
    p 0 if the means differ, 1 if not).

    Returns:
        ``{"difference", "ci95", "p", "excludes_zero", "relative",
        "relative_ci95", "n": [na, nb], "test": "welch"}``; ``relative`` is
        ``mean(a) / mean(b) - 1`` with a delta-method interval.
    """
    a, b = _finite(a), _finite(b)
    n = [int(a.size), int(b.size)]
    if a.size < 2 or b.size < 2:
        return _empty(n, "welch")
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    diff = float(a.mean() - b.mean())
    se = math.sqrt(va + vb)
    if se == 0.0:
        half, p = 0.0, float(diff == 0.0 and 1.0 or 0.0)
    else:
        dof = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
        half = t_quantile(confidence, dof) * se
        p = float(2 * stats.t.sf(abs(diff) / se, dof))
    return _comparison(diff, half, p, _relative(float(a.mean()), float(b.mean()), va, vb), n, "welch")


def paired(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray, confidence: float = 0.95) -> dict:
    """``mean(a - b)`` over runs that share their seed (``a[i]`` with ``b[i]``).

    Pairs where either value is nan are left out. Same keys as :func:`welch`
    (``"test": "paired"``); the relative difference's interval uses the
    covariance of the pair means.

    Examples:
        >>> paired([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])["ci95"]
        [0.0, 0.0]
    """
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"paired: expected two equal-length value lists, got {a.shape} and {b.shape}")
    keep = ~(np.isnan(a) | np.isnan(b))
    a, b = a[keep], b[keep]
    n = [int(a.size), int(b.size)]
    if a.size < 2:
        return _empty(n, "paired")
    d = a - b
    diff, sd = float(d.mean()), float(d.std(ddof=1))
    if sd == 0.0:
        half, p = 0.0, float(diff == 0.0 and 1.0 or 0.0)
    else:
        half = _t_half(sd, a.size, confidence)
        p = float(stats.ttest_rel(a, b).pvalue)
    cov = float(np.cov(a, b, ddof=1)[0, 1]) / a.size
    relative = _relative(float(a.mean()), float(b.mean()), a.var(ddof=1) / a.size, b.var(ddof=1) / b.size, cov)
    return _comparison(diff, half, p, relative, n, "paired")


def one_sample(values: Sequence[float] | np.ndarray, confidence: float = 0.95) -> dict:
    """``mean(values)`` against 0 (runs without a value left out): Student-t interval and
    p-value (scipy ``ttest_1samp``); values without spread give an exact mean (zero-width
    interval; p 0 if it is not 0, 1 if it is).

    Returns:
        ``{"difference", "ci95", "p", "n"}`` (``difference``: the mean), nan with fewer than two values.

    Examples:
        >>> t = one_sample([1.0, 2.0, 3.0])  # mean 2, s = 1, t = 2 / (1 / sqrt 3) = 3.46 on 2 df
        >>> t["difference"], round(t["p"], 4), [round(x, 3) for x in t["ci95"]]
        (2.0, 0.0742, [-0.484, 4.484])
    """
    finite = _finite(values)
    n = int(finite.size)
    if n < 2:
        return {"difference": NAN, "ci95": [NAN, NAN], "p": NAN, "n": n}
    mean, sd = float(finite.mean()), float(finite.std(ddof=1))
    if sd == 0.0:
        half, p = 0.0, float(mean == 0.0 and 1.0 or 0.0)
    else:
        half, p = _t_half(sd, n, confidence), float(stats.ttest_1samp(finite, 0.0).pvalue)
    return {"difference": mean, "ci95": [mean - half, mean + half], "p": p, "n": n}


def ratio_of_estimates(numerator: float, denominator: float, var_numerator: float, var_denominator: float,
                       covariance: float = 0.0) -> tuple[float, list[float]]:
    """``numerator / denominator`` of two estimates and its delta-method 95% interval
    ``r +- z * sqrt(var_n - 2 r cov + r^2 var_d) / |d|``, with ``covariance`` the two
    estimates' covariance (of estimates that share data, e.g. two differences that share
    a cell); nan where the denominator is 0 or either is not finite.

    Examples:
        >>> r, (lo, hi) = ratio_of_estimates(2.0, 4.0, 0.04, 0.16, covariance=0.08)  # perfectly correlated
        >>> r, round(lo, 6), round(hi, 6)
        (0.5, 0.5, 0.5)
    """
    if not (math.isfinite(numerator) and math.isfinite(denominator) and denominator != 0.0):
        return NAN, [NAN, NAN]
    ratio = numerator / denominator
    spread = var_numerator - 2.0 * ratio * covariance + ratio * ratio * var_denominator
    half = Z95 * math.sqrt(max(spread, 0.0)) / abs(denominator)
    return ratio, [ratio - half, ratio + half]


def equivalence(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray, margin: float,
                pairs: bool = False) -> dict:
    """TOST of ``-margin < mean(a) - mean(b) < margin`` (statsmodels ``ttost_ind``
    with unequal variances, or ``ttost_paired`` when ``pairs``).

    Returns:
        ``{"margin", "p"}``: ``p`` small means the difference is shown to lie
        within the margin. Groups without spread: p 0 if the exact difference
        is within the margin, 1 if not.

    Examples:
        >>> equivalence([1.0, 1.1, 0.9, 1.0], [1.0, 1.05, 0.95, 1.0], margin=0.5)["p"] < 0.05
        True
    """
    if not margin > 0:
        raise ValueError(f"margin: expected a number > 0, got {margin}")
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if pairs:
        keep = ~(np.isnan(a) | np.isnan(b))
        a, b = a[keep], b[keep]
    else:
        a, b = _finite(a), _finite(b)
    if a.size < 2 or b.size < 2:
        return {"margin": margin, "p": NAN}
    spread = np.std(a - b) if pairs else max(np.std(a), np.std(b))
    if spread == 0.0:
        diff = float(np.mean(a) - np.mean(b))
        return {"margin": margin, "p": 0.0 if abs(diff) < margin else 1.0}
    # statsmodels on use (it loads pandas, 0.6 s): the experiment's comparisons need neither it nor pandas
    from statsmodels.stats.weightstats import ttost_ind, ttost_paired

    if pairs:
        p = ttost_paired(a, b, -margin, margin)[0]
    else:
        p = ttost_ind(a, b, -margin, margin, usevar="unequal")[0]
    return {"margin": margin, "p": float(p)}


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm-adjusted p-values, as statsmodels' ``multipletests(method="holm")`` computes them (bit for bit,
    tested): the ``m`` finite p-values sorted, the ``i``-th smallest times ``m - i`` (``i`` from 0), a running
    maximum, at most 1; nan entries stay nan and are not counted in the family.

    numpy alone: statsmodels' Holm ends with a full ``gc.collect()``, and loads pandas.

    Examples:
        >>> holm([0.01, 0.04, 0.03, 0.005])  # 0.005 * 4, 0.01 * 3, 0.03 * 2, max(0.06, 0.04 * 1)
        [0.03, 0.06, 0.06, 0.02]
    """
    p = np.asarray(pvalues, dtype=np.float64)
    out = np.full(p.shape, NAN)
    finite = np.flatnonzero(~np.isnan(p))
    order = finite[np.argsort(p[finite])]  # [m] the finite entries, smallest first
    adjusted = np.maximum.accumulate(p[order] * np.arange(order.size, 0, -1))  # [m] ties: the same value, any order
    out[order] = np.minimum(adjusted, 1.0)
    return out.tolist()


# -- a right-censored time: the episode by which every goal was found ----------------------


def _censored(times, censored) -> stats.CensoredData:
    times = np.asarray(times, dtype=np.float64)
    censored = np.asarray(censored, dtype=bool)
    if times.shape != censored.shape:
        raise ValueError(f"survival: expected times and censored flags of one shape, got {times.shape}, "
                         f"{censored.shape}")
    return stats.CensoredData(uncensored=times[~censored], right=times[censored])


def survival(times: Sequence[float], censored: Sequence[bool], horizon: float) -> dict:
    """Kaplan-Meier estimate of ``P(time > t)`` (``scipy.stats.ecdf``) of a time
    right-censored at ``horizon`` (``censored[i]``: run ``i`` never had the event).

    Returns:
        ``{"times", "survival", "lower", "upper"}`` (the curve at its steps,
        log-log pointwise 95% band), ``"median"`` with ``"median_ci95"`` (the
        times where the band crosses 1/2; nan where it never does),
        ``"restricted_mean"`` (area under the curve up to ``horizon``: the mean
        of ``min(time, horizon)``) and ``"censored_fraction"``.

    Examples:
        >>> km = survival([2, 3, 3, 5], [False, False, True, True], horizon=5)
        >>> km["times"], [round(s, 3) for s in km["survival"]]
        ([2.0, 3.0, 5.0], [0.75, 0.5, 0.5])
    """
    data = _censored(times, censored)
    if len(data) == 0:
        return {"times": [], "survival": [], "lower": [], "upper": [], "median": NAN, "median_ci95": [NAN, NAN],
                "restricted_mean": NAN, "censored_fraction": NAN}
    sf = stats.ecdf(data).sf
    with warnings.catch_warnings():  # the log-log band is undefined where the curve is 0 or 1
        warnings.simplefilter("ignore", RuntimeWarning)
        band = sf.confidence_interval(0.95, method="log-log")
    grid, curve = sf.quantiles, sf.probabilities
    lower = np.where(np.isnan(band.low.probabilities), curve, band.low.probabilities)
    upper = np.where(np.isnan(band.high.probabilities), curve, band.high.probabilities)

    def first_below_half(values: np.ndarray) -> float:
        hit = np.nonzero(values <= 0.5)[0]
        return float(grid[hit[0]]) if hit.size else NAN

    steps = np.concatenate([[0.0], grid[grid < horizon], [horizon]])
    heights = np.concatenate([[1.0], curve[grid < horizon]])
    return {
        "times": grid.tolist(), "survival": curve.tolist(), "lower": lower.tolist(), "upper": upper.tolist(),
        "median": first_below_half(curve), "median_ci95": [first_below_half(lower), first_below_half(upper)],
        "restricted_mean": float(np.sum(np.diff(steps) * heights)),
        "censored_fraction": float(np.mean(np.asarray(censored, dtype=bool))),
    }


def compare_survival(times_a, censored_a, times_b, censored_b) -> dict:
    """Rank tests of two right-censored samples: ``{"logrank_p", "mannwhitney_p"}``
    (``scipy.stats.logrank``; ``mannwhitneyu`` on the times with censored runs at
    their censoring time, valid when both share one horizon)."""
    a, b = _censored(times_a, censored_a), _censored(times_b, censored_b)
    if min(len(np.asarray(times_a)), len(np.asarray(times_b))) < 2:
        return {"logrank_p": NAN, "mannwhitney_p": NAN}
    ta, tb = np.asarray(times_a, dtype=np.float64), np.asarray(times_b, dtype=np.float64)
    if np.all(ta == ta[0]) and np.all(tb == ta[0]):
        return {"logrank_p": 1.0, "mannwhitney_p": 1.0}
    logrank = stats.logrank(a, b).pvalue if (~np.asarray(censored_a, bool)).any() or \
        (~np.asarray(censored_b, bool)).any() else 1.0
    return {"logrank_p": float(logrank), "mannwhitney_p": float(stats.mannwhitneyu(ta, tb).pvalue)}
