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


# The record fields the metrics read.
_FIELDS = ("run", "episode", "step", "explore", "known_goals", "next_state", "goal_entered", "legibility_gain")


def taken_steps(records: TensorDict) -> TensorDict:
    """The ``[N]`` steps actually taken (``records["active"]``), flattened across runs."""
    records = records.cpu()
    taken = records["active"].flatten().nonzero().squeeze(1)
    return TensorDict(
        {key: records[key].flatten(0, 1).index_select(0, taken) for key in _FIELDS}, batch_size=[taken.numel()]
    )


def episode_goals(steps: TensorDict, runs: int, episodes: int) -> torch.Tensor:
    """``[B, E]`` the goal each episode ended in (-1 none), from taken steps."""
    slot = steps["run"].long() * episodes + steps["episode"].long()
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
    """Observer and agent legibility of the ``[M]`` taken steps whose episode
    ended in a goal (``"index"``: their positions among ``steps``);
    ``normalize`` is the agent's option (or ``[B]``, each run's), used for its own score."""
    run = steps["run"].long()
    gstar = goals.view(-1)[run * goals.shape[1] + steps["episode"].long()]  # [N]
    index = (gstar >= 0).nonzero().squeeze(1)
    run, gstar = run[index], gstar[index]
    cells = params.row_offset.cpu()[run] + steps["next_state"][index].long()
    observer = params.observer_posterior.cpu().to(torch.float64)[cells, gstar]
    normalize = normalize.cpu()[run] if isinstance(normalize, torch.Tensor) else normalize
    steps_next = steps["step"][index].long() + 1
    agent = agent_legibility(steps["legibility_gain"][index], steps_next, normalize, goal=gstar)
    return {"observer": observer, "agent": agent, "index": index}


def run_metrics(
    records: TensorDict, params: GridParams, episodes: int, normalize: bool | torch.Tensor = False
) -> dict[str, dict[str, np.ndarray]]:
    """Per-run metrics of one cell (``records`` ``[K, B]`` from a learner with
    ``episodes`` episodes and the ``normalize`` option, or ``[B]`` per run).

    Returns:
        ``{"observer": {...}, "agent": {...}, "learning": {...}}``; the first
        two hold ``exploit_legibility_both_minus_one``,
        ``exploit_minus_explore_legibility`` and ``mean_step_legibility`` (each
        ``[B]``, nan where a run has no value), ``learning`` holds
        ``episode_all_goals_found`` ``[B]``, ``censored`` ``[B]`` bool,
        ``reward_over_time`` ``[B, 5]`` and ``no_goal_episode_fraction`` ``[B]``.
    """
    runs = records.batch_size[1]
    steps = taken_steps(records)
    goals = episode_goals(steps, runs, episodes)  # [B, E]
    legibility = step_legibility(steps, params, goals, normalize)
    num_goals = params.num_goals
    index = legibility["index"]  # the steps of episodes that ended in a goal
    run = steps["run"][index].long()
    explore = steps["explore"][index]
    exploit = ~explore
    known = steps["known_goals"][index].long()
    everything = torch.ones_like(explore)
    scored = {}
    for name in ("observer", "agent"):
        values = legibility[name]

        def mean(mask: torch.Tensor) -> torch.Tensor:
            return _per_run_mean(values, mask, run, runs)

        scored[name] = {
            "exploit_legibility_both_minus_one": (mean(exploit & (known == num_goals)) - mean(exploit & (known == 1))).numpy(),
            "exploit_minus_explore_legibility": (mean(exploit) - mean(explore)).numpy(),
            "mean_step_legibility": mean(everything).numpy(),
        }
    episode_index = torch.arange(episodes).expand_as(goals)
    found_at = torch.stack([torch.where(goals == g, episode_index, episodes).amin(dim=1) for g in range(num_goals)], 1)
    last_found = found_at.amax(dim=1)  # the first episode index by whose end every goal was visited
    censored = last_found >= episodes
    all_found = torch.where(censored, episodes, last_found + 1)  # counted from 1
    returns = (goals >= 0).to(torch.float64) * 10.0
    bounds = [episodes * i // SLICES for i in range(SLICES + 1)]
    reward_over_time = torch.stack([returns[:, lo:hi].mean(dim=1) for lo, hi in zip(bounds, bounds[1:])], dim=1)
    scored["learning"] = {
        "episode_all_goals_found": all_found.to(torch.float64).numpy(),
        "censored": censored.numpy(),
        "reward_over_time": reward_over_time.numpy(),
        "no_goal_episode_fraction": (goals < 0).to(torch.float64).mean(dim=1).numpy(),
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
