"""The compiled loops' streamed metrics tally (``run(tally=True)``) against the compiled walk over the
same learning's step records: every array equal bit for bit, for both algorithms, both distance
rules, batches mixing shaping options, four goals and a step limit, and any runs' records kept."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from legiq_torch import load_task, paper_task
from legiq_torch.agents.learners import make_learner
from legiq_torch.core.config import paper_config
from legiq_torch.core.layout_files import layouts_dir
from legiq_torch.core.scores import ShapingOptions
from legiq_torch.results.metrics import compiled_tally, metrics_of_tally, run_metrics

_FIELDS = ("sums", "counts", "goals", "episode_steps", "grid_sums", "grid_counts", "episode_sums", "episode_counts")


def _mixed(runs: int) -> ShapingOptions:
    return ShapingOptions.per_run(
        [ShapingOptions(normalize=b % 2 == 1, q_squash="paper" if b % 3 == 0 else "logistic",
                        unknown_score="prior_times_q" if b % 4 == 1 else "prior", min_goals=1 + b % 2)
         for b in range(runs)])


def _streamed_and_walked(tasks, cfg, runs, normalize=False, limit=None, **kwargs):
    """``(streamed, walked)``: the tally of one learning, streamed, and walked over its records."""
    learner = make_learner(tasks, cfg, runs, **kwargs)
    result = learner.run(progress=False, backend="compiled", tally=True, max_batched_steps=limit)
    return result.tally, compiled_tally(result.records, learner.params, cfg.episodes, normalize)


def _assert_equal(streamed, walked) -> None:
    for name in _FIELDS:
        a, b = getattr(streamed, name), getattr(walked, name)
        assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True), name


@pytest.mark.parametrize("algorithm", ["original", "modified"])
@pytest.mark.parametrize("distances", ["paper", "relaxed"])
def test_the_streamed_tally_is_the_walk_over_the_records_on_a_mixed_batch(algorithm, distances):
    tasks = [paper_task(name, 5) for name in ("classic", "behind", "between")]
    cfg = paper_config(algorithm, 5, episodes=30, dtype="float32", distances=distances)
    shaping = _mixed(6)
    streamed, walked = _streamed_and_walked(tasks, cfg, 6, shaping.normalize, seed=5, shaping=shaping,
                                            decays=[0.05 * (b % 3) for b in range(6)])
    _assert_equal(streamed, walked)
    assert streamed.counts[2].sum() > 0 and (streamed.goals >= 0).any()  # the agent reading is compared too


@pytest.mark.parametrize("algorithm", ["original", "modified"])
def test_the_streamed_tally_counts_the_unfinished_episode_at_a_step_limit_with_four_goals(algorithm):
    task = load_task(layouts_dir() / "corners_9.txt")
    cfg = paper_config(algorithm, 9, episodes=12, dtype="float64")
    streamed, walked = _streamed_and_walked(task, cfg, 3, seed=2, limit=250)
    _assert_equal(streamed, walked)
    assert streamed.episode_steps.sum() == 3 * 250  # every run was cut mid-learning


def test_a_learning_without_records_gives_the_same_metrics_and_tables():
    tasks = [paper_task(name, 5) for name in ("classic", "behind")]
    cfg = paper_config("modified", 5, episodes=25)
    recorded, streamed = (make_learner(tasks, cfg, 4, seed=3) for _ in range(2))
    with_records = recorded.run(progress=False, backend="compiled")
    without = streamed.run(record=False, tally=True, progress=False, backend="compiled")
    assert without.records is None
    expected = run_metrics(with_records.records, recorded.params, cfg.episodes)
    got = metrics_of_tally(without.tally, streamed.params, cfg.episodes)
    assert expected.keys() == got.keys()
    for name in expected:
        assert np.array_equal(expected[name], got[name], equal_nan=True), name
    for name in ("q", "feedback", "distances", "known", "visit_clock", "clock"):
        assert torch.equal(getattr(recorded.state, name), getattr(streamed.state, name)), name


@pytest.mark.parametrize("backend", ["torch", "compiled"])
def test_the_records_of_listed_runs_are_those_runs_columns_of_every_runs_records(backend):
    task, cfg = paper_task("classic", 5), paper_config("original", 5, episodes=20, dtype="float64")
    every = make_learner(task, cfg, 5, seed=1).run(progress=False, backend=backend)
    some = make_learner(task, cfg, 5, seed=1).run(record=[3, 1], tally=True, progress=False, backend=backend)
    assert some.records.batch_size == torch.Size([every.steps, 2])
    for name in every.records:
        a, b = some.records[name], every.records[name][:, [1, 3]]
        assert torch.equal(a.isnan(), b.isnan()) and torch.equal(a.nan_to_num(), b.nan_to_num()), name
    assert some.tally.sums.shape[-1] == 5


def test_recording_a_run_outside_the_batch_is_a_one_line_error():
    learner = make_learner(paper_task("classic", 3), paper_config("original", 3), 2)
    with pytest.raises(ValueError, match=r"record: expected run indices in 0 \.\. 1, got \[2\]"):
        learner.run(record=[2], progress=False, backend="compiled")
