"""The DQN agents under TorchRL's own trainer (``torchrl.trainers.algorithms.DQNTrainer``).

TorchRL's ``DQNTrainer`` (a ``torchrl.trainers.Trainer``) runs the collector,
fills the replay buffer (``ReplayBufferTrainer``), steps the optimiser and the
target network (``TargetNetUpdaterHook``), pushes the loss's value network to
the collector's policy (``UpdateWeights``) and logs rewards (``LogScalar`` on
``("next", "reward")`` and ``("next", "reward_sum")``). The agents of
:func:`~legiq_torch.deep.training.make_agent` fit it as built:

* their env carries TorchRL's ``RewardSum`` (writing ``reward_sum``, the
  trainer's episode-reward key);
* legible DQN's policy runs the goal heads first, so its parameters sit where
  the loss's value network, ``TensorDictSequential(heads)``, has them, and the
  trainer's weight push finds every key; the baseline's policy is
  ``TensorDictSequential(actor, egreedy)``, which the trainer's
  ``greedy_module`` expects.

What a trainer does not know is the tabular agent's bookkeeping: the feedback
and optimal-steps tables (legible DQN's map of the world), the known goals and
the episode counters behind the paper's epsilon schedule. :class:`TableLearningHook`
is that piece as a trainer hook: on every collected batch it applies the
transitions to the tables (in time order, each step recorded first, as
:func:`~legiq_torch.deep.table_records.record_and_learn` does for the library's own loop)
and keeps the step records, so the paper's metrics score a trainer-trained
agent too. :func:`make_trainer` builds the whole ``DQNTrainer`` with it.

Examples:
    >>> import warnings
    >>> from legiq_torch import paper_task
    >>> from legiq_torch.core.config import paper_config
    >>> from legiq_torch.deep.settings import DQNConfig
    >>> from legiq_torch.deep.training import make_agent
    >>> dqn = DQNConfig(hidden=(8,), batch_size=16)
    >>> agent = make_agent(paper_task("classic", 3), paper_config("modified", 3, episodes=5), dqn,
    ...                    agent="legible_dqn", seeds=(0,), envs=2)
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")  # TorchRL marks its DQNTrainer experimental
    ...     trainer = make_trainer(agent, dqn, total_frames=32)
    ...     trainer.train()
    >>> trainer.collected_frames, trainer.table_learning.records.batch_size
    (32, torch.Size([16, 2]))
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.objectives import SoftUpdate
from torchrl.trainers import Trainer, TrainerHookBase
from torchrl.trainers.algorithms import DQNTrainer as TorchRLDQNTrainer

from legiq_torch.agents.checkpoints import ResumableCollector, plain_state
from legiq_torch.deep.checkpoints import TrainerRandomStream, register_checkpoint_hooks
from legiq_torch.deep.table_records import record_and_learn
from legiq_torch.deep.settings import DQNConfig
from legiq_torch.deep.training import EXPLORATION_STREAM, DQNAgent
from legiq_torch.core.options import check_integer


class TableLearningHook(TrainerHookBase):
    """A trainer hook (``batch_process``): the agent's tables learn from each
    collected batch ``[envs, T]``, and the batch's step records are kept.

    Args:
        agent: the :class:`~legiq_torch.deep.training.DQNAgent` the trainer trains.

    Attributes:
        records: ``[K, envs]`` the step records so far, in the format of
            :func:`legiq_torch.results.metrics.run_metrics` (``None`` before the first batch).
    """

    def __init__(self, agent: DQNAgent) -> None:
        self.agent = agent
        self._records: list[TensorDict] = []

    @property
    def records(self) -> TensorDict | None:
        return torch.cat(self._records) if self._records else None

    def __call__(self, batch: TensorDictBase) -> TensorDictBase:
        self._records.append(record_and_learn(self.agent, batch))
        return batch

    def state_dict(self) -> dict:
        """The tables and counters, and the records ``[K, envs]`` as a plain dict (``None`` before the first batch)."""
        return {"tabular": self.agent.tabular.state_dict(), "records": plain_state(self.records)}

    def load_state_dict(self, state_dict: dict) -> None:
        self.agent.tabular.load_state_dict(state_dict["tabular"])
        records = state_dict["records"]
        self._records = [] if records is None else [TensorDict(records).auto_batch_size_(batch_dims=2).clone()]

    def register(self, trainer: Trainer, name: str = "table_learning") -> None:
        trainer.register_op("batch_process", self)
        trainer.register_module(name, self)


def make_trainer(agent: DQNAgent, dqn: DQNConfig, total_frames: int, **trainer_options) -> TorchRLDQNTrainer:
    """TorchRL's ``DQNTrainer`` for ``agent``, with :class:`TableLearningHook` registered
    (as ``trainer.table_learning``).

    The pieces follow ``dqn``: a ``Collector`` of ``steps_per_batch`` steps of
    every grid per batch, a ``TensorDictReplayBuffer`` over a
    ``LazyTensorStorage`` of ``buffer_size`` sampled ``batch_size`` at a
    time, ``updates_per_batch`` Adam steps of ``learning_rate`` per batch and
    a ``SoftUpdate`` target network of ``target_update``; the baseline's
    ``EGreedyModule`` is the trainer's ``greedy_module`` (annealed by frames).
    Gradient steps start with the first batch (TorchRL's trainer has no
    ``learning_starts``; its ``init_random_frames`` would act at random).

    The trainer's ``state_dict()`` (and so TorchRL's trainer file, ``save_trainer_file=``)
    resumes the run bitwise, and ``load_from_file`` reads it with ``weights_only=True``:
    the collector is a :class:`~legiq_torch.agents.checkpoints.ResumableCollector` (the
    episodes in progress), and :func:`~legiq_torch.deep.checkpoints.register_checkpoint_hooks`
    adds the replay buffer, the trainer's own random stream (seeded by the first member's
    seed plus :data:`~legiq_torch.deep.training.EXPLORATION_STREAM`, as
    :class:`~legiq_torch.deep.training.SeedBatchedTrainer`'s) and the greedy module's
    annealing position.

    Args:
        agent: from :func:`~legiq_torch.deep.training.make_agent`.
        dqn: its hyperparameters.
        total_frames: env steps to train for, all grids together.
        trainer_options: passed to ``DQNTrainer`` (``logger``, ``log_interval``,
            ``progress_bar`` (default ``False``), ...).
    """
    check_integer("total_frames", total_frames, minimum=1)
    stream = TrainerRandomStream(EXPLORATION_STREAM + agent.members[0])
    with stream.owned():  # the collector's first reset draws from it too
        collector = ResumableCollector(agent.env, agent.policy, total_frames=total_frames,
                                       frames_per_batch=agent.tabular.runs * dqn.steps_per_batch)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(dqn.buffer_size), batch_size=dqn.batch_size)
    trainer = TorchRLDQNTrainer(
        collector=collector,
        total_frames=total_frames,
        frame_skip=1,
        optim_steps_per_batch=dqn.updates_per_batch,
        loss_module=agent.loss,
        optimizer=torch.optim.Adam(agent.loss.parameters(), lr=dqn.learning_rate),
        replay_buffer=buffer,
        target_net_updater=SoftUpdate(agent.loss, eps=dqn.target_update),
        greedy_module=agent.egreedy,
        **{"progress_bar": False, **trainer_options},
    )
    trainer.table_learning = TableLearningHook(agent)
    trainer.table_learning.register(trainer)
    register_checkpoint_hooks(trainer, stream)
    return trainer
