"""DQN agents on the grids, trained with TorchRL's own stack: plain DQN and legible DQN.

Two agents, each a network trained off-policy from a replay buffer:

* ``"dqn"``, the baseline: an MLP over
  :class:`~legiq_torch.transforms.CellFeatures` writing ``action_value``
  ``[*, A]``, TorchRL's ``QValueModule`` and ``EGreedyModule`` (epsilon
  annealed by frames), and TorchRL's ``DQNLoss`` on the task's reward.
* ``"legible_dqn"``: a goal-conditioned network
  (:func:`~legiq_torch.networks.goal_q_module`) behind the modified agent's
  own policy (:meth:`~legiq_torch.agent.TabularAgent.policy` with
  ``q_module``): the same :class:`~legiq_torch.modules.LegibilityShaper` and
  :class:`~legiq_torch.modules.LeastLegibleExplorer` as the tabular agent,
  the paper's epsilon schedule per episode, and the all-goals loss
  (:class:`~legiq_torch.dqn_loss.AllGoalsDQNLoss`). The legibility features
  read the agent's feedback and optimal-steps tables, which stay its map of
  the world as in the paper, learned by
  :class:`~legiq_torch.update.TabularUpdate` from the same transitions.

Both run through a TorchRL ``Collector`` over a ``GridWorldEnv`` with the
tabular agent's transforms (for the baseline, an
:class:`~legiq_torch.agent.OriginalAgent` keeps the same tables as
bookkeeping for the agent-legibility metric and counts its episodes), a
``TensorDictReplayBuffer`` with ``LazyTensorStorage``, a ``SoftUpdate``
target network and Adam. Every step is recorded as the learners' fast loop
records it, so :func:`legiq_torch.metrics.run_metrics` scores both agents
with the paper's metrics.

The ``envs`` grids of one training share its network: they are one learner
acting in parallel, not independent runs; independent runs are separate seeds.

Examples:
    >>> from legiq_torch import paper_task
    >>> from legiq_torch.config import paper_config
    >>> agent = make_agent(paper_task("classic", 3), paper_config("modified", 3), DQNConfig(hidden=(8,)),
    ...                    agent="legible_dqn", seed=0, envs=2)
    >>> agent.env.rollout(5, agent.policy, break_when_any_done=False)["goal_action_value"].shape
    torch.Size([2, 5, 2, 4])
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import RewardSum, TransformedEnv
from torchrl.modules import MLP, EGreedyModule, QValueModule
from torchrl.objectives import DQNLoss, SoftUpdate

from .agent import TabularAgent
from .config import LearnerConfig
from .dqn_loss import LOSS_FUNCTIONS, AllGoalsDQNLoss
from .env import GridWorldEnv
from .network_distances import DISTANCE_SOURCES, legibility_features
from .networks import goal_q_module
from .options import check_integer, check_real
from .policy import legibility_gains
from .tasks import NUM_ACTIONS, Task
from .transforms import CellFeatures
from .update import TabularUpdate

AGENTS = ("dqn", "legible_dqn")
# What a transition in the replay buffer keeps (both losses' inputs).
_BUFFER_KEYS = ("cell_features", "action", ("next", "cell_features"), ("next", "reward"), ("next", "goal_reward"),
                ("next", "done"), ("next", "terminated"))


@dataclass(frozen=True)
class DQNConfig:
    """The DQN agents' hyperparameters (the tabular schedule, episodes and
    step limit come from the :class:`~legiq_torch.config.LearnerConfig`)."""

    hidden: tuple[int, ...] = (64, 64)  # widths of the Q-network's hidden layers
    learning_rate: float = 1e-3  # Adam's step size
    gamma: float = 0.85  # discount factor of the TD target (the paper's)
    batch_size: int = 128  # transitions per gradient step, sampled uniformly from the buffer
    buffer_size: int = 20_000  # replay buffer capacity, in transitions
    steps_per_batch: int = 4  # env steps per collector batch (times the grids)
    updates_per_batch: int = 2  # gradient steps after each collector batch
    learning_starts: int = 256  # transitions in the buffer before the first gradient step
    target_update: float = 0.98  # SoftUpdate's eps: target <- eps * target + (1 - eps) * online
    double_dqn: bool = False  # next action from the online network, its value from the target
    loss_function: str = "smooth_l1"  # TorchRL distance_loss: l2, l1 or smooth_l1
    eps_init: float = 1.0  # the baseline's EGreedyModule: epsilon at frame 0
    eps_end: float = 0.05  # the baseline's epsilon after annealing
    anneal_frames: int = 3000  # frames over which the baseline's epsilon anneals linearly
    distances: str = "tables"  # legible DQN's legibility distances: the agent's tables, or the network's own

    def __post_init__(self) -> None:
        if not self.hidden or any(isinstance(w, bool) or not isinstance(w, int) or w < 1 for w in self.hidden):
            raise ValueError(f"hidden: expected one or more layer widths >= 1, got {self.hidden!r}")
        check_real("learning_rate", self.learning_rate, 0.0, low_open=True)
        check_real("gamma", self.gamma, 0.0, 1.0)
        for name in ("batch_size", "buffer_size", "steps_per_batch", "anneal_frames"):
            check_integer(name, getattr(self, name), minimum=1)
        check_integer("updates_per_batch", self.updates_per_batch, minimum=0)
        check_integer("learning_starts", self.learning_starts, minimum=0)
        check_real("target_update", self.target_update, 0.0, 1.0, low_open=True)
        check_real("eps_init", self.eps_init, 0.0, 1.0)
        check_real("eps_end", self.eps_end, 0.0, 1.0)
        if self.distances not in DISTANCE_SOURCES:
            raise ValueError(f"distances: expected one of {', '.join(DISTANCE_SOURCES)}, got {self.distances!r}")
        if self.loss_function not in LOSS_FUNCTIONS:
            raise ValueError(f"loss_function: expected one of {', '.join(LOSS_FUNCTIONS)}, got {self.loss_function!r}")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class DQNAgent:
    """The pieces of one agent: its tabular agent, env, policy, loss and the
    baseline's ``EGreedyModule`` (``None`` for legible DQN)."""

    name: str
    tabular: TabularAgent
    env: TransformedEnv
    policy: TensorDictSequential
    loss: torch.nn.Module
    egreedy: EGreedyModule | None


