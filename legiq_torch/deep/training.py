"""DQN agents on the grids, trained with TorchRL's own stack: plain DQN, legible DQN and potential DQN.

Three agents, each a network trained off-policy from a replay buffer:

* ``"dqn"``, the baseline: an MLP over
  :class:`~legiq_torch.envs.transforms.CellFeatures` writing ``action_value``
  ``[*, A]``, TorchRL's ``QValueModule`` and ``EGreedyModule`` (epsilon
  annealed by frames), and TorchRL's ``DQNLoss`` on the task's reward.
* ``"legible_dqn"``: a goal-conditioned network
  (:func:`~legiq_torch.deep.networks.goal_q_module`) behind the modified agent's
  own policy (:meth:`~legiq_torch.agents.tabular_agent.TabularAgent.policy` with
  ``q_module``): the same :class:`~legiq_torch.agents.policy_modules.LegibilityShaper` and
  :class:`~legiq_torch.agents.policy_modules.LeastLegibleExplorer` as the tabular agent,
  the paper's epsilon schedule per episode, and the all-goals loss
  (:class:`~legiq_torch.deep.losses.AllGoalsDQNLoss`). The legibility features
  read the agent's feedback and optimal-steps tables, which stay its map of
  the world as in the paper, learned by
  :class:`~legiq_torch.agents.update.TabularUpdate` from the same transitions.
* ``"potential_dqn"``: legible DQN's network and loss on goal rewards shaped
  by the observer's posterior, greedy on the target head
  (:mod:`legiq_torch.deep.potential_dqn`).

All run through a TorchRL ``Collector`` over a ``GridWorldEnv`` with the
tabular agent's transforms (for the baseline, an
:class:`~legiq_torch.agents.tabular_agent.OriginalAgent` keeps the same tables as
bookkeeping for the agent-legibility metric and counts its episodes), a
``SoftUpdate`` target network and Adam (the baseline's loss is ``DQNLoss`` summed
per member, :class:`~legiq_torch.deep.losses.MemberDQNLoss`). Every step is recorded as the
learners' fast loop records it, so :func:`legiq_torch.results.metrics.run_metrics`
scores both agents with the paper's metrics.

**Seeds and tasks run batched.** One training holds ``M = T * S``
independent runs, one per task (of ``T``, one size) and seed (of ``S``),
each with its own network (a :class:`~legiq_torch.deep.networks.SeedBatchedMLP`
member), target network, replay buffer
(:class:`~legiq_torch.deep.seed_replay.SeedReplayBuffer`), tables and ``envs``
grids: member ``m = t * S + s`` is seed ``seeds[s]`` on task ``t``, its grids
``m * envs .. m * envs + envs - 1`` of one batched env; it draws its
network, replay samples and decisions (run stream ``seeds[s] * envs + e``,
:mod:`legiq_torch.core.random_streams`) from its seed, the same on every task.
Adam and ``SoftUpdate`` act element by element and the losses sum each
member's mean, so one optimiser over the stacked parameters is ``M``
optimisers. A legible DQN seed in a batch
therefore trains as it would alone (tested); the baseline's exploration
draws come from torch's global generator over the whole batch
(``EGreedyModule``), so its seeds are independent but not batch-invariant.
The ``envs`` grids of one seed share its network: they are one learner
acting in parallel. A training may also hold ``A`` *arms* (``arms=``: learner
configs that differ only in the options of the action choice, held per run):
member ``m = (a * T + t) * S + s`` is seed ``seeds[s]`` on task ``t`` under arm
``a``, with the same streams under every arm (common random numbers), so an
arm in the batch trains as it would alone (tested).

New agents: :data:`AGENT_BUILDERS` maps a name to a builder
(:class:`AgentParts` to :class:`DQNAgent`); adding an agent is adding an entry.

Examples:
    >>> from legiq_torch import paper_task
    >>> from legiq_torch.core.config import paper_config
    >>> agent = make_agent([paper_task("classic", 3), paper_task("behind", 3)], paper_config("modified", 3),
    ...                    DQNConfig(hidden=(8,)), agent="legible_dqn", seeds=(0, 1), envs=2)
    >>> agent.env.rollout(5, agent.policy, break_when_any_done=False)["goal_action_value"].shape  # 2 tasks x 2 seeds x 2
    torch.Size([8, 5, 2, 4])
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable, Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs import RewardSum, TransformedEnv
from torchrl.modules import EGreedyModule, QValueModule
from torchrl.objectives import SoftUpdate

from legiq_torch.agents.checkpoints import carry_tensordict, plain_state
from legiq_torch.agents.tabular_agent import TabularAgent
from legiq_torch.core.config import LearnerConfig
from legiq_torch.deep.losses import AllGoalsDQNLoss, MemberDQNLoss
from legiq_torch.envs.grid_world import GridWorldEnv
from legiq_torch.deep.network_distances import legibility_features
from legiq_torch.deep.networks import goal_q_module, seed_batched_mlp
from legiq_torch.core.options import SHAPING_OPTIONS, check_integer
from legiq_torch.core.scores import ShapingOptions
from legiq_torch.deep.potential_dqn import with_potential_shaping
from legiq_torch.core.progress import progress_bar
from legiq_torch.deep.seed_replay import SeedReplayBuffer
from legiq_torch.deep.settings import DQN, LEGIBLE_DQN, POTENTIAL_DQN, DQNConfig
from legiq_torch.deep.table_records import record_and_learn
from legiq_torch.core.tasks import NUM_ACTIONS, Task
from legiq_torch.envs.transforms import CellFeatures

# What a transition in the replay buffer keeps (both losses' inputs).
_BUFFER_KEYS = ("cell_features", "action", ("next", "cell_features"), ("next", "reward"), ("next", "goal_reward"),
                ("next", "done"), ("next", "terminated"))
# The trainer's torch random stream (EGreedyModule's draws) is seeded by its first seed plus this,
# apart from the networks' initialisations (the seed itself) and the replay samplers' (2**20 above it).
EXPLORATION_STREAM = 1 << 21


@dataclass
class DQNAgent:
    """The pieces of one agent: its tabular agent, env, policy, loss and the
    baseline's ``EGreedyModule`` (``None`` for an agent whose policy writes ``explore``)."""

    name: str
    tabular: TabularAgent
    env: TransformedEnv
    policy: TensorDictSequential
    loss: torch.nn.Module
    egreedy: EGreedyModule | None
    members: tuple[int, ...]  # the seed of each member (task and seed) of the batch, one network each

    def seed_loss(self, sample: TensorDictBase) -> torch.Tensor:
        """``[M]`` each member's loss on a member-major ``sample``; their sum is the training loss
        (the loss's ``loss``), so each member's gradient is its own."""
        return self.loss(sample)["seed_loss"]


