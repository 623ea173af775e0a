"""The DQN report's two sections beyond the arms: the network ablation and the large grids.

:func:`ablation_section` trains legible DQN with the policy score at its default ``beta`` on one task,
once with the section 3 legibility and once with its Dragan-normalised form (``normalize``), and
runs :func:`~legiq_torch.deep.network_ablation.network_ablation` on each training;
:func:`~legiq_torch.deep.large_grids.large_grids` gives the other section. :func:`ablation_lines`
and :func:`large_grid_lines` turn each section of a results document into the report's lines, so
every number DQN.md prints comes from the document.

Examples:
    >>> AblationSettings(seeds=1)
    Traceback (most recent call last):
    ...
    ValueError: seeds: expected an integer >= 2, got 1
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

from legiq_torch.core.config import paper_config
from legiq_torch.core.options import check_integer
from legiq_torch.core.tasks import paper_task
from legiq_torch.deep.network_ablation import ARMS, network_ablation
from legiq_torch.deep.settings import DQNConfig
from legiq_torch.deep.training import train
from legiq_torch.experiment.run import default_workers, run_one_core_loops
from legiq_torch.report.formatting import fmt
from legiq_torch.report.markdown_parts import fmt_summary, table


@dataclass(frozen=True)
class AblationSettings:
    """What :func:`ablation_section` trains: legible DQN, the policy score at ``beta``, each ``normalize``."""

    task: str = "classic"
    size: int = 9
    seeds: int = 8
    episodes: int = 0  # 0: the paper's at the size
    legibility_weight: float = 1.0  # the policy score's default beta
    normalize: tuple[bool, ...] = (False, True)
    dqn: DQNConfig = field(default_factory=DQNConfig)

    def __post_init__(self) -> None:
        check_integer("seeds", self.seeds, minimum=2)
        check_integer("episodes", self.episodes, minimum=0)
        if not self.normalize:
            raise ValueError("normalize: expected one or more settings, got none")


def ablation_training(job: tuple[AblationSettings, bool]) -> dict:
    """One training of the section and its ablation (the job of a worker)."""
    settings, normalize = job
    config = paper_config("modified", settings.size)
    config = config.replace(episodes=settings.episodes or config.episodes, exploit_score="policy",
                            legibility_weight=settings.legibility_weight, normalize=normalize)
    start = time.perf_counter()
    training = train(paper_task(settings.task, settings.size), config, settings.dqn, agent="legible_dqn",
                     seeds=range(settings.seeds), envs=1)
    return {"normalize": normalize, **network_ablation(training), "wall_seconds": time.perf_counter() - start}


def ablation_section(settings: AblationSettings = AblationSettings(), workers: int = 0) -> dict:
    """The ablation section: one :func:`ablation_training` per ``normalize`` setting, in ``workers`` processes."""
    start = time.perf_counter()
    jobs = [(settings, normalize) for normalize in settings.normalize]
    rows, workers = run_one_core_loops(ablation_training, jobs, min(default_workers(workers), len(jobs)))
    return {"settings": asdict(settings), "rows": rows, "workers": workers, "wall_seconds": time.perf_counter() - start}


def ablation_lines(section: dict) -> list[str]:
    """The report's lines of an :func:`ablation_section`."""
    s = section["settings"]
    lines = [f"Legible DQN, policy score at beta = {s['legibility_weight']:g}, {s['task']} {s['size']}, {s['seeds']} "
             "seeds; the same policy modules and tables with the trained network, a random one and a zero one. "
             "Probes: every distinct (run, step, cell, target) of the last 20% of episodes with both goals known. "
             "`d(n)`: share of probes where network n's choice differs from the trained network's; *ties*: share "
             "where the zero network (the legibility term alone) leaves several best actions; *overrides*: share "
             "where the trained network's choice is outside that best set. Greedy evaluation: one deterministic "
             "episode per run and goal from the start; legibility is the observer's (exact distances).", ""]
    rows = []
    for row in section["rows"]:
        for arm in ARMS:
            ev = row["evaluation"][arm]
            d = "-" if arm == "trained" else fmt(row["disagreement"][arm], 3)
            rows.append([str(row["normalize"]).lower(), str(row["probes"]), arm, d,
                         fmt(row["legibility_ties"], 3) if arm == "zero" else "",
                         fmt(row["overrides"], 3) if arm == "zero" else "",
                         fmt_summary(ev["reward"], 2), fmt_summary(ev["observer_legibility"], 3),
                         fmt_summary(ev["reached_target"], 2)])
    header = ["normalize", "probes", "network", "d(n)", "ties", "overrides", "greedy reward",
              "greedy observer legibility", "reached target"]
    return lines + table(header, rows) + ["", f"Section wall time {section['wall_seconds']:.0f} s "
                                              f"({section['workers']} workers)."]


def large_grid_lines(section: dict) -> list[str]:
    """The report's lines of a :func:`~legiq_torch.deep.large_grids.large_grids` section."""
    s = section["settings"]
    lines = [f"Coordinate features (no one-hot cell), {len(s['tasks'])} tasks x {s['seeds']} seeds, "
             f"{s['frames']:,} frames per run for every agent (the tabular modified algorithm on the same budget); "
             f"legible agents' shaping: {dict(s['shaping'])}. *Late*: the episodes completed in the last "
             f"{section['late_window']:.0%} of a run's frames. Greedy: one deterministic episode per run (and "
             "known goal, for the legible agents) from the start.", ""]
    rows = [[str(r["size"]), r["agent"], str(r["runs"]), fmt(r["found_both_goals"], 2), fmt(r["episodes"], 1),
             fmt_summary(r["late"]["reward"], 2), fmt_summary(r["late"]["observer_legibility"], 3),
             fmt_summary(r["greedy"]["reward"], 2), f"{r['frames']:,}", f"{r['wall_seconds']:.0f}"]
            for r in section["rows"]]
    header = ["N", "agent", "runs", "found both goals", "episodes", "late reward", "late observer legibility",
              "greedy reward", "frames per run", "wall s"]
    return lines + table(header, rows) + ["", f"Section wall time {section['wall_seconds']:.0f} s "
                                              f"({section['workers']} workers)."]
