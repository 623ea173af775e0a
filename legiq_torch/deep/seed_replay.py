"""``SeedReplayBuffer``: one replay buffer per seed, held as one tensordict.

Seed-batched DQN (:mod:`legiq_torch.deep.training`) trains ``S`` independent runs at once;
each must learn only from its own transitions and sample them with its own
random stream. This buffer keeps seed ``s``'s transitions in slots
``s * capacity .. (s + 1) * capacity - 1`` of one ``[S * capacity]``
tensordict, each seed's slots a ring buffer with its own write
position and fill, and samples ``batch_size`` transitions per seed uniformly
from that seed's filled slots, with a ``torch.Generator`` seeded by the seed.
A seed's slots, positions and draws depend on its own transitions only, so a
seed in a batch fills and samples exactly as it would alone.

**Why not TorchRL's buffers:** ``TensorDictReplayBuffer`` over
``LazyTensorStorage`` holds one ring; ``S`` of them (one per seed) took 16.8 ms
per collector batch of 20 seeds (an extend and two samples each), this one
1.6 ms (measured on 2 shared cores). ``LazyTensorStorage`` itself cannot hold
``S`` rings: it reads only up to its single fill level.

Examples:
    >>> from tensordict import TensorDict
    >>> buffer = SeedReplayBuffer(capacity=3, seeds=(0, 1), batch_size=4)
    >>> rows = TensorDict(x=torch.arange(5.0), batch_size=[5])
    >>> buffer.extend(rows, torch.tensor([0, 0, 1, 1, 1]))
    >>> buffer.counts.tolist()
    [2, 3]
    >>> sample = buffer.sample()  # [S * batch_size], seed-major
    >>> bool((sample["x"][:4] <= 1).all() and (sample["x"][4:] >= 2).all())
    True
"""

from __future__ import annotations

from typing import Sequence

import torch
from tensordict import TensorDict, TensorDictBase

from legiq_torch.core.options import check_integer

# Added to a seed for its sampling generator, so it does not replay the stream that initialised its network.
_SAMPLER_STREAM = 1 << 20


class SeedReplayBuffer:
    """``S`` ring buffers of transitions, one per seed, sampled per seed.

    Args:
        capacity: transitions each seed keeps (the oldest are overwritten).
        seeds: the seeds; seed ``seeds[s]`` samples from ``torch.Generator`` seeded ``seeds[s] + 2**20``.
        batch_size: transitions sampled per seed.
    """

    def __init__(self, capacity: int, seeds: Sequence[int], batch_size: int) -> None:
        self.capacity = check_integer("capacity", capacity, minimum=1)
        self.batch_size = check_integer("batch_size", batch_size, minimum=1)
        if not seeds:
            raise ValueError("seeds: expected one or more seeds, got none")
        self.seeds = tuple(int(s) for s in seeds)
        self.generators = [torch.Generator().manual_seed(s + _SAMPLER_STREAM) for s in self.seeds]
        self.data: TensorDict | None = None  # [S * capacity], seed-major, made from the first transitions
        self.cursor = torch.zeros(len(self.seeds), dtype=torch.int64)  # [S] next slot to write
        self.counts = torch.zeros(len(self.seeds), dtype=torch.int64)  # [S] filled slots

    def extend(self, transitions: TensorDictBase, seed_index: torch.Tensor) -> None:
        """Appends ``transitions`` ``[N]``; row ``i`` belongs to seed ``seed_index[i]`` (``0 .. S - 1``),
        in the order given."""
        seeds = len(self.seeds)
        if self.data is None:
            self.data = transitions[:1].expand(seeds * self.capacity).clone().zero_()
        added = torch.bincount(seed_index, minlength=seeds)  # [S]
        # [N] each row's place among its seed's rows, in the order given: its index in the rows sorted
        # stably by seed, less its seed's first index there (O(N log N), where a one-hot cumsum is O(N S))
        order = torch.argsort(seed_index, stable=True)
        rank = torch.empty_like(seed_index)
        rank[order] = torch.arange(len(seed_index)) - (added.cumsum(0) - added)[seed_index[order]]
        self.data[seed_index * self.capacity + (self.cursor[seed_index] + rank) % self.capacity] = transitions
        self.cursor = (self.cursor + added) % self.capacity
        self.counts = (self.counts + added).clamp(max=self.capacity)

    def sample(self) -> TensorDictBase:
        """``[S * batch_size]`` transitions, seed-major: ``batch_size`` per seed, uniform over its filled slots."""
        if self.data is None or int(self.counts.min()) == 0:
            raise ValueError(f"sample: expected every seed to hold transitions, got counts {self.counts.tolist()}")
        slots = torch.stack([torch.randint(int(n), (self.batch_size,), generator=g)
                             for n, g in zip(self.counts, self.generators)])  # [S, batch_size]
        first = torch.arange(len(self.seeds))[:, None] * self.capacity  # [S, 1] each seed's first slot
        return self.data[(first + slots).reshape(-1)]

    def state_dict(self) -> dict:
        """The slots ``[S * capacity]`` (a plain dict, for ``torch.load(weights_only=True)``), positions and generators."""
        return {"data": None if self.data is None else self.data.to_dict(), "cursor": self.cursor.clone(), "counts": self.counts.clone(),
                "generators": [g.get_state() for g in self.generators]}

    def load_state_dict(self, state: dict) -> None:
        slots = [len(self.seeds) * self.capacity]
        self.data = None if state["data"] is None else TensorDict(state["data"], batch_size=slots).clone()
        self.cursor, self.counts = state["cursor"].clone(), state["counts"].clone()
        for g, s in zip(self.generators, state["generators"]):
            g.set_state(s)