def make_agent(task: Task, config: LearnerConfig, dqn: DQNConfig, agent: str, seed: int, envs: int) -> DQNAgent:
    """Builds ``agent`` (``"dqn"`` or ``"legible_dqn"``) on ``envs`` grids of ``task``."""
    if agent not in AGENTS:
        raise ValueError(f"agent: expected one of {', '.join(AGENTS)}, got {agent!r}")
    torch.manual_seed(seed)
    legible = agent == "legible_dqn"
    base = GridWorldEnv(task, envs, max_steps=config.max_steps)
    tabular = TabularAgent.from_env(base, config.replace(algorithm="modified" if legible else "original"), seed=seed)
    features = CellFeatures(task.size, 1)
    env = TransformedEnv(base, tabular.env_transforms())
    env.append_transform(features)
    env.append_transform(RewardSum(in_keys=["reward"], out_keys=["reward_sum"]))  # what TorchRL's trainers log
    if legible:
        q = goal_q_module(features.num_features, tabular.num_goals, dqn.hidden)
        heads, head_of_target = q[0], q[1]
        # The heads run first, so the policy's module.0 is the loss's TensorDictSequential(heads): TorchRL's
        # weight sync (DQNTrainer pushes the loss's value network to the collector) finds its keys.
        policy = tabular.policy(q_module=head_of_target, network=heads,
                                features=legibility_features(dqn.distances, tabular, heads, features, dqn.gamma))
        loss = AllGoalsDQNLoss(TensorDictSequential(heads), dqn.gamma, dqn.loss_function, dqn.double_dqn)
        return DQNAgent(agent, tabular, env, policy, loss, None)
    spec = env.action_spec_unbatched
    network = TensorDictModule(MLP(in_features=features.num_features, out_features=NUM_ACTIONS, num_cells=list(dqn.hidden)),
                               in_keys=["cell_features"], out_keys=["action_value"])
    actor = TensorDictSequential(network, QValueModule(spec=spec))
    egreedy = EGreedyModule(spec, eps_init=dqn.eps_init, eps_end=dqn.eps_end, annealing_num_steps=dqn.anneal_frames)
    loss = DQNLoss(actor, action_space=spec, loss_function=dqn.loss_function, delay_value=True, double_dqn=dqn.double_dqn)
    loss.make_value_estimator(gamma=dqn.gamma)
    return DQNAgent(agent, tabular, env, TensorDictSequential(actor, egreedy), loss, egreedy)


