"""The paper's metrics (docs/algorithms.md section 5), per run, from the step records.

Legibility of a step is the legibility of the cell it entered, for one goal
of its episode, under three readings:

* **observer** (the headline): the Dragan posterior ``P(G* | S' -> x)`` with
  the task's exact distances and a uniform prior
  (:meth:`legiq_torch.tasks.Task.observer_posterior`), ``G*`` the goal the
  episode ended in; episodes that end in no goal are left out (their share is
  ``no_goal_episode_fraction``, shown beside every legibility number);
* **target**: the same posterior for the episode's target goal ``E`` (the
  modified algorithm's; the original has none, so ``G*``), and for episodes
  with neither the chance level ``1 / G``: no episode is left out;
* **agent**: the section 3 score ``L(x, G*)`` with the agent's own tables at
  the time of the step (:func:`legiq_torch.policy.agent_legibility`); steps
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

import numpy as np
import torch
from tensordict import TensorDict

try:
    import numba
except ImportError:  # the optional extra "compiled" is not installed: numpy sums the same floats
    numba = None

from .kernels import GOAL_REWARD, GridParams
from .policy import agent_legibility

SLICES = 5  # reward over time: 20% slices of the episodes
READINGS = ("observer", "target", "agent")
LEGIBILITY_METRICS = (
    "exploit_legibility_both_minus_one",
    "exploit_minus_explore_legibility",
    "mean_step_legibility",
    "exploit_legibility",
    "explore_legibility",
)

# The record fields the metrics read.
_FIELDS = ("run", "episode", "step", "cell", "explore", "known_goals", "target_goal", "next_cell", "goal_entered",
           "legibility_gain")


def taken_steps(records: TensorDict) -> TensorDict:
    """The ``[N]`` steps actually taken (``records["active"]``), flattened across runs."""
    records = records.cpu()
    taken = records["active"].flatten().nonzero().squeeze(1)
    return TensorDict(
        {key: records[key].flatten(0, 1).index_select(0, taken) for key in _FIELDS}, batch_size=[taken.numel()]
    )


def episode_goals(steps: TensorDict, runs: int, episodes: int) -> torch.Tensor:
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
    sum adds its values in step order (so every path gives the same floats).

    Returns:
        ``([M, groups], [M, groups])`` float64 sums and counts; one compiled
        pass over the steps when numba imports, numpy's ``bincount`` per mask else.

    Examples:
        >>> sums, counts = masked_group_sums(np.array([0, 2, 0]), 3, np.array([0.5, 1.0, 2.0]),
        ...                                  np.array([[True, True, True], [False, True, True]]))
        >>> sums.tolist(), counts.tolist()
        ([[2.5, 0.0, 1.0], [2.0, 0.0, 1.0]], [[2.0, 0.0, 1.0], [1.0, 0.0, 1.0]])
    """
    group, values = np.ascontiguousarray(group, dtype=np.int64), np.ascontiguousarray(values, dtype=np.float64)
    if numba is None:
        return numpy_group_sums(group, groups, values, masks)
    selected = np.zeros(group.shape, dtype=np.uint8)  # [N] bit m: mask m selects the step
    for m, mask in enumerate(masks):
        selected |= mask.astype(np.uint8) << m
    sums, counts = _compiled_group_sums(group, groups, values, selected, len(masks))  # [groups, M]
    return sums.T, counts.T


