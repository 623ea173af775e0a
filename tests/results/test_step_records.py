"""StepRecords, a fast loop's records without TensorDict: indexed and sliced as a TensorDict of the same columns."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from legiq_torch.agents.record_buffers import RECORD_FIELDS
from legiq_torch.results.step_records import StepRecords


def _records() -> tuple[StepRecords, TensorDict]:
    # K = 4 steps, B = 3 runs, G = 2 goals; field i of step k, run b holds (10 * k + b + i) % 3 - 1
    # (so goal_entered and the flags take -1, 0 and 1), the gains 100 * k + 10 * b + g.
    k, b, g = torch.meshgrid(torch.arange(4), torch.arange(3), torch.arange(len(RECORD_FIELDS)), indexing="ij")
    ints = ((10 * k + b + g) % 3 - 1).to(torch.int16)
    kk, bb, gg = torch.meshgrid(torch.arange(4), torch.arange(3), torch.arange(2), indexing="ij")
    gains = (100 * kk + 10 * bb + gg).float()
    records = StepRecords.from_buffers(ints, gains, RECORD_FIELDS)
    columns = {name: ints[..., i] for i, name in enumerate(RECORD_FIELDS)}
    columns.update(active=columns["active"].bool(), explore=columns["explore"].bool(), legibility_gain=gains,
                   reward=(columns["goal_entered"] >= 0).float() * 10.0,
                   run=torch.arange(3).expand(4, 3))
    return records, TensorDict(columns, batch_size=[4, 3])


@pytest.mark.parametrize("index", [(slice(None), slice(1, 3)), (slice(None), 1), 2, slice(1, 3), (Ellipsis, 0),
                                   (Ellipsis, slice(0, 2)), (slice(None), torch.tensor([0, 2]))])
def test_indexing_gives_the_columns_a_tensordict_of_them_gives(index):
    records, expected = _records()
    got, want = records[index], expected[index]
    assert got.batch_size == want.batch_size
    assert sorted(got) == sorted(want.keys())
    for name in want.keys():
        assert torch.equal(got[name], want[name]), name


def test_a_boolean_mask_of_the_steps_selects_them_in_every_column():
    records, expected = _records()
    mask = expected["active"]  # [K, B]
    assert torch.equal(records[mask]["legibility_gain"], expected[mask]["legibility_gain"])
    assert records[mask].batch_size == expected[mask].batch_size


def test_flags_and_reward_are_derived_on_first_use_and_the_flags_kept_as_written():
    records, expected = _records()
    assert records.written("active").dtype == torch.int16  # no copy: the buffer's column
    assert records["active"].dtype == torch.bool and torch.equal(records["active"], expected["active"])
    assert torch.equal(records["reward"], expected["reward"])
    assert set(records.to_dict()) == set(expected.keys())
    assert torch.equal(records.cpu()[:, 0]["explore"], expected[:, 0]["explore"])


def test_an_unknown_field_is_a_key_error():
    records, _ = _records()
    with pytest.raises(KeyError):
        records["q_value"]
