"""``OriginalAgent`` and ``LegibleAgent``: the learning state of a batch of runs
as an ``nn.Module``, with its TorchRL policy, env transforms and update.

The agent owns, as buffers, what it learns (``q``, ``feedback``, ``distances``,
``known``) and its counters (``episode``, ``clock``, and ``decision_step``, the
position of its random decision streams), so ``state_dict()``,
``load_state_dict()`` and ``.to(device)`` work as for any module and a
checkpoint resumes exactly. What an episode remembers (its target goal, the
goals known at its start, its first cell and path) travels in the tensordict:
:meth:`TabularAgent.env_transforms` adds it to an env, reset per run by
``_reset`` masks.

Acting and learning are separate, as in TorchRL: :meth:`TabularAgent.policy`
never changes a table, and :class:`~legiq_torch.agents.update.TabularUpdate` applies
transitions (from ``env.rollout``, a collector's batches, or each step through
:class:`~legiq_torch.agents.transforms.OnlineUpdate`).

Examples:
    >>> import torch
    >>> from legiq_torch import LegibleAgent, GridWorldEnv, paper_config, paper_task
    >>> env = GridWorldEnv(paper_task("classic", 3), batch_size=4, max_steps=25)
    >>> agent = LegibleAgent.from_env(env, paper_config("modified", 3), seed=0)
    >>> env = env.append_transform(agent.env_transforms())
    >>> rollout = env.rollout(50, agent.policy(), break_when_any_done=False)
    >>> agent.update(rollout)
    >>> bool(agent.known.any())
    True
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Sequence

import torch
from torch import nn

from legiq_torch.core.tables import BatchIndex
from legiq_torch.core.config import LearnerConfig
from legiq_torch.core.options import SHAPING_OPTIONS
from legiq_torch.core.scores import ShapingOptions, epsilon_table, log_prior_table
from legiq_torch.core.random_streams import DecisionStream, Draws
from legiq_torch.core.step_rule import StepParams, Tables
from legiq_torch.core.tasks import NUM_ACTIONS
from legiq_torch.agents.update import TabularUpdate

if TYPE_CHECKING:
    from torchrl.envs import Compose, EnvBase, TensorDictPrimer

    from legiq_torch.agents.policy_modules import AgentPolicy

# The options the agent holds (ShapingOptions' fields, from the registry): per-run ones as
# buffers (and the decays as epsilon tables), rebuilt into ShapingOptions; they are
# configuration, not learned, so they are not saved in the state dict.
_OPTION_FIELDS = SHAPING_OPTIONS


class TabularAgent(nn.Module):
    """``R`` independent learning runs of tabular Q-learning, original or legibility-shaped.

    Args:
        config: the :class:`~legiq_torch.core.config.LearnerConfig`.
        batch_shape: the env's batch shape (``[B]``, or ``[workers, B]`` for a
            ``SerialEnv``/``ParallelEnv``); ``R`` is its number of elements.
        num_states: ``S``, the grid's cells.
        num_goals: ``G``.
        seed: the experiment seed; run ``i`` draws from stream ``(seed, run_ids[i])``.
        run_ids: ``[R]`` run indices (default ``0 .. R-1``).
        shaping: per-run shaping options (:meth:`~legiq_torch.core.scores.ShapingOptions.per_run`)
            replacing ``config``'s.
        decays: ``[R]`` per-run epsilon decay rates replacing ``config.decay``.
        task_signature: ``[R]`` each run's task fingerprint
            (:func:`~legiq_torch.envs.grid_world.task_signature`; :meth:`from_env` reads it from the
            env's spec): the policy and the update then check every step's ``task_signature``
            against it (``None``: no check, the cells are still checked against ``num_states``).
        device: where the tables live.

    **After the schedule.** A run that has completed its ``config.episodes`` episodes has
    finished learning (:attr:`finished`): the update leaves its tables alone, and the policy
    goes on acting on what it learned by the rule of its last episodes: each new episode draws
    a target among the known goals, the choice is the shaped (or greedy) exploit of its tables,
    and epsilon stays at ``epsilon_E = epsilon_start * exp(-decay * E)``, entry ``E`` of the
    schedule (the rate it decays to after its ``E`` episodes, the entry the step rule reads
    for finished runs, so the fast loop's records are unchanged). Under ``DETERMINISTIC`` it
    never explores, so an evaluation after training follows the learned paths.
    """

    algorithm: str = ""

    def __init__(
        self,
        config: LearnerConfig,
        batch_shape: int | Sequence[int] | torch.Size,
        num_states: int,
        num_goals: int,
        seed: int = 0,
        run_ids: torch.Tensor | Sequence[int] | None = None,
        shaping: ShapingOptions | None = None,
        decays: torch.Tensor | Sequence[float] | None = None,
        task_signature: torch.Tensor | Sequence[int] | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        super().__init__()
        if self.algorithm and config.algorithm != self.algorithm:
            raise ValueError(f"algorithm: {type(self).__name__} runs {self.algorithm!r}, "
                             f"got a config for {config.algorithm!r}")
        self.batch_shape = torch.Size([batch_shape] if isinstance(batch_shape, int) else batch_shape)
        runs = self.batch_shape.numel()
        if runs < 1:
            raise ValueError(f"batch_shape: expected at least one run, got {tuple(self.batch_shape)}")
        if num_goals < 1:
            raise ValueError("num_goals: expected tasks with at least one goal, got G = 0")
        self.config = config
        self.modified = config.algorithm == "modified"
        self.num_states, self.num_goals, self.seed = num_states, num_goals, seed
        device, dtype = torch.device(device), getattr(torch, config.dtype)
        num_tables = num_goals if self.modified else 1
        long = dict(dtype=torch.int64, device=device)
        self.register_buffer("q", torch.zeros(runs, num_tables, num_states, NUM_ACTIONS, dtype=dtype, device=device))
        self.register_buffer("feedback", torch.full((runs, num_states, NUM_ACTIONS), -1, **long))
        self.register_buffer("distances", torch.full((runs, num_goals, num_states), math.inf, dtype=dtype, device=device))
        self.register_buffer("known", torch.zeros(runs, num_goals, dtype=torch.bool, device=device))
        self.register_buffer("episode", torch.zeros(runs, **long))
        self.register_buffer("clock", torch.zeros(runs, **long))
        self.register_buffer("decision_step", torch.zeros((), **long))
        # false once the original's model of the grid went untracked (require_tracked_model)
        self.register_buffer("model_tracked", torch.ones((), dtype=torch.bool, device=device))
        run_ids = torch.arange(runs) if run_ids is None else torch.as_tensor(run_ids, dtype=torch.int64).flatten()
        if run_ids.shape != (runs,):
            raise ValueError(f"run_ids: expected {runs} entries, got shape {tuple(run_ids.shape)}")
        self.register_buffer("run_ids", run_ids.to(device))
        self.register_buffer("task_signature", _per_run_signatures(task_signature, runs, device))  # load checks it
        self._transforms = None  # the agent's last env transforms (where the policy's spec finds the env)
        epsilon, epsilon_rows = _epsilon_schedules(config, runs, decays, device)
        self.register_buffer("epsilon", epsilon, persistent=False)
        self.register_buffer("epsilon_rows", epsilon_rows, persistent=False)
        self.register_buffer("log_prior", log_prior_table(num_goals, dtype, device), persistent=False)
        options = shaping or ShapingOptions(**config.shaping())
        self._scalar_options = {}
        for name in _OPTION_FIELDS:
            value = getattr(options, name)
            if isinstance(value, torch.Tensor):
                if value.shape != (runs,):
                    raise ValueError(f"shaping: expected per-run options of {runs} runs, got {tuple(value.shape)}")
                self.register_buffer(f"option_{name}", value.to(device), persistent=False)
            else:
                self._scalar_options[name] = value
        self._cache: dict = {}
        _check_distinct_runs(self)

    # -- construction from an env ----------------------------------------------

    @classmethod
    def from_env(cls, env: EnvBase, config: LearnerConfig, seed: int = 0, **kwargs) -> "TabularAgent":
        """An agent for every element of ``env``'s batch (``[B]`` or ``[workers, B]``).

        Reads the cell count from the ``observation`` spec, the goal count
        from the ``goal_reward`` spec and each element's ``task_signature`` of a
        :class:`~legiq_torch.envs.grid_world.GridWorldEnv` (or a batched or transformed env
        around it).
        """
        spec = env.observation_spec
        if "observation" not in spec.keys() or "goal_reward" not in spec.keys():
            raise ValueError(
                "env: expected a GridWorldEnv (observation spec with 'observation' and 'goal_reward'), "
                f"got keys {sorted(map(str, spec.keys()))}"
            )
        num_states = int(spec["observation"].space.n)
        num_goals = int(spec["goal_reward"].shape[-1])
        if "task_signature" in spec.keys():
            kwargs.setdefault("task_signature", spec["task_signature"].space.low)
        cls = cls if cls.algorithm else agent_class(config.algorithm)
        return cls(config, env.batch_size, num_states, num_goals, seed=seed, device=env.device or "cpu", **kwargs)

    # -- what the step rule reads ----------------------------------------------

    @property
    def runs(self) -> int:
        return self.q.shape[0]

    @property
    def finished(self) -> torch.Tensor:
        """``[R]`` bool: the runs that have completed their episode schedule (they act, and learn no more)."""
        return self.episode >= self.config.episodes

    def attached_env(self) -> EnvBase | None:
        """The env that :meth:`env_transforms` were last appended to (``None`` before, or once it is gone)."""
        return None if self._transforms is None else self._transforms.container

    def tables(self) -> Tables:
        """The learned tables and counters (the buffers themselves, written in place)."""
        return Tables(self.q, self.feedback, self.distances, self.known, self.episode, self.clock)

    def step_params(self) -> StepParams:
        """The static :class:`~legiq_torch.core.step_rule.StepParams` on the agent's device."""
        if "params" not in self._cache:
            cfg = self.config
            self._cache["params"] = StepParams(
                modified=self.modified,
                alpha=cfg.alpha,
                gamma=cfg.gamma,
                relaxed=cfg.distances == "relaxed",
                episodes=cfg.episodes,
                options=self.options,
                index=BatchIndex.build(self.runs, self.q.shape[1], self.num_states, self.num_goals, self.q.device),
                epsilon=self.epsilon,
                epsilon_rows=self.epsilon_rows,
                log_prior=self.log_prior,
            )
        return self._cache["params"]

    @property
    def options(self) -> ShapingOptions:
        """The shaping options (per-run ``[R]`` tensors where the batch mixes them)."""
        return ShapingOptions(
            **{name: self._scalar_options.get(name, getattr(self, f"option_{name}", None)) for name in _OPTION_FIELDS}
        )

    def decision_stream(self) -> DecisionStream:
        """The runs' random decision streams on the agent's device."""
        if "stream" not in self._cache:
            self._cache["stream"] = DecisionStream(self.seed, self.run_ids.cpu(), NUM_ACTIONS, self.num_goals,
                                                   self.q.device)
        return self._cache["stream"]

    def draws(self, k: int) -> Draws:
        """The random decisions of batched step ``k`` of every run."""
        return self.decision_stream().draws(k)

    def deterministic_draws(self) -> Draws:
        """Draws that never explore, give ties to the lowest action and pick the
        lowest-index known goal as target (the policy's deterministic mode)."""
        device, runs = self.q.device, self.runs
        return Draws(
            explore_uniform=torch.ones(runs, dtype=torch.float64, device=device),  # never below epsilon <= 1
            action_keys=(NUM_ACTIONS - 1 - torch.arange(NUM_ACTIONS, device=device)).expand(runs, -1),
            goal_keys=(self.num_goals - 1 - torch.arange(self.num_goals, device=device)).expand(runs, -1),
        )

    def require_tracked_model(self, what: str, learning: bool = False) -> None:
        """Raises where ``what`` would read, or (``learning``: a run not yet finished) learn on from, a model of
        the grid an earlier run left untracked (:attr:`model_tracked` turns false once a fast-loop run of the
        original keeps neither records nor a tally: its feedback, distances and known goals, which only those
        read, are then left as they were). Finished runs learn no more, so they may act and be updated.

        Raises:
            RuntimeError: :attr:`model_tracked` is false.
        """
        if not bool(self.model_tracked) and not (learning and bool(self.finished.all())):
            raise RuntimeError(f"{what}: an earlier run of this original kept neither records nor a tally, so its "
                               "model of the grid (feedback, distances, known goals) was not tracked and "
                               f"{what} would read a stale one; make a new learner")

    def _load_from_state_dict(self, state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys,
                              error_msgs) -> None:
        """``nn.Module``'s hook of ``load_state_dict`` (of this agent, or of a learner holding it): a one-line
        ``ValueError`` for a saved table of another shape (another size, goal count, algorithm or run count)
        or runs of other tasks (their ``task_signature``); a side without signatures is not checked. A whole
        state saved before ``model_tracked`` was kept tracked its model (every run did then); a partial one
        leaves the flag as it is."""
        persistent = [name for name in self._buffers if name not in self._non_persistent_buffers_set]
        if all(prefix + name in state_dict for name in persistent if name not in ("model_tracked", "task_signature")):
            state_dict.setdefault(prefix + "model_tracked", torch.ones((), dtype=torch.bool))
        for name, buffer in self._buffers.items():
            saved = state_dict.get(prefix + name)
            if buffer is not None and isinstance(saved, torch.Tensor) and saved.shape != buffer.shape:
                raise ValueError(f"state_dict: {prefix}{name} has the shape {list(saved.shape)}, this agent's "
                                 f"{list(buffer.shape)} (an agent of another size, goal count, algorithm or run count)")
        saved, own = state_dict.get(prefix + "task_signature"), self.task_signature
        if saved is not None and own is not None and not torch.equal(saved.cpu(), own.cpu()):
            runs = (saved.cpu() != own.cpu()).nonzero().flatten().tolist()
            raise ValueError(f"state_dict: the runs {runs[:5]}{' ...' if len(runs) > 5 else ''} learned other tasks "
                             "(another start, goals or walls) than this agent's; load an agent of the same tasks")
        super()._load_from_state_dict(state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys,
                                      error_msgs)
        for keys in (missing_keys, unexpected_keys):  # a signature on one side only: nothing to compare
            if prefix + "task_signature" in keys:
                keys.remove(prefix + "task_signature")

    def _apply(self, fn, recurse: bool = True):
        self._cache = {}  # offsets and streams are rebuilt on the new device
        return super()._apply(fn, recurse)

    # -- TorchRL -----------------------------------------------------------------

    def policy(self, q_module=None, features=None, network=None, target: int | None = None,
               shaper=None) -> AgentPolicy:
        """The agent's policy, a ``TensorDictSequential`` of TorchRL modules
        (see :mod:`legiq_torch.agents.policy_modules`); ``q_module`` replaces the Q-table,
        ``features`` the legibility features, ``network`` runs first, ``target`` fixes each
        episode's target goal where known, ``shaper`` replaces the legibility shaper (e.g. one
        that acts by sampling) (:func:`~legiq_torch.agents.policy_modules.make_policy`)."""
        # TorchRL is imported where it is used: the fast loop and the reproduction never load it
        # (its import is about 0.4 s of every `legiq reproduce`).
        from legiq_torch.agents.policy_modules import make_policy

        return make_policy(self, q_module, features, network, target, shaper)

    def make_tensordict_primer(self) -> TensorDictPrimer:
        """The primer of the policy's episode context: ``target_goal`` (``-1``)
        and ``known_goals`` (none), set at every reset of a run."""
        from torchrl.data import Bounded, Categorical, Composite
        from torchrl.envs import TensorDictPrimer

        specs = Composite(
            target_goal=Bounded(-1, self.num_goals - 1, shape=(), dtype=torch.int64),
            known_goals=Categorical(2, shape=(self.num_goals,), dtype=torch.bool),
        )
        return TensorDictPrimer(specs, default_value={"target_goal": -1, "known_goals": False}, expand_specs=True)

    def env_transforms(self, online_update: bool = False) -> Compose:
        """What the agent needs in its env: the episode's path
        (:class:`~legiq_torch.agents.transforms.EpisodePath`), the policy's context
        primer and TorchRL's ``InitTracker`` (which collectors expect beside a
        policy with a primer); with ``online_update``, also
        :class:`~legiq_torch.agents.transforms.OnlineUpdate` (the agent learns from
        every step the env takes)."""
        from torchrl.envs import Compose, InitTracker

        from legiq_torch.agents.transforms import EpisodePath, OnlineUpdate  # TorchRL transforms: on use

        parts = [EpisodePath(self.num_states), self.make_tensordict_primer(), InitTracker()]
        if online_update:
            parts.append(OnlineUpdate(self))
        transforms = Compose(*parts)
        object.__setattr__(self, "_transforms", transforms)  # held, not registered (the env owns it)
        return transforms

    def update(self, transitions) -> None:
        """Learns from ``transitions`` (see :class:`~legiq_torch.agents.update.TabularUpdate`)."""
        TabularUpdate(self)(transitions)


class OriginalAgent(TabularAgent):
    """The paper's baseline: one Q-table, epsilon-greedy with random ties (docs/algorithms.md section 2).

    The feedback and optimal-steps tables are kept beside it as bookkeeping
    for the agent-legibility metric; they never influence its actions.
    """

    algorithm = "original"


class LegibleAgent(TabularAgent):
    """The paper's modified algorithm: per-goal Q-tables, legibility-shaped
    exploitation and least-legible exploration (docs/algorithms.md section 3)."""

    algorithm = "modified"


def agent_class(algorithm: str) -> type[TabularAgent]:
    """The agent class of ``algorithm`` (``"original"`` or ``"modified"``)."""
    return LegibleAgent if algorithm == "modified" else OriginalAgent


def _check_distinct_runs(agent: TabularAgent) -> None:
    """Raises a one-line ``ValueError`` where two runs of ``agent`` would be one run twice: the same run id
    (so the same random stream), task, decay and options. (An experiment's batch holds the same ids
    under other decays or options: the same seeds for each configuration.)"""
    per_run = [agent.run_ids, agent.epsilon_rows]
    per_run += [agent.task_signature] if agent.task_signature is not None else []
    per_run += [buffer for name, buffer in agent.named_buffers() if name.startswith("option_")]
    # [R, k] int64, a real value by its float64 bits (a task signature takes all 63 bits of an int64)
    rows = torch.stack([v.to(torch.float64).view(torch.int64) if v.is_floating_point() else v.to(torch.int64)
                        for v in per_run], dim=1)
    _, first = torch.unique(rows, dim=0, return_inverse=True)
    if int(first.max()) + 1 < agent.runs:
        seen: dict[int, int] = {}
        a, b = next((seen[k], r) for r, k in enumerate(first.tolist()) if seen.setdefault(k, r) != r)
        raise ValueError(f"run_ids: runs {a} and {b} are the same run (run id {int(agent.run_ids[a])}, the same task, "
                         "decay and options: one random stream); expected distinct run ids")


def _per_run_signatures(task_signature, runs: int, device: torch.device) -> torch.Tensor | None:
    """``[R]`` int64 each run's task signature (``None`` stays ``None``: no check)."""
    if task_signature is None:
        return None
    task_signature = torch.as_tensor(task_signature, dtype=torch.int64).flatten().to(device)
    if task_signature.shape != (runs,):
        raise ValueError(f"task_signature: expected {runs} entries, got shape {tuple(task_signature.shape)}")
    return task_signature


def _epsilon_schedules(
    config: LearnerConfig, runs: int, decays, device: torch.device
) -> tuple[torch.Tensor, torch.Tensor]:
    """The epsilon schedules of a batch: ``[V, E + 1]`` one row per distinct decay
    rate, and ``[R]`` the flat offset of each run's row."""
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
