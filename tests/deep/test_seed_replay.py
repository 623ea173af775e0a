"""The per-seed replay buffer: each seed's ring holds its own transitions only, wraps at its capacity,
samples from its own generator; and the seed-batched MLP: each seed's rows go through its own network."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.modules import MLP

from legiq_torch.deep.networks import SeedBatchedMLP, seed_batched_mlp
from legiq_torch.deep.seed_replay import SeedReplayBuffer


def _rows(values):
    return TensorDict(x=torch.tensor(values, dtype=torch.float32), batch_size=[len(values)])


def test_each_seed_ring_wraps_at_its_capacity_and_keeps_its_newest_transitions():
    buffer = SeedReplayBuffer(capacity=3, seeds=(0, 1), batch_size=2)
    buffer.extend(_rows([1, 2, 10]), torch.tensor([0, 0, 1]))
    buffer.extend(_rows([3, 4, 11]), torch.tensor([0, 0, 1]))
    # seed 0 wrote 1, 2, 3, 4 into 3 slots: slot 0 was overwritten by 4 -> [4, 2, 3]; seed 1 holds [10, 11, 0].
    assert buffer.data["x"].reshape(2, 3).tolist() == [[4.0, 2.0, 3.0], [10.0, 11.0, 0.0]]
    assert buffer.counts.tolist() == [3, 2] and buffer.cursor.tolist() == [1, 2]


def test_a_seed_samples_only_its_own_transitions_with_the_draws_it_has_alone():
    together = SeedReplayBuffer(capacity=8, seeds=(4, 7), batch_size=5)
    together.extend(_rows([1, 2, 3, 100, 200]), torch.tensor([0, 0, 0, 1, 1]))
    alone = SeedReplayBuffer(capacity=8, seeds=(7,), batch_size=5)
    alone.extend(_rows([100, 200]), torch.tensor([0, 0]))
    sample = together.sample()["x"].reshape(2, 5)
    assert set(sample[0].tolist()) <= {1.0, 2.0, 3.0} and set(sample[1].tolist()) <= {100.0, 200.0}
    assert torch.equal(sample[1], alone.sample()["x"])


def test_sampling_before_every_seed_holds_a_transition_is_rejected():
    buffer = SeedReplayBuffer(capacity=4, seeds=(0, 1), batch_size=2)
    buffer.extend(_rows([1.0]), torch.tensor([0]))
    with pytest.raises(ValueError, match=r"sample: expected every seed to hold transitions, got counts \[1, 0\]"):
        buffer.sample()


def test_seed_batched_mlp_runs_each_seeds_rows_through_the_network_it_has_alone():
    batched = seed_batched_mlp(3, 2, (5,), seeds=(0, 1, 2))
    torch.manual_seed(1)
    alone = MLP(in_features=3, out_features=2, num_cells=[5])  # seed 1's network, built under its seed
    x = torch.rand(3, 4, 3)  # [seeds, rows, features]
    torch.testing.assert_close(batched(x.reshape(12, 3))[4:8], alone(x[1]), rtol=1e-6, atol=1e-6)


def test_seed_batched_mlp_rejects_rows_not_in_whole_seeds():
    batched = SeedBatchedMLP([MLP(in_features=3, out_features=2, num_cells=[4]) for _ in range(2)])
    with pytest.raises(ValueError, match=r"input: expected rows in whole seeds \(2 seeds\), got 3 rows"):
        batched(torch.rand(3, 3))
