"""Goal-conditioned Q-networks (UVFA-style): one head of action values per goal.

A universal value function approximator (Schaul et al., 2015) gives a value
for every goal; here an MLP over :class:`~legiq_torch.envs.transforms.CellFeatures`
has ``G * A`` outputs, read as ``G`` heads of ``A`` action values. It is the
neural form of the modified algorithm's per-goal Q-tables:

* :func:`goal_heads` writes ``goal_action_value`` ``[*, G, A]`` (what the
  all-goals loss of :mod:`legiq_torch.deep.training` trains);
* :func:`target_goal_value` writes ``action_value`` ``[*, A]``, the head of the
  episode's ``target_goal``: goal 0's head while the target is ``-1`` (no goal
  known yet), the same choice as the Q-table lookup
  (:func:`legiq_torch.core.scores.q_values` clamps the goal to 0);
* :func:`goal_q_module` chains both as a ``TensorDictSequential``, the
  ``q_module`` of :meth:`legiq_torch.agents.tabular_agent.TabularAgent.policy`.

**Seed batching.** Independent training runs (seeds) share one forward pass:
:class:`SeedBatchedMLP` stacks ``S`` MLPs, each initialised from its own seed,
into weights ``[S, in, out]`` applied with ``torch.baddbmm``. Rows are
seed-major: of ``S * n`` rows, rows ``s * n .. s * n + n - 1`` go through
seed ``s``'s network, so a batch of ``S`` seeds' grids (or of their replay
samples) needs no reshaping by the caller. One optimiser over the stacked
parameters is ``S`` optimisers: Adam, ``SoftUpdate`` and the TD losses act
element by element, and the losses sum each seed's mean, so each seed's
gradient is its own (tested against a run of that seed alone).

Examples:
    >>> import torch
    >>> from tensordict import TensorDict
    >>> torch.manual_seed(0) is not None
    True
    >>> q = goal_q_module(num_features=12, num_goals=2, hidden=(8,))
    >>> td = q(TensorDict(cell_features=torch.zeros(3, 12), target_goal=torch.tensor([-1, 0, 1]), batch_size=[3]))
    >>> td["goal_action_value"].shape, td["action_value"].shape
    (torch.Size([3, 2, 4]), torch.Size([3, 4]))
    >>> bool((td["action_value"][2] == td["goal_action_value"][2, 1]).all())
    True
"""

from __future__ import annotations

from typing import Callable, Sequence

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import MLP

from legiq_torch.core.tasks import NUM_ACTIONS


class SeedBatchedLinear(nn.Module):
    """``S`` linear layers, one per seed: ``[S, n, in]`` to ``[S, n, out]`` by ``torch.baddbmm``.

    Args:
        layers: the seeds' ``nn.Linear`` layers (same shapes), whose weights are copied.
    """

    def __init__(self, layers: Sequence[nn.Linear]) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.stack([layer.weight.detach().T for layer in layers]).contiguous())  # [S, in, out]
        self.bias = nn.Parameter(torch.stack([layer.bias.detach() for layer in layers])[:, None].contiguous())  # [S, 1, out]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class SeedBatchedMLP(nn.Module):
    """``S`` MLPs of one architecture, one per seed, run as one: ``[*, in]`` to ``[*, out]`` on seed-major rows.

    Args:
        networks: the seeds' ``nn.Sequential`` networks (``Linear`` layers and
            parameter-free activations), e.g. from :func:`seed_networks`.

    Examples:
        >>> torch.manual_seed(0) is not None
        True
        >>> solo = [MLP(in_features=3, out_features=2, num_cells=[4]) for _ in range(2)]
        >>> batched = SeedBatchedMLP(solo)
        >>> x = torch.rand(2 * 5, 3)  # 5 rows per seed, seed-major
        >>> bool(torch.allclose(batched(x)[5:], solo[1](x[5:]), atol=1e-6))
        True
    """

    def __init__(self, networks: Sequence[nn.Sequential]) -> None:
        super().__init__()
        if not networks:
            raise ValueError("networks: expected one network per seed, got none")
        self.seeds = len(networks)
        self.layers = nn.Sequential(*(
            SeedBatchedLinear([n[i] for n in networks]) if isinstance(layer, nn.Linear) else layer
            for i, layer in enumerate(networks[0])
        ))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        lead = x.shape[:-1]
        if lead.numel() % self.seeds:
            raise ValueError(f"input: expected rows in whole seeds ({self.seeds} seeds), got {lead.numel()} rows")
        out = self.layers(x.reshape(self.seeds, -1, x.shape[-1]))  # [S, n, out]
        return out.reshape(*lead, out.shape[-1])