@dataclass
class AgentParts:
    """What an agent builder gets: the run's settings, the batched grids and their features.

    ``arms`` holds the learner config of each arm of the batch (by default ``(config,)``): arms differ
    only in the options of the action choice (:data:`~legiq_torch.core.options.SHAPING_OPTIONS`), which
    the tabular agent holds per run, so one batch trains them side by side (member
    ``(a * T + t) * S + s`` is seed ``s`` on task ``t`` under arm ``a``).
    """

    tasks: tuple[Task, ...]
    config: LearnerConfig
    dqn: DQNConfig
    seeds: tuple[int, ...]
    envs: int
    base: GridWorldEnv
    features: CellFeatures
    arms: tuple[LearnerConfig, ...] = ()

    @property
    def members(self) -> tuple[int, ...]:
        """The seed of each member ``(a * T + t) * S + s`` (one network each)."""
        return self.seeds * (len(self.tasks) * max(len(self.arms), 1))

    def tabular(self, algorithm: str) -> TabularAgent:
        """The tabular agent of ``algorithm`` on the batched grids: member ``m``'s grid ``e`` is run stream
        ``members[m] * envs + e`` of experiment seed 0 (the same streams under every arm), with each arm's
        options of the action choice on its members' grids."""
        run_ids = torch.tensor([seed * self.envs + e for seed in self.members for e in range(self.envs)])
        config = self.config.replace(algorithm=algorithm)
        shaping = None
        if len(self.arms) > 1:
            grids = len(self.tasks) * len(self.seeds) * self.envs  # an arm's grids
            shaping = ShapingOptions.per_run([ShapingOptions(**arm.shaping()) for arm in self.arms for _ in range(grids)])
        return TabularAgent.from_env(self.base, config, seed=0, run_ids=run_ids, shaping=shaping)

    def env(self, tabular: TabularAgent) -> TransformedEnv:
        """The batched grids with ``tabular``'s transforms, then the ``CellFeatures`` the networks read and
        TorchRL's ``RewardSum`` (``reward_sum``, what TorchRL's trainers log)."""
        env = TransformedEnv(self.base, tabular.env_transforms())
        env.append_transform(self.features)
        env.append_transform(RewardSum(in_keys=["reward"], out_keys=["reward_sum"]))
        return env

