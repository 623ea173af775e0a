"""Per-run metrics from hand-made step records."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from legiq_torch import make_learner, paper_config, paper_task
from legiq_torch.results import metrics
from legiq_torch.core.grid import GridParams
from legiq_torch.core.scores import ShapingOptions
from legiq_torch.results.metrics import run_episodes, run_metrics
from support import ANY_GOALS, goals_task

FIELDS = ("active", "episode", "step", "cell", "action", "explore", "target_goal", "known_goals", "next_cell",
          "goal_entered", "run")


def records(rows: list[dict], runs: int, num_goals: int = 2) -> TensorDict:
    """Records [K, B] from per-step dicts (missing runs at a step are inactive)."""
    k = max(r["k"] for r in rows) + 1
    data = {f: torch.zeros(k, runs, dtype=torch.int32) for f in FIELDS}
    data["run"] = torch.arange(runs).expand(k, runs).clone()
    data["target_goal"] -= 1
    gains = torch.full((k, runs, num_goals), math.nan)
    for r in rows:
        for f in FIELDS:
            if f in r:
                data[f][r["k"], r["b"]] = int(r[f])
        data["active"][r["k"], r["b"]] = 1
        gains[r["k"], r["b"]] = torch.tensor(r.get("gain", [math.nan] * num_goals))
    td = TensorDict({f: v.bool() if f in ("active", "explore") else v for f, v in data.items()}, batch_size=[k, runs])
    td["legibility_gain"] = gains
    return td


def classic_3_rows(b: int = 0) -> list[dict]:
    # Episode 0 (knows no goal, explores): 1 -> 0 -> 3 -> 6, ends in goal 0.
    # Episode 1 (knows 1 goal, exploits, target goal 1): 1 -> 2 -> 5 -> 8, ends in goal 1.
    # Episode 2 (knows 2 goals, exploits, target goal 0): 1 -> 4, truncated (no goal).
    rows, k = [], 0
    for episode, (cells, explore, known, goal, target) in enumerate(
        [([1, 0, 3, 6], True, 0, 0, -1), ([1, 2, 5, 8], False, 1, 1, 1), ([1, 4], False, 2, -1, 0)]
    ):
        for t, (s, x) in enumerate(zip(cells, cells[1:])):
            last = t == len(cells) - 2
            rows.append(dict(k=k, b=b, episode=episode, step=t, cell=s, next_cell=x, explore=explore,
                             known_goals=known, goal_entered=goal if last else -1, target_goal=target))
            k += 1
    return rows


def test_run_metrics_on_hand_made_records_of_classic_3():
    task = paper_task("classic", 3)
    post = task.observer_posterior()  # [S, G]
    metrics = run_metrics(records(classic_3_rows(), 1), GridParams.build(task, 1), episodes=5)
    explore_values = [post[0, 0], post[3, 0], post[6, 0]]  # episode 0, goal 0
    exploit_values = [post[2, 1], post[5, 1], post[8, 1]]  # episode 1, goal 1
    assert metrics["observer/mean_step_legibility"][0] == pytest.approx(float(sum(explore_values + exploit_values)) / 6)
    assert metrics["observer/exploit_legibility"][0] == pytest.approx(float(sum(exploit_values)) / 3)
    assert metrics["observer/explore_legibility"][0] == pytest.approx(float(sum(explore_values)) / 3)
    assert metrics["observer/exploit_minus_explore_legibility"][0] == pytest.approx(
        float(sum(exploit_values)) / 3 - float(sum(explore_values)) / 3)
    # No exploitation step of an episode that knew both goals ended in a goal: no value.
    assert math.isnan(metrics["observer/exploit_legibility_both_minus_one"][0])
    assert metrics["episode_all_goals_found"][0] == 2.0  # both visited by the end of episode 2 (from 1)
    assert not metrics["censored"][0]
    # Returns per episode: 10, 10, 0, 0, 0 (episodes 3, 4 never ran); 5 slices of 1 episode.
    assert [metrics[f"reward_slice_{j}"][0] for j in range(1, 6)] == [10.0, 10.0, 0.0, 0.0, 0.0]
    assert metrics["reward_mean"][0] == pytest.approx(4.0)
    assert metrics["no_goal_episode_fraction"][0] == pytest.approx(3 / 5)
    assert metrics["episode_steps"][0].tolist() == [3.0, 3.0, 1.0, 0.0, 0.0]


def test_target_reading_keeps_the_episodes_that_reached_no_goal():
    task = paper_task("classic", 3)
    post = task.observer_posterior()
    metrics = run_metrics(records(classic_3_rows(), 1), GridParams.build(task, 1), episodes=5)
    # Episode 0 has no target: its ending goal 0; episode 1 targets goal 1; the truncated
    # episode 2 targets goal 0 and is kept: both goals known, exploiting, cell 4.
    both = float(post[4, 0])
    one = float(post[2, 1] + post[5, 1] + post[8, 1]) / 3
    assert metrics["target/exploit_legibility_both_minus_one"][0] == pytest.approx(both - one)
    assert metrics["target/mean_step_legibility"][0] == pytest.approx(
        float(post[0, 0] + post[3, 0] + post[6, 0] + post[2, 1] + post[5, 1] + post[8, 1] + post[4, 0]) / 7)


@pytest.mark.parametrize("layout", ["classic_3", *ANY_GOALS[1:]])
def test_run_metrics_counts_runs_that_never_find_every_goal_as_censored(layout):
    # Episode e enters goal e (one recorded move from the start): G - 1 episodes leave a goal unfound
    # (censored, counted as the episode count G + 1); one more episode entering the last goal finds
    # them all by episode G (from 1).
    task = goals_task(layout)
    num_goals = task.num_goals
    rows = [dict(k=g, b=0, episode=g, step=0, cell=task.start, next_cell=goal, goal_entered=g, known_goals=g)
            for g, goal in enumerate(task.goals)]
    params = GridParams.build(task, 1)
    missing_one = run_metrics(records(rows[:-1], 1, num_goals), params, episodes=num_goals + 1)
    assert missing_one["censored"][0] and missing_one["episode_all_goals_found"][0] == num_goals + 1
    every = run_metrics(records(rows, 1, num_goals), params, episodes=num_goals + 1)
    assert not every["censored"][0] and every["episode_all_goals_found"][0] == num_goals


@pytest.mark.parametrize("layout", ANY_GOALS)
def test_observer_posterior_is_a_distribution_over_every_goal(layout):
    # softmax_g over all G goals: rows sum to 1; at a goal cell that goal has probability 1.
    # At the start the path is empty: the posterior is softmax_g(0) = 1/G for every goal.
    task = goals_task(layout)
    post = task.observer_posterior().to(torch.float64)  # [S, G]
    free = [s for s in range(task.num_states) if s not in task.walls]
    assert torch.allclose(post[free].sum(dim=1), torch.ones(len(free), dtype=torch.float64))
    assert torch.equal(post[list(task.goals)], torch.eye(task.num_goals, dtype=torch.float64))
    assert post[task.start].tolist() == pytest.approx([1 / task.num_goals] * task.num_goals)


def _plain_metrics(task, records_, episodes):
    """Per run, in plain Python: the episode (from 1) by which every goal was found, and the observer
    exploitation legibility with every goal known minus with one known (episodes that ended in a goal)."""
    post = task.observer_posterior().tolist()
    found, both_minus_one = [], []
    for b in range(records_.batch_size[1]):
        taken = records_["active"][:, b]
        keys = ("episode", "next_cell", "explore", "known_goals", "goal_entered")
        columns = [records_[key][taken, b].tolist() for key in keys]
        rows = [dict(zip(keys, values)) for values in zip(*columns)]
        ending = {r["episode"]: r["goal_entered"] for r in rows if r["goal_entered"] >= 0}
        seen, when = set(), episodes
        for e in range(episodes):
            if e in ending:
                seen.add(ending[e])
            if len(seen) == task.num_goals:
                when = e + 1
                break
        found.append(when)
        means = []
        for count in (task.num_goals, 1):
            values = [post[r["next_cell"]][ending[r["episode"]]] for r in rows
                      if not r["explore"] and r["known_goals"] == count and r["episode"] in ending]
            means.append(sum(values) / len(values) if values else math.nan)
        both_minus_one.append(means[0] - means[1])
    return found, both_minus_one


@pytest.mark.parametrize("layout", ANY_GOALS)
def test_run_metrics_of_a_learner_equal_a_plain_recount_for_any_goal_count(layout):
    task = goals_task(layout)
    episodes = 30
    cfg = paper_config("modified", 5, episodes=episodes, dtype="float64")
    result = make_learner(task, cfg, 4, seed=3).run(progress=False)
    metrics = run_metrics(result.records, GridParams.build(task, 4), episodes)
    found, both_minus_one = _plain_metrics(task, result.records, episodes)
    assert metrics["episode_all_goals_found"].tolist() == found
    assert np.allclose(metrics["observer/exploit_legibility_both_minus_one"], both_minus_one, equal_nan=True)
    assert np.isfinite(both_minus_one).any()  # some run exploited with every goal known and with one
    assert not metrics["censored"].all()


def test_metrics_of_a_column_slice_equal_those_of_the_whole_batch():
    task = paper_task("classic", 3)
    whole = records(classic_3_rows(0) + [dict(r, b=1) for r in classic_3_rows(1)][:4], 2)
    params = GridParams.build(task, 2)
    everything = run_metrics(whole, params, episodes=5)
    second = run_metrics(whole[:, 1:2], params, episodes=5)
    for key, values in second.items():
        assert np.allclose(values, everything[key][1:2], equal_nan=True), key


def test_run_episodes_lists_each_episode_from_its_first_cell():
    episodes = run_episodes(records(classic_3_rows(), 1), 0)
    assert [e["cells"] for e in episodes] == [[1, 0, 3, 6], [1, 2, 5, 8], [1, 4]]
    assert [e["goal"] for e in episodes] == [0, 1, -1]
    assert episodes[0]["explore"] == [True, True, True]


def test_run_episodes_shown_keeps_the_first_and_last_episodes_that_ended_in_a_goal():
    learner = make_learner(paper_task("classic", 5), paper_config("original", 5, episodes=40), 3, seed=2)
    records = learner.run(progress=False).records
    for run in range(3):
        every = run_episodes(records, run)
        ended = [e for e in every if e["goal"] >= 0]  # episodes 0 .. 39, most of them ending in a goal
        assert len(ended) > 8
        assert run_episodes(records, run, shown=3) == ended[:3] + ended[-3:]
        assert run_episodes(records, run, shown=1) == [ended[0], ended[-1]]
        assert run_episodes(records, run, shown=len(ended)) == ended  # no episode twice


@pytest.mark.parametrize("backend", ["torch", "compiled"])  # [K, B] rows in memory, or each run's steps together
@pytest.mark.parametrize("layouts", [("classic_5", "behind_5"), ("ring3goals_5",), ("edge4goals_5",)])
def test_compiled_walk_and_vectorized_tally_give_the_same_metrics_on_a_learners_records(
        monkeypatch, layouts, backend):
    assert metrics.compiled_available()  # the test extra installs numba: the compiled walk is the default
    config = paper_config("modified", 5, episodes=30)
    runs = 6
    shaping = ShapingOptions.per_run([ShapingOptions(**{**config.shaping(), "normalize": b % 2 == 0})
                                      for b in range(runs)], "cpu")
    tasks = [goals_task(layout) for layout in layouts]
    learner = make_learner(tasks, config, runs, seed=4, shaping=shaping)
    records = learner.run(progress=False, backend=backend).records
    for columns in (slice(0, runs), slice(1, 4)):
        compiled = run_metrics(records[:, columns], learner.params, config.episodes, shaping.normalize)
        monkeypatch.setattr(metrics, "compiled_available", lambda: False)
        plain = run_metrics(records[:, columns], learner.params, config.episodes, shaping.normalize)
        monkeypatch.undo()
        assert compiled.keys() == plain.keys()
        for key, values in compiled.items():
            assert values.dtype == plain[key].dtype, key
            if key.startswith("agent/"):  # exp and log of the C library against torch's: the last bit may differ
                np.testing.assert_allclose(values, plain[key], rtol=1e-13, atol=0, err_msg=key)
            else:
                assert values.tobytes() == plain[key].tobytes(), key


def test_a_step_outside_the_learners_episodes_is_an_index_error_not_a_stray_write():
    # classic 3's hand-made records have episodes 0, 1, 2: with episodes=2 the third lies outside.
    task = paper_task("classic", 3)
    with pytest.raises(IndexError, match="outside the learner's"):
        run_metrics(records(classic_3_rows(), 1), GridParams.build(task, 1), episodes=2)


def test_the_legibility_trend_is_the_slope_of_the_per_episode_exploit_legibility():
    # Three exploit episodes of classic 3, each ending in a goal: 1 -> 0 -> 3 -> 6 (goal 0), 1 -> 2 -> 5 -> 8
    # (goal 1), 1 -> 4 -> 7 -> 6 (goal 0), at x = 0, 1/2, 1 of the phase. With three equally spaced points the
    # least-squares slope is (y2 - y0) / (1 - 0): the last episode's mean minus the first's.
    task = paper_task("classic", 3)
    post = task.observer_posterior()
    rows, k = [], 0
    for episode, (cells, goal) in enumerate([([1, 0, 3, 6], 0), ([1, 2, 5, 8], 1), ([1, 4, 7, 6], 0)]):
        for t, (s, x) in enumerate(zip(cells, cells[1:])):
            rows.append(dict(k=k, b=0, episode=episode, step=t, cell=s, next_cell=x, explore=False, known_goals=2,
                             goal_entered=goal if t == len(cells) - 2 else -1, target_goal=goal))
            k += 1
    out = run_metrics(records(rows, 1), GridParams.build(task, 1), episodes=3)
    first, last = float(post[[0, 3, 6], 0].mean()), float(post[[4, 7, 6], 0].mean())
    assert out["exploit_legibility_trend"][0] == pytest.approx(last - first)
    assert math.isnan(run_metrics(records(classic_3_rows(), 1), GridParams.build(task, 1), 5)
                      ["exploit_legibility_trend"][0])  # one exploit episode ended in a goal: no trend
