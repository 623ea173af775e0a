"""The paper's metrics (docs/algorithms.md section 5), per run, from the step records.

Legibility of a step is the legibility of the cell it entered, for one goal
of its episode, under three readings:

* **observer** (the headline): the Dragan posterior ``P(G* | S' -> x)`` with
  the task's exact distances and a uniform prior
  (:meth:`legiq_torch.core.tasks.Task.observer_posterior`), ``G*`` the goal the
  episode ended in; episodes that end in no goal are left out (their share is
  ``no_goal_episode_fraction``, shown beside every legibility number);
* **target**: the same posterior for the episode's target goal ``E`` (the
  modified algorithm's; the original has none, so ``G*``), and for episodes
  with neither the chance level ``1 / G``: no episode is left out;
* **agent**: the section 3 score ``L(x, G*)`` with the agent's own tables at
  the time of the step (:func:`legiq_torch.core.scores.agent_legibility`); steps
  whose ``G*`` the agent did not know yet have no agent score.

Each reading gives per run: exploitation legibility with both goals known
minus one goal known (section VI.A), exploitation minus exploration
legibility (VI.B) and its two parts, and the mean over all steps.

Examples:
    >>> READINGS, LEGIBILITY_METRICS[:2]
    (('observer', 'target', 'agent'), ('exploit_legibility_both_minus_one', 'exploit_minus_explore_legibility'))
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import torch

from legiq_torch.backends.selection import compiled_available
from legiq_torch.core.grid import GOAL_REWARD, GridParams
from legiq_torch.core.scores import agent_legibility, log_prior_table

if TYPE_CHECKING:
    from tensordict import TensorDict

    from legiq_torch.results.step_records import StepRecords

    # ``[K, B]`` step records: a fast loop's, or a TensorDict with the same fields (the DQN trainings')
    Records = StepRecords | TensorDict

SLICES = 5  # reward over time: 20% slices of the episodes
READINGS = ("observer", "target", "agent")
LEGIBILITY_METRICS = (
    "exploit_legibility_both_minus_one",
    "exploit_minus_explore_legibility",
    "mean_step_legibility",
    "exploit_legibility",
    "explore_legibility",
)

TRAJECTORY_EPISODES = 3  # a cell's trajectory: the first and the last 3 episodes that ended in a goal
# The record fields the metrics read.
_FIELDS = ("run", "episode", "step", "cell", "explore", "known_goals", "target_goal", "next_cell", "goal_entered",
           "legibility_gain")


def taken_steps(records: Records, fields: tuple[str, ...] = _FIELDS) -> dict[str, torch.Tensor]:
    """The ``[N]`` steps actually taken (``records["active"]``), flattened across runs: each of the
    ``fields`` (the ones the metrics read by default) to its ``[N]`` column (``[N, G]`` for
    ``legibility_gain``)."""
    records = records.cpu()
    taken = _taken_rows(records)
    return {key: _rows_of(records, key, taken) for key in fields}


def _taken_rows(records: Records) -> torch.Tensor:
    """``[N]`` the rows of the taken steps (``records["active"]``) among the ``[K * B]`` flattened records."""
    return records["active"].flatten().nonzero().squeeze(1)


def _rows_of(records: Records, key: str, rows: torch.Tensor) -> torch.Tensor:
    """Field ``key`` of the flattened records at ``rows`` ``[N]``: ``[N]`` (``[N, G]`` for ``legibility_gain``)."""
    return records[key].flatten(0, 1).index_select(0, rows)


def episode_goals(steps: dict[str, torch.Tensor], runs: int, episodes: int) -> torch.Tensor:
    """``[B, E]`` the goal each episode ended in (-1 none), from taken steps."""
    column = steps["column"] if "column" in steps.keys() else steps["run"].long()
    entered = steps["goal_entered"].long()
    hit = entered >= 0  # the steps that entered a goal: the only ones that raise the maximum
    goal = torch.full((runs * episodes,), -1, dtype=torch.int64)
    goal.scatter_reduce_(0, column[hit] * episodes + steps["episode"][hit].long(), entered[hit], "amax")
    return goal.view(runs, episodes)


def masked_group_sums(group: np.ndarray, groups: int, values: np.ndarray,
                      masks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per group, the sum and the count of the ``values[N]`` selected by each
    mask of ``masks`` ``[M, N]`` (bool), ``group[N]`` in ``[0, groups)``; each
    sum adds its values in step order (numpy's ``bincount``), as the compiled
    walk does.

    Returns:
        ``([M, groups], [M, groups])`` float64 sums and counts.

    Examples:
        >>> sums, counts = masked_group_sums(np.array([0, 2, 0]), 3, np.array([0.5, 1.0, 2.0]),
        ...                                  np.array([[True, True, True], [False, True, True]]))
        >>> sums.tolist(), counts.tolist()
        ([[2.5, 0.0, 1.0], [2.0, 0.0, 1.0]], [[2.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
    """
    group, values = np.ascontiguousarray(group, dtype=np.int64), np.ascontiguousarray(values, dtype=np.float64)
    sums = np.stack([np.bincount(group[m], values[m], minlength=groups) for m in masks]).astype(np.float64)
    counts = np.stack([np.bincount(group[m], minlength=groups) for m in masks]).astype(np.float64)
    return sums.reshape(len(masks), groups), counts.reshape(len(masks), groups)


