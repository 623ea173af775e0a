"""Greedy evaluation episodes of a trained agent from its tasks' start, scored by the observer.

A trained policy (legible DQN's, plain DQN's, a tabular agent's) acts in its env under
``ExplorationType.DETERMINISTIC`` (it never explores and draws nothing; ties go to the lowest
action index, a new episode's target is the policy's ``target``) and ``torch.no_grad()``. A
shaped agent is evaluated once per goal ``g``, with the policy built with ``target=g``
(:meth:`~legiq_torch.agents.tabular_agent.TabularAgent.policy`), on the runs that know ``g``;
an agent without targets (plain DQN) once. Each evaluation is one episode of every grid from its
task's start, at most the env's step limit long. As the choice is deterministic, a second episode
of the same grid and target would repeat the first: the evaluation episodes of a run are one per
goal it knows (one in all for an agent without targets).

Per episode, with ``x_1 .. x_T`` the cells it entered and ``G*`` the goal it ended in:

* ``reward``: its return (:data:`~legiq_torch.core.grid.GOAL_REWARD` when it ends in a goal, else 0);
* ``observer_legibility``: ``(1/T) sum_t P(G* | S' -> x_t)``, the Dragan posterior with the task's
  exact distances (:meth:`~legiq_torch.core.tasks.Task.observer_posterior`), the observer reading
  of :mod:`legiq_torch.results.metrics`' mean step legibility on this episode alone; ``nan`` (left
  out) where it ended in no goal;
* ``reached_target``: it ended in its target goal (for an agent without targets: in any goal).

:func:`greedy_evaluation` averages them per run (grid) over its episodes;
:func:`evaluation_summary` summarises runs (mean and Student-t 95% interval,
:func:`~legiq_torch.results.statistics.summarize`).

Examples:
    >>> from tensordict.nn import TensorDictModule
    >>> from legiq_torch import GridWorldEnv, paper_task
    >>> env = GridWorldEnv(paper_task("classic", 3), batch_size=1, max_steps=5)
    >>> left_then_down = torch.tensor([1, 2, 0, 1, 0, 0, 0, 0, 0])  # cell -> action: 1, 0, 3, then goal 0 at 6
    >>> policy = TensorDictModule(lambda cell: left_then_down[cell], in_keys=["observation"], out_keys=["action"])
    >>> evaluation = greedy_evaluation(env, [(policy, None)])
    >>> evaluation["reward"].tolist(), evaluation["episodes"].tolist()
    ([10.0], [1])
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from legiq_torch.results.statistics import summarize

EVALUATION_METRICS = ("reward", "observer_legibility", "reached_target")


def greedy_episodes(env: EnvBase, policy) -> dict[str, torch.Tensor]:
    """The first episode of every grid of ``env`` under ``policy``, deterministic: ``[B]`` float64
    ``reward``, ``observer_legibility`` (nan where it ended in no goal), ``goal`` (int64, -1 none) and
    ``target`` (the episode's ``target_goal``, -1 where the policy writes none)."""
    base = env.base_env if hasattr(env, "base_env") else env
    if base.max_steps is None:
        raise ValueError("env: expected a GridWorldEnv with a step limit, got max_steps=None")
    params = base.params
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        rollout = env.rollout(base.max_steps, policy, break_when_any_done=False)  # [B, T]
    rollout = rollout.reshape(params.batch_size, -1).cpu()
    done = rollout.get(("next", "done")).reshape(params.batch_size, -1)  # [B, T]
    first = (done.long().cumsum(dim=1) - done.long()) == 0  # [B, T] the steps of each grid's first episode
    entered = rollout.get(("next", "goal_id")).reshape(params.batch_size, -1)
    goal = torch.where(first & (entered >= 0), entered, -1).amax(dim=1)  # [B]
    cells = rollout.get(("next", "observation")).reshape(params.batch_size, -1)  # [B, T] x_t
    posterior = params.observer_posterior.cpu().to(torch.float64)  # [T * S, G]
    rows = params.row_offset.cpu()[:, None] + cells  # [B, T]
    on_goal = posterior[rows, goal.clamp(min=0)[:, None].expand_as(rows)]  # [B, T] P(G* | S' -> x_t)
    steps = first.sum(dim=1).to(torch.float64)
    legibility = torch.where(first, on_goal, 0.0).sum(dim=1) / steps
    target = rollout.get("target_goal", None)
    target = torch.full_like(goal, -1) if target is None else target.reshape(params.batch_size, -1)[:, 0]
    return {
        "reward": torch.where(first, rollout.get(("next", "reward")).reshape(first.shape).double(), 0.0).sum(dim=1),
        "observer_legibility": torch.where(goal >= 0, legibility, math.nan),
        "goal": goal,
        "target": target,
    }


def greedy_evaluation(env: EnvBase, policies: Sequence[tuple[object, torch.Tensor | None]]) -> dict[str, np.ndarray]:
    """Per run (grid) of ``env``, the means of :data:`EVALUATION_METRICS` over its greedy episodes
    (module docstring), and ``episodes``, their count.

    Args:
        env: the agent's env (its transforms; a ``GridWorldEnv`` with a step limit at its base).
        policies: ``(policy, include)`` pairs, one episode of every grid each; ``include`` ``[B]`` bool
            marks the grids whose episode counts (``None``: all), e.g. the runs that know the policy's target.
    """
    sums = {name: torch.zeros(env.batch_size.numel(), dtype=torch.float64) for name in EVALUATION_METRICS}
    scored = torch.zeros_like(sums["reward"])
    counts = torch.zeros_like(sums["reward"])
    for policy, include in policies:
        include = torch.ones_like(counts, dtype=torch.bool) if include is None else include.reshape(-1).cpu()
        if not bool(include.any()):
            continue  # no episode of this policy counts: none is played
        episode = greedy_episodes(env, policy)
        reached = torch.where(episode["target"] >= 0, episode["goal"] == episode["target"], episode["goal"] >= 0)
        legible = include & episode["observer_legibility"].isfinite()
        sums["reward"] += torch.where(include, episode["reward"], 0.0)
        sums["reached_target"] += (include & reached).double()
        sums["observer_legibility"] += torch.where(legible, episode["observer_legibility"], 0.0)
        counts += include.double()
        scored += legible.double()
    out = {name: (sums[name] / (scored if name == "observer_legibility" else counts)).numpy()
           for name in EVALUATION_METRICS}
    out["episodes"] = counts.long().numpy()
    return out


def evaluation_summary(evaluation: dict[str, np.ndarray], runs: np.ndarray | slice | None = None) -> dict:
    """The mean and 95% interval over ``runs`` (default all; runs without episodes left out) of each
    metric of a :func:`greedy_evaluation`, and the episodes counted."""
    runs = slice(None) if runs is None else runs
    counted = evaluation["episodes"][runs] > 0
    out = {name: {k: v for k, v in summarize(evaluation[name][runs][counted]).items() if k != "values"}
           for name in EVALUATION_METRICS}
    out["episodes"] = int(evaluation["episodes"][runs].sum())
    return out
