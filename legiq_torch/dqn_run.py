"""The DQN run: both DQN agents on the paper's tasks, scored with the paper's metrics.

:func:`run` trains ``"dqn"`` and ``"legible_dqn"`` (:mod:`legiq_torch.dqn`)
for each task, size and seed, and writes ``results.json`` to the output
folder in the experiment's cell format (``metrics`` with the observer
legibility, ``episode_all_goals_found`` and ``reward_over_time``,
``agent_metrics``, ``no_goal_episode_fraction``), plus Welch comparisons of
legible DQN against the DQN baseline (:func:`legiq_torch.experiment.compare`)
and the frames per second of each training.

A seed is one independent run: its own networks and tables, acting in
``envs`` grids that share them. Its value of a metric is the mean over its
grids; intervals are over seeds.

:func:`main` is the command line (``python scripts/dqn.py``), its flags made
from the fields of :class:`DQNRunArgs` and :class:`~legiq_torch.dqn.DQNConfig`.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

import numpy as np

from .arguments import add_dataclass_flags
from .config import LearnerConfig, paper_config
from .dqn import AGENTS, DQNConfig, Training, train
from .experiment import versions
from .metrics import LEGIBILITY_METRICS, SLICES, run_metrics
from .statistics import summarize, welch
from .options import check_integer
from .outputs import write_json_atomic
from .progress import progress_bar
from .tasks import paper_task


@dataclass(frozen=True)
class DQNRunArgs:
    """What the DQN run covers (the agents' hyperparameters are a :class:`~legiq_torch.dqn.DQNConfig`)."""

    tasks: tuple[str, ...] = ("classic", "behind", "between")  # the paper's tasks to train on
    sizes: tuple[int, ...] = (9, 15)  # grid sides N; episodes and step limits from paper_config
    seeds: int = 20  # independent runs per agent and task (seeds 0 .. seeds-1)
    envs: int = 4  # grids per run, acting in parallel and sharing the run's network and tables
    episodes: int = 0  # episodes per grid; 0: paper_config's for the size
    legibility_weight: float = 1.0  # beta of legible DQN's shaped score beta * log L + log sigma(Q / tau)
    q_temperature: float = 1.0  # tau of legible DQN's shaped score
    agents: tuple[str, ...] = AGENTS  # the agents to train: dqn, legible_dqn
    out: str = "reports/dqn"  # output folder of results.json
    quick: bool = False  # the smoke run: classic 3 only, 3 seeds, 2 grids each, 20 episodes (seconds)
    progress: bool = True  # show a progress bar over the trainings

    def __post_init__(self) -> None:
        unknown = sorted(set(self.agents) - set(AGENTS))
        if unknown or not self.agents:
            raise ValueError(f"agents: expected some of {', '.join(AGENTS)}, got {', '.join(self.agents) or 'none'}")
        for name in ("seeds", "envs"):
            check_integer(name, getattr(self, name), minimum=1)
        check_integer("episodes", self.episodes, minimum=0)
        LearnerConfig(legibility_weight=self.legibility_weight, q_temperature=self.q_temperature)  # checks both

    def resolved(self) -> "DQNRunArgs":
        """The args with ``quick``'s overrides applied."""
        return replace(self, tasks=("classic",), sizes=(3,), seeds=3, envs=2, episodes=20) if self.quick else self


def seed_values(training: Training) -> dict:
    """One run's metrics, each the mean over its grids (nan where none has a value)."""
    tabular = training.agent.tabular
    params = training.agent.env.base_env.params
    per_grid = run_metrics(training.records, params, tabular.config.episodes, tabular.config.normalize)

    def mean(values: np.ndarray) -> float:
        values = np.asarray(values, dtype=np.float64)
        finite = values[~np.isnan(values)]
        return float(finite.mean()) if finite.size else math.nan

    return {
        "observer": {m: mean(per_grid[f"observer/{m}"]) for m in LEGIBILITY_METRICS},
        "agent": {m: mean(per_grid[f"agent/{m}"]) for m in LEGIBILITY_METRICS},
        "episode_all_goals_found": mean(per_grid["episode_all_goals_found"]),
        "censored": mean(per_grid["censored"]),
        "reward_over_time": [mean(per_grid[f"reward_slice_{j + 1}"]) for j in range(SLICES)],
        "no_goal_episode_fraction": mean(per_grid["no_goal_episode_fraction"]),
    }


def make_cell(task: str, size: int, agent: str, seeds: list[dict], trainings: list[Training], dqn: DQNConfig) -> dict:
    """The results cell of one agent on one task and size, from its seeds' :func:`seed_values`."""
    config = trainings[0].agent.tabular.config
    found = summarize([s["episode_all_goals_found"] for s in seeds])
    found["censored_fraction"] = float(np.mean([s["censored"] for s in seeds]))
    frames = sum(t.frames for t in trainings)
    wall = sum(t.wall_seconds for t in trainings)
    final_losses = [float(np.mean(t.losses[-20:])) for t in trainings if t.losses]
    return {
        "task": task,
        "size": size,
        "algorithm": agent,
        "runs": len(seeds),
        "episodes": config.episodes,
        "max_steps": config.max_steps,
        "decay": config.decay,
        "options": config.options(),
        "config": config.to_dict(),
        "dqn": dqn.to_dict(),
        "metrics": {
            **{m: summarize([s["observer"][m] for s in seeds]) for m in LEGIBILITY_METRICS},
            "episode_all_goals_found": found,
            "reward_over_time": [summarize([s["reward_over_time"][j] for s in seeds]) for j in range(SLICES)],
        },
        "agent_metrics": {m: summarize([s["agent"][m] for s in seeds]) for m in LEGIBILITY_METRICS},
        "no_goal_episode_fraction": summarize([s["no_goal_episode_fraction"] for s in seeds]),
        "agent_steps": frames,
        "frames_per_second": frames / wall if wall > 0 else math.nan,
        "final_loss": summarize(final_losses),
    }


def compare_agents(cell: dict, other: dict) -> dict:
    """Welch comparisons ``cell - other`` of every metric of two agents' cells (one task and size)."""
    metrics, agents = cell["metrics"], other["metrics"]
    return {
        "task": cell["task"],
        "size": cell["size"],
        "observer": {m: welch(metrics[m]["values"], agents[m]["values"]) for m in LEGIBILITY_METRICS},
        "agent": {m: welch(cell["agent_metrics"][m]["values"], other["agent_metrics"][m]["values"])
                  for m in LEGIBILITY_METRICS},
        "episode_all_goals_found": welch(metrics["episode_all_goals_found"]["values"],
                                         agents["episode_all_goals_found"]["values"]),
        "reward_over_time": [welch(a["values"], b["values"])
                             for a, b in zip(metrics["reward_over_time"], agents["reward_over_time"])],
    }


def run(args: DQNRunArgs, dqn: DQNConfig = DQNConfig()) -> dict:
    """Trains both agents on every task, size and seed of ``args`` and writes
    ``results.json`` to ``args.out``; returns the document."""
    args = args.resolved()
    start = time.perf_counter()
    jobs = [(task, size, agent) for size in args.sizes for task in args.tasks for agent in AGENTS if agent in args.agents]
    bar = progress_bar(len(jobs) * args.seeds, show=None if args.progress else False, label="dqn", unit="run")
    cells, comparisons = [], []
    for task, size, agent in jobs:
        config = paper_config("modified", size)  # legible DQN's epsilon schedule; episodes and step limit of both
        config = config.replace(episodes=args.episodes or config.episodes, legibility_weight=args.legibility_weight,
                                q_temperature=args.q_temperature)
        trainings, seeds = [], []
        for seed in range(args.seeds):
            training = train(paper_task(task, size), config, dqn, agent=agent, seed=seed, envs=args.envs)
            trainings.append(training)
            seeds.append(seed_values(training))
            bar.update(1)
        cells.append(make_cell(task, size, agent, seeds, trainings, dqn))
        if agent == AGENTS[-1] and len(args.agents) == len(AGENTS):
            comparison = compare_agents(cells[-1], cells[-2])
            comparison["versus"] = f"{AGENTS[-1]} - {AGENTS[0]}"
            comparisons.append(comparison)
    bar.close()
    document = {
        "kind": "dqn",
        "args": asdict(args),
        "cells": cells,
        "comparisons": comparisons,
        "wall_seconds": time.perf_counter() - start,
        "versions": versions(),
    }
    write_json_atomic(document, Path(args.out) / "results.json")
    (Path(args.out) / "DQN.md").write_text(summary_markdown(document))
    return document


def _interval(summary: dict, digits: int = 3) -> str:
    """``mean [lo, hi]`` of a :func:`~legiq_torch.statistics.summarize` or Welch summary."""
    value = summary["mean"] if "mean" in summary else summary["difference"]
    lo, hi = summary["ci95"]
    return f"{value:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def summary_markdown(document: dict) -> str:
    """The tables of a DQN run: each agent's observer legibility, reward and speed, and legible DQN minus DQN.

    Examples:
        >>> ci = {"mean": 0.5, "ci95": [0.4, 0.6]}
        >>> cell = {"task": "classic", "size": 3, "algorithm": "dqn", "runs": 2, "frames_per_second": 900.0,
        ...         "metrics": {"mean_step_legibility": ci, "exploit_legibility_both_minus_one": ci,
        ...                     "reward_over_time": [ci], "episode_all_goals_found": ci}}
        >>> summary_markdown({"cells": [cell], "comparisons": []}).splitlines()[4]
        '| classic | 3 | dqn | 2 | 0.500 [0.400, 0.600] | 0.500 [0.400, 0.600] | 0.50 [0.40, 0.60] | 0.5 [0.4, 0.6] | 900 |'
    """
    lines = [
        "## Each agent (observer legibility; intervals are 95% over seeds)",
        "",
        "| task | N | agent | seeds | mean step legibility | exploit legibility, both minus one known "
        "| reward, last 20% of episodes | episode all goals found | frames/s |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in document["cells"]:
        m = c["metrics"]
        lines.append(
            f"| {c['task']} | {c['size']} | {c['algorithm']} | {c['runs']} | {_interval(m['mean_step_legibility'])} "
            f"| {_interval(m['exploit_legibility_both_minus_one'])} | {_interval(m['reward_over_time'][-1], 2)} "
            f"| {_interval(m['episode_all_goals_found'], 1)} | {c['frames_per_second']:.0f} |"
        )
    if document["comparisons"]:
        lines += [
            "",
            "## Legible DQN minus DQN (Welch, 95%)",
            "",
            "| task | N | mean step legibility | exploit legibility, both minus one known | reward, last 20% |",
            "|---|---|---|---|---|",
        ]
        for c in document["comparisons"]:
            o = c["observer"]
            lines.append(
                f"| {c['task']} | {c['size']} | {_interval(o['mean_step_legibility'])} "
                f"| {_interval(o['exploit_legibility_both_minus_one'])} | {_interval(c['reward_over_time'][-1], 2)} |"
            )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """The command line of the DQN run (``python scripts/dqn.py --quick``)."""
    parser = argparse.ArgumentParser(prog="legiq dqn", description=__doc__.splitlines()[0])
    add_dataclass_flags(parser, DQNRunArgs)
    add_dataclass_flags(parser, DQNConfig)
    given = {k: v for k, v in vars(parser.parse_args(argv)).items() if v is not None}
    try:
        args = DQNRunArgs(**{k: v for k, v in given.items() if k in {f.name for f in fields(DQNRunArgs)}})
        dqn = DQNConfig(**{k: v for k, v in given.items() if k in {f.name for f in fields(DQNConfig)}})
    except ValueError as error:
        parser.error(str(error))
    document = run(args, dqn)
    for cell in document["cells"]:
        leg = cell["metrics"]["mean_step_legibility"]
        print(f"{cell['task']} N={cell['size']} {cell['algorithm']}: mean step legibility {leg['mean']:.3f} "
              f"[{leg['ci95'][0]:.3f}, {leg['ci95'][1]:.3f}], final reward "
              f"{cell['metrics']['reward_over_time'][-1]['mean']:.2f}, {cell['frames_per_second']:.0f} frames/s")
    print(f"wrote {Path(document['args']['out']) / 'results.json'}")
    return 0
