"""The random streams' words in plain Python: the ``lowbias32`` hash, each run's key and a step's words.

Torch-free, so that the plain-Python oracle reads the same words as the tensor
streams of :mod:`legiq_torch.core.random_streams` (whose module docstring
describes the streams) without loading torch; ``mix32`` there is the int32
tensor form of :func:`mix32_int` (tested equal bit for bit).

Examples:
    >>> draw_words(run_key(0, 0), 0, 3) == draw_words(run_key(0, 0), 0, 3)
    True
"""

from __future__ import annotations

MASK32 = 0xFFFFFFFF
MULT1 = 0x21F0AAAD
MULT2 = 0x735A2D97


def mix32_int(x: int) -> int:
    """The same hash as :func:`~legiq_torch.core.random_streams.mix32` on a Python ``int`` (used by the reference)."""
    x ^= x >> 16
    x = (x * MULT1) & MASK32
    x ^= x >> 15
    x = (x * MULT2) & MASK32
    return x ^ (x >> 15)


SEED_LIMIT = 1 << 32  # seeds and run ids are 32-bit: 0 <= seed < SEED_LIMIT
_RUN_SALT = 0x9E3779B9  # the golden-ratio word: run ids hash apart from seeds


def run_key(seed: int, run_id: int) -> int:
    """The 32-bit key of run ``run_id``'s stream under ``seed``.

    ``key = mix(mix(seed) + mix(run_id ^ SALT))`` modulo ``2**32``. Each step
    is a bijection of 32-bit words, so for a fixed run id distinct seeds give
    distinct keys (and for a fixed seed distinct run ids do): the map is
    injective on the whole accepted range. The run id is hashed before it
    is combined, so two seeds never share their runs in a shifted or
    permuted pattern (as ``mix(seed) ^ run_id`` would for seeds whose hashes
    differ in low bits); across seeds two runs share a key only by chance,
    about once in ``2**32`` pairs.

    Raises:
        ValueError: ``seed`` or ``run_id`` is not an integer in ``[0, 2**32)``;
            values are rejected, never wrapped.

    Examples:
        >>> run_key(0, 5) != run_key(1, 5) and run_key(0, 5) != run_key(0, 6)
        True
        >>> run_key(2**32, 5)
        Traceback (most recent call last):
        ValueError: seed: expected an integer in [0, 2**32), got 4294967296
    """
    for name, value in (("seed", seed), ("run_id", run_id)):
        if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < SEED_LIMIT:
            raise ValueError(f"{name}: expected an integer in [0, 2**32), got {value!r}")
    return mix32_int((mix32_int(seed) + mix32_int(run_id ^ _RUN_SALT)) & MASK32)


def draw_words(key: int, k: int, num_slots: int) -> list[int]:
    """The ``num_slots`` words of step ``k`` for the run with ``key`` (plain Python)."""
    return [mix32_int(mix32_int((k * num_slots + slot) & MASK32) ^ key) for slot in range(num_slots)]
