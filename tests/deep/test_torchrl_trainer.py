"""The DQN agents under TorchRL's own ``DQNTrainer`` (a ``torchrl.trainers.Trainer``), as
built and with nothing patched: the env has the trainer's episode reward, the loss's
value network is where the policy's weights are, and the tables learn through a hook."""

from __future__ import annotations

import ast
import inspect
import math
import re
import warnings
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.objectives import SoftUpdate
from torchrl.trainers import Trainer
from torchrl.trainers.algorithms import DQNTrainer as TorchRLDQNTrainer

from legiq_torch import paper_task
from legiq_torch.core.config import paper_config
from legiq_torch.deep.settings import DQNConfig
from legiq_torch.deep.training import make_agent
from legiq_torch.results.metrics import run_metrics
from legiq_torch.deep.torchrl_trainer import TableLearningHook, make_trainer

TASK = paper_task("classic", 3)
SMALL = DQNConfig(hidden=(32,), batch_size=32, anneal_frames=200)
CONFIG = paper_config("modified", 3, episodes=20)

pytestmark = pytest.mark.filterwarnings("ignore:DQNTrainer is an experimental:UserWarning")


def _record_losses(trainer: Trainer) -> list[float]:
    """The value of every loss the trainer computes (a ``process_loss`` hook, TorchRL's own extension point)."""
    losses = []

    def record(sub_batch, losses_td):
        losses.append(float(losses_td["loss"].detach()))
        return losses_td

    trainer.register_op("process_loss", record)
    return losses


@pytest.mark.parametrize("agent", ["dqn", "legible_dqn"])
def test_torchrls_dqn_trainer_trains_the_agent_as_built(agent):
    # The recipe of TorchRL's DQNTrainer docstring on make_agent's env, policy and loss. It used to
    # fail twice: no ("next", "reward_sum") for the trainer's reward log (the env had no RewardSum),
    # then a KeyError in the weight push (the network sat at index 1 of the policy, under other keys).
    built = make_agent(TASK, CONFIG, SMALL, agent=agent, seeds=(0,), envs=4)
    collector = Collector(built.env, built.policy, frames_per_batch=16, total_frames=192)
    trainer = TorchRLDQNTrainer(
        collector=collector, total_frames=192, frame_skip=1, optim_steps_per_batch=2, loss_module=built.loss,
        optimizer=torch.optim.Adam(built.loss.parameters(), lr=1e-3), progress_bar=False,
        replay_buffer=TensorDictReplayBuffer(storage=LazyTensorStorage(1000), batch_size=32),
        target_net_updater=SoftUpdate(built.loss, eps=0.98), greedy_module=built.egreedy)
    losses = _record_losses(trainer)
    trainer.train()
    assert trainer.collected_frames == 192
    assert len(losses) == 2 * 192 // 16 and all(math.isfinite(v) for v in losses)


def test_the_weights_the_trainer_pushes_are_the_legible_policys_own():
    built = make_agent(TASK, CONFIG, SMALL, agent="legible_dqn", seeds=(0,), envs=2)
    pushed = TensorDict.from_module(built.loss.value_network)  # what DQNTrainer sends to the collector
    policy = TensorDict.from_module(built.policy)
    assert pushed.keys(True, True) and set(pushed.keys(True, True)) <= set(policy.keys(True, True))
    for key, value in pushed.items(True, True):
        assert value.data_ptr() == policy[key].data_ptr()  # the same tensors: the push is a no-op copy


def test_make_trainer_trains_legible_dqn_and_its_tables_under_torchrls_trainer():
    built = make_agent(TASK, CONFIG, SMALL, agent="legible_dqn", seeds=(0,), envs=4)
    trainer = make_trainer(built, SMALL, total_frames=400)
    assert isinstance(trainer, Trainer) and isinstance(trainer.table_learning, TableLearningHook)
    losses = _record_losses(trainer)
    trainer.train()
    assert trainer.collected_frames == 400  # 25 batches of 4 grids x 4 steps
    assert len(losses) == 25 * SMALL.updates_per_batch and all(math.isfinite(v) for v in losses)
    tabular = built.tabular
    assert bool(tabular.known.any(dim=1).all()) and int(tabular.episode.min()) > 0  # goals found; episodes counted
    records = trainer.table_learning.records
    assert records.batch_size == (100, 4)
    metrics = run_metrics(records, built.env.base_env.params, CONFIG.episodes, CONFIG.normalize)
    legibility = torch.as_tensor(metrics["observer/mean_step_legibility"], dtype=torch.float64)
    assert bool(((legibility > 0) & (legibility <= 1)).all())


def test_make_trainer_trains_legible_dqn_with_the_networks_own_distances():
    dqn = DQNConfig(hidden=(32,), batch_size=32, distances="network")
    built = make_agent(TASK, CONFIG, dqn, agent="legible_dqn", seeds=(1,), envs=4)
    trainer = make_trainer(built, dqn, total_frames=320)
    losses = _record_losses(trainer)
    trainer.train()
    assert len(losses) == 20 * dqn.updates_per_batch and all(math.isfinite(v) for v in losses)


def test_make_trainer_rejects_a_bad_frame_count():
    built = make_agent(TASK, CONFIG, SMALL, agent="dqn", seeds=(0,), envs=1)
    with pytest.raises(ValueError, match="total_frames: expected an integer >= 1"):
        make_trainer(built, SMALL, total_frames=0)


def test_table_learning_state_round_trips():
    built = make_agent(TASK, CONFIG, SMALL, agent="legible_dqn", seeds=(0,), envs=2)
    trainer = make_trainer(built, SMALL, total_frames=64)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        trainer.train()
    state = trainer.table_learning.state_dict()
    fresh = TableLearningHook(make_agent(TASK, CONFIG, SMALL, agent="legible_dqn", seeds=(5,), envs=2))
    fresh.load_state_dict(state)
    assert torch.equal(fresh.agent.tabular.distances, built.tabular.distances)
    assert torch.equal(fresh.records["cell"], trainer.table_learning.records["cell"])


def test_every_run_metrics_the_docs_show_is_a_call_that_binds_to_its_signature():
    # docs/dqn.md named run_metrics beside the trainer's records only: run_metrics(records), as a reader
    # would write it, raises TypeError (it needs the grids and the episode count too).
    root = Path(__file__).resolve().parents[2]
    blocks = [(doc.name, block) for doc in [root / "README.md", *sorted((root / "docs").glob("*.md"))]
              for block in re.findall(r"```python\n(.*?)```", doc.read_text(encoding="utf-8"), re.S)
              if "run_metrics" in block]
    assert blocks
    for name, block in blocks:
        calls = [node for node in ast.walk(ast.parse(block)) if isinstance(node, ast.Call)
                 and getattr(node.func, "id", getattr(node.func, "attr", None)) == "run_metrics"]
        assert calls, f"{name}: an example names run_metrics without calling it"
        for call in calls:
            inspect.signature(run_metrics).bind(*call.args, **{k.arg: k.value for k in call.keywords})
