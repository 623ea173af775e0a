"""``OriginalQLearner`` and ``LegibleQLearner``: ``B`` learning runs as one batch.

A learner owns the runs' :class:`~legiq_torch.agent_state.AgentState`, their
decision streams and the grids' static tables. It learns in two equivalent
ways that share every rule:

* :meth:`TabularLearner.run`, the fast loop: pure tensor kernels, no
  TensorDict, one batched step per iteration (a size-9 cell needs up to
  ``episodes * max_steps`` iterations in sequence);
* TorchRL: :meth:`TabularLearner.policy` (a ``TensorDictSequential`` of the
  modules in :mod:`legiq_torch.modules`) acting in :meth:`TabularLearner.make_env`,
  an env whose :class:`~legiq_torch.modules.LearningUpdate` transform applies
  the updates, driven by ``env.rollout`` or a ``torchrl.collectors.Collector``.

For the same seed both give bitwise-identical tables (tested).

Examples:
    >>> from legiq_torch import LegibleQLearner, paper_config, paper_task
    >>> learner = LegibleQLearner(paper_task("classic", 3), paper_config("modified", 3), runs=8, seed=0)
    >>> result = learner.run()
    >>> result.records.batch_size[1], learner.state.known.all(dim=1).float().mean().item() > 0.5
    (8, True)
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from typing import NamedTuple, Sequence

import torch
from tensordict import TensorDict
from torchrl.envs import Compose, EnvBase, StepCounter, TransformedEnv

from .agent_state import (
    AgentState,
    BatchIndex,
    advance_episode,
    choose_targets,
    propagate_distances,
    record_feedback,
    relax_distances,
    update_q_tables,
)
from .compiled import run_compiled, select_backend
from .config import LearnerConfig
from .env import GridWorldEnv
from .kernels import GOAL_REWARD, GridParams, grid_step, tie_break_argmax
from .policy import (
    ShapingOptions,
    epsilon_table,
    exploit_scores,
    explore_scores,
    legibility_gains,
    legibility_inputs,
    log_prior_table,
    q_values,
)
from .random_streams import Draws, DecisionStream
from .tasks import NUM_ACTIONS, Task

# Integer per-step record fields, in the column order of the packed buffer.
RECORD_FIELDS = (
    "active",  # the run took this step (False once it finished its episodes)
    "episode",  # episode index, 0-based
    "step",  # step within the episode, 0-based
    "state",  # cell before the step
    "action",
    "explore",  # 1 if the step explored
    "target_goal",  # the episode's target goal, -1 none (always -1 for the original)
    "known_goals",  # number of goals known at the step (constant within an episode)
    "next_state",  # cell after the move
    "goal_entered",  # goal entered, -1 none (reward is 10 exactly when >= 0)
)


class Decision(NamedTuple):
    """One batched action choice."""

    action: torch.Tensor  # [B] int64
    explore: torch.Tensor  # [B] bool
    active: torch.Tensor  # [B] bool, runs still learning
    num_known: torch.Tensor  # [B] goals known at the step


@dataclass
class LearningResult:
    """The outcome of :meth:`TabularLearner.run`.

    Attributes:
        state: the runs' final tables.
        records: ``TensorDict`` ``[K, B]`` of the per-step fields in
            ``RECORD_FIELDS`` (plus ``reward`` and ``legibility_gain`` ``[K, B, G]``,
            see :func:`~legiq_torch.policy.legibility_gains`, and ``run``, the run's
            index), ``K`` the number of batched steps taken; ``None`` without recording.
        episodes: ``E``, the episodes of each run.
        steps: ``K``.
        agent_steps: steps actually taken, summed over runs.
        wall_seconds: the loop's wall time.
    """

    state: AgentState
    records: TensorDict | None
    episodes: int
    steps: int
    agent_steps: int
    wall_seconds: float

    def episode_returns(self) -> torch.Tensor:
        """``[B, E]`` the return of each episode (``+10`` for a goal, else 0); needs records."""
        if self.records is None:
            raise ValueError("episode_returns: this result has no records; run with record=True")
        from .metrics import episode_goals, taken_steps

        goals = episode_goals(taken_steps(self.records), self.records.batch_size[1], self.episodes)
        return (goals >= 0).to(torch.float32) * GOAL_REWARD


class TabularLearner:
    """``B`` independent runs of tabular Q-learning, original or legibility-shaped.

    Args:
        tasks: one :class:`~legiq_torch.tasks.Task` or several of one size.
        config: the :class:`~legiq_torch.config.LearnerConfig`.
        runs: ``B``, the number of learning runs (learning periods).
        seed: the experiment seed; run ``i`` draws from stream ``(seed, run_ids[i])``.
        run_ids: ``[B]`` run indices (default ``0 .. B-1``); a run's results
            depend only on ``(seed, run_id, task, config)``, not on its batch.
        task_id: ``[B]`` task of each run (default ``b % len(tasks)``).
        device: ``"cpu"``, ``"cuda"``, ...
        shaping: per-run shaping options (:meth:`~legiq_torch.policy.ShapingOptions.per_run`)
            replacing ``config``'s, so that one batch holds several configurations
            that differ only in ``normalize``, ``q_squash``, ``unknown_score`` and ``min_goals``.
        decays: ``[B]`` per-run epsilon decay rates replacing ``config.decay``
            (so that one batch sweeps the exploration schedule).
    """

    algorithm: str = ""

    def __init__(
        self,
        tasks: Task | Sequence[Task],
        config: LearnerConfig,
        runs: int,
        seed: int = 0,
        run_ids: torch.Tensor | Sequence[int] | None = None,
        task_id: torch.Tensor | Sequence[int] | None = None,
        device: torch.device | str = "cpu",
        shaping: ShapingOptions | None = None,
        decays: torch.Tensor | Sequence[float] | None = None,
    ) -> None:
        if self.algorithm and config.algorithm != self.algorithm:
            raise ValueError(
                f"algorithm: {type(self).__name__} runs {self.algorithm!r}, got a config for {config.algorithm!r}"
            )
        if runs < 1:
            raise ValueError(f"runs: expected an integer >= 1, got {runs}")
        self.config = config
        self.device = torch.device(device)
        self.params = GridParams.build(tasks, runs, task_id, device=self.device)
        if self.params.num_goals < 1:
            raise ValueError("tasks: expected tasks with at least one goal, got G = 0")
        run_ids = torch.arange(runs) if run_ids is None else torch.as_tensor(run_ids, dtype=torch.int64).flatten()
        if run_ids.shape != (runs,):
            raise ValueError(f"run_ids: expected {runs} entries, got shape {tuple(run_ids.shape)}")
        self.seed = seed
        self.run_ids = run_ids
        self.modified = config.algorithm == "modified"
        self.options = shaping or ShapingOptions(config.normalize, config.q_squash, config.unknown_score, config.min_goals)
        if shaping is not None and shaping.min_goals.shape != (runs,):
            raise ValueError(f"shaping: expected per-run options of {runs} runs, got {tuple(shaping.min_goals.shape)}")
        dtype = getattr(torch, config.dtype)
        num_tables = self.params.num_goals if self.modified else 1
        self.state = AgentState.initial(
            runs, num_tables, self.params.num_states, self.params.num_goals, self.params.start, dtype, self.device
        )
        self.index = BatchIndex.build(self.state, self.params.start)
        self.stream = DecisionStream(seed, run_ids, NUM_ACTIONS, self.params.num_goals, self.device)
        self.epsilon, self.epsilon_rows = _epsilon_rows(config, runs, decays, self.device)
        self.log_prior = log_prior_table(self.params.num_goals, dtype, self.device)  # [G + 1]
        self.global_step = 0  # batched steps taken, the k of the decision streams

    # -- one step, shared by the fast loop and the TorchRL modules ---------------

    @property
    def max_batched_steps(self) -> int:
        """An upper bound on the batched steps of a whole run."""
        return self.config.episodes * self.config.max_steps

    def active(self) -> torch.Tensor:
        """``[B]`` bool: runs that have not finished their episodes."""
        return self.state.episode < self.config.episodes

    def begin_step(self, draws: Draws, active: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Picks each new episode's target goal (modified algorithm).

        Returns:
            ``explore`` ``[B]`` bool and ``num_known`` ``[B]`` (goals known).
        """
        state = self.state
        num_known = state.known.sum(dim=1)
        if self.modified:
            active = self.active() if active is None else active
            choose_targets(state, draws.goal_keys, (state.step == 0) & active, num_known)
        return draws.explore_uniform < self.epsilon.take(self.epsilon_rows + state.episode), num_known

    def decide(self, draws: Draws) -> Decision:
        """The action of every run at the current step (DESIGN.md sections 2-3)."""
        state = self.state
        active = self.active()
        explore, num_known = self.begin_step(draws, active)
        action_value = q_values(state.q, state.cell, state.target, self.index)
        if self.modified:
            log_prior = self.log_prior.index_select(0, num_known)
            inputs = legibility_inputs(
                state.feedback,
                state.distances,
                state.known,
                state.target,
                state.cell,
                state.step,
                self.params.start,
                log_prior,
                self.options.normalize,
                self.index,
            )
            scores = torch.where(
                explore[:, None],
                explore_scores(inputs, state.target >= 0),
                exploit_scores(action_value, inputs, num_known, log_prior, self.options),
            )
        else:
            scores = torch.where(explore[:, None], 0.0, action_value)
        return Decision(tie_break_argmax(scores, draws.action_keys), explore, active, num_known)

    def observe(
        self, action: torch.Tensor, next_cell: torch.Tensor, goal_id: torch.Tensor, active: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Applies every update of the step ``(cell, action) -> next_cell``; returns ``[B]`` done.

        ``active`` (``[B]`` bool, the runs still learning) is recomputed when not given.
        """
        state, cfg, index = self.state, self.config, self.index
        active = self.active() if active is None else active
        entered = goal_id >= 0
        goal_hit = goal_id[:, None] == index.goal_range  # [B, G]
        q_hit = goal_hit if self.modified else entered[:, None]
        update_q_tables(state, action, next_cell, q_hit, entered, active, cfg.alpha, cfg.gamma, index)
        new_transition = record_feedback(state, action, next_cell, active, index)
        relaxed = cfg.distances == "relaxed"
        propagate_distances(state, next_cell, goal_hit, entered, active, index, forward=not relaxed)
        if relaxed:
            relax_distances(state, new_transition | (entered & active), index)
        done = entered | (state.step + 1 >= cfg.max_steps)
        advance_episode(state, next_cell, done, active, self.params.start)
        self.global_step += 1
        return done

    # -- the fast loop -------------------------------------------------------------

    def run(
        self,
        record: bool = True,
        progress: bool | None = None,
        sync_every: int = 64,
        label: str | None = None,
        max_batched_steps: int | None = None,
        backend: str = "torch",
    ) -> LearningResult:
        """Runs every run to the end of its episodes with the fast loop.

        Args:
            record: keep the per-step records (``[K, B]`` buffers).
            progress: show a tqdm bar; by default only on a terminal.
            sync_every: batched steps between checks that some run is still
                learning (the loop's only host-device synchronisation).
            label: the progress bar's label.
            max_batched_steps: stop after this many batched steps (benchmarks);
                by default the runs learn to the end of their episodes.
            backend: ``"torch"`` (this loop), ``"compiled"`` (:mod:`legiq_torch.compiled`,
                CPU, needs numba, no progress bar) or ``"auto"`` (compiled where it can run).
        """
        if self.global_step:
            raise RuntimeError("run: this learner has already stepped; make a new one")
        limit = self.max_batched_steps if max_batched_steps is None else min(max_batched_steps, self.max_batched_steps)
        batch = self.state.batch_size
        ints = gains = None
        if record:
            # Every field fits 16 bits while cells, episodes and steps stay below 2**15.
            small = max(self.params.num_states, self.config.episodes, self.config.max_steps) < 1 << 15
            dtype = torch.int16 if small else torch.int32
            ints = torch.empty(limit, batch, len(RECORD_FIELDS), dtype=dtype, device=self.device)
            gains = torch.empty(limit, batch, self.params.num_goals, dtype=torch.float32, device=self.device)
        if select_backend(backend, self.device) == "compiled":
            k, wall = run_compiled(self, ints, gains, limit, sync_every)
            records = _records_tensordict(ints[:k], gains[:k]) if record else None
            return LearningResult(self.state, records, self.config.episodes, k, int(self.state.clock.sum()), wall)
        show = sys.stderr.isatty() if progress is None else progress
        bar = progress_bar(limit, show, label or f"{self.config.algorithm} x{batch}")
        began = time.perf_counter()
        state = self.state
        k = 0
        while k < limit:
            if k % sync_every == 0:
                if not bool(self.active().any()):
                    break
                bar.update(min(sync_every, limit - k)) if k else None
            decision = self.decide(self.stream.draws(k))
            next_cell, goal_id = grid_step(self.params, state.cell, decision.action)
            if record:
                gains[k] = legibility_gains(state.distances, next_cell, self.index)
                ints[k] = torch.stack(
                    [
                        decision.active.long(),
                        state.episode,
                        state.step,
                        state.cell,
                        decision.action,
                        decision.explore.long(),
                        state.target,
                        decision.num_known,
                        next_cell,
                        goal_id,
                    ],
                    dim=1,
                )
            self.observe(decision.action, next_cell, goal_id, decision.active)
            k += 1
        bar.close()
        wall = time.perf_counter() - began
        records = _records_tensordict(ints[:k], gains[:k]) if record else None
        return LearningResult(state, records, self.config.episodes, k, int(state.clock.sum()), wall)

    # -- TorchRL -------------------------------------------------------------------

    def policy(self):
        """The learner's policy as a ``TensorDictSequential`` of TorchRL modules."""
        from .modules import learner_policy

        return learner_policy(self)

    def make_env(self) -> EnvBase:
        """The learner's grids with a step limit and the learning-update transform."""
        from .modules import LearningUpdate

        base = GridWorldEnv(
            self.params.tasks, self.state.batch_size, task_id=self.params.task_id, device=self.device,
            validate_actions=False,
        )
        return TransformedEnv(base, Compose(StepCounter(max_steps=self.config.max_steps), LearningUpdate(self)))

    def run_rollout(self) -> TensorDict:
        """Learns through ``env.rollout(policy=...)``; returns the rollout ``[B, K]``."""
        env = self.make_env()
        return env.rollout(self.max_batched_steps, policy=self.policy(), break_when_any_done=False)


class OriginalQLearner(TabularLearner):
    """The paper's baseline: one Q-table, epsilon-greedy with random ties (DESIGN.md section 2).

    The feedback and optimal-steps tables are kept beside it as bookkeeping
    for the agent-legibility metric; they never influence its actions.
    """

    algorithm = "original"


class LegibleQLearner(TabularLearner):
    """The paper's modified algorithm: per-goal Q-tables, legibility-shaped
    exploitation and least-legible exploration (DESIGN.md section 3)."""

    algorithm = "modified"


def make_learner(tasks, config: LearnerConfig, runs: int, **kwargs) -> TabularLearner:
    """The learner class that matches ``config.algorithm``."""
    cls = LegibleQLearner if config.algorithm == "modified" else OriginalQLearner
    return cls(tasks, config, runs, **kwargs)


def _epsilon_rows(
    config: LearnerConfig, runs: int, decays, device: torch.device
) -> tuple[torch.Tensor, torch.Tensor]:
    """The epsilon schedules of a batch: ``[V, E + 1]`` one row per distinct decay
    rate, and ``[B]`` the flat offset of each run's row."""
    if decays is None:
        decays = torch.full((runs,), float(config.decay), dtype=torch.float64)
    decays = torch.as_tensor(decays, dtype=torch.float64).flatten().cpu()
    if decays.shape != (runs,):
        raise ValueError(f"decays: expected {runs} per-run decay rates, got shape {tuple(decays.shape)}")
    if not bool(torch.isfinite(decays).all()) or bool((decays < 0).any()):
        raise ValueError(f"decays: expected finite rates >= 0, got {decays.unique().tolist()}")
    distinct, row = torch.unique(decays, return_inverse=True)
    table = torch.stack([epsilon_table(config.episodes, config.epsilon_start, float(d), device) for d in distinct])
    return table, (row * (config.episodes + 1)).to(device)


def _records_tensordict(ints: torch.Tensor, gains: torch.Tensor) -> TensorDict:
    columns = {name: ints[..., i] for i, name in enumerate(RECORD_FIELDS)}
    columns["active"] = columns["active"].bool()
    columns["explore"] = columns["explore"].bool()
    columns["reward"] = (columns["goal_entered"] >= 0).float() * GOAL_REWARD
    columns["legibility_gain"] = gains
    columns["run"] = torch.arange(ints.shape[1], device=ints.device).expand(ints.shape[:2])
    return TensorDict(columns, batch_size=ints.shape[:2])


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(total: int, show: bool, label: str, unit: str = "step", leave: bool = False):
    """A tqdm bar of ``total`` ``unit``, or one that does nothing when not ``show``."""
    if not show:
        return _NoBar()
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=label, unit=unit, leave=leave)
