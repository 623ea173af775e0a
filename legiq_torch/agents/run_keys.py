"""A policy's tensordict entries as the agent's runs: :func:`flat_runs` reads an entry as
``[R, *feature]``, :func:`set_runs` writes one back with the tensordict's batch shape.

The policy modules accept inputs of any batch shape whose number of elements is the
agent's number of runs ``R`` (``[B]``, or ``[workers, B]`` from a batched env); these
two helpers are where that shape is read and restored.

Examples:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> td = TensorDict(observation=torch.arange(6).reshape(2, 3), batch_size=[2, 3])
    >>> flat_runs(td, "observation", 6).tolist()
    [0, 1, 2, 3, 4, 5]
    >>> set_runs(td, "doubled", 2 * flat_runs(td, "observation", 6)); td["doubled"].shape
    torch.Size([2, 3])
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase


def flat_runs(tensordict: TensorDictBase, key: str, runs: int, *feature: int) -> torch.Tensor:
    """``tensordict[key]`` as ``[R, *feature]``, with a clear error when it is missing or mis-sized."""
    value = tensordict.get(key, None)
    if value is None:
        raise KeyError(
            f"{key!r}: the policy needs it in the tensordict; build the env with the agent's transforms "
            "(env.append_transform(agent.env_transforms()))"
        )
    if value.numel() != runs * max(1, torch.Size(feature).numel()):
        raise ValueError(f"{key!r}: expected {runs} runs, got shape {tuple(value.shape)}")
    return value.reshape(runs, *feature)


def set_runs(tensordict: TensorDictBase, key: str, value: torch.Tensor) -> None:
    """Writes ``value`` ``[R, *feature]`` under ``key`` with the tensordict's batch shape."""
    tensordict.set(key, value.reshape(tensordict.batch_size + value.shape[1:]))