def numpy_group_sums(group: np.ndarray, groups: int, values: np.ndarray,
                     masks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`masked_group_sums` with numpy alone (``bincount`` adds in step order, as the compiled pass)."""
    sums = np.stack([np.bincount(group[m], values[m], minlength=groups) for m in masks]).astype(np.float64)
    counts = np.stack([np.bincount(group[m], minlength=groups) for m in masks]).astype(np.float64)
    return sums.reshape(len(masks), groups), counts.reshape(len(masks), groups)


if numba is not None:

    @numba.njit(cache=True)
    def _compiled_group_sums(group, groups, values, selected, num_masks):
        sums = np.zeros((groups, num_masks))
        counts = np.zeros((groups, num_masks))
        for i in range(group.shape[0]):
            g, bits = group[i], selected[i]
            for m in range(num_masks):
                if bits >> m & 1:
                    sums[g, m] += values[i]
                    counts[g, m] += 1.0
        return sums, counts


def _per_run_means(values: np.ndarray, masks: np.ndarray, run: np.ndarray, runs: int) -> np.ndarray:
    """``[M, B]`` mean of ``values[N]`` per run where each mask of ``masks`` ``[M, N]``
    (and ``values`` is not nan); nan where a run has none."""
    total, count = masked_group_sums(run, runs, values, masks & ~np.isnan(values))
    return np.where(count > 0, total / np.maximum(count, 1.0), math.nan)


def step_legibility(
    steps: TensorDict, params: GridParams, goals: torch.Tensor, normalize: bool | torch.Tensor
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


def _legibility_metrics(values: np.ndarray, run: np.ndarray, explore: np.ndarray, known: np.ndarray,
                        num_goals: int, runs: int) -> dict[str, np.ndarray]:
    """The :data:`LEGIBILITY_METRICS` ``[B]`` of one reading's step scores ``values[N]``
    (``run`` ``[N]`` the step's batch column, ``explore`` ``[N]`` bool, ``known`` ``[N]`` goals known)."""
    exploit = ~explore
    masks = np.stack([exploit & (known == num_goals), exploit & (known == 1), exploit, explore,
                      np.ones_like(explore)])
    both, one, exploit_mean, explore_mean, every = _per_run_means(values, masks, run, runs)
    return {
        "exploit_legibility_both_minus_one": both - one,
        "exploit_minus_explore_legibility": exploit_mean - explore_mean,
        "mean_step_legibility": every,
        "exploit_legibility": exploit_mean,
        "explore_legibility": explore_mean,
    }


def run_metrics(
    records: TensorDict, params: GridParams, episodes: int, normalize: bool | torch.Tensor = False
) -> dict[str, np.ndarray]:
    """Per-run metrics of one batch (``records`` ``[K, B]`` from a learner with
    ``episodes`` episodes and the ``normalize`` option, or ``[B]`` per run of the
    learner's whole batch), or of consecutive columns ``records[:, i:j]`` of it.

    Returns:
        ``[B]`` arrays (nan where a run has no value) named
        ``"{reading}/{metric}"`` for every reading of :data:`READINGS` and
        metric of :data:`LEGIBILITY_METRICS`, and ``episode_all_goals_found``
        (the episode, from 1, by whose end every goal was visited; the episode
        count where never), ``censored`` (bool: never), ``reward_slice_{1..5}``
        (mean return per 20% slice), ``reward_mean`` (over all episodes) and
        ``no_goal_episode_fraction``; ``[B, E]`` ``episode_return`` and
        ``episode_steps``; ``[B, S]`` ``visits_exploit``, ``visits_explore``
        (steps entering each cell) and ``legibility_exploit``,
        ``legibility_explore`` (their summed observer legibility).
    """
    runs = records.batch_size[1]
    steps = taken_steps(records)
    first = int(records["run"][0, 0])
    steps["column"] = steps["run"].long() - first  # the run's column in ``records``
    if isinstance(normalize, torch.Tensor):
        mine = normalize[first : first + runs]
        if bool((mine == mine[0]).all()):
            normalize = bool(mine[0])  # one option for every run here: the agent's score computed once, not both ways
    goals = episode_goals(steps, runs, episodes)  # [B, E]
    legibility = step_legibility(steps, params, goals, normalize)
    num_goals = params.num_goals
    run, episode = steps["column"].numpy(), steps["episode"].numpy().astype(np.int64)
    explore, known = steps["explore"].numpy(), steps["known_goals"].numpy()
    out: dict[str, np.ndarray] = {}
    for reading in READINGS:
        for name, values in _legibility_metrics(legibility[reading].numpy(), run, explore, known, num_goals,
                                                runs).items():
            out[f"{reading}/{name}"] = values
    episode_index = torch.arange(episodes).expand_as(goals)
    found_at = torch.stack([torch.where(goals == g, episode_index, episodes).amin(dim=1) for g in range(num_goals)], 1)
    last_found = found_at.amax(dim=1)  # the first episode index by whose end every goal was visited
    censored = last_found >= episodes
    returns = (goals >= 0).to(torch.float64) * GOAL_REWARD  # [B, E]
    bounds = [episodes * i // SLICES for i in range(SLICES + 1)]
    for j, (lo, hi) in enumerate(zip(bounds, bounds[1:]), start=1):
        out[f"reward_slice_{j}"] = returns[:, lo:hi].mean(dim=1).numpy()
    _, (per_episode,) = masked_group_sums(run * episodes + episode, runs * episodes, np.zeros(run.shape),
                                          np.ones((1, run.size), dtype=bool))
    num_states = params.num_states
    cell = run * num_states + steps["next_cell"].numpy()
    observer, scored = legibility["observer"].numpy(), legibility["ended"].numpy()
    sums, counts = masked_group_sums(cell, runs * num_states, observer,
                                     np.stack([~explore & scored, explore & scored, ~explore, explore]))
    grid = {}
    for j, phase in enumerate(("exploit", "explore")):
        grid[f"visits_{phase}"] = counts[2 + j]
        grid[f"legibility_{phase}"] = sums[j]
        grid[f"scored_{phase}"] = counts[j]
    out.update({
        "episode_all_goals_found": torch.where(censored, episodes, last_found + 1).to(torch.float64).numpy(),
        "censored": censored.numpy(),
        "reward_mean": returns.mean(dim=1).numpy(),
        "no_goal_episode_fraction": (goals < 0).to(torch.float64).mean(dim=1).numpy(),
        "episode_return": returns.numpy(),
        "episode_steps": per_episode.reshape(runs, episodes),
        **{key: value.reshape(runs, num_states) for key, value in grid.items()},
    })
    return out


def run_episodes(records: TensorDict, run: int) -> list[dict]:
    """The episodes of batch column ``run`` of ``records``: per episode
    ``episode``, ``cells`` (its first cell, then each cell entered), ``explore``
    (a flag per move) and ``goal`` (-1 none)."""
    mine = taken_steps(records[:, run : run + 1])
    episode = mine["episode"].numpy()
    order = np.argsort(episode, kind="stable")  # [N] each episode's steps together, in step order
    cell, entered = mine["cell"].numpy()[order], mine["next_cell"].numpy()[order]
    explore, goal = mine["explore"].numpy()[order], mine["goal_entered"].numpy()[order]
    starts = np.flatnonzero(np.diff(episode[order], prepend=-1))  # each episode's first step
    out = []
    for lo, hi in zip(starts, [*starts[1:], order.size]):
        reached = goal[lo:hi][goal[lo:hi] >= 0]
        out.append({"episode": int(episode[order[lo]]), "cells": [int(cell[lo]), *entered[lo:hi].tolist()],
                    "explore": explore[lo:hi].tolist(), "goal": int(reached[-1]) if reached.size else -1})
    return out
