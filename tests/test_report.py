"""Figures and the generated report (legiq_torch.plots, legiq_torch.report).

Running the real experiment even at 4 runs takes over a minute on a shared
2-core machine, so the results document here is synthesised: per-run values
drawn at random, summarised and compared by the experiment's own functions
(``mean_ci``, ``welch``, ``compare``), so its shape is exactly that of
``run_experiment``.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from legiq_torch import paper_task
from legiq_torch.config import paper_config
from legiq_torch.experiment import ABLATIONS, LEGIBILITY_METRICS, SCHEMA, compare
from legiq_torch.metrics import SLICES, mean_ci, welch
from legiq_torch.plots import (
    FIGURE_NAMES,
    learning_episodes,
    least_and_most_legible_paths,
    make_figures,
    path_legibility,
    reward_figure_name,
    shortest_paths,
    trajectory_figure_name,
)
from legiq_torch.report import (
    AGREES,
    DISAGREES,
    NOT_RUN,
    PARTLY,
    evaluate_claims,
    render_report,
    verdict_direction,
    verdict_magnitude,
    verdict_no_difference,
    write_report,
)

TASKS = ("classic", "behind")
SIZES = (3,)
RUNS = 6


def _cell(rng, task, size, algorithm, runs=RUNS, shift=0.0, **options):
    config = paper_config(algorithm, size, **options)

    def values(loc, scale=0.05):
        return rng.normal(loc + shift, scale, runs)

    found = np.minimum(rng.integers(2, 12, runs).astype(float), config.episodes)
    found_summary = mean_ci(found)
    found_summary["censored_fraction"] = 0.0
    agent_values = values(0.2)
    agent_values[0] = math.nan  # a run without a value, as the real metrics have
    return {
        "task": task,
        "size": size,
        "algorithm": algorithm,
        "runs": runs,
        "episodes": config.episodes,
        "max_steps": config.max_steps,
        "decay": config.decay,
        "options": config.options(),
        "config": config.to_dict(),
        "metrics": {
            "exploit_legibility_both_minus_one": mean_ci(values(0.1)),
            "exploit_minus_explore_legibility": mean_ci(values(0.15 if algorithm == "original" else 0.27)),
            "mean_step_legibility": mean_ci(values(0.7)),
            "episode_all_goals_found": found_summary,
            "reward_over_time": [mean_ci(np.clip(rng.normal(9 + j, 0.3, runs), 0, 10)) for j in range(SLICES)],
        },
        "agent_metrics": {m: mean_ci(agent_values) for m in LEGIBILITY_METRICS},
        "no_goal_episode_fraction": mean_ci(rng.uniform(0, 0.05, runs)),
        "agent_steps": 1000,
    }


def synthetic_results(tasks=TASKS, sizes=SIZES, ablation=True, seed=0) -> dict:
    """A results document of ``run_experiment``'s shape with random per-run values."""
    rng = np.random.default_rng(seed)
    cells = [_cell(rng, t, s, a) for s in sizes for a in ("original", "modified") for t in tasks]
    by_key = {(c["task"], c["size"], c["algorithm"]): c for c in cells}
    comparisons = [compare(by_key[(t, s, "modified")], by_key[(t, s, "original")]) for s in sizes for t in tasks]
    variants = []
    if ablation:
        size = max(sizes)
        for option, value in ABLATIONS:
            for t in tasks:
                c = _cell(rng, t, size, "modified", shift=0.02, **{option: value})
                c["ablation"] = {"option": option, "value": value}
                base = by_key[(t, size, "modified")]
                vs = {m: welch(c["metrics"][m]["values"], base["metrics"][m]["values"]) for m in LEGIBILITY_METRICS}
                vs["episode_all_goals_found"] = welch(c["metrics"]["episode_all_goals_found"]["values"],
                                                      base["metrics"]["episode_all_goals_found"]["values"])
                vs["final_reward"] = welch(c["metrics"]["reward_over_time"][-1]["values"],
                                           base["metrics"]["reward_over_time"][-1]["values"])
                c["versus_default"] = vs
                variants.append(c)
    return {
        "schema": SCHEMA,
        "wall_seconds": 12.5,
        "main_wall_seconds": 4.25,
        "versions": {"legiq_torch": "0.1.0", "torch": "test"},
        "seed": 0,
        "spec": {"runs": RUNS, "tasks": list(tasks), "sizes": list(sizes), "seed": 0, "device": "cpu", "options": {},
                 "ablation": ablation},
        "device": "cpu",
        "loops": [{"size": s, "algorithm": a, "wall_seconds": 1.0} for s in sizes for a in ("original", "modified")],
        "cells": cells,
        "comparisons": comparisons,
        "ablation": variants,
    }


def comp(lo, hi, relative=None):
    """A Welch comparison with interval [lo, hi] (its mean the midpoint)."""
    diff = (lo + hi) / 2
    out = {"difference": diff, "ci95": [lo, hi], "excludes_zero": bool(lo > 0 or hi < 0),
           "relative": diff if relative is None else relative[0],
           "relative_ci95": [lo, hi] if relative is None else list(relative[1:])}
    return out