def step_legibility(
    steps: dict[str, torch.Tensor], params: GridParams, goals: torch.Tensor, normalize: bool | torch.Tensor
) -> dict[str, torch.Tensor]:
    """Legibility of every ``[N]`` taken step under each reading (nan where a
    step has no score: observer and agent outside episodes that ended in a goal,
    agent where the goal was unknown to it); ``"ended"`` ``[N]`` bool marks the
    steps of episodes that ended in a goal. ``normalize`` is the agent's option
    (or ``[B]``, each run's), used for its own score."""
    run, column = steps["run"].long(), steps["column"]
    gstar = goals.view(-1).index_select(0, column * goals.shape[1] + steps["episode"].long())  # [N]
    ended = gstar >= 0
    posterior = params.observer_posterior.cpu().to(torch.float64)  # [cells of every grid, G]
    num_goals = posterior.shape[1]
    rows = (params.row_offset.cpu().index_select(0, run) + steps["next_cell"].long()) * num_goals  # [N]

    def on_goal(goal: torch.Tensor) -> torch.Tensor:  # [N] P(goal | S' -> x) of each step's cell x
        return posterior.take(rows + goal.clamp(min=0))

    observer = torch.where(ended, on_goal(gstar), math.nan)
    target = steps["target_goal"].long()
    aim = torch.where(target >= 0, target, gstar)
    on_target = torch.where(aim >= 0, on_goal(aim), 1.0 / num_goals)
    normalize = normalize.cpu().index_select(0, run) if isinstance(normalize, torch.Tensor) else normalize
    agent = agent_legibility(steps["legibility_gain"], steps["step"].long() + 1, normalize, goal=gstar.clamp(min=0))
    agent = torch.where(ended, agent, math.nan)
    return {"observer": observer, "target": on_target, "agent": agent, "ended": ended}


@dataclass
class StepTally:
    """What the metrics need of a batch's taken steps, summed per run in step order.

    Attributes:
        sums: ``[3, 5, B]`` float64, per reading of :data:`READINGS` and mask of :data:`MASKS`, the sum of
            the steps' legibility (steps without a score left out).
        counts: ``[3, 5, B]`` float64, how many steps each sum adds.
        goals: ``[B, E]`` int64, the goal each episode ended in (-1 none).
        episode_steps: ``[B, E]`` float64, the steps of each episode.
        grid_sums: ``[2, B, S]`` float64, the observer legibility summed per cell entered, by exploit
            and explore steps of episodes that ended in a goal.
        grid_counts: ``[4, B, S]`` float64, the steps counted by ``grid_sums``, then every exploit
            and every explore step entering each cell.
        episode_sums: ``[B, E]`` float64, the observer legibility of each episode's exploit steps summed
            (episodes that ended in a goal), for the trend over the learning phase.
        episode_counts: ``[B, E]`` float64, the steps counted by ``episode_sums``.
    """

    sums: np.ndarray
    counts: np.ndarray
    goals: np.ndarray
    episode_steps: np.ndarray
    grid_sums: np.ndarray
    grid_counts: np.ndarray
    episode_sums: np.ndarray
    episode_counts: np.ndarray

    @classmethod
    def zeros(cls, runs: int, episodes: int, states: int) -> "StepTally":
        """The tally of no step of ``runs`` runs (goals -1: none entered)."""
        sums = (len(READINGS), len(MASKS), runs)
        return cls(np.zeros(sums), np.zeros(sums), np.full((runs, episodes), -1, dtype=np.int64),
                   np.zeros((runs, episodes)), np.zeros((2, runs, states)), np.zeros((4, runs, states)),
                   np.zeros((runs, episodes)), np.zeros((runs, episodes)))

    def arrays(self) -> tuple[np.ndarray, ...]:
        """The eight arrays in field order (the order the compiled loop and walk write them)."""
        return (self.sums, self.counts, self.goals, self.episode_steps, self.grid_sums, self.grid_counts,
                self.episode_sums, self.episode_counts)

    def columns(self, first: int, last: int) -> "StepTally":
        """The tally of runs ``first .. last - 1`` (views).

        Examples:
            >>> StepTally.zeros(4, 2, 3).columns(1, 3).grid_counts.shape
            (4, 2, 3)
        """
        runs = slice(first, last)
        return StepTally(self.sums[..., runs], self.counts[..., runs], self.goals[runs], self.episode_steps[runs],
                         self.grid_sums[:, runs], self.grid_counts[:, runs], self.episode_sums[runs],
                         self.episode_counts[runs])


