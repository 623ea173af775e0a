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
    slot = column * episodes + steps["episode"].long()
    goal = torch.full((runs * episodes,), -1, dtype=torch.int64)
    goal.scatter_reduce_(0, slot, steps["goal_entered"].long(), "amax")
    return goal.view(runs, episodes)


def _per_run_mean(values: torch.Tensor, mask: torch.Tensor, run: torch.Tensor, runs: int) -> torch.Tensor:
    """``[B]`` mean of ``values[N]`` where ``mask`` per run; nan where a run has none."""
    mask = mask & ~torch.isnan(values)
    total = torch.zeros(runs, dtype=torch.float64).index_add_(0, run, torch.where(mask, values, 0.0).to(torch.float64))
    count = torch.zeros(runs, dtype=torch.float64).index_add_(0, run, mask.to(torch.float64))
    return torch.where(count > 0, total / count.clamp(min=1), math.nan)


def step_legibility(
    steps: TensorDict, params: GridParams, goals: torch.Tensor, normalize: bool | torch.Tensor
) -> dict[str, torch.Tensor]:
    """Legibility of every ``[N]`` taken step under each reading (nan where a
    step has no score: observer and agent outside episodes that ended in a goal,
    agent where the goal was unknown to it); ``"ended"`` ``[N]`` bool marks the
    steps of episodes that ended in a goal. ``normalize`` is the agent's option
    (or ``[B]``, each run's), used for its own score."""
    run, column = steps["run"].long(), steps["column"]
    gstar = goals.view(-1)[column * goals.shape[1] + steps["episode"].long()]  # [N]
    ended = gstar >= 0
    cells = params.row_offset.cpu()[run] + steps["next_cell"].long()
    posterior = params.observer_posterior.cpu().to(torch.float64)[cells]  # [N, G]
    observer = torch.where(ended, posterior.gather(1, gstar.clamp(min=0)[:, None]).squeeze(1), math.nan)
    target = steps["target_goal"].long()
    aim = torch.where(target >= 0, target, gstar)
    chance = 1.0 / posterior.shape[1]
    on_target = torch.where(aim >= 0, posterior.gather(1, aim.clamp(min=0)[:, None]).squeeze(1), chance)
    normalize = normalize.cpu()[run] if isinstance(normalize, torch.Tensor) else normalize
    agent = agent_legibility(steps["legibility_gain"], steps["step"].long() + 1, normalize, goal=gstar.clamp(min=0))
    agent = torch.where(ended, agent, math.nan)
    return {"observer": observer, "target": on_target, "agent": agent, "ended": ended}


def _legibility_metrics(values: torch.Tensor, steps: TensorDict, num_goals: int, runs: int) -> dict[str, np.ndarray]:
    """The :data:`LEGIBILITY_METRICS` ``[B]`` of one reading's step scores ``values[N]``."""
    run = steps["column"]
    explore = steps["explore"]
    exploit = ~explore
    known = steps["known_goals"].long()

    def mean(mask: torch.Tensor) -> torch.Tensor:
        return _per_run_mean(values, mask, run, runs)

    exploit_mean, explore_mean = mean(exploit), mean(explore)
    return {
        "exploit_legibility_both_minus_one": (mean(exploit & (known == num_goals)) - mean(exploit & (known == 1))).numpy(),
        "exploit_minus_explore_legibility": (exploit_mean - explore_mean).numpy(),
        "mean_step_legibility": mean(torch.ones_like(explore)).numpy(),
        "exploit_legibility": exploit_mean.numpy(),
        "explore_legibility": explore_mean.numpy(),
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
    steps["column"] = steps["run"].long() - int(records["run"][0, 0])  # the run's column in ``records``
    goals = episode_goals(steps, runs, episodes)  # [B, E]
    legibility = step_legibility(steps, params, goals, normalize)
    num_goals = params.num_goals
    out: dict[str, np.ndarray] = {}
    for reading in READINGS:
        for name, values in _legibility_metrics(legibility[reading], steps, num_goals, runs).items():
            out[f"{reading}/{name}"] = values
    episode_index = torch.arange(episodes).expand_as(goals)
    found_at = torch.stack([torch.where(goals == g, episode_index, episodes).amin(dim=1) for g in range(num_goals)], 1)
    last_found = found_at.amax(dim=1)  # the first episode index by whose end every goal was visited
    censored = last_found >= episodes
    returns = (goals >= 0).to(torch.float64) * GOAL_REWARD  # [B, E]
    bounds = [episodes * i // SLICES for i in range(SLICES + 1)]
    for j, (lo, hi) in enumerate(zip(bounds, bounds[1:]), start=1):
        out[f"reward_slice_{j}"] = returns[:, lo:hi].mean(dim=1).numpy()
    run, episode = steps["column"], steps["episode"].long()
    per_episode = torch.zeros(runs * episodes, dtype=torch.float64).index_add_(
        0, run * episodes + episode, torch.ones(run.shape, dtype=torch.float64))
    num_states = params.num_states
    cell = run * num_states + steps["next_cell"].long()
    grid = {}
    for phase, mask in (("exploit", ~steps["explore"]), ("explore", steps["explore"])):
        ended = mask & legibility["ended"]
        grid[f"visits_{phase}"] = torch.zeros(runs * num_states, dtype=torch.float64).index_add_(
            0, cell, mask.to(torch.float64))
        grid[f"legibility_{phase}"] = torch.zeros(runs * num_states, dtype=torch.float64).index_add_(
            0, cell[ended], legibility["observer"][ended])
        grid[f"scored_{phase}"] = torch.zeros(runs * num_states, dtype=torch.float64).index_add_(
            0, cell, ended.to(torch.float64))
    out.update({
        "episode_all_goals_found": torch.where(censored, episodes, last_found + 1).to(torch.float64).numpy(),
        "censored": censored.numpy(),
        "reward_mean": returns.mean(dim=1).numpy(),
        "no_goal_episode_fraction": (goals < 0).to(torch.float64).mean(dim=1).numpy(),
        "episode_return": returns.numpy(),
        "episode_steps": per_episode.view(runs, episodes).numpy(),
        **{key: value.view(runs, num_states).numpy() for key, value in grid.items()},
    })
    return out


def run_episodes(records: TensorDict, run: int) -> list[dict]:
    """The episodes of batch column ``run`` of ``records``: per episode
    ``episode``, ``cells`` (its first cell, then each cell entered), ``explore``
    (a flag per move) and ``goal`` (-1 none)."""
    mine = taken_steps(records[:, run : run + 1])
    episodes: dict[int, dict] = {}
    rows = zip(mine["episode"].tolist(), mine["cell"].tolist(), mine["next_cell"].tolist(),
               mine["explore"].tolist(), mine["goal_entered"].tolist())
    for e, cell, entered, explore, goal in rows:
        ep = episodes.setdefault(int(e), {"episode": int(e), "cells": [int(cell)], "explore": [], "goal": -1})
        ep["cells"].append(int(entered))
        ep["explore"].append(bool(explore))
        if goal >= 0:
            ep["goal"] = int(goal)
    return [episodes[e] for e in sorted(episodes)]
