"""The memory a DQN run's trainings take, estimated without torch, so that ``legiq dqn`` refuses a run
that cannot fit before any work (with :func:`~legiq_torch.experiment.local_engine.fit_workers`, as the
experiment does for its loops) and :func:`~legiq_torch.deep.run.train_all` runs only as many trainings at
once as fit.

A training (:meth:`~legiq_torch.deep.settings.DQNRunArgs.trainings`: one size, a batch of arms, every task
and seed) holds ``M = arms x tasks x seeds`` networks (one arm for another agent), each with (``F``
features, ``G`` goals, ``A`` actions, ``N x N`` cells; measured on the trainer's tensors):

* its replay buffer: ``buffer_size`` transitions of the keys the trainer stores, ``8 F + 4 G + 14``
  bytes each (the features and the next features float32 ``[F]``, the action int64, the reward
  float32, the goal rewards float32 ``[G]``, done and terminated);
* its parameters (float32), five times over: the online and target networks, the gradient and Adam's
  two moments;
* its tables (the tabular agent's q, feedback and distance tables and counters), at most
  ``8 (2 G + 1) N^2 A`` bytes;
* its step records, ``66 + 4 G`` bytes a step (eight int64 fields, two flags, the legibility gain of
  each goal) for each step of the run, :data:`RECORDS_PEAK` times over with the metrics' working copies.

The ablation and large-grid sections train far fewer networks (their own seeds) and are not counted.

Examples:
    >>> from legiq_torch.deep.settings import DQNConfig, DQNRunArgs
    >>> peaks = training_peaks(DQNRunArgs(quick=True).resolved(), DQNConfig())
    >>> [round(peak / 2**20, 1) for _, peak in peaks]  # MiB of each training: 5 arms, then 1, x 3 seeds
    [11.6, 2.3]
    >>> peaks[0][0]
    'the legible_dqn training at N=3 (5 arms x 1 tasks x 3 seeds)'
"""

from __future__ import annotations

from typing import Sequence

from legiq_torch.core.layout_files import goal_count
from legiq_torch.deep.settings import DQN, DQNConfig, DQNRunArgs
from legiq_torch.envs.feature_encodings import feature_width

ACTIONS = 4  # the grid's moves (core.tasks.NUM_ACTIONS, whose module loads torch; a test checks they agree)
PARAMETER_COPIES = 5  # online, target, gradient, Adam's two moments
RECORDS_PEAK = 3.0  # the step records with the metrics' working copies (as experiment.run's METRICS_PEAK)


def parameter_count(widths: Sequence[int]) -> int:
    """The weights and biases of an MLP through layers of ``widths`` (inputs first, outputs last).

    Examples:
        >>> parameter_count([12, 8, 4])  # 12 * 8 + 8, then 8 * 4 + 4
        140
    """
    return sum(fan_in * fan_out + fan_out for fan_in, fan_out in zip(widths, widths[1:]))


def network_bytes(agent: str, size: int, tasks: Sequence[str], steps: int, dqn: DQNConfig) -> int:
    """The bytes one network of ``agent`` takes over a run of ``steps`` steps at ``size`` on ``tasks``
    (one size, trained together): its buffer, parameters, tables and step records.

    Examples:
        DQN on classic 3 (``F = 12``, ``G = 2``): the buffer ``50 (8 * 12 + 4 * 2 + 14) = 5900``, the
        parameters ``5 * 4 * 140 = 2800``, the tables ``8 * 5 * 9 * 4 = 1440``, the records ``3 * 40 * 74 = 8880``:

        >>> network_bytes("dqn", 3, ["classic"], 40, DQNConfig(hidden=(8,), buffer_size=50))
        19020
    """
    features = feature_width(size, len(tasks), dqn.features)
    goals = max(goal_count(name, size) for name in tasks)
    outputs = ACTIONS if agent == DQN else goals * ACTIONS  # legible DQN's network: one head per goal
    buffer = dqn.buffer_size * (8 * features + 4 * goals + 14)
    parameters = PARAMETER_COPIES * 4 * parameter_count([features, *dqn.hidden, outputs])
    tables = 8 * (2 * goals + 1) * size * size * ACTIONS
    records = RECORDS_PEAK * steps * (66 + 4 * goals)
    return int(buffer + parameters + tables + records)


def training_peaks(args: DQNRunArgs, dqn: DQNConfig) -> list[tuple[str, int]]:
    """Each training of ``args`` (resolved) and its estimated peak memory in bytes, in the order they run."""
    peaks = []
    for size, agent, arms in args.trainings():
        config = args.config(size)
        steps = config.episodes * config.max_steps
        steps = min(steps, args.max_frames) if args.max_frames else steps
        networks = max(len(arms), 1) * len(args.tasks) * args.seeds
        label = f"the {agent} training at N={size} ({max(len(arms), 1)} arms x {len(args.tasks)} tasks x {args.seeds} seeds)"
        peaks.append((label, networks * network_bytes(agent, size, args.tasks, steps + dqn.steps_per_batch, dqn)))
    return peaks