@pytest.fixture(scope="module")
def results() -> dict:
    return synthetic_results()


@pytest.fixture(scope="module")
def made(results, tmp_path_factory):
    """Figures (trajectories of classic 3 through the fast reference engine) and the report."""
    out = tmp_path_factory.mktemp("report")
    figures = make_figures(results, out / "figures", trajectory_task=("classic", 3), trajectory_engine="reference")
    report = write_report(results, out, figures)
    return out, figures, report


# -- claim rules ------------------------------------------------------------------------


def test_magnitude_agrees_when_the_papers_value_lies_in_our_interval():
    assert verdict_magnitude(comp(0.3, 0.5), 0.4, margin=0.1) == AGREES


def test_magnitude_agrees_when_our_mean_is_within_the_papers_margin():
    assert verdict_magnitude(comp(0.36, 0.38), 0.4, margin=0.03) == AGREES


def test_magnitude_is_partly_when_significant_with_the_papers_sign_but_off_in_size():
    assert verdict_magnitude(comp(0.05, 0.1), 0.33, margin=0.03) == PARTLY


def test_magnitude_does_not_agree_with_the_opposite_sign_or_no_significance():
    assert verdict_magnitude(comp(-0.14, -0.05), 0.4, margin=0.1) == DISAGREES
    assert verdict_magnitude(comp(-0.05, 0.1), 0.4, margin=0.1) == DISAGREES


def test_magnitude_reads_the_relative_difference_when_asked():
    w = comp(-5.0, -3.0, relative=(-0.32, -0.45, -0.2))
    assert verdict_magnitude(w, -0.30, margin=0.10, relative=True) == AGREES
    assert verdict_magnitude(w, -0.30, margin=0.10) == PARTLY  # -4.0 episodes is far from -0.3


def test_no_difference_agrees_with_an_interval_across_zero():
    assert verdict_no_difference([comp(-0.1, 0.05)]) == AGREES


def test_no_difference_does_not_agree_with_an_interval_above_zero():
    assert verdict_no_difference([comp(0.1, 0.2)]) == DISAGREES


def test_no_difference_over_several_comparisons_is_partly_when_only_some_differ():
    assert verdict_no_difference([comp(-0.1, 0.05), comp(0.1, 0.2)]) == PARTLY


def test_direction_needs_significance_with_the_claimed_sign():
    assert verdict_direction([comp(0.1, 0.2), comp(0.2, 0.3)], +1) == AGREES
    assert verdict_direction([comp(0.1, 0.2), comp(-0.1, 0.3)], +1) == PARTLY
    assert verdict_direction([comp(0.1, 0.2)], -1) == DISAGREES


def test_nan_comparisons_give_no_data_not_a_verdict():
    nan = {"difference": math.nan, "ci95": [math.nan, math.nan], "excludes_zero": False,
           "relative": math.nan, "relative_ci95": [math.nan, math.nan]}
    assert verdict_no_difference([nan]) == "no data"
    assert verdict_magnitude(nan, 0.4, 0.1) == "no data"


# -- claims on a results document ----------------------------------------------------------


def test_claims_cover_every_section_vi_claim_once(results):
    rows = evaluate_claims(results)
    ids = [r.id for r in rows]
    assert len(ids) == len(set(ids))
    for expected in ("A1", "A2", "A3", "A4", "B1", "B2", "B3", "B1m", "B2m", "B3m", "B4", "B5", "B6", "B7",
                     "C1a", "C1b", "C1c", "C1d", "C1e", "C1f", "C2a", "C2b", "C2c", "C2d", "C2e", "C2f", "C2g",
                     "D1", "D2", "D3"):
        assert expected in ids


def test_claims_whose_task_or_size_was_not_run_say_not_run(results):
    rows = {r.id: r for r in evaluate_claims(results)}
    for missing in ("A2", "B2", "B3", "B4", "C1c", "C1d", "C1e", "C2b", "C2d", "C2e", "C2g"):
        assert rows[missing].verdict == NOT_RUN, missing
        assert rows[missing].ours == "not run"
    assert rows["B1"].verdict != NOT_RUN  # classic 3 was run
    assert "not run: behind 5, behind 9" in rows["A1"].ours


def test_a_claim_follows_the_comparison_in_the_results(results):
    rows = {r.id: r for r in evaluate_claims(results)}
    w = next(c for c in results["comparisons"] if c["task"] == "classic")["observer"]["exploit_minus_explore_legibility"]
    assert rows["B1"].verdict == verdict_magnitude(w, 0.12, 0.03)
    assert f"{w['difference']:+.3f}" in rows["B1"].ours


def test_agent_reading_uses_the_agent_comparisons(results):
    rows = {r.id: r for r in evaluate_claims(results, reading="agent")}
    w = next(c for c in results["comparisons"] if c["task"] == "classic")["agent"]["exploit_minus_explore_legibility"]
    assert rows["B1"].verdict == verdict_magnitude(w, 0.12, 0.03)


# -- figures -------------------------------------------------------------------------------------