def build_dqn(parts: AgentParts) -> DQNAgent:
    """The baseline: a seed-batched MLP, ``QValueModule``, ``EGreedyModule`` and ``DQNLoss``."""
    tabular, dqn = parts.tabular("original"), parts.dqn
    env = parts.env(tabular)
    spec = env.action_spec_unbatched
    network = TensorDictModule(seed_batched_mlp(parts.features.num_features, NUM_ACTIONS, dqn.hidden, parts.members),
                               in_keys=["cell_features"], out_keys=["action_value"])
    actor = TensorDictSequential(network, QValueModule(spec=spec))
    egreedy = EGreedyModule(spec, eps_init=dqn.eps_init, eps_end=dqn.eps_end, annealing_num_steps=dqn.anneal_frames)
    loss = MemberDQNLoss(actor, action_space=spec, loss_function=dqn.loss_function, delay_value=True,
                         double_dqn=dqn.double_dqn, members=len(parts.members))
    loss.make_value_estimator(gamma=dqn.gamma)
    return DQNAgent(DQN, tabular, env, TensorDictSequential(actor, egreedy), loss, egreedy, parts.members)


def build_legible_dqn(parts: AgentParts) -> DQNAgent:
    """Legible DQN: the modified agent's policy over a seed-batched goal-conditioned network, the all-goals loss."""
    tabular, dqn = parts.tabular("modified"), parts.dqn
    q = goal_q_module(parts.features.num_features, tabular.num_goals, dqn.hidden, seeds=parts.members)
    heads, head_of_target = q[0], q[1]
    # The heads run first, so the policy's module.0 is the loss's TensorDictSequential(heads): TorchRL's
    # weight sync (its DQNTrainer pushes the loss's value network to the collector) finds its keys.
    features = legibility_features(dqn.distances, tabular, heads, parts.features, dqn.gamma)
    policy = tabular.policy(q_module=head_of_target, network=heads, features=features)
    loss = AllGoalsDQNLoss(TensorDictSequential(heads), dqn.gamma, dqn.loss_function, dqn.double_dqn,
                           seeds=len(parts.members))
    return DQNAgent(LEGIBLE_DQN, tabular, parts.env(tabular), policy, loss, None, parts.members)


def build_potential_dqn(parts: AgentParts) -> DQNAgent:
    """Potential-based reward shaping on legible DQN's network (:mod:`legiq_torch.deep.potential_dqn`)."""
    return with_potential_shaping(build_legible_dqn(parts), parts.dqn.gamma)


# The builder of each agent of deep.settings.AGENTS, in its order; the first is the baseline the others are
# compared with.
AGENT_BUILDERS: dict[str, Callable[[AgentParts], DQNAgent]] = {
    DQN: build_dqn, LEGIBLE_DQN: build_legible_dqn, POTENTIAL_DQN: build_potential_dqn}


def make_agent(tasks: Task | Sequence[Task], config: LearnerConfig, dqn: DQNConfig, agent: str,
               seeds: Sequence[int] = (0,), envs: int = 4, arms: Sequence[LearnerConfig] = ()) -> DQNAgent:
    """Builds ``agent`` (a key of :data:`AGENT_BUILDERS`) for every task (one size) and seed, ``envs`` grids
    each, under each of ``arms`` (configs that differ from ``config`` only in the options of the action
    choice; none: ``config`` alone)."""
    if agent not in AGENT_BUILDERS:
        raise ValueError(f"agent: expected one of {', '.join(AGENT_BUILDERS)}, got {agent!r}")
    seeds = tuple(int(s) for s in seeds)
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise ValueError(f"seeds: expected distinct seeds >= 0, got {seeds!r}")
    check_integer("envs", envs, minimum=1)
    arms = tuple(arms)
    shared = {name: getattr(config, name) for name in SHAPING_OPTIONS}
    for arm in arms:
        if arm.replace(**shared) != config:
            raise ValueError(f"arms: expected configs that differ from config only in {', '.join(SHAPING_OPTIONS)}, "
                             f"got {arm}")
    tasks = (tasks,) if isinstance(tasks, Task) else tuple(tasks)
    blocks = max(len(arms), 1)
    task_id = torch.arange(len(tasks)).repeat_interleave(len(seeds) * envs).repeat(blocks)  # arm-, then task-major
    base = GridWorldEnv(tasks, blocks * len(tasks) * len(seeds) * envs, max_steps=config.max_steps, task_id=task_id)
    features = CellFeatures(tasks[0].size, len(tasks), encoding=dqn.features)
    return AGENT_BUILDERS[agent](AgentParts(tasks, config, dqn, seeds, envs, base, features, arms))


