"""Counter-based random decisions, one independent stream per learning run.

Every random choice a learner makes (explore or exploit, which action wins a
tie, which known goal becomes the episode's target) is read from a stream that
depends only on ``(seed, run_id, k, slot)``: ``k`` is the run's step counter
(its number of steps taken since the start of learning, across episodes) and
``slot`` says which decision. A run therefore sees the same decisions whatever
batch it sits in, so a batch of ``B`` runs equals ``B`` batches of one run, and
the plain-Python reference can replay the exact decisions of the tensor code.

Per step ``k`` a run draws ``1 + A + G`` unsigned 32-bit words:

* slot ``0``: ``explore_uniform = word / 2**32`` in ``[0, 1)``; the step
  explores when it is below epsilon;
* slots ``1 .. A``: one key per action; a tie (or "one at random among a set")
  goes to the candidate with the largest key, the lowest index on equal keys;
* slots ``1 + A .. A + G``: one key per goal; an episode's target is the known
  goal with the largest key, drawn at the episode's first step.

The words come from Chris Wellons' ``lowbias32`` integer hash (multipliers
below ``2**31``). The tensor version works on int32 lanes holding the words'
bit patterns: products wrap modulo ``2**32`` and shifts are masked to be
logical, so it gives the same bits as the plain-Python :func:`~legiq_torch.core.stream_words.mix32_int`
(tested), at 8 lanes per AVX2 instruction where int64 products are emulated.

Examples:
    >>> stream = DecisionStream(seed=0, run_ids=torch.arange(3), num_actions=4, num_goals=2)
    >>> draws = stream.draws(0)
    >>> draws.explore_uniform.shape, draws.action_keys.shape, draws.goal_keys.shape
    (torch.Size([3]), torch.Size([3, 4]), torch.Size([3, 2]))
"""

from __future__ import annotations

from typing import NamedTuple

import torch

from legiq_torch.core.stream_words import MASK32, MULT1, MULT2, mix32_int, run_key

def mix32(x: torch.Tensor) -> torch.Tensor:
    """Hashes int32 bit patterns of unsigned 32-bit words to well-mixed words (int32)."""
    x = x ^ ((x >> 16) & 0xFFFF)
    x = x * MULT1
    x = x ^ ((x >> 15) & 0x1FFFF)
    x = x * MULT2
    return x ^ ((x >> 15) & 0x1FFFF)


def _as_int32(words: torch.Tensor) -> torch.Tensor:
    """int64 values in ``[0, 2**32)`` to int32 with the same bits."""
    return torch.where(words >= 1 << 31, words - (1 << 32), words).to(torch.int32)


def _as_unsigned(words: torch.Tensor) -> torch.Tensor:
    """int32 bit patterns back to int64 values in ``[0, 2**32)``."""
    return words.to(torch.int64) & MASK32


def as_uniform(words: torch.Tensor) -> torch.Tensor:
    """Words in ``[0, 2**32)`` (int64) as float64 uniforms ``word / 2**32`` in ``[0, 1)``."""
    return words.to(torch.float64) / 4294967296.0


class Draws(NamedTuple):
    """The random decisions of one batched step."""

    explore_uniform: torch.Tensor  # [B] float64 in [0, 1)
    action_keys: torch.Tensor  # [B, A] int64 tie-break keys
    goal_keys: torch.Tensor  # [B, G] int64 target-choice keys


class WordStream:
    """Batched 32-bit words, ``num_slots`` per step, for runs ``run_ids`` under ``seed``.

    Words are generated a chunk of steps at a time (one hash over a
    ``[chunk, B, num_slots]`` tensor), so a step costs one slice.

    Args:
        seed: the experiment's seed.
        run_ids: ``[B]`` integer run indices; the stream of run ``i`` is the
            same in any batch.
        num_slots: the words of each step.
        device: where the words live.
        chunk: steps generated at once; by default sized to about 32 Ki words.
        salt: ``0`` for the decision streams; another word gives every run a second
            stream, independent of the first (its key is ``mix32(run_key ^ salt)``).
    """

    def __init__(
        self,
        seed: int,
        run_ids: torch.Tensor,
        num_slots: int,
        device: torch.device | str = "cpu",
        chunk: int | None = None,
        salt: int = 0,
    ) -> None:
        self.device = torch.device(device)
        self.num_slots = num_slots
        keys = [run_key(seed, int(r)) for r in run_ids.tolist()]
        keys = [mix32_int(key ^ salt) for key in keys] if salt else keys
        self.keys = _as_int32(torch.tensor(keys, dtype=torch.int64, device=self.device))  # [B]
        batch = len(keys)
        # About 32 Ki words a chunk: large enough to amortise the call overhead,
        # small enough to stay in cache (measured best on CPU).
        self.chunk = chunk or max(1, min(1024, (1 << 15) // max(1, batch * self.num_slots)))
        self._chunk_start = -(1 << 62)  # no chunk generated yet
        self._words = torch.empty(0, dtype=torch.int64, device=self.device)

    def _fill(self, start: int) -> None:
        k = torch.arange(start, start + self.chunk, device=self.device, dtype=torch.int64)
        slots = torch.arange(self.num_slots, device=self.device, dtype=torch.int64)
        counter = mix32(_as_int32((k[:, None] * self.num_slots + slots) & MASK32))  # [chunk, slots]
        self._words = _as_unsigned(mix32(counter[:, None, :] ^ self.keys[None, :, None]))  # [chunk, B, slots]
        self._chunk_start = start

    def words(self, k: int) -> torch.Tensor:
        """``[B, num_slots]`` int64 the words of step ``k`` of every run, in ``[0, 2**32)``."""
        if not self._chunk_start <= k < self._chunk_start + self.chunk:
            self._fill(k - k % self.chunk)
        return self._words[k - self._chunk_start]

    def uniforms(self, k: int) -> torch.Tensor:
        """``[B, num_slots]`` float64 the words of step ``k`` as uniforms ``word / 2**32`` in ``[0, 1)``."""
        return as_uniform(self.words(k))


class DecisionStream(WordStream):
    """The decision draws (:class:`Draws`) of runs ``run_ids`` under ``seed``: a
    :class:`WordStream` of ``1 + A + G`` slots, read as the module docstring says.

    Args:
        seed: the experiment's seed.
        run_ids: ``[B]`` integer run indices.
        num_actions: ``A``.
        num_goals: ``G``.
        device: where the words live.
        chunk: steps generated at once (:class:`WordStream`).
    """

    def __init__(
        self,
        seed: int,
        run_ids: torch.Tensor,
        num_actions: int,
        num_goals: int,
        device: torch.device | str = "cpu",
        chunk: int | None = None,
    ) -> None:
        super().__init__(seed, run_ids, 1 + num_actions + num_goals, device, chunk)
        self.num_actions = num_actions
        self.num_goals = num_goals

    def draws(self, k: int) -> Draws:
        """The draws of step ``k`` for every run of the batch."""
        words = self.words(k)  # [B, slots]
        return Draws(
            explore_uniform=as_uniform(words[:, 0]),
            action_keys=words[:, 1 : 1 + self.num_actions],
            goal_keys=words[:, 1 + self.num_actions :],
        )