# The step masks of each reading's sums: exploit with every goal known, exploit with one goal known,
# exploit, explore, every step.
MASKS = ("exploit_every_goal_known", "exploit_one_goal_known", "exploit", "explore", "every")


def vectorized_tally(steps: dict[str, torch.Tensor], params: GridParams, runs: int, episodes: int,
                     normalize: bool | torch.Tensor) -> StepTally:
    """The :class:`StepTally` of taken ``steps`` (:func:`taken_steps` with a ``"column"``), by whole-batch
    torch and numpy passes (:func:`masked_group_sums`)."""
    goals = episode_goals(steps, runs, episodes)  # [B, E]
    legibility = step_legibility(steps, params, goals, normalize)
    num_goals, num_states = params.num_goals, params.num_states
    run, episode = steps["column"].numpy(), steps["episode"].numpy().astype(np.int64)
    explore, known = steps["explore"].numpy(), steps["known_goals"].numpy()
    exploit = ~explore
    masks = np.stack([exploit & (known == num_goals), exploit & (known == 1), exploit, explore,
                      np.ones_like(explore)])
    sums, counts = zip(*(masked_group_sums(run, runs, values, masks & ~np.isnan(values))
                         for values in (legibility[reading].numpy() for reading in READINGS)))
    _, (per_episode,) = masked_group_sums(run * episodes + episode, runs * episodes, np.zeros(run.shape),
                                          np.ones((1, run.size), dtype=bool))
    cell = run * num_states + steps["next_cell"].numpy()
    observer, scored = legibility["observer"].numpy(), legibility["ended"].numpy()
    grid_sums, grid_counts = masked_group_sums(cell, runs * num_states, observer,
                                               np.stack([exploit & scored, explore & scored, exploit, explore]))
    (trend_sums,), (trend_counts,) = masked_group_sums(run * episodes + episode, runs * episodes, observer,
                                                        (exploit & scored)[None])
    return StepTally(np.stack(sums), np.stack(counts), goals.numpy(), per_episode.reshape(runs, episodes),
                     grid_sums[:2].reshape(2, runs, num_states), grid_counts.reshape(4, runs, num_states),
                     trend_sums.reshape(runs, episodes), trend_counts.reshape(runs, episodes))


def compiled_tally(records: Records, params: GridParams, episodes: int, normalize: bool | torch.Tensor) -> StepTally:
    """The :class:`StepTally` of ``records`` ``[K, B]`` by one compiled walk over them (numba), the
    batch's columns split over the compiled loop's threads.

    Every sum adds the same values in the same order as :func:`vectorized_tally`, so the sums are
    its bit for bit, except the agent reading's: its ``exp`` and ``log`` come from the C library,
    torch's vectorised ones can differ in the last bit.
    """
    from legiq_torch.backends.metrics_walk import walk_over_threads  # deferred: the compiled walk loads numba

    records = records.cpu()
    runs = records.batch_size[1]
    num_goals, num_states = params.num_goals, params.num_states
    column = getattr(records, "written", records.__getitem__)  # StepRecords' flags as written: no bool copies
    columns = [column(key).numpy() for key in ("active", "episode", "step", "next_cell", "explore", "known_goals",
                                                "target_goal", "goal_entered", "run")]
    gains = records["legibility_gain"].numpy()
    total = params.row_offset.numel()
    per_run = (normalize.cpu() if isinstance(normalize, torch.Tensor) else torch.tensor(bool(normalize)).expand(total))
    statics = (params.observer_posterior.cpu().to(torch.float64).numpy(), params.row_offset.cpu().numpy(),
               per_run.to(torch.bool).contiguous().numpy(), log_prior_table(num_goals, torch.float64).numpy())
    tally = StepTally.zeros(runs, episodes, num_states)
    walk_over_threads(runs, tuple(columns), gains, statics, tally.arrays())
    return tally


