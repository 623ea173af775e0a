"""Every figure of the reproduction from a results document
(:mod:`legiq_torch.results.schema`), drawn by :func:`make_figures` into one
folder, and the captions of the report (:data:`FIGURE_CAPTIONS`).

The paper's figures have analogues (Figs. 1-2 the least and the most legible
optimal path, Figs. 3-5 the layouts, Fig. 6 both - one goal exploitation
legibility, Fig. 7 exploitation - exploration legibility, Figs. 8-10 reward
over time); the others show the controls and the distributions behind them.
The drawings are in :mod:`legiq_torch.report.result_figures` and
:mod:`legiq_torch.report.path_figures`, their style in
:mod:`legiq_torch.report.figure_style`. Plotting only draws: nothing here
learns, and no matplotlib backend is set.
"""

from __future__ import annotations

import multiprocessing
import signal
from functools import partial
from pathlib import Path

from legiq_torch.report.aggregates import aggregate_available, plot_aggregates, summaries
from legiq_torch.report.path_figures import (
    animate_episodes,
    plot_heatmaps,
    plot_layouts,
    plot_optimal_paths,
    plot_policy,
    plot_trajectories,
)
from legiq_torch.report.result_figures import (
    plot_agent_scores,
    plot_fig6,
    plot_fig7,
    plot_forest_ablation,
    plot_forest_claims,
    plot_kaplan_meier,
    plot_learning_curves,
    plot_reward_over_time,
    plot_violins,
)
from legiq_torch.results.schema import tasks_and_sizes

FIGURE_CAPTIONS = {
    "fig01_least_legible_optimal_path_classic_5.png": "Fig. 1 analogue: the least legible optimal path of classic 5.",
    "fig02_most_legible_optimal_path_classic_5.png": "Fig. 2 analogue: the most legible optimal path of classic 5.",
    "fig03_05_layouts.png": "Figs. 3-5 analogues: the classic, behind and between layouts at each size.",
    "fig06_exploit_legibility_both_minus_one.png": "Fig. 6 analogue: exploitation legibility with both goals known "
    "minus one goal known (observer score): each algorithm (top, n runs per bar) and mod - orig with the paper's "
    "value (bottom).",
    "fig07_exploit_minus_explore_legibility.png": "Fig. 7 analogue: legibility of exploitation minus exploration "
    "steps, each algorithm and mod - orig with the paper's values.",
    "fig07b_mean_step_legibility.png": "Fig. 7 companion: mean legibility per step (the alternative reading of "
    "section VI.B) with the paper's values.",
    "agent_legibility_metrics.png": "The legibility metrics with the agent's own score: median and interquartile "
    "range of log10 |score| over runs (the score is unbounded).",
    "fig08_10_reward_over_time_classic.png": "Figs. 8-10 analogues: average reward per 20% slice, classic 3, 5, 9 "
    "(shared axis).",
    "reward_over_time_behind.png": "Average reward per 20% slice, behind (shared axis).",
    "reward_over_time_between.png": "Average reward per 20% slice, between (shared axis).",
    "forest_claims.png": "Every mod - orig difference the claims name (95% interval) against the paper's value.",
    "forest_ablation.png": "Ablation: each switched option, paired difference variant - default modified (95%).",
    "kaplan_meier_all_goals_found.png": "Kaplan-Meier curves of the episode by which every goal was found (95% "
    "bands; censored at the episode count).",
    "learning_curves.png": "Reward per episode (top row) and steps per episode (bottom row), mean over runs with "
    "95% bands.",
    "policy_classic_9.png": "The learned greedy policy (arrows) and value max_a Q (colour) of the runs' mean final "
    "Q-table, classic 9; the modified has one table per goal.",
    "heatmaps_classic_9.png": "Visits per run and mean observer legibility of the cells entered, exploitation and "
    "exploration apart, classic 9.",
    "violins_legibility.png": "Per-run distributions of the two legibility objectives (observer score).",
    "trajectories_classic_9.png": "The first run's early and late episodes that ended in a goal, classic 9 (dots: "
    "exploration moves).",
    "episode_classic_9.gif": "One learned episode early and late for each algorithm, classic 9 (animated).",
    "bench_throughput.png": "Fast-loop throughput against the batch size and the grid size.",
    "aggregates_rliable.png": "Across the cells (rliable): each score's interquartile mean per algorithm and the "
    "probability that the modified beats the original (95% stratified bootstrap), and each score's performance "
    "profile (share of runs above each threshold, 95% bands).",
}