def seed_networks(make: Callable[[], nn.Module], seeds: Sequence[int]) -> list[nn.Module]:
    """``make()`` once per seed, each under ``torch.manual_seed(seed)`` (torch's global state restored after)."""
    networks = []
    for seed in seeds:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            networks.append(make())
    return networks


def seed_batched_mlp(in_features: int, out_features: int, hidden: Sequence[int], seeds: Sequence[int]) -> SeedBatchedMLP:
    """A :class:`SeedBatchedMLP` of TorchRL ``MLP``s (Tanh), seed ``s``'s initialised under ``torch.manual_seed(s)``."""
    return SeedBatchedMLP(seed_networks(
        lambda: MLP(in_features=in_features, out_features=out_features, num_cells=list(hidden)), seeds))


class GoalHeadsMLP(nn.Module):
    """An MLP from cell features ``[*, F]`` to ``G`` heads of action values ``[*, G, A]``, one per seed.

    Args:
        num_features: ``F``, the width of the features.
        num_goals: ``G``.
        num_actions: ``A``.
        hidden: the widths of the hidden layers.
        seeds: one network per seed, initialised from it (:func:`seed_batched_mlp`); rows are seed-major.
    """

    def __init__(
        self, num_features: int, num_goals: int, num_actions: int = NUM_ACTIONS, hidden: Sequence[int] = (64, 64),
        seeds: Sequence[int] = (0,),
    ) -> None:
        super().__init__()
        if num_features < 1 or num_goals < 1 or num_actions < 1:
            raise ValueError(
                f"num_features, num_goals, num_actions: expected >= 1 each, got {num_features}, {num_goals}, {num_actions}"
            )
        self.num_goals, self.num_actions = num_goals, num_actions
        self.body = seed_batched_mlp(num_features, num_goals * num_actions, hidden, seeds)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.body(features).unflatten(-1, (self.num_goals, self.num_actions))


class TargetGoalSelect(nn.Module):
    """``[*, A]`` the head of ``target`` ``[*]`` from ``[*, G, A]`` (head 0 where ``target < 0``)."""

    def forward(self, goal_action_value: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        index = target.clamp(min=0).long()[..., None, None].expand(*target.shape, 1, goal_action_value.shape[-1])
        return goal_action_value.gather(-2, index).squeeze(-2)


def goal_heads(network: nn.Module, in_key: str = "cell_features") -> TensorDictModule:
    """``network`` (features → ``[*, G, A]``) reading ``in_key``, writing ``goal_action_value``."""
    return TensorDictModule(network, in_keys=[in_key], out_keys=["goal_action_value"])


def target_goal_value() -> TensorDictModule:
    """Writes ``action_value`` ``[*, A]``: the ``goal_action_value`` head of ``target_goal``."""
    return TensorDictModule(TargetGoalSelect(), in_keys=["goal_action_value", "target_goal"], out_keys=["action_value"])


def goal_q_module(
    num_features: int, num_goals: int, hidden: Sequence[int] = (64, 64), in_key: str = "cell_features",
    seeds: Sequence[int] = (0,),
) -> TensorDictSequential:
    """A goal-conditioned Q-network: :func:`goal_heads` over a :class:`GoalHeadsMLP` (one per seed), then
    :func:`target_goal_value`; ``module[0]`` is the network the all-goals loss trains."""
    network = GoalHeadsMLP(num_features, num_goals, hidden=hidden, seeds=seeds)
    return TensorDictSequential(goal_heads(network, in_key), target_goal_value())