@dataclass
class Training:
    """What :func:`train` returns.

    Attributes:
        agent: the trained :class:`DQNAgent`.
        records: ``[K, envs]`` per-step records in the learners' format
            (:func:`legiq_torch.metrics.run_metrics` reads them).
        losses: the loss of each gradient step.
        frames: env steps taken (all grids).
        wall_seconds: the training's wall time.
    """

    agent: DQNAgent
    records: TensorDict
    losses: list[float]
    frames: int
    wall_seconds: float


def record_and_learn(agent: DQNAgent, batch: TensorDictBase) -> TensorDict:
    """Applies a collector batch ``[envs, T]`` to the tabular agent's tables in
    time order and returns its ``[T, envs]`` step records, each taken from the
    tables before its step (as the learners' fast loop records)."""
    tabular = agent.tabular
    update, index, episodes = TabularUpdate(tabular), tabular.step_params().index, tabular.config.episodes
    rows = []
    for t in range(batch.shape[-1]):
        step = batch[..., t]
        after = step.get("next")
        if agent.egreedy is None:
            explore = step.get("explore")
        else:  # an epsilon-greedy step explored if it left the greedy action
            explore = step.get("action") != step.get("action_value").argmax(dim=-1)
        start_cells = index.goal_cells + step.get("start_cell")[:, None]
        rows.append(TensorDict(
            run=torch.arange(tabular.runs),
            episode=tabular.episode.clone(),
            step=step.get("step_count").reshape(-1),
            explore=explore.reshape(-1),
            known_goals=tabular.known.sum(dim=1),
            cell=step.get("observation").reshape(-1),
            target_goal=step.get("target_goal", torch.full((tabular.runs,), -1)).reshape(-1),
            next_cell=after.get("observation"),
            goal_entered=after.get("goal_id"),
            active=tabular.episode < episodes,
            legibility_gain=legibility_gains(tabular.distances, start_cells, after.get("observation"), index),
            batch_size=[tabular.runs],
        ))
        update.learn_step(step, after)
    return torch.stack(rows)


