"""A fast loop's per-step records: named ``[K, B]`` columns, a plain mapping of tensors.

:meth:`~legiq_torch.agents.learners.TabularLearner.run` writes every run's steps
into two buffers, ``ints`` ``[K, B, F]`` (the fields of
:data:`~legiq_torch.agents.record_buffers.RECORD_FIELDS`) and ``gains`` ``[K, B, G]``;
:class:`StepRecords` names their columns (views; the two flags and the reward
are made on first use) and slices them together, as a ``TensorDict`` of batch size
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

from legiq_torch.core.grid import GOAL_REWARD

_FLAGS = ("active", "explore")  # int fields that are read as bool


def _reward(ints: dict[str, torch.Tensor]) -> torch.Tensor:
    return (ints["goal_entered"] >= 0).float() * GOAL_REWARD


# The columns computed from the written ones on first use (the metrics walk reads the flags as written).
_DERIVED = {**{name: lambda ints, name=name: ints[name].bool() for name in _FLAGS}, "reward": _reward}


class StepRecords(Mapping):
    """Named per-step columns sharing their first dimensions, the batch size (``[K, B]`` as
    written): ``records[name]`` is a column, ``records[index]`` indexes every column's
    batch dimensions (``records[:, i:j]``: runs ``i .. j - 1``).

    ``active``, ``explore`` (bool) and ``reward`` (float, 10 where a goal was entered) are made
    from the written int columns on first use; :meth:`written` gives a column as written.
    """

    def __init__(self, ints: dict[str, torch.Tensor], others: dict[str, torch.Tensor], batch_dims: int = 2) -> None:
        self._ints = ints  # the written int columns, flags included
        self._columns = dict(others)  # the other written columns, and the derived ones once made
        self._batch_dims = batch_dims

    @classmethod
    def from_buffers(cls, ints: torch.Tensor, gains: torch.Tensor, fields: tuple[str, ...],
                     runs: torch.Tensor | None = None) -> "StepRecords":
        """The records of ``ints`` ``[K, B, len(fields)]`` and ``gains`` ``[K, B, G]``, with ``reward``
        and ``run`` (each column's run: ``runs`` ``[B]``, by default the column's own index) added."""
        written = {name: ints[..., i] for i, name in enumerate(fields)}
        runs = torch.arange(ints.shape[1]) if runs is None else runs
        run = runs.to(ints.device).expand(ints.shape[:2])
        return cls(written, {"legibility_gain": gains, "run": run})

    def written(self, name: str) -> torch.Tensor:
        """Column ``name`` as written (the flags as ints: no copy)."""
        return self._ints[name] if name in self._ints else self[name]

    @property
    def batch_size(self) -> torch.Size:
        return self._ints["active"].shape[: self._batch_dims]

    def __getitem__(self, key):
        if isinstance(key, str):
            if key not in self._columns:
                self._columns[key] = _DERIVED[key](self._ints) if key in _DERIVED else self._ints[key]
            return self._columns[key]
        key = self._batch_index(key)
        ints = {name: value[key] for name, value in self._ints.items()}
        others = {name: value[key] for name, value in self._columns.items() if name not in _DERIVED}
        return StepRecords(ints, others, ints["active"].dim())

    def _batch_index(self, key):
        """``key`` with an ``...`` spelled out over the batch dimensions, so that it never reaches a
        column's own (the goals of ``legibility_gain``)."""
        key = key if isinstance(key, tuple) else (key,)
        if Ellipsis not in key:
            return key
        at = key.index(Ellipsis)
        fill = self._batch_dims - (len(key) - 1 - sum(k is None for k in key))
        return key[:at] + (slice(None),) * max(fill, 0) + key[at + 1:]

    def __iter__(self):
        reward = ["reward"] if "goal_entered" in self._ints else []
        return iter(dict.fromkeys([*self._ints, *self._columns, *reward]))

    def __len__(self) -> int:
        return len(list(iter(self)))

    def cpu(self) -> "StepRecords":
        return StepRecords({name: value.cpu() for name, value in self._ints.items()},
                           {name: value.cpu() for name, value in self._columns.items() if name not in _DERIVED},
                           self._batch_dims)

    def to_dict(self) -> dict[str, torch.Tensor]:
        return {name: self[name] for name in self}

    def __repr__(self) -> str:
        return f"StepRecords(batch_size={list(self.batch_size)}, fields={list(self)})"
