"""``OriginalQLearner`` and ``LegibleQLearner``: ``B`` learning runs as one batch, with the fast loop.

A learner is an ``nn.Module`` holding the runs' agent
(:class:`~legiq_torch.agents.tabular_agent.TabularAgent`, the learned tables), the grids'
static tables and the fast loop's episode context, all as buffers, so
``state_dict()`` / ``load_state_dict()`` resume a run exactly. It learns in
two equivalent ways that share the one step rule of :mod:`legiq_torch.core.step_rule`:

* :meth:`TabularLearner.run`, the fast loop: pure tensor kernels, no
  TensorDict, one batched step per iteration (a size-9 cell needs up to
  ``episodes * max_steps`` iterations in sequence);
* TorchRL: :meth:`TabularLearner.policy` acting in :meth:`TabularLearner.make_env`,
  whose :class:`~legiq_torch.agents.transforms.OnlineUpdate` applies the update on
  every step, driven by ``env.rollout`` or a ``torchrl.collectors.Collector``.

For the same seed both give bitwise-identical tables (tested).

Examples:
    >>> from legiq_torch import LegibleQLearner, paper_config, paper_task
    >>> learner = LegibleQLearner(paper_task("classic", 3), paper_config("modified", 3), runs=8, seed=0)
    >>> result = learner.run()
    >>> result.records.batch_size[1], learner.agent.known.all(dim=1).float().mean().item() > 0.5
    (8, True)
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import torch
from torch import nn

from legiq_torch.agents.kernel_inputs import kernel_arguments
from legiq_torch.agents.record_buffers import RECORD_FIELDS, record_buffers, recorded_runs
from legiq_torch.agents.tabular_agent import TabularAgent, agent_class
from legiq_torch.backends.selection import compiled_unsupported, select_backend, thread_count
from legiq_torch.core.tables import AgentState, mark_visit
from legiq_torch.core.config import LearnerConfig
from legiq_torch.core.tasks import task_signature
from legiq_torch.core.grid import GridParams, episode_end, goal_reward, goal_rewards, grid_step
from legiq_torch.core.scores import ShapingOptions, legibility_gains
from legiq_torch.core.progress import progress_bar
from legiq_torch.results.metrics import StepTally, records_tally
from legiq_torch.results.step_records import StepRecords
from legiq_torch.core.step_rule import Decision, EpisodeContext, choose_action, learn
from legiq_torch.core.tasks import Task

if TYPE_CHECKING:
    from tensordict import TensorDict
    from torchrl.envs import EnvBase

    from legiq_torch.agents.policy_modules import AgentPolicy


@dataclass
class LearningResult:
    """The outcome of :meth:`TabularLearner.run`.

    Attributes:
        state: the runs' final state (the agent's tables and the fast loop's context).
        records: :class:`~legiq_torch.results.step_records.StepRecords` ``[K, B]`` of the per-step fields in
            ``RECORD_FIELDS`` (plus ``reward`` and ``legibility_gain`` ``[K, B, G]``,
            see :func:`~legiq_torch.core.scores.legibility_gains`, and ``run``, the run's
            index), ``K`` the number of batched steps taken; ``None`` without recording.
        episodes: ``E``, the episodes of each run.
        steps: ``K``.
        agent_steps: steps actually taken, summed over runs.
        wall_seconds: the loop's wall time.
        tally: with ``run(tally=True)``, the :class:`~legiq_torch.results.metrics.StepTally` of every
            run's taken steps (what :func:`~legiq_torch.results.metrics.metrics_of_tally` reads), else ``None``.
    """

    state: AgentState
    records: StepRecords | None
    episodes: int
    steps: int
    agent_steps: int
    wall_seconds: float
    tally: StepTally | None = None


class TabularLearner(nn.Module):
    """``B`` independent runs of tabular Q-learning, original or legibility-shaped.

    Args:
        tasks: one :class:`~legiq_torch.core.tasks.Task` or several of one size.
        config: the :class:`~legiq_torch.core.config.LearnerConfig`.
        runs: ``B``, the number of learning runs (learning periods).
        seed: the experiment seed; run ``i`` draws from stream ``(seed, run_ids[i])``.
        run_ids: ``[B]`` run indices (default ``0 .. B-1``); a run's results
            depend only on ``(seed, run_id, task, config)``, not on its batch.
        task_id: ``[B]`` task of each run (default ``b % len(tasks)``).
        device: ``"cpu"``, ``"cuda"``, ...
        shaping: per-run shaping options (:meth:`~legiq_torch.core.scores.ShapingOptions.per_run`)
            replacing ``config``'s, so that one batch holds several configurations
            that differ only in ``normalize``, ``q_squash``, ``unknown_score`` and ``min_goals``.
        decays: ``[B]`` per-run epsilon decay rates replacing ``config.decay``
            (so that one batch sweeps the exploration schedule).

    The original learns from ``Q`` alone: its model of the grid (``feedback``, ``distances``, ``known``,
    ``visit_clock``), read by the records and the tally only, is left as it was by a :meth:`run` with
    neither (on every backend; ``agent.model_tracked`` turns false, and whatever would read or learn on from
    that model after is refused: records, a tally, online updates, :meth:`observe`).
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
        super().__init__()
        if self.algorithm and config.algorithm != self.algorithm:
            raise ValueError(
                f"algorithm: {type(self).__name__} runs {self.algorithm!r}, got a config for {config.algorithm!r}"
            )
        if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
            raise ValueError(f"runs: expected an integer >= 1, got {runs!r}")
        self.config = config
        self.device = torch.device(device)
        self.params = GridParams.build(tasks, runs, task_id, device=self.device)
        if self.params.num_goals < 1:
            raise ValueError("tasks: expected tasks with at least one goal, got G = 0")
        signatures = torch.tensor([task_signature(task) for task in self.params.tasks])[self.params.task_id.cpu()]
        self.agent: TabularAgent = agent_class(config.algorithm)(
            config, runs, self.params.num_states, self.params.num_goals, seed=seed, run_ids=run_ids,
            shaping=shaping, decays=decays, task_signature=signatures, device=self.device,
        )
        long = dict(dtype=torch.int64, device=self.device)
        # The fast loop's episode context and grid state (the TorchRL path keeps
        # these in the tensordict): see AgentState.
        self.register_buffer("target", torch.full((runs,), -1, **long))
        self.register_buffer("cell", self.params.start.clone())
        self.register_buffer("step", torch.zeros(runs, **long))
        self.register_buffer("episode_start", torch.zeros(runs, **long))
        self.register_buffer("visit_clock", torch.full((runs, self.params.num_states), -1, **long))

    @property
    def modified(self) -> bool:
        return self.agent.modified

    @property
    def state(self) -> AgentState:
        """The runs' state: the agent's tables and counters and the fast loop's context (the buffers themselves)."""
        agent = self.agent
        return AgentState(
            agent.q, agent.feedback, agent.distances, agent.known, self.target, self.cell, self.step,
            agent.episode, agent.clock, self.episode_start, self.visit_clock,
        )

    @property
    def max_batched_steps(self) -> int:
        """An upper bound on the batched steps of a whole run."""
        return self.config.episodes * self.config.max_steps

    # -- the fast loop -------------------------------------------------------------

    def run(
        self,
        record: bool = True,
        progress: bool | None = None,
        sync_every: int = 64,
        label: str | None = None,
        max_batched_steps: int | None = None,
        backend: str = "torch",
        threads: int | None = None,
        tally: bool = False,
    ) -> LearningResult:
        """Runs every run to the end of its episodes with the fast loop
        (or resumes it, from a learner that stopped early or was loaded from a
        ``state_dict``).

        Args:
            record: keep the per-step records: of every run (``True``, ``[K, B]``), of none
                (``False``) or of the runs (batch indices) listed (``[K, R]``, their ``run`` column
                the batch index).
            progress: show a tqdm bar; by default only on a terminal.
            sync_every: batched steps between checks that some run is still
                learning (the loop's only host-device synchronisation); the
                checks fall on multiples of it, counted from the start of learning.
            label: the progress bar's label.
            max_batched_steps: stop after this many batched steps (benchmarks,
                checkpoints); by default the runs learn to the end of their episodes.
            backend: ``"torch"`` (this loop), ``"compiled"`` (:mod:`legiq_torch.backends.cpu`,
                CPU, needs numba), ``"cuda"`` (:mod:`legiq_torch.backends.cuda`, one GPU
                thread per run, needs numba's CUDA target) or ``"auto"`` (``"compiled"`` on
                the CPU, ``"cuda"`` on a GPU, where they can run; the torch loop, with a
                warning once per process, where they cannot run the shaping options: see
                :func:`~legiq_torch.backends.selection.select_backend`). The compiled backends
                show no progress bar and start fresh learners only.
            threads: the ``"compiled"`` backend's CPU threads (the runs are split
                between them; the results do not depend on the count); by default
                :func:`legiq_torch.backends.selection.threads`, every core numba sees.
            tally: also tally every run's taken steps for the metrics (``result.tally``): streamed
                by the compiled backends as they learn (no records needed; memory per run does not
                grow with the steps), from every run's records after the torch loop.

        Raises:
            RuntimeError: every run has already completed its episodes, or records or a tally are
                asked of an original whose model an earlier run left untracked.
            ValueError: an unknown backend, or one that cannot run here or resume.
        """
        if isinstance(sync_every, bool) or not isinstance(sync_every, int) or sync_every < 1:
            raise ValueError(f"sync_every: expected an integer >= 1, got {sync_every!r}")
        if threads is not None:
            thread_count(threads)  # raises naming a bad count, whichever loop runs
        cfg, tables = self.config, self.agent.tables()
        first = int(self.agent.decision_step)
        limit = self.max_batched_steps - first
        if max_batched_steps is not None:
            limit = min(limit, max_batched_steps)
        if limit <= 0 or not bool((tables.episode < cfg.episodes).any()):
            raise RuntimeError("run: every run has already completed its episodes; make a new learner")
        selected = select_backend(backend, self.device, self.agent.options)
        recorded = recorded_runs(record, self.params.batch_size)  # [R] the runs whose records are kept
        return self._learn(selected, recorded, tally, (first, limit, sync_every), progress, label, threads)

    def _learn(self, selected: str, recorded: torch.Tensor, tally: bool, steps: tuple, progress: bool | None,
               label: str | None, threads: int | None) -> LearningResult:
        """:meth:`run` on backend ``selected`` (:meth:`_run_loop`), refused where records or a tally would read
        an untracked model of the grid; ``agent.model_tracked`` turns false once the original takes a step
        without them."""
        read = bool(len(recorded)) or tally  # whether anything reads the model of the grid
        if read:
            self.agent.require_tracked_model("run(record=..., tally=...)")
        clock = int(self.agent.clock.sum())
        try:
            return self._run_loop(selected, recorded, tally, steps, progress, label, threads)
        finally:
            if not (read or self.modified) and int(self.agent.clock.sum()) != clock:  # steps without the model
                self.agent.model_tracked.fill_(False)

    def _run_loop(self, selected: str, recorded: torch.Tensor, tally: bool, steps: tuple, progress: bool | None,
                  label: str | None, threads: int | None) -> LearningResult:
        """The loop of backend ``selected`` from ``steps`` ``(first, limit, sync_every)``, keeping the
        ``recorded`` runs' records and, with ``tally``, every run's tally."""
        cfg, (first, limit, sync_every) = self.config, steps
        from_records = tally and selected == "torch"  # the torch loop's tally: a walk over every run's records
        kept = torch.arange(self.params.batch_size) if from_records else recorded
        ints, gains = record_buffers(self.params, self.config, limit, selected == "compiled", len(kept)) \
            if len(kept) else (None, None)
        streamed = StepTally.zeros(self.params.batch_size, cfg.episodes, self.params.num_states) \
            if tally and not from_records else None
        if selected == "torch":
            k, wall = self._run_torch_loop((ints, gains, kept), first, limit, sync_every, progress, label)
        else:
            k, wall = self._run_compiled_loop(selected, (ints, gains, kept, streamed), first, limit, sync_every,
                                              threads)
        records = StepRecords.from_buffers(ints[:k], gains[:k], RECORD_FIELDS, kept) if len(kept) else None
        if from_records:
            streamed = records_tally(records, self.params, cfg.episodes, self.agent.options.normalize)
            records = None if not len(recorded) else records if len(recorded) == len(kept) else records[:, recorded]
        return LearningResult(self.state, records, cfg.episodes, k, int(self.agent.clock.sum()), wall, streamed)

    def _run_compiled_loop(self, selected: str, outputs: tuple, first: int, limit: int, sync_every: int,
                           threads: int | None) -> tuple[int, float]:
        """:meth:`run` on the compiled backend ``selected`` (``"compiled"`` or ``"cuda"``), writing ``outputs``
        (``(ints, gains, kept, tally)``: the record buffers of the ``kept`` runs, the tally or ``None``):
        ``(K, wall_seconds)``."""
        if first:
            raise ValueError(f"backend: the {selected} loop starts fresh learners only; resume with backend='torch'")
        unsupported = compiled_unsupported(self.agent.options)
        if unsupported:
            raise ValueError(f"backend: {unsupported}; use backend='torch'")
        ints, gains, kept, tally = outputs
        slots = torch.full((self.params.batch_size,), -1, dtype=torch.int64)
        slots[kept] = torch.arange(len(kept))
        arrays = None if tally is None else [torch.from_numpy(a).to(self.device) for a in tally.arrays()]
        arguments = kernel_arguments(self, ints, gains, slots.to(self.device), arrays)
        if selected == "compiled":
            from legiq_torch.backends.cpu import run_compiled  # deferred: loads numba, which the torch loop never does

            k, wall = run_compiled(arguments, limit, sync_every, threads)
        else:
            from legiq_torch.backends.cuda import run_cuda  # deferred: loads numba and numba.cuda (0.1 s more)

            k, wall = run_cuda(arguments, limit, sync_every)
        if arrays is not None and self.device.type != "cpu":  # on the CPU the kernel wrote the tally's own arrays
            for mine, written in zip(tally.arrays(), arrays):
                mine[...] = written.cpu().numpy()
        self.agent.decision_step.fill_(k)
        return k, wall

    def _run_torch_loop(self, outputs: tuple, first: int, limit: int, sync_every: int, progress: bool | None,
                        label: str | None) -> tuple[int, float]:
        """:meth:`run`'s torch loop from batched step ``first``, at most ``limit`` steps, recording the ``kept``
        runs of ``outputs`` ``(ints, gains, kept)`` (``[limit, R, ...]``) unless ``ints`` is ``None``:
        ``(K, wall_seconds)``."""
        (ints, gains, kept), agent, grid, cfg = outputs, self.agent, self.params, self.config
        rows = slice(None) if len(kept) == grid.batch_size else kept  # the kept runs of a [B, ...] step
        params, tables = agent.step_params(), agent.tables()
        bar = progress_bar(limit, progress, label or f"{cfg.algorithm} x{grid.batch_size}")
        began = time.perf_counter()
        start = grid.start
        start_cells = params.index.goal_cells + start[:, None]  # [B, G] flat offsets of D[b, g, S'_b]
        target, cell, step, episode_start = self.target, self.cell, self.step, self.episode_start
        tracked = self.modified or ints is not None  # the original's model: where records or a tally read it
        k = 0
        while k < limit:
            if (first + k) % sync_every == 0:  # global checkpoints: a resumed run stops where a whole one does
                if not bool((tables.episode < cfg.episodes).any()):
                    break
                bar.update(min(sync_every, limit - k)) if k else None
            context = EpisodeContext(target, tables.known, start)
            context, decision = self.decide(params, tables, context, cell, step, first + k)
            target, action, active = context.target, decision.action, decision.active
            next_cell, goal_id = grid_step(grid, cell, action)
            if ints is not None:
                gains[k] = legibility_gains(tables.distances, start_cells, next_cell, params.index)[rows]
                ints[k] = torch.stack(
                    [active.long(), tables.episode, step, cell, action, decision.explore.long(), target,
                     decision.num_known, next_cell, goal_id],
                    dim=1,
                )[rows]
            cell, step, episode_start = self.learn_and_advance(
                params, tables, (cell, step, episode_start), action, next_cell, goal_id, active, tracked
            )
            k += 1
        bar.close()
        wall = time.perf_counter() - began
        for name, value in (("target", target), ("cell", cell), ("step", step), ("episode_start", episode_start)):
            getattr(self, name).copy_(value)
        agent.decision_step.fill_(first + k)
        return k, wall

    def decide(self, params, tables, context: EpisodeContext, cell: torch.Tensor, step: torch.Tensor,
               k: int) -> tuple[EpisodeContext, Decision]:
        """The fast loop's action choice at batched step ``k``: the step rule's
        :func:`~legiq_torch.core.step_rule.choose_action` with the agent's draws (an
        :class:`~legiq_torch.agents.advised_learners.AdvisedLearner` shapes it by advice)."""
        return choose_action(params, tables, context, cell, step, self.agent.draws(k))

    def learn_and_advance(self, params, tables, where, action, next_cell, goal_id, active, model: bool = True):
        """One transition of every run, as the fast loop applies it: the episode's
        end (:func:`~legiq_torch.core.grid.episode_end`), the path, the agent's
        :func:`~legiq_torch.core.step_rule.learn` (with its ``model`` of the grid, or the original's
        ``Q`` alone), and the grid's side (a new episode where one ended; the TorchRL path resets the
        env instead).

        ``where`` is ``(cell, step, episode_start)`` ``[B]`` before the move; returns them after.
        """
        cell, step, episode_start = where
        terminated, truncated = episode_end(goal_id, step + 1, self.config.max_steps)
        done = terminated | truncated
        visits = self.visit_clock
        if model:
            mark_visit(visits, cell, tables.clock, active)
        rewards = goal_rewards(goal_id, self.params.num_goals) if self.modified else goal_reward(goal_id)
        path = (visits, tables.clock, episode_start)
        ended = learn(params, tables, cell, action, next_cell, goal_id, rewards, terminated, done, path, active, model)
        step = torch.where(ended, 0, step + active)
        episode_start = torch.where(ended, tables.clock, episode_start)
        cell = torch.where(ended, self.params.start, torch.where(active, next_cell, cell))
        return cell, step, episode_start

    def observe(self, action: torch.Tensor, next_cell: torch.Tensor, goal_id: torch.Tensor) -> None:
        """Applies one given transition of every run from its current cell, as
        :meth:`run` does after its own choice (for tests and hand-driven runs)."""
        agent = self.agent
        agent.require_tracked_model("observe", learning=True)
        active = agent.episode < self.config.episodes
        where = (self.cell, self.step, self.episode_start)
        after = self.learn_and_advance(agent.step_params(), agent.tables(), where, action, next_cell, goal_id, active)
        for buffer, value in zip(where, after):
            buffer.copy_(value)

    # -- TorchRL -------------------------------------------------------------------

    def policy(self, q_module=None) -> AgentPolicy:
        """The agent's policy (:meth:`~legiq_torch.agents.tabular_agent.TabularAgent.policy`)."""
        return self.agent.policy(q_module)

    def make_env(self, online_update: bool = True) -> EnvBase:
        """The learner's grids with their step limit and the agent's env transforms;
        with ``online_update`` (the default) the agent learns on every ``env.step``."""
        # TorchRL is imported where it is used: the fast loop and the reproduction never load it
        # (its import is about 0.4 s of every `legiq reproduce`).
        from torchrl.envs import TransformedEnv

        from legiq_torch.envs.grid_world import GridWorldEnv  # deferred with TorchRL: the env module imports it

        base = GridWorldEnv(
            self.params.tasks, self.params.batch_size, self.config.max_steps, task_id=self.params.task_id,
            device=self.device, validate_actions=False,
        )
        return TransformedEnv(base, self.agent.env_transforms(online_update=online_update))

    def run_rollout(self) -> TensorDict:
        """Learns through ``env.rollout(policy=...)`` with online updates; returns the rollout ``[B, K]``."""
        remaining = self.max_batched_steps - int(self.agent.decision_step)
        if remaining <= 0 or not bool((self.agent.episode < self.config.episodes).any()):
            raise RuntimeError("run_rollout: every run has already completed its episodes; make a new learner")
        env = self.make_env(online_update=True)
        return env.rollout(remaining, policy=self.policy(), break_when_any_done=False)


class OriginalQLearner(TabularLearner):
    """The paper's baseline (:class:`~legiq_torch.agents.tabular_agent.OriginalAgent`) with the fast loop."""

    algorithm = "original"


class LegibleQLearner(TabularLearner):
    """The paper's modified algorithm (:class:`~legiq_torch.agents.tabular_agent.LegibleAgent`) with the fast loop."""

    algorithm = "modified"


def make_learner(tasks, config: LearnerConfig, runs: int, **kwargs) -> TabularLearner:
    """The learner class that matches ``config.algorithm``."""
    cls = LegibleQLearner if config.algorithm == "modified" else OriginalQLearner
    return cls(tasks, config, runs, **kwargs)

