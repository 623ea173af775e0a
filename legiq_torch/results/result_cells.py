"""Cells of the results document: built from one batch's per-run metrics,
merged across run chunks, summarised, and compared.

A cell keeps its per-run ``values`` (lists, one entry per run) and additive
``sums`` (totals over runs); :func:`summarize_cell` computes everything else
from them, so a loop split into run chunks is merged by concatenating values
and adding sums (:func:`merge_cells`) before summarising.

Examples:
    >>> a = {"runs": 2, "episodes": 2, "values": {"x": [1.0, 2.0]}, "sums": {"q": [1.0]}}
    >>> b = {"runs": 1, "episodes": 2, "values": {"x": [3.0]}, "sums": {"q": [2.0]}}
    >>> merged = merge_cells([a, b])
    >>> merged["runs"], merged["values"]["x"], merged["sums"]["q"]
    (3, [1.0, 2.0, 3.0], [3.0])
"""

from __future__ import annotations

import copy
import math

import numpy as np

from legiq_torch.results.statistics import compare_survival, paired, summarize, survival, welch

FOUND = "episode_all_goals_found"
# Per-run [B, X] arrays of the metrics that a cell keeps as sums over runs
# (with their squares where the report needs an interval).
SUMMED = ("episode_return", "episode_steps", "visits_exploit", "visits_explore", "legibility_exploit",
          "legibility_explore", "scored_exploit", "scored_explore")
SQUARED = ("episode_return", "episode_steps")


def short(values) -> list:
    """A float array as a (nested) list of 7-significant-digit floats (keeps
    ``results.json`` small); other arrays as they are.

    Examples:
        >>> short(np.array([1 / 3, 2.0])), short(np.array([1, 2])), short(np.array([12345678.0, -0.0, np.nan]))
        ([0.3333333, 2.0], [1, 2], [12345680.0, -0.0, nan])
    """
    array = np.asarray(values)
    if array.dtype.kind != "f":
        return array.tolist()
    if array.ndim != 1:
        return [short(a) for a in array]
    out = array.tolist()
    # a whole number under 10^7 is its own 7 significant digits (a visit count, an unvisited cell's 0): only the
    # others are rounded through their text (an N = 51 cell's grids hold 6 x 2,601 values, most of them 0)
    for i in np.flatnonzero((array != np.trunc(array)) | ~(np.abs(array) < 1e7)).tolist():
        out[i] = float(f"{out[i]:.7g}")
    return out


def cell_values(per_run: dict[str, np.ndarray], cols: slice) -> tuple[dict[str, list], dict[str, list]]:
    """``(values, sums)`` of the batch columns ``cols`` of
    :func:`legiq_torch.results.metrics.run_metrics`'s output (values to 7 significant
    digits, which keeps ``results.json`` small)."""
    values, sums = {}, {}
    for key, array in per_run.items():
        part = np.asarray(array)[cols]
        if key in SUMMED:
            sums[key] = part.sum(axis=0).tolist()
            if key in SQUARED:
                sums[key + "_sq"] = (part.astype(np.float64) ** 2).sum(axis=0).tolist()
        else:
            values[key] = short(part)
    return values, sums


def merge_cells(chunks: list[dict]) -> dict:
    """One cell from cells of the same configuration over consecutive run
    chunks: values concatenated, sums added, ``runs`` added, summaries redone."""
    if not chunks:
        raise ValueError("merge_cells: expected at least one cell")
    merged = copy.deepcopy(chunks[0])
    for chunk in chunks[1:]:
        merged["runs"] += chunk["runs"]
        for key, values in chunk["values"].items():
            merged["values"][key] = merged["values"][key] + values
        for key, total in chunk["sums"].items():
            merged["sums"][key] = (np.asarray(merged["sums"][key]) + np.asarray(total)).tolist()
        merged["agent_steps"] = merged.get("agent_steps", 0) + chunk.get("agent_steps", 0)
    return summarize_cell(merged) if "metrics" in chunks[0] else merged


def _band(total: np.ndarray, squares: np.ndarray, n: int) -> dict[str, list[float]]:
    """Per-point mean and normal 95% band of ``n`` runs from sums and sums of squares."""
    mean = total / n
    var = np.maximum(squares - n * mean**2, 0.0) / max(n - 1, 1)
    half = 1.96 * np.sqrt(var / n)
    return {"mean": short(mean), "lo": short(mean - half), "hi": short(mean + half)}


def summarize_cell(cell: dict) -> dict:
    """Fills ``metrics``, ``survival``, ``curves``, ``grid`` and ``policy`` of
    ``cell`` from its ``values`` and ``sums``; returns the cell."""
    values, sums, runs = cell["values"], cell["sums"], cell["runs"]
    metrics = {}
    for key, vals in values.items():
        if key != "censored":
            summary = summarize(vals)
            del summary["values"]
            metrics[key] = summary
    cell["metrics"] = metrics
    if FOUND in values:
        cell["survival"] = survival(values[FOUND], values["censored"], horizon=cell["episodes"])
    if "episode_return" in sums:
        cell["curves"] = {name: _band(np.asarray(sums[f"episode_{key}"]), np.asarray(sums[f"episode_{key}_sq"]), runs)
                          for name, key in (("reward", "return"), ("steps", "steps"))}
    if "visits_exploit" in sums:
        grid = {}
        for phase in ("exploit", "explore"):
            visits = np.asarray(sums[f"visits_{phase}"])
            scored = np.asarray(sums[f"scored_{phase}"])
            grid[f"visits_{phase}"] = short(visits / runs)
            with np.errstate(invalid="ignore", divide="ignore"):
                grid[f"legibility_{phase}"] = short(np.where(
                    scored > 0, np.asarray(sums[f"legibility_{phase}"]) / np.maximum(scored, 1), math.nan))
        cell["grid"] = grid
    if "q" in sums:
        q = np.asarray(sums["q"]) / runs  # [Gq, S, A]
        cell["policy"] = {"value": short(q.max(axis=2)), "greedy": q.argmax(axis=2).tolist()}
    return cell


def compare_cells(a: dict, b: dict, kind: str, pairs: bool) -> dict:
    """``a - b`` of every per-run metric both cells have (paired when their runs
    share seeds, run for run), and rank tests of the time to find every goal."""
    test = paired if pairs else welch
    metrics = {key: test(a["values"][key], b["values"][key]) for key in a["values"]
               if key != "censored" and key in b["values"]}
    out = {"id": f"{a['id']} - {b['id']}", "a": a["id"], "b": b["id"], "kind": kind,
           "test": "paired" if pairs else "welch", "metrics": metrics}
    if FOUND in a["values"] and FOUND in b["values"]:
        tests = compare_survival(a["values"][FOUND], a["values"]["censored"], b["values"][FOUND],
                                 b["values"]["censored"])
        tests["median_difference"] = a["survival"]["median"] - b["survival"]["median"]
        out["survival"] = tests
    return out
