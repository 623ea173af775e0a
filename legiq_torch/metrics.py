"""The paper's metrics (DESIGN.md section 5): per run from the step records,
then mean and 95% interval over runs, and Welch comparisons of two algorithms.

Legibility of a step is the legibility of the cell it entered, for the goal
``G*`` its episode ended in; episodes that end in no goal are left out (their
share is reported as ``no_goal_episode_fraction``). Two scores are computed:

* **observer** (the headline): the Dragan posterior ``P(G* | S' -> x)`` with
  the task's exact distances and a uniform prior
  (:meth:`legiq_torch.tasks.Task.observer_posterior`);
* **agent**: the section 3 score ``L(x, G*)`` with the agent's own tables at
  the time of the step (scored from ``records["legibility_gain"]`` by
  :func:`legiq_torch.policy.agent_legibility`); steps whose ``G*`` the agent
  did not know yet have no agent score.

Examples:
    >>> summary = mean_ci([1.0, 2.0, 3.0])
    >>> summary["mean"], [round(v, 3) for v in summary["ci95"]]
    (2.0, [-0.484, 4.484])
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
from scipy import stats
from tensordict import TensorDict

from .kernels import GridParams
from .policy import agent_legibility

SLICES = 5  # reward over time: 20% slices of the episodes


def episode_outcomes(records: TensorDict, episodes: int) -> dict[str, torch.Tensor]:
    """Per-episode ``goal`` (``[B, E]``, -1 none) and each step's episode slot ``group`` ``[K, B]``."""
    batch = records.batch_size[1]
    active = records["active"]
    group = (torch.arange(batch)[None, :] * episodes + records["episode"].long()).clamp(max=batch * episodes - 1)
    group = torch.where(active, group, batch * episodes)  # inactive steps into a spill slot
    goal = torch.full((batch * episodes + 1,), -1, dtype=torch.int64)
    goal.scatter_reduce_(0, group.flatten(), records["goal_entered"].long().flatten(), "amax")
    return {"goal": goal[:-1].view(batch, episodes), "group": group}


def _masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """``[B]`` mean over axis 0 of ``values[K, B]`` where ``mask``; nan where empty."""
    mask = mask & ~torch.isnan(values)
    total = torch.where(mask, values, 0.0).sum(dim=0)
    count = mask.sum(dim=0)
    return torch.where(count > 0, total / count.clamp(min=1), math.nan)


def step_legibility(
    records: TensorDict, params: GridParams, outcomes: dict[str, torch.Tensor], normalize: bool
) -> dict[str, torch.Tensor]:
    """``[K, B]`` observer and agent legibility of each step (nan where excluded);
    ``normalize`` is the agent's option, used for its own score."""
    goal_of_step = torch.cat([outcomes["goal"].flatten(), torch.tensor([-1])])[outcomes["group"]]  # [K, B]
    counted = records["active"] & (goal_of_step >= 0)
    gstar = goal_of_step.clamp(min=0)
    cells = params.row_offset.cpu()[None, :] + records["next_state"].long()
    observer = params.observer_posterior.cpu().to(torch.float64)[cells, gstar]
    gains = records["legibility_gain"].to(torch.float64)  # [K, B, G]
    steps_next = (records["step"].long() + 1).flatten()
    scores = agent_legibility(gains.flatten(0, 1), steps_next, normalize).view_as(gains)
    agent = scores.gather(2, gstar.unsqueeze(-1)).squeeze(-1)
    nan = torch.tensor(math.nan, dtype=torch.float64)
    return {
        "observer": torch.where(counted, observer, nan),
        "agent": torch.where(counted, agent, nan),
        "counted": counted,
    }


