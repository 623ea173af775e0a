"""The DQN run's memory estimate: the buffer and record sizes are the trainer's own, and a run lowers its
workers to what fits, or refuses before any work."""

from __future__ import annotations

import pytest
import torch

from legiq_torch.core.config import paper_config
from legiq_torch.core.tasks import NUM_ACTIONS, paper_task
from legiq_torch.deep import run as dqn_run
from legiq_torch.deep.run_memory import ACTIONS, RECORDS_PEAK, network_bytes, parameter_count
from legiq_torch.deep.settings import DQNConfig, DQNRunArgs
from legiq_torch.deep.training import SeedBatchedTrainer
from legiq_torch.experiment.local_engine import NotEnoughMemory


def _bytes(tensordict) -> int:
    return sum(v.numel() * v.element_size() for v in tensordict.values(True, True))


def test_actions_agree_with_the_grid():
    assert ACTIONS == NUM_ACTIONS


@pytest.mark.parametrize("agent", ["dqn", "legible_dqn"])
def test_the_estimate_counts_the_trainers_buffer_parameters_and_records(agent):
    dqn = DQNConfig(hidden=(8,), buffer_size=50, learning_starts=10)
    trainer = SeedBatchedTrainer(paper_task("classic", 3), paper_config("modified", 3).replace(episodes=3), dqn,
                                 agent, seeds=(0, 1), envs=1)
    training = trainer.run()
    trainer.shutdown()
    buffer = _bytes(trainer.buffer.data) // 2  # [2 * 50] slots: one network's
    records = _bytes(training.records) / training.records.numel()  # a step of one network
    parameters = sum(p.numel() for p in trainer.built.loss.parameters()) // 2  # the online network's, 2 seeds
    assert (buffer, records) == (50 * (8 * 12 + 4 * 2 + 14), 66 + 4 * 2)  # F = 12 (9 cells, 2 coordinates, 1 task), G = 2
    assert parameters == parameter_count([12, 8, 4 if agent == "dqn" else 8])
    steps = training.records.shape[0]
    tables = network_bytes(agent, 3, ["classic"], steps, dqn) - buffer - 5 * 4 * parameters - RECORDS_PEAK * steps * records
    state = trainer.built.tabular.state_dict()
    assert sum(v.numel() * v.element_size() for v in state.values() if torch.is_tensor(v)) / 2 <= tables


def test_a_run_too_large_for_the_memory_is_refused_before_any_training(tmp_path, monkeypatch):
    monkeypatch.setattr(dqn_run, "available_bytes", lambda: 2**20)  # 1 MiB free
    with pytest.raises(NotEnoughMemory, match="use fewer --seeds"):
        dqn_run.run(DQNRunArgs(quick=True, out=str(tmp_path / "out")), DQNConfig())
    assert not (tmp_path / "out").exists()
