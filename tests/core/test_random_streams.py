"""The per-run stream keys: injective in the seed, rejecting what is out of range."""

from __future__ import annotations

import random

import pytest

from legiq_torch.core.stream_words import _RUN_SALT
from legiq_torch.core.stream_words import SEED_LIMIT, mix32_int, run_key

MASK = 0xFFFFFFFF


def _unmix(x: int) -> int:
    """The inverse of ``mix32_int``: undo each xorshift and multiply by the multipliers' inverses."""

    def unshift(y: int, s: int) -> int:  # inverse of y ^ (y >> s) on 32 bits
        out = y
        for _ in range(32 // s + 1):
            out = y ^ (out >> s)
        return out & MASK

    x = unshift(x, 15)
    x = (x * pow(0x735A2D97, -1, 1 << 32)) & MASK
    x = unshift(x, 15)
    x = (x * pow(0x21F0AAAD, -1, 1 << 32)) & MASK
    return unshift(x, 16)


def _seed_of(key: int, run_id: int) -> int:
    """The seed whose run ``run_id`` has ``key``: run_key inverted step by step."""
    return _unmix((_unmix(key) - mix32_int(run_id ^ _RUN_SALT)) & MASK)


@pytest.mark.parametrize("seed", [-1, 2**32, 123 << 32, 3 + 2**64, True, 1.0])
def test_seeds_outside_0_to_2_pow_32_are_rejected_not_wrapped(seed):
    # Before, -1 gave the key of 0, 2**32 that of 1, 123 << 32 that of 123 and 3 + 2**64 that of 3.
    with pytest.raises(ValueError, match=r"seed: expected an integer in \[0, 2\*\*32\)"):
        run_key(seed, 5)


def test_run_ids_outside_0_to_2_pow_32_are_rejected():
    with pytest.raises(ValueError, match="run_id: expected an integer"):
        run_key(0, -1)
    with pytest.raises(ValueError, match="run_id: expected an integer"):
        run_key(0, SEED_LIMIT)


def test_the_issues_colliding_seeds_in_range_get_distinct_keys():
    # The in-range members of the issue's pairs, and the seeds whose halves used to cancel.
    seeds = [0, 1, 3, 123, 2**32 - 1, 2**31, 0x00010001]
    keys = [run_key(s, 5) for s in seeds]
    assert len(set(keys)) == len(seeds)


def test_mix32_inverse_used_by_these_tests_is_exact():
    rng = random.Random(7)
    for x in [0, 1, MASK] + [rng.getrandbits(32) for _ in range(1000)]:
        assert _unmix(mix32_int(x)) == x


def test_the_seed_is_recovered_from_its_key_so_the_map_is_injective():
    # Recovering every seed from (key, run id) proves seed -> key is one-to-one for that run id;
    # a key that dropped or cancelled seed bits could not be inverted.
    rng = random.Random(11)
    for _ in range(5000):
        seed, run = rng.getrandbits(32), rng.getrandbits(32)
        assert _seed_of(run_key(seed, run), run) == seed


def test_random_seed_pairs_have_distinct_keys_for_every_run_id():
    rng = random.Random(3)
    for _ in range(5000):
        a, b = rng.getrandbits(32), rng.getrandbits(32)
        if a != b:
            run = rng.getrandbits(20)
            assert run_key(a, run) != run_key(b, run)


def test_two_seeds_do_not_share_runs_even_when_their_hashes_differ_in_one_bit():
    # mix(s) ^ run_id (the old combination) gives seeds with mix(a) ^ mix(b) == 1 the same
    # runs with ids 2i and 2i + 1 swapped; hashing the run id first leaves no such pattern.
    # Among 64 + 64 keys a chance collision has probability about 64 * 64 / 2**32 = 1e-6.
    for a in (0, 42, 2**31 + 5):
        b = _unmix(mix32_int(a) ^ 1)
        assert {run_key(a, r) for r in range(64)}.isdisjoint({run_key(b, r) for r in range(64)})


def test_runs_of_one_seed_have_distinct_keys():
    # 2**16 run ids of one seed: distinct by construction (a bijection of the run id).
    keys = {run_key(9, r) for r in range(1 << 16)}
    assert len(keys) == 1 << 16