def _means(total: np.ndarray, count: np.ndarray) -> np.ndarray:
    return np.where(count > 0, total / np.maximum(count, 1.0), math.nan)


def legibility_trend(sums: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """``[B]`` each run's trend over the learning phase: the least-squares slope of its per-episode mean
    legibility (``sums / counts``, ``[B, E]``; episodes without a step left out) on the episode's place in
    the phase, ``x = e / (E - 1)`` from 0 to 1, so the slope is the fitted change from the first episode
    to the last; nan for a run with fewer than two episodes with a value.

    Examples:
        >>> legibility_trend(np.array([[0.5, 1.2, 0.7, 0.0]]), np.array([[1.0, 2.0, 1.0, 0.0]]))  # 0.5, 0.6, 0.7
        array([0.3])
    """
    episodes = sums.shape[1]
    y = _means(sums, counts)  # [B, E]
    has = np.isfinite(y)
    x = np.where(has, np.arange(episodes) / max(episodes - 1, 1), 0.0)
    n = has.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        x_mean, y_mean = x.sum(axis=1) / n, np.where(has, y, 0.0).sum(axis=1) / n
        dx = np.where(has, x - x_mean[:, None], 0.0)
        sxx = (dx * dx).sum(axis=1)
        slope = (dx * np.where(has, y - y_mean[:, None], 0.0)).sum(axis=1) / sxx
    return np.where((n >= 2) & (sxx > 0), slope, math.nan)


def slice_means(values: torch.Tensor) -> list[torch.Tensor]:
    """The ``[B]`` mean of ``values`` ``[B, E]`` (per run and episode) over each 20% slice of the episodes,
    ``SLICES`` of them: slice ``i`` (from 0) holds the episodes ``E * i // 5`` to ``E * (i + 1) // 5 - 1``.

    Examples:
        >>> [m.tolist() for m in slice_means(torch.arange(10.0)[None])]
        [[0.5], [2.5], [4.5], [6.5], [8.5]]
    """
    episodes = values.shape[1]
    bounds = [episodes * i // SLICES for i in range(SLICES + 1)]
    return [values[:, lo:hi].mean(dim=1) for lo, hi in zip(bounds, bounds[1:])]


def run_metrics(
    records: Records, params: GridParams, episodes: int, normalize: bool | torch.Tensor = False
) -> dict[str, np.ndarray]:
    """Per-run metrics of one batch (``records`` ``[K, B]`` from a learner with
    ``episodes`` episodes and the ``normalize`` option, or ``[B]`` per run of the
    learner's whole batch), or of consecutive columns ``records[:, i:j]`` of it.

    The steps are tallied by :func:`compiled_tally` where numba imports, else by
    :func:`vectorized_tally`.

    Returns:
        ``[B]`` arrays (nan where a run has no value) named
        ``"{reading}/{metric}"`` for every reading of :data:`READINGS` and
        metric of :data:`LEGIBILITY_METRICS`, and ``episode_all_goals_found``
        (the episode, from 1, by whose end every goal was visited; the episode
        count where never), ``censored`` (bool: never), ``reward_slice_{1..5}``
        (mean return per 20% slice), ``reward_mean`` (over all episodes),
        ``no_goal_episode_fraction`` and ``exploit_legibility_trend`` (the fitted change of the
        per-episode observer legibility of exploit steps over the phase, :func:`legibility_trend`);
        ``[B, E]`` ``episode_return`` and
        ``episode_steps``; ``[B, S]`` ``visits_exploit``, ``visits_explore``
        (steps entering each cell) and ``legibility_exploit``,
        ``legibility_explore`` (their summed observer legibility).
    """
    return metrics_of_tally(records_tally(records, params, episodes, normalize), params, episodes)


def records_tally(records: Records, params: GridParams, episodes: int,
                  normalize: bool | torch.Tensor = False) -> StepTally:
    """The :class:`StepTally` of ``records`` (as :func:`run_metrics` takes them): :func:`compiled_tally`
    where numba imports, else :func:`vectorized_tally`."""
    runs = records.batch_size[1]
    first = int(records["run"][0, 0])
    if isinstance(normalize, torch.Tensor):
        mine = normalize[first : first + runs]
        if bool((mine == mine[0]).all()):
            normalize = bool(mine[0])  # one option for every run here: the agent's score computed once, not both ways
    if compiled_available():
        return compiled_tally(records, params, episodes, normalize)
    steps = taken_steps(records)
    steps["column"] = steps["run"].long() - first  # the run's column in ``records``
    return vectorized_tally(steps, params, runs, episodes, normalize)


def metrics_of_tally(tally: StepTally, params: GridParams, episodes: int) -> dict[str, np.ndarray]:
    """:func:`run_metrics`' metrics from a batch's :class:`StepTally`."""
    out: dict[str, np.ndarray] = {}
    for r, reading in enumerate(READINGS):
        both, one, exploit, explore, every = _means(tally.sums[r], tally.counts[r])
        out.update({
            f"{reading}/exploit_legibility_both_minus_one": both - one,
            f"{reading}/exploit_minus_explore_legibility": exploit - explore,
            f"{reading}/mean_step_legibility": every,
            f"{reading}/exploit_legibility": exploit,
            f"{reading}/explore_legibility": explore,
        })
    goals = torch.from_numpy(tally.goals)  # [B, E]
    episode_index = torch.arange(episodes).expand_as(goals)
    found_at = torch.stack([torch.where(goals == g, episode_index, episodes).amin(dim=1)
                            for g in range(params.num_goals)], 1)
    last_found = found_at.amax(dim=1)  # the first episode index by whose end every goal was visited
    censored = last_found >= episodes
    returns = (goals >= 0).to(torch.float64) * GOAL_REWARD  # [B, E]
    for j, mean in enumerate(slice_means(returns), start=1):
        out[f"reward_slice_{j}"] = mean.numpy()
    out.update({
        "episode_all_goals_found": torch.where(censored, episodes, last_found + 1).to(torch.float64).numpy(),
        "censored": censored.numpy(),
        "reward_mean": returns.mean(dim=1).numpy(),
        "no_goal_episode_fraction": (goals < 0).to(torch.float64).mean(dim=1).numpy(),
        "exploit_legibility_trend": legibility_trend(tally.episode_sums, tally.episode_counts),
        "episode_return": returns.numpy(),
        "episode_steps": tally.episode_steps,
        "visits_exploit": tally.grid_counts[2],
        "legibility_exploit": tally.grid_sums[0],
        "scored_exploit": tally.grid_counts[0],
        "visits_explore": tally.grid_counts[3],
        "legibility_explore": tally.grid_sums[1],
        "scored_explore": tally.grid_counts[1],
    })
    return out


def run_episodes(records: Records, run: int, shown: int | None = None) -> list[dict]:
    """The episodes of batch column ``run`` of ``records``: per episode
    ``episode``, ``cells`` (its first cell, then each cell entered), ``explore``
    (a flag per move) and ``goal`` (-1 none). With ``shown`` (at least 1), only the first and
    the last ``shown`` of the episodes that ended in a goal (a trajectory figure's; an N = 51 run
    has thousands of episodes, and their lists cost more than its metrics): the cells and flags
    are then read for those episodes' steps alone."""
    column = records[:, run : run + 1].cpu()
    taken = _taken_rows(column)  # [N]

    def read(key: str, rows: torch.Tensor) -> np.ndarray:
        return _rows_of(column, key, rows).numpy()

    episode = read("episode", taken)
    if not episode.size:
        return []
    order = np.argsort(episode, kind="stable")  # [N] each episode's steps together, in step order
    episode, goal = episode[order], read("goal_entered", taken)[order]
    starts = np.flatnonzero(np.diff(episode, prepend=-1))  # [E] each episode's first step
    ends = np.append(starts[1:], order.size)
    entry = np.maximum.reduceat(np.where(goal >= 0, np.arange(goal.size), -1), starts)  # [E] its last goal entry
    ended_in = np.where(entry >= 0, goal[np.maximum(entry, 0)], -1)  # [E] the goal it entered last, -1 none
    chosen = list(range(starts.size))
    if shown is not None:
        ended = np.flatnonzero(ended_in >= 0).tolist()
        chosen = ended[:shown] + ended[shown:][-shown:]
    spans = [order[starts[i]:ends[i]] for i in chosen]  # each chosen episode's steps among the taken ones
    rows = taken[torch.from_numpy(np.concatenate(spans))] if spans else taken[:0]
    cell, entered, explore = (read(key, rows).tolist() for key in ("cell", "next_cell", "explore"))
    out, first = [], 0
    for i, span in zip(chosen, spans):
        last = first + span.size
        out.append({"episode": int(episode[starts[i]]), "cells": [cell[first], *entered[first:last]],
                    "explore": explore[first:last], "goal": int(ended_in[i])})
        first = last
    return out
