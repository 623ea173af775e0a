"""Env transforms of the grid: :class:`CellFeatures`, a float encoding of the cell
and the task for networks that read the observation."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform

from legiq_torch.envs.feature_encodings import FEATURE_ENCODINGS, feature_width


class CellFeatures(Transform):
    """``cell_features`` ``[*, F]`` float for a network that reads the observation: by default
    (``"one_hot_and_coordinates"``, ``F = S + 2 + T``) the one-hot cell, its ``(row, column) / (N - 1)``
    coordinates in ``[0, 1]`` and the one-hot ``task_id``; with ``"coordinates"`` (``F = 2 + T``) the
    coordinates and the task only, so that the network's input no longer names each cell.

    Args:
        size: ``N``, the grid side (``S = N * N``).
        num_tasks: ``T``, the tasks of the env's batch (``GridWorldEnv.params.tasks``).
        out_key: where to write.
        encoding: one of :data:`~legiq_torch.envs.feature_encodings.FEATURE_ENCODINGS`.

    Examples:
        >>> from legiq_torch import GridWorldEnv, paper_task
        >>> env = GridWorldEnv(paper_task("classic", 3), batch_size=1).append_transform(CellFeatures(3, 1))
        >>> env.reset()["cell_features"].tolist()  # cell 1 = (0, 1) of a 3x3 grid, task 0
        [[0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 1.0]]
        >>> CellFeatures(3, 1, encoding="coordinates").encode(torch.tensor([1]), torch.tensor([0])).tolist()
        [[0.0, 0.5, 1.0]]
    """

    def __init__(self, size: int, num_tasks: int = 1, out_key: str = "cell_features",
                 encoding: str = FEATURE_ENCODINGS[0]) -> None:
        super().__init__(in_keys=["observation", "task_id"], out_keys=[out_key])
        if size < 2 or num_tasks < 1:
            raise ValueError(f"size, num_tasks: expected a side >= 2 and >= 1 task, got {size}, {num_tasks}")
        feature_width(size, num_tasks, encoding)  # raises for an unknown encoding
        self.size, self.num_tasks, self.encoding = size, num_tasks, encoding

    @property
    def num_features(self) -> int:
        return feature_width(self.size, self.num_tasks, self.encoding)

    def encode(self, cell: torch.Tensor, task: torch.Tensor) -> torch.Tensor:
        """``[*, F]`` the features of ``cell`` ``[*]`` in task ``task`` ``[*]``."""
        coords = torch.stack([cell // self.size, cell % self.size], dim=-1).to(torch.float32) / (self.size - 1)
        task_hot = torch.nn.functional.one_hot(task, self.num_tasks).to(torch.float32)
        if self.encoding == "coordinates":
            return torch.cat([coords, task_hot], dim=-1)
        one_hot = torch.nn.functional.one_hot(cell, self.size * self.size).to(torch.float32)
        return torch.cat([one_hot, coords, task_hot], dim=-1)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        features = self.encode(next_tensordict.get("observation"), next_tensordict.get("task_id"))
        next_tensordict.set(self.out_keys[0], features)
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = (*observation_spec.shape, self.num_features)
        observation_spec[self.out_keys[0]] = Unbounded(shape=shape, dtype=torch.float32, device=observation_spec.device)
        return observation_spec