# -- all figures -----------------------------------------------------------------------------------


# The drawings of make_figures, costliest first (measured on the paper's results), so that
# workers that take them in this order finish together.
_COSTLIEST_FIRST = ("animate_episodes", "plot_trajectories", "plot_learning_curves", "plot_heatmaps",
                    "plot_kaplan_meier", "plot_reward_over_time", "plot_layouts", "plot_forest_claims")
_drawings: list[partial] = []  # the drawings a forked worker draws (inherited, not pickled)


def _draw(drawing: partial, catch: bool) -> tuple[list[Path], str | None]:
    """The paths ``drawing`` wrote, and ``None``; with ``catch``, an error it raised as one line instead."""
    try:
        return drawing(), None
    except Exception as error:  # noqa: BLE001 - with catch, any failure of one drawing is reported, not raised
        if not catch:
            raise
        return [], f"{type(error).__name__}: {(str(error).splitlines() or [''])[0]}"


def _draw_forked(index: int, catch: bool) -> tuple[list[Path], str | None]:
    return _draw(_drawings[index], catch)


def make_figures(results: dict, out_dir, *, detail_task: tuple[str, int] = ("classic", 9),
                 animate: bool = True, workers: int = 1, failures: dict[str, str] | None = None) -> list[Path]:
    """Draws every figure of ``results`` into ``out_dir``; returns the written paths.

    ``detail_task`` is the cell of the per-cell figures (policy, heat maps,
    trajectories, the GIF); they are skipped when it was not run. With
    ``workers > 1`` (and the ``fork`` start method) the figures are drawn in
    that many forked processes, the same files in the same order. A drawing
    that raises stops the call, unless ``failures`` is given: the error is then
    recorded there (the drawing's name: its error in one line) and the other
    figures are still drawn.
    """
    global _drawings
    out_dir = Path(out_dir)
    tasks, sizes = tasks_and_sizes(results)
    task, size = detail_task
    drawings = [partial(plot_layouts, out_dir, sizes, tasks), partial(plot_optimal_paths, out_dir)]
    drawings += [partial(plot, results, out_dir) for plot in (
        plot_fig6, plot_fig7, plot_reward_over_time, plot_forest_claims, plot_forest_ablation, plot_kaplan_meier,
        plot_learning_curves, plot_violins, plot_agent_scores, plot_aggregates)]
    if aggregate_available():
        summaries(results)  # the bootstrap once, here: forked workers and the report's section reuse it
    drawings += [partial(plot, results, out_dir, task, size) for plot in (
        (plot_policy, plot_heatmaps, plot_trajectories) + ((animate_episodes,) if animate else ()))]
    catch = failures is not None
    if workers <= 1 or "fork" not in multiprocessing.get_all_start_methods():
        drawn = [_draw(drawing, catch) for drawing in drawings]
    else:
        order = sorted(range(len(drawings)), key=lambda i: _cost_rank(drawings[i].func.__name__))
        _drawings = drawings
        pool = multiprocessing.get_context("fork").Pool(min(workers, len(drawings)), initializer=_default_signals)
        try:
            by_index = dict(zip(order, pool.map(partial(_draw_forked, catch=catch), order, chunksize=1)))
            pool.close()
            pool.join()
        finally:
            pool.terminate()
            _drawings = []
        drawn = [by_index[i] for i in range(len(drawings))]
    for drawing, (_, error) in zip(drawings, drawn):
        if error is not None:
            failures[drawing.func.__name__] = error
    return [path for paths, _ in drawn for path in paths]


def _default_signals() -> None:
    """A figure worker leaves interrupts to its parent and ends quietly on SIGTERM
    (a fork inherits the parent's handlers, such as the CLI's SIGTERM -> exception)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _cost_rank(name: str) -> int:
    return _COSTLIEST_FIRST.index(name) if name in _COSTLIEST_FIRST else len(_COSTLIEST_FIRST)
