"""Where tables cannot go: DQN and legible DQN on coordinates at N = 25 and 51, on a frame budget.

A Q-table holds one row per cell; a network that reads the cell's coordinates instead of a one-hot
cell (:class:`~legiq_torch.envs.transforms.CellFeatures` with ``encoding="coordinates"``,
:attr:`~legiq_torch.deep.settings.DQNConfig.features`) can generalise across cells. On the paper's
tasks at the larger sizes (every one of them has a layout at 25 and 51), the scaled schedule
(:func:`~legiq_torch.core.config.paper_config`: ``200 N / 9`` episodes of up to ``100 N / 9``
steps) is far beyond a short run, so every agent here gets the same **frame budget**: each run
(a DQN member, a tabular run) takes ``frames`` env steps, the schedule's epsilon decaying per
episode as in a full run, and stops there.

:func:`large_grids` trains, per size, each DQN agent of the settings (every task and seed batched
in one training, one grid per seed) and the tabular modified algorithm (the compiled fast loop,
the same runs, seeds and budget), and reports per agent and size, over its runs:

* ``found_both_goals``: the share of runs that know every goal at the end of the budget;
* ``late``: the episodes completed in the last 20% of the run's frames (those whose last step
  lies there): their mean return (``reward``) and the observer legibility of their steps
  (``observer_legibility``, the mean over the steps of those that ended in a goal ``G*`` of
  ``P(G* | S' -> x)``, :meth:`~legiq_torch.core.tasks.Task.observer_posterior`), per run
  (:func:`late_window`);
* ``greedy``: the trained policy's greedy evaluation from the start
  (:mod:`legiq_torch.deep.greedy_evaluation`: one deterministic episode per known goal);
* ``frames`` (per run), ``episodes`` (completed, mean per run) and ``wall_seconds`` (the training
  and its evaluation, all runs together).

The rows are independent jobs (:func:`section_row`), run in ``workers`` processes; a caller that is
itself a worker process (which may not start processes) runs them with ``workers=1``, or hands the
jobs to its own pool.

**Cost and what it found** on this project's 2-core machine, shared with other sessions: a training's
cost grows with its frames and hardly with its runs (about 20 to 40 ms a frame for legible DQN and
15 to 30 for DQN at load 4 to 9, every run of the batch together), the tabular fast loop's is
seconds. The defaults (5 seeds, 3,000 frames, 2 workers) took 314 s at load average 8.7; 4,000
frames took 235 s in one process at load 4.3 (and the same numbers in 2 workers, 384 s at load 10).
With 3,000 frames (10 to 14 episodes at N = 25, 5 to 6 at N = 51) no agent found both goals at
N = 51; at N = 25, 3 of 15 DQN runs, 2 of 15 legible DQN and 2 of 15 tabular runs did. Greedy from
the start, legible DQN and the tabular agent reached the target in a third of the episodes of the 3
runs that knew a goal (mean reward 3.3), DQN in none of its 15.

Examples:
    >>> settings = LargeGridSettings(sizes=(25,), frames=500)  # large_grids(settings): one size, a shorter budget
    >>> settings.dqn.features, settings.agents
    ('coordinates', ('dqn', 'legible_dqn'))
    >>> LargeGridSettings(frames=0)
    Traceback (most recent call last):
    ...
    ValueError: frames: expected an integer >= 1, got 0
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np
import torch

from legiq_torch.agents.learners import make_learner
from legiq_torch.agents.score_modules import LegibilityShaper
from legiq_torch.core.config import paper_config
from legiq_torch.core.grid import GOAL_REWARD, GridParams
from legiq_torch.core.options import check_integer
from legiq_torch.core.tasks import PAPER_TASKS, paper_task
from legiq_torch.deep.greedy_evaluation import evaluation_summary, greedy_evaluation
from legiq_torch.deep.network_ablation import shaped_policy, trained_network
from legiq_torch.deep.settings import AGENTS, DQNConfig
from legiq_torch.deep.training import train
from legiq_torch.experiment.run import default_workers, run_one_core_loops
from legiq_torch.results.statistics import summarize

LATE_WINDOW = 0.2  # the share of a run's frames whose completed episodes are its late ones
TABULAR = "modified"  # the tabular algorithm beside the DQN agents


@dataclass(frozen=True)
class LargeGridSettings:
    """What :func:`large_grids` runs (the defaults: the DQN report's section, measured to fit its time)."""

    sizes: tuple[int, ...] = (25, 51)
    tasks: tuple[str, ...] = PAPER_TASKS
    seeds: int = 5  # runs per task of every agent (seeds 0 .. seeds - 1); a training batches them at little cost
    frames: int = 3_000  # env steps of each run (every agent's budget): what fits about 3 minutes on 2 cores
    agents: tuple[str, ...] = ("dqn", "legible_dqn")  # the DQN agents; the tabular modified algorithm is added
    dqn: DQNConfig = field(default_factory=lambda: DQNConfig(features="coordinates"))
    # the legible agents' shaping (legible DQN and the tabular algorithm): the policy score, as the DQN run's arms
    shaping: tuple[tuple[str, object], ...] = (("exploit_score", "policy"),)
    workers: int = 0  # rows at once, each in a single-threaded worker process; 0: one per core (at most 4); 1: here

    def __post_init__(self) -> None:
        check_integer("seeds", self.seeds, minimum=1)
        check_integer("frames", self.frames, minimum=1)
        check_integer("workers", self.workers, minimum=0)
        unknown = sorted(set(self.agents) - set(AGENTS))
        if unknown:
            raise ValueError(f"agents: expected some of {', '.join(AGENTS)}, got {', '.join(self.agents)}")
        for size in self.sizes:
            check_integer("sizes", size, minimum=2)


def late_window(records, params: GridParams, max_steps: int, window: float = LATE_WINDOW) -> dict[str, np.ndarray]:
    """Per run (column of ``records`` ``[K, B]``): ``reward`` and ``observer_legibility`` of its late
    episodes (module docstring), and ``episodes``, the episodes it completed (nan where none is late)."""
    active = records["active"].cpu().bool()
    runs = active.shape[1]
    episode, step = records["episode"].cpu().long(), records["step"].cpu().long()
    entered, cell = records["goal_entered"].cpu().long(), records["next_cell"].cpu().long()
    row = torch.arange(active.shape[0])[:, None].expand_as(active)
    ends = active & ((entered >= 0) | (step == max_steps - 1))  # [K, B] the last step of a completed episode
    late_from = (active.sum(dim=0).double() * (1.0 - window)).ceil().long()  # [B] the window's first row
    late_end = ends & (row >= late_from)
    slots = int(episode[active].max()) + 1 if bool(active.any()) else 1
    column = torch.arange(runs).expand_as(active)
    key = column * slots + episode  # [K, B] each step's (run, episode)
    late_episode = torch.zeros(runs * slots, dtype=torch.bool).index_fill_(0, key[late_end], True)
    goal = torch.full((runs * slots,), -1, dtype=torch.int64).index_put_((key[late_end],), entered[late_end])
    returns = torch.where(goal >= 0, GOAL_REWARD, 0.0).view(runs, slots)
    late = late_episode.view(runs, slots)
    reward = torch.where(late, returns, 0.0).sum(dim=1) / late.sum(dim=1)
    gstar = goal[key]  # [K, B] the goal each step's episode ended in, if it is late
    scored = active & late_episode[key] & (gstar >= 0)
    posterior = params.observer_posterior.cpu().to(torch.float64)
    on_goal = posterior[params.row_offset.cpu()[None, :] + cell, gstar.clamp(min=0)]
    legibility = torch.where(scored, on_goal, 0.0).sum(dim=0) / scored.sum(dim=0)
    return {"reward": reward.numpy(), "observer_legibility": legibility.numpy(),
            "episodes": ends.sum(dim=0).numpy()}


def _row(agent: str, size: int, found: np.ndarray, late: dict, greedy: dict, frames: int, wall: float,
         task_of_run: np.ndarray, tasks: tuple[str, ...]) -> dict:
    """One agent and size's results over its runs, and per task."""

    def summary(runs: np.ndarray) -> dict:
        return {"runs": int(runs.size), "found_both_goals": float(found[runs].mean()),
                "late": {name: _stats(late[name][runs]) for name in ("reward", "observer_legibility")},
                "episodes": float(late["episodes"][runs].mean()), "greedy": evaluation_summary(greedy, runs)}

    every = np.arange(found.size)
    return {"agent": agent, "size": size, **summary(every), "frames": frames, "wall_seconds": wall,
            "by_task": {name: summary(np.flatnonzero(task_of_run == t)) for t, name in enumerate(tasks)}}


def _stats(values: np.ndarray) -> dict:
    return {k: v for k, v in summarize(values).items() if k != "values"}


def evaluation_policies(agent) -> list:
    """The ``(policy, include)`` pairs of a DQN agent's greedy evaluation: a shaped agent's policy once per
    goal, with that target, on the runs that know it; another agent's own policy once, on every run."""
    if not any(isinstance(m, LegibilityShaper) for m in agent.policy.module):
        return [(agent.policy, None)]
    network = trained_network(agent)
    return [(shaped_policy(agent, network, target=g), agent.tabular.known[:, g]) for g in range(agent.tabular.num_goals)]


def dqn_row(settings: LargeGridSettings, size: int, agent: str) -> dict:
    """One DQN agent at ``size``: every task and seed in one training on the frame budget, then evaluated."""
    start = time.perf_counter()
    tasks = [paper_task(name, size) for name in settings.tasks]
    config = paper_config("modified", size).replace(**dict(settings.shaping))
    training = train(tasks, config, settings.dqn, agent, seeds=range(settings.seeds), envs=1,
                     max_frames=settings.frames)
    built, params = training.agent, training.agent.env.base_env.params
    greedy = greedy_evaluation(built.env, evaluation_policies(built))
    late = late_window(training.records, params, config.max_steps)
    found = built.tabular.known.all(dim=1).numpy()
    return _row(agent, size, found, late, greedy, training.frames, time.perf_counter() - start,
                params.task_id.numpy(), settings.tasks)


def tabular_row(settings: LargeGridSettings, size: int) -> dict:
    """The tabular modified algorithm at ``size`` on the same budget (compiled fast loop), then evaluated."""
    start = time.perf_counter()
    tasks = [paper_task(name, size) for name in settings.tasks]
    config = paper_config(TABULAR, size).replace(**dict(settings.shaping))
    runs = len(tasks) * settings.seeds
    task_id = torch.arange(len(tasks)).repeat_interleave(settings.seeds)  # task-major, as the DQN members
    run_ids = torch.arange(settings.seeds).repeat(len(tasks))  # run s of every task: seed s
    learner = make_learner(tasks, config, runs, seed=0, run_ids=run_ids, task_id=task_id)
    result = learner.run(backend="compiled", max_batched_steps=settings.frames, progress=False)
    agent = learner.agent
    policies = [(agent.policy(target=g), agent.known[:, g]) for g in range(agent.num_goals)]
    greedy = greedy_evaluation(learner.make_env(online_update=False), policies)
    late = late_window(result.records, learner.params, config.max_steps)
    return _row(TABULAR, size, agent.known.all(dim=1).numpy(), late, greedy, result.steps,
                time.perf_counter() - start, task_id.numpy(), settings.tasks)


def section_row(job: tuple[LargeGridSettings, int, str]) -> dict:
    """The row of ``(settings, size, agent)``: a DQN agent's, or the tabular algorithm's (the job of a worker)."""
    settings, size, agent = job
    return tabular_row(settings, size) if agent == TABULAR else dqn_row(settings, size, agent)


def large_grids(settings: LargeGridSettings = LargeGridSettings()) -> dict:
    """The section (module docstring): the settings, one row per size and agent (the DQN agents, then the
    tabular algorithm), the workers and the section's wall seconds. The rows run in ``settings.workers``
    processes, the largest size first; each training owns its random streams, so they do not depend on it."""
    start = time.perf_counter()
    order = [(size, agent) for size in sorted(settings.sizes, reverse=True) for agent in (*settings.agents, TABULAR)]
    rows, workers = run_one_core_loops(section_row, [(settings, size, agent) for size, agent in order],
                                       min(default_workers(settings.workers), len(order)))
    rows.sort(key=lambda row: (settings.sizes.index(row["size"]), [*settings.agents, TABULAR].index(row["agent"])))
    return {"settings": asdict(settings), "tabular": TABULAR, "late_window": LATE_WINDOW, "rows": rows,
            "workers": workers, "wall_seconds": time.perf_counter() - start}