def test_make_figures_writes_nonempty_pngs_with_the_expected_names(made):
    out, figures, _ = made
    names = {p.name for p in figures}
    expected = set(FIGURE_NAMES.values()) | {reward_figure_name(t) for t in TASKS} | {trajectory_figure_name("classic", 3)}
    assert names == expected
    for path in figures:
        assert path.parent == out / "figures"
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_shortest_paths_of_classic_5_are_all_the_monotone_paths():
    task = paper_task("classic", 5)
    paths = shortest_paths(task, 0)
    assert len(paths) == 15  # 4 down and 2 left in any order
    distance = task.distances[0].tolist()
    for p in paths:
        assert p[0] == task.start and p[-1] == task.goals[0] and len(p) == 7
        assert all(distance[b] == distance[a] - 1 for a, b in zip(p, p[1:]))


def test_least_and_most_legible_paths_bound_every_shortest_path():
    task = paper_task("classic", 5)
    least, most = least_and_most_legible_paths(task, 0)
    scores = [path_legibility(task, p, 0) for p in shortest_paths(task, 0)]
    assert path_legibility(task, least, 0) == pytest.approx(min(scores))
    assert path_legibility(task, most, 0) == pytest.approx(max(scores))
    assert most[1] == task.start - 1  # the most legible path turns towards G1 at once
    assert least[1] == task.start + task.size  # the least legible one goes straight down first


def test_learner_and_reference_engines_give_the_same_episodes():
    task = paper_task("classic", 3)
    config = paper_config("modified", 3, episodes=4)
    episodes = learning_episodes(task, config, seed=0, engine="learner")
    assert episodes == learning_episodes(task, config, seed=0, engine="reference")
    assert [e["episode"] for e in episodes] == [0, 1, 2, 3]
    for e in episodes:
        assert e["cells"][0] == task.start and len(e["cells"]) == len(e["explore"]) + 1
        assert (e["goal"] >= 0) == (e["cells"][-1] in task.goals)


# -- the report -------------------------------------------------------------------------------------


def test_report_has_the_claim_table_with_one_row_per_claim(made, results):
    _, _, report = made
    text = report.read_text()
    assert "| id | section | claim | paper | ours (mod - orig, 95% CI) | verdict | rule |" in text
    for row in evaluate_claims(results):
        lines = [line for line in text.splitlines() if line.startswith(f"| {row.id} |")]
        assert len(lines) == 1, row.id
        assert f"**{row.verdict}**" in lines[0]
    assert "Rules (applied by" in text and "**magnitude**" in text


def test_report_shows_not_run_for_claims_outside_the_results(made):
    text = made[2].read_text()
    line = next(line for line in text.splitlines() if line.startswith("| A2 |"))
    assert "not run" in line


def test_report_has_the_ablation_table_with_every_option(made, results):
    text = made[2].read_text()
    assert "## Ablation: each DESIGN.md option switched" in text
    header = next(line for line in text.splitlines() if line.startswith("| option switched | task |"))
    assert "final_reward" not in header and "reward, last 20%" in header
    for option, value in ABLATIONS:
        rows = [line for line in text.splitlines() if line.startswith(f"| `{option}={value}` |")]
        assert len(rows) == len(TASKS)


def test_report_links_only_to_figures_that_exist(made):
    out, figures, report = made
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report.read_text())
    assert sorted(links) == sorted(f"figures/{p.name}" for p in figures)
    for link in links:
        assert (out / link).is_file()


def test_report_lists_what_was_run_from_the_results(made, results):
    text = made[2].read_text()
    assert "## What was run" in text
    assert "| 3 | 50 | 25 | 0.025 | 0.050 |" in text  # the paper's size-3 schedule
    assert "Seed: 0; device: cpu." in text
    assert "torch test" in text  # versions come from the results


def test_report_explains_the_claims_that_do_not_agree(made, results):
    text = made[2].read_text()
    section = text.split("## Where we do not reproduce the paper and why we think so", 1)[1].split("\n## ", 1)[0]
    off = [r for r in evaluate_claims(results) if r.verdict in (DISAGREES, PARTLY)]
    assert off, "the synthetic results should disagree somewhere"
    for r in off:
        assert f"`{r.id}`" in section
    assert "Why we think so" in section


def test_report_is_deterministic_for_the_same_results(results, made):
    out, figures, report = made
    assert render_report(results, out, figures) == report.read_text()


def test_report_numbers_come_from_the_results():
    a = render_report(synthetic_results(seed=1), "/tmp/x")
    b = render_report(synthetic_results(seed=2), "/tmp/x")
    assert a != b


def test_report_handles_results_without_ablation_and_nan_values(tmp_path):
    results = synthetic_results(tasks=("between",), ablation=False)
    cell = results["cells"][0]
    nan_summary = mean_ci([math.nan] * RUNS)
    cell["metrics"]["exploit_legibility_both_minus_one"] = nan_summary
    results["comparisons"][0]["observer"]["exploit_legibility_both_minus_one"] = welch([math.nan] * RUNS, [1.0] * RUNS)
    path = write_report(results, tmp_path)
    text = path.read_text()
    assert "No ablation in these results" in text
    assert "n/a" in text
