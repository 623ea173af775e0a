"""A fast loop's per-step records: named ``[K, B]`` columns, a plain mapping of tensors.

:meth:`~legiq_torch.learners.TabularLearner.run` writes every run's steps
into two buffers, ``ints`` ``[K, B, F]`` (the fields of
:data:`~legiq_torch.learners.RECORD_FIELDS`) and ``gains`` ``[K, B, G]``;
:class:`StepRecords` names their columns (views, no copies but the two flags
and the reward) and slices them together, as a ``TensorDict`` of batch size
``[K, B]`` would, without importing tensordict (about a second of a
reproduction's start, most of it the ``torch._dynamo`` that tensordict loads).

Examples:
    >>> ints = torch.zeros(3, 2, 2, dtype=torch.int16)
    >>> records = StepRecords.from_buffers(ints, torch.zeros(3, 2, 1), ("active", "goal_entered"))
    >>> records.batch_size, sorted(records)
    (torch.Size([3, 2]), ['active', 'goal_entered', 'legibility_gain', 'reward', 'run'])
    >>> records[:, 1:].batch_size, records["active"].dtype
    (torch.Size([3, 1]), torch.bool)
"""

from __future__ import annotations

from collections.abc import Mapping

import torch

from .kernels import GOAL_REWARD

_FLAGS = ("active", "explore")  # int fields that are read as bool


class StepRecords(Mapping):
    """Named per-step columns sharing their first dimensions, the batch size (``[K, B]`` as
    written): ``records[name]`` is a column, ``records[index]`` indexes every column's
    batch dimensions (``records[:, i:j]``: runs ``i .. j - 1``)."""

    def __init__(self, columns: dict[str, torch.Tensor], batch_dims: int = 2) -> None:
        self._columns = columns
        self._batch_dims = batch_dims

    @classmethod
    def from_buffers(cls, ints: torch.Tensor, gains: torch.Tensor, fields: tuple[str, ...]) -> "StepRecords":
        """The records of ``ints`` ``[K, B, len(fields)]`` and ``gains`` ``[K, B, G]``, with ``reward``
        (10 where a goal was entered) and ``run`` (the batch column) added."""
        columns = {name: ints[..., i] for i, name in enumerate(fields)}
        for name in _FLAGS:
            if name in columns:
                columns[name] = columns[name].bool()
        columns["reward"] = (columns["goal_entered"] >= 0).float() * GOAL_REWARD
        columns["legibility_gain"] = gains
        columns["run"] = torch.arange(ints.shape[1], device=ints.device).expand(ints.shape[:2])
        return cls(columns)

    @property
    def batch_size(self) -> torch.Size:
        return self._columns["active"].shape[: self._batch_dims]

    def __getitem__(self, key):
        if isinstance(key, str):
            return self._columns[key]
        columns = {name: value[key] for name, value in self._columns.items()}
        return StepRecords(columns, columns["active"].dim())

    def __iter__(self):
        return iter(self._columns)

    def __len__(self) -> int:
        return len(self._columns)

    def cpu(self) -> "StepRecords":
        return StepRecords({name: value.cpu() for name, value in self._columns.items()}, self._batch_dims)

    def to_dict(self) -> dict[str, torch.Tensor]:
        return dict(self._columns)

    def __repr__(self) -> str:
        return f"StepRecords(batch_size={list(self.batch_size)}, fields={list(self._columns)})"