def run_metrics(
    records: TensorDict, params: GridParams, episodes: int, normalize: bool = False
) -> dict[str, dict[str, np.ndarray]]:
    """Per-run metrics of one cell (``records`` ``[K, B]`` from a learner with
    ``episodes`` episodes and the ``normalize`` option).

    Returns:
        ``{"observer": {...}, "agent": {...}, "learning": {...}}``; the first
        two hold ``exploit_legibility_both_minus_one``,
        ``exploit_minus_explore_legibility`` and ``mean_step_legibility`` (each
        ``[B]``, nan where a run has no value), ``learning`` holds
        ``episode_all_goals_found`` ``[B]``, ``censored`` ``[B]`` bool,
        ``reward_over_time`` ``[B, 5]`` and ``no_goal_episode_fraction`` ``[B]``.
    """
    records = records.cpu()
    outcomes = episode_outcomes(records, episodes)
    legibility = step_legibility(records, params, outcomes, normalize)
    num_goals = params.num_goals
    explore = records["explore"]
    known = records["known_goals"].long()
    exploit = ~explore
    scored = {}
    for name in ("observer", "agent"):
        values = legibility[name]
        both = _masked_mean(values, exploit & (known == num_goals))
        one = _masked_mean(values, exploit & (known == 1))
        scored[name] = {
            "exploit_legibility_both_minus_one": (both - one).numpy(),
            "exploit_minus_explore_legibility": (_masked_mean(values, exploit) - _masked_mean(values, explore)).numpy(),
            "mean_step_legibility": _masked_mean(values, legibility["counted"]).numpy(),
        }
    goal = outcomes["goal"]  # [B, E]
    found_at = torch.full((goal.shape[0], num_goals), episodes, dtype=torch.int64)  # first episode index per goal
    episode_index = torch.arange(episodes).expand_as(goal)
    for g in range(num_goals):
        found_at[:, g] = torch.where(goal == g, episode_index, episodes).amin(dim=1)
    last_found = found_at.amax(dim=1)
    censored = last_found >= episodes
    all_found = torch.where(censored, episodes, last_found + 1)  # counted from 1
    returns = (goal >= 0).to(torch.float64) * 10.0
    bounds = [episodes * i // SLICES for i in range(SLICES + 1)]
    reward_over_time = torch.stack([returns[:, lo:hi].mean(dim=1) for lo, hi in zip(bounds, bounds[1:])], dim=1)
    scored["learning"] = {
        "episode_all_goals_found": all_found.to(torch.float64).numpy(),
        "censored": censored.numpy(),
        "reward_over_time": reward_over_time.numpy(),
        "no_goal_episode_fraction": (goal < 0).to(torch.float64).mean(dim=1).numpy(),
    }
    return scored


def mean_ci(values: Sequence[float] | np.ndarray, confidence: float = 0.95) -> dict:
    """Mean and Student-t interval over runs, nans left out of the statistics.

    Returns ``{"mean", "ci95": [lo, hi], "n", "values"}`` (``values`` keeps
    every run, nan included); mean and interval are nan with no value, the
    interval is nan with a single one.
    """
    values = np.asarray(values, dtype=np.float64)
    finite = values[~np.isnan(values)]
    n = int(finite.size)
    mean = float(finite.mean()) if n else math.nan
    if n >= 2:
        half = float(stats.t.ppf(0.5 + confidence / 2, n - 1) * finite.std(ddof=1) / math.sqrt(n))
    else:
        half = math.nan
    return {"mean": mean, "ci95": [mean - half, mean + half], "n": n, "values": values.tolist()}


def welch(a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray, confidence: float = 0.95) -> dict:
    """Difference of means ``mean(a) - mean(b)`` with a Welch interval.

    Returns ``{"difference", "ci95", "excludes_zero", "relative", "relative_ci95"}``;
    ``relative`` is the difference over ``mean(b)`` (the interval scaled the same
    way, ignoring the uncertainty of the denominator).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a, b = a[~np.isnan(a)], b[~np.isnan(b)]
    if a.size < 2 or b.size < 2:
        nan = math.nan
        return {"difference": nan, "ci95": [nan, nan], "excludes_zero": False, "relative": nan, "relative_ci95": [nan, nan]}
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    diff = float(a.mean() - b.mean())
    se = math.sqrt(va + vb)
    if se == 0.0:
        half = 0.0
    else:
        dof = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
        half = float(stats.t.ppf(0.5 + confidence / 2, dof) * se)
    lo, hi = diff - half, diff + half
    base = float(b.mean())
    scale = abs(base) if base != 0 else math.nan
    return {
        "difference": diff,
        "ci95": [lo, hi],
        "excludes_zero": bool(lo > 0 or hi < 0),
        "relative": diff / scale,
        "relative_ci95": [lo / scale, hi / scale],
    }
