"""The agents' run-time checks of what they read: one fused test per call.

The policy modules and the update read cells, Q values, legibility features,
rewards and the env's ``task_signature`` on every step. A bad value (a cell off
the grid, a NaN) would otherwise index another run's table row or turn into
action 0 without a word. Each check below is a pair ``(ok, message)``: ``ok`` a
bool tensor, ``message`` a function giving the one-line error; :func:`require`
reduces all the ``ok`` tensors of a call on the device and reads one bool back
(one host synchronisation per call), and only when that fails looks for the
culprit.

Examples:
    >>> import torch
    >>> require([cells_in_grid("observation", torch.tensor([3, 9]), 9)])
    Traceback (most recent call last):
        ...
    ValueError: observation: expected cells in 0..8 of the agent's 9-cell grid, got [9] (runs [1])
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import torch

Check = tuple[torch.Tensor, Callable[[], str]]


def require(checks: Sequence[Check]) -> None:
    """Raises ``ValueError`` with the message of the first failed check; one host sync when all pass."""
    ok = checks[0][0].all()
    for flags, _ in checks[1:]:
        ok = ok & flags.all()
    if bool(ok):
        return
    for flags, message in checks:
        if not bool(flags.all()):
            raise ValueError(message())


def _runs(bad: torch.Tensor) -> list[int]:
    """The first few runs (rows of the ``[R, ...]`` flag ``bad``) where a check failed."""
    return bad.reshape(bad.shape[0], -1).any(dim=1).nonzero().flatten()[:8].tolist()


def cells_in_grid(name: str, cell: torch.Tensor, num_states: int) -> Check:
    """``cell`` ``[R]`` lies on the agent's ``num_states``-cell grid."""
    ok = (cell >= 0) & (cell < num_states)

    def message() -> str:
        return (f"{name}: expected cells in 0..{num_states - 1} of the agent's {num_states}-cell grid, "
                f"got {cell[~ok].unique()[:8].tolist()} (runs {_runs(~ok)})")

    return ok, message


def finite(name: str, value: torch.Tensor, where: torch.Tensor | None = None) -> Check:
    """``value`` ``[R, ...]`` is finite (only where ``where``, when given)."""
    ok = torch.isfinite(value) if where is None else torch.isfinite(value) | ~where

    def message() -> str:
        bad = value[~ok]
        kinds = [kind for kind in (math.nan, math.inf, -math.inf)
                 if bool((bad.isnan() if math.isnan(kind) else bad == kind).any())]
        return f"{name}: expected finite values, got {kinds} (runs {_runs(~ok)})"

    return ok, message


def same_task(signature: torch.Tensor, expected: torch.Tensor, num_states: int, num_goals: int) -> Check:
    """The env's ``task_signature`` ``[R]`` is each run's own (the task the agent was built from)."""
    ok = signature == expected

    def message() -> str:
        runs = _runs(~ok)
        return (f"task_signature: expected the task the agent was built from ({num_states} cells, {num_goals} goals; "
                f"signature {expected[runs[0]].item()}), got {signature[runs[0]].item()} in runs {runs}: "
                "an env of another task, size or goal count")

    return ok, message
