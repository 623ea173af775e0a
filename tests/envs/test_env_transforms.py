"""CellFeatures: its two encodings, written out by hand on a 3x3 grid."""

from __future__ import annotations

import pytest
import torch

from legiq_torch import GridWorldEnv, paper_task
from legiq_torch.envs.transforms import FEATURE_ENCODINGS, CellFeatures


def test_the_default_encoding_is_the_one_hot_cell_then_coordinates_then_task():
    features = CellFeatures(3, 2)
    # cell 5 = (row 1, column 2) of a 3x3 grid: coordinates (1/2, 2/2); task 1 of 2
    assert features.encode(torch.tensor([5]), torch.tensor([1])).tolist() == [
        [0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.5, 1.0, 0.0, 1.0]]
    assert features.num_features == 9 + 2 + 2


def test_the_coordinates_encoding_leaves_the_one_hot_cell_out():
    features = CellFeatures(3, 2, encoding="coordinates")
    assert features.encode(torch.tensor([5, 0]), torch.tensor([1, 0])).tolist() == [
        [0.5, 1.0, 0.0, 1.0], [0.0, 0.0, 1.0, 0.0]]
    assert features.num_features == 2 + 2


@pytest.mark.parametrize("encoding", FEATURE_ENCODINGS)
def test_the_env_writes_features_of_the_stated_width(encoding):
    transform = CellFeatures(3, 1, encoding=encoding)
    env = GridWorldEnv(paper_task("classic", 3), batch_size=2, max_steps=5).append_transform(transform)
    assert env.rollout(3)["cell_features"].shape == (2, 3, transform.num_features)
    assert env.observation_spec["cell_features"].shape == (2, transform.num_features)


def test_an_unknown_encoding_is_refused_by_name():
    with pytest.raises(ValueError, match="encoding: expected one of one_hot_and_coordinates, coordinates, got 'pixels'"):
        CellFeatures(3, 1, encoding="pixels")