@dataclass
class Training:
    """What :func:`train` returns.

    Attributes:
        agent: the trained :class:`DQNAgent`.
        records: ``[K, M * envs]`` per-step records in the learners' format
            (:func:`legiq_torch.results.metrics.run_metrics` reads them); member ``m``'s
            grids are columns ``m * envs .. m * envs + envs - 1``.
        losses: ``[updates, M]`` each member's loss at each gradient step.
        frames: env steps taken by each member (over its grids).
        wall_seconds: the training's wall time (all members).
    """

    agent: DQNAgent
    records: TensorDict
    losses: torch.Tensor
    frames: int
    wall_seconds: float


class SeedBatchedTrainer:
    """One training of a DQN agent over a batch of tasks and seeds, batch by batch, that can be checkpointed and resumed.

    Holds the agent, a ``SoftUpdate`` target network, Adam, the per-seed replay
    buffers and the ``Collector``; :meth:`run` trains until every grid has
    completed ``config.episodes`` episodes or each seed has taken
    ``max_frames`` env steps (over its grids). Only the steps of grids still
    within their episodes enter their seed's buffer. Gradient steps start
    once every seed holds ``learning_starts`` transitions; as every grid is
    active until it completes its episodes, all seeds reach it at the same
    batch, the one a seed alone would.

    :meth:`state_dict` holds everything a resumed training needs, as TorchRL
    and PyTorch state dicts: the networks (online and target, in the loss),
    the optimiser, the replay buffers (storage, write positions, generators),
    the tabular agent's tables and counters, the baseline's epsilon, the
    trainer's torch random stream (epsilon-greedy draws), the episode in
    progress of every grid (the collector's current tensordict) and the
    records so far, every TensorDict as a plain dict, so ``torch.load`` reads
    it with ``weights_only=True``. A trainer built the same way and given it
    with :meth:`load_state_dict` continues as the original would have.

    ``EGreedyModule`` (and the collector's first reset) draw from torch's
    global generator. The trainer owns that stream: it swaps its own state in
    (seeded by the first seed, :data:`EXPLORATION_STREAM` above it) and
    torch's back out, so a training's draws do not depend on what ran before
    it in the process, and trainings give the same results in one process or
    in several.
    """

    def __init__(self, tasks: Task | Sequence[Task], config: LearnerConfig, dqn: DQNConfig, agent: str,
                 seeds: Sequence[int] = (0,), envs: int = 4, max_frames: int | None = None,
                 arms: Sequence[LearnerConfig] = ()) -> None:
        self.built = built = make_agent(tasks, config, dqn, agent, seeds, envs, arms)
        self.dqn, self.episodes, self.envs = dqn, config.episodes, envs
        self.size = built.env.base_env.params.tasks[0].size  # N, for the progress bar
        self.updater = SoftUpdate(built.loss, eps=dqn.target_update)
        self.optimizer = torch.optim.Adam(built.loss.parameters(), lr=dqn.learning_rate)
        self.buffer = SeedReplayBuffer(dqn.buffer_size, built.members, dqn.batch_size)
        self.limit = max_frames if max_frames is not None else envs * config.episodes * config.max_steps
        self.records: list[TensorDict] = []
        self.losses: list[torch.Tensor] = []  # [S] each gradient step's loss of every seed
        self.frames, self.wall_seconds = 0, 0.0
        self.torch_rng = torch.Generator().manual_seed(EXPLORATION_STREAM + int(seeds[0])).get_state()
        with self._own_stream():  # the collector's first reset draws from it too
            self.collector = Collector(built.env, built.policy, total_frames=-1,
                                       frames_per_batch=built.tabular.runs * dqn.steps_per_batch)

    @contextmanager
    def _own_stream(self):
        """Torch's global generator holds the trainer's stream inside, and its own state again after."""
        with torch.random.fork_rng(devices=[]):
            torch.set_rng_state(self.torch_rng)
            yield
            self.torch_rng = torch.get_rng_state()

    @property
    def finished(self) -> bool:
        return self.frames >= self.limit or not bool((self.built.tabular.episode < self.episodes).any())

    def run(self, batches: int | None = None, progress: bool | None = False) -> Training:
        """Trains for ``batches`` more collector batches (default: until finished); ``progress``: a bar
        over each member's env steps (``None``: on a terminal)."""
        built, members = self.built, len(self.built.members)
        start = time.perf_counter()
        iterator = iter(self.collector)
        row_seed = (torch.arange(built.tabular.runs) // self.envs).repeat_interleave(self.dqn.steps_per_batch)  # [grids * T]
        bar = progress_bar(self.limit, progress, f"{built.name} N={self.size}", leave=True)
        with self._own_stream():
            self._train(iterator, row_seed, batches, bar)
        bar.close()
        self.wall_seconds += time.perf_counter() - start
        losses = torch.stack(self.losses) if self.losses else torch.zeros(0, members)
        return Training(built, torch.cat(self.records), losses, self.frames, self.wall_seconds)

    def _train(self, iterator, row_seed: torch.Tensor, batches: int | None, bar) -> None:
        """Collector batches until finished or ``batches`` of them."""
        built, dqn, members = self.built, self.dqn, len(self.built.members)
        done = 0
        while not self.finished and (batches is None or done < batches):
            batch = next(iterator)  # [M * envs, steps_per_batch]
            steps = record_and_learn(built, batch)  # [steps_per_batch, M * envs]
            active = steps["active"].transpose(0, 1).reshape(-1)
            self.records.append(steps)
            self.buffer.extend(batch.reshape(-1)[active].select(*_BUFFER_KEYS), row_seed[active])
            if int(self.buffer.counts.min()) >= max(dqn.learning_starts, 1):
                for _ in range(dqn.updates_per_batch):
                    sample = self.buffer.sample()  # [M * batch_size]
                    per_seed = built.seed_loss(sample)  # [M]
                    self.optimizer.zero_grad()
                    per_seed.sum().backward()
                    self.optimizer.step()
                    self.updater.step()
                    self.losses.append(per_seed.detach())
            self.frames += batch.numel() // members
            bar.update(batch.numel() // members)
            if built.egreedy is not None:
                built.egreedy.step(batch.numel() // members)
            done += 1

    def state_dict(self) -> dict:
        built = self.built
        return {
            "loss": built.loss.state_dict(),
            "policy": built.policy.state_dict(),
            "tabular": built.tabular.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "buffer": self.buffer.state_dict(),
            "torch_rng": self.torch_rng.clone(),
            "carry": plain_state(self.collector._carrier),  # the episode in progress of every grid
            "records": plain_state(torch.cat(self.records)) if self.records else None,
            "losses": [v.clone() for v in self.losses],
            "frames": self.frames,
        }

    def load_state_dict(self, state: dict) -> None:
        built = self.built
        built.loss.load_state_dict(state["loss"])
        built.policy.load_state_dict(state["policy"])
        built.tabular.load_state_dict(state["tabular"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.buffer.load_state_dict(state["buffer"])
        self.torch_rng = state["torch_rng"].clone()
        self.collector._carrier = carry_tensordict(state["carry"], like=self.collector._carrier)
        records = state["records"]
        self.records = [] if records is None else [TensorDict(records).auto_batch_size_(batch_dims=2).clone()]
        self.losses, self.frames = [v.clone() for v in state["losses"]], state["frames"]

    def shutdown(self) -> None:
        self.collector.shutdown()


def train(tasks: Task | Sequence[Task], config: LearnerConfig, dqn: DQNConfig, agent: str,
          seeds: Sequence[int] = (0,), envs: int = 4, max_frames: int | None = None,
          progress: bool | None = False, arms: Sequence[LearnerConfig] = ()) -> Training:
    """Trains ``agent`` for every task and seed (under each of ``arms``) on ``envs`` grids each, to the end
    (a :class:`SeedBatchedTrainer` run once)."""
    trainer = SeedBatchedTrainer(tasks, config, dqn, agent, seeds, envs, max_frames, arms)
    training = trainer.run(progress=progress)
    trainer.shutdown()
    return training