class DQNTrainer:
    """One training of a DQN agent, batch by batch, that can be checkpointed and resumed.

    Holds the agent, a ``SoftUpdate`` target network, Adam, the replay buffer
    and the ``Collector``; :meth:`run` trains until every grid has completed
    ``config.episodes`` episodes or ``max_frames`` env steps in all. Only the
    steps of grids still within their episodes enter the replay buffer.

    :meth:`state_dict` holds everything a resumed training needs, as TorchRL
    and PyTorch state dicts: the networks (online and target, in the loss),
    the optimiser, the replay buffer (storage and write position), the tabular
    agent's tables and counters, the baseline's epsilon, torch's random state
    (buffer sampling, epsilon-greedy draws), the episode in progress of every
    grid (the collector's current tensordict) and the records so far. A trainer
    built the same way and given it with :meth:`load_state_dict` continues as
    the original would have.
    """

    def __init__(self, task: Task, config: LearnerConfig, dqn: DQNConfig, agent: str, seed: int = 0,
                 envs: int = 4, max_frames: int | None = None) -> None:
        self.built = built = make_agent(task, config, dqn, agent, seed, envs)
        self.dqn, self.episodes = dqn, config.episodes
        self.updater = SoftUpdate(built.loss, eps=dqn.target_update)
        self.optimizer = torch.optim.Adam(built.loss.parameters(), lr=dqn.learning_rate)
        self.buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(dqn.buffer_size), batch_size=dqn.batch_size)
        self.collector = Collector(built.env, built.policy, frames_per_batch=envs * dqn.steps_per_batch, total_frames=-1)
        self.limit = max_frames if max_frames is not None else envs * config.episodes * config.max_steps
        self.records: list[TensorDict] = []
        self.losses: list[float] = []
        self.frames, self.wall_seconds = 0, 0.0

    @property
    def finished(self) -> bool:
        return self.frames >= self.limit or not bool((self.built.tabular.episode < self.episodes).any())

    def run(self, batches: int | None = None) -> Training:
        """Trains for ``batches`` more collector batches (default: until finished)."""
        built, dqn, loss = self.built, self.dqn, self.built.loss
        start = time.perf_counter()
        iterator = iter(self.collector)
        done = 0
        while not self.finished and (batches is None or done < batches):
            batch = next(iterator)  # [envs, steps_per_batch]
            steps = record_and_learn(built, batch)  # [T, envs]
            active = steps["active"].transpose(0, 1).reshape(-1)
            self.records.append(steps)
            self.buffer.extend(batch.reshape(-1)[active].select(*_BUFFER_KEYS))
            if len(self.buffer) >= max(dqn.learning_starts, 1):
                for _ in range(dqn.updates_per_batch):
                    value = loss(self.buffer.sample())["loss"]
                    self.optimizer.zero_grad()
                    value.backward()
                    self.optimizer.step()
                    self.updater.step()
                    self.losses.append(float(value.detach()))
            if built.egreedy is not None:
                built.egreedy.step(batch.numel())
            self.frames += batch.numel()
            done += 1
        self.wall_seconds += time.perf_counter() - start
        return Training(built, torch.cat(self.records), list(self.losses), self.frames, self.wall_seconds)

    def state_dict(self) -> dict:
        built = self.built
        return {
            "loss": built.loss.state_dict(),
            "policy": built.policy.state_dict(),
            "tabular": built.tabular.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "buffer": self.buffer.state_dict(),
            "torch_rng": torch.get_rng_state(),
            "carry": self.collector._carrier.clone(),  # the episode in progress of every grid
            "records": torch.cat(self.records) if self.records else None,
            "losses": list(self.losses),
            "frames": self.frames,
        }

    def load_state_dict(self, state: dict) -> None:
        built = self.built
        built.loss.load_state_dict(state["loss"])
        built.policy.load_state_dict(state["policy"])
        built.tabular.load_state_dict(state["tabular"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.buffer.load_state_dict(state["buffer"])
        torch.set_rng_state(state["torch_rng"])
        self.collector._carrier = state["carry"].clone()
        self.records = [state["records"]] if state["records"] is not None else []
        self.losses, self.frames = list(state["losses"]), state["frames"]

    def shutdown(self) -> None:
        self.collector.shutdown()


def train(task: Task, config: LearnerConfig, dqn: DQNConfig, agent: str, seed: int = 0, envs: int = 4,
          max_frames: int | None = None) -> Training:
    """Trains ``agent`` on ``envs`` grids to the end (a :class:`DQNTrainer` run once)."""
    trainer = DQNTrainer(task, config, dqn, agent, seed, envs, max_frames)
    training = trainer.run()
    trainer.shutdown()
    return training
