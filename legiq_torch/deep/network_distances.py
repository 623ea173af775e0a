"""Legibility features from a goal-conditioned Q-network itself: no optimal-steps table.

The paper computes legibility from the agent's optimal-steps table ``D``
(:class:`~legiq_torch.agents.policy_modules.LegibilityFeatures`). A goal-conditioned network
(:mod:`legiq_torch.deep.networks`) already holds the same information: with the
reward ``R`` (:data:`~legiq_torch.core.grid.GOAL_REWARD`) on entering goal ``g``,
no other reward, and the episode ending in any goal, the optimal value of
action ``a`` in cell ``s`` is

    ``Q*_g(s, a) = R * gamma ** d_g(x)``, ``x`` the cell ``a`` leads to,

``d_g(x)`` its steps to goal ``g`` (``0`` when ``x`` is ``g``). So

    ``D̂_g(s, a) = log_gamma(Q_g(s, a) / R)``

is the network's estimate of ``D[g, x]`` for the next cell of each action,
read off the ``goal_action_value`` ``[*, G, A]`` the policy already computes,
and ``D̂_g(s) = 1 + min_a D̂_g(s, a)`` (``V = max_a Q``) that of a cell that is
not a goal, used for the episode's start cell ``S'``
(:func:`network_distances`). The estimate is clipped to ``[0, max_distance]``:
``Q >= R`` gives ``0``, and ``Q <= R * gamma ** max_distance`` (never rewarded,
or not positive, where ``log`` fails) gives ``max_distance``: "far", never the
table's "unknown". A network has an estimate everywhere, and ``Q_g = 0`` is
what it learns for a move into another goal (the episode ends there without
``g``'s reward), where the paper's default score for unknown legibility,
``P(E)``, would beat every known move. The default ``max_distance`` is
``S - 1``, the longest shortest path.

:class:`NetworkLegibilityFeatures` writes the keys
:class:`~legiq_torch.agents.policy_modules.LegibilityFeatures` writes, so the unchanged
:class:`~legiq_torch.agents.policy_modules.LegibilityShaper` and
:class:`~legiq_torch.agents.policy_modules.LeastLegibleExplorer` read them:
``log_legibility`` from ``gain = D̂_E(S') - D̂_E(s, a)`` by the same
:func:`~legiq_torch.core.legibility.log_legibility` (or its normalised form), known
wherever a target is set. The next cells
(``next_cells``, ``feedback_known``) still come from the agent's feedback
table ``F``: they are the explorer's "untried actions first", and legibility
itself no longer needs them.

Examples:
    >>> q = torch.tensor([[[10.0, 8.5, 0.0, 20.0]]], dtype=torch.float64)  # [1, G=1, A=4]: R, R * 0.85, 0, above R
    >>> network_distances(q, gamma=0.85, max_distance=8)[0, 0].tolist()
    [0.0, 1.0, 8.0, 0.0]
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase

from legiq_torch.core.grid import GOAL_REWARD
from legiq_torch.core.legibility import log_legibility, log_legibility_normalized
from legiq_torch.agents.policy_modules import flat_runs, set_runs
from legiq_torch.core.options import check_real
from legiq_torch.core.scores import LegibilityInputs
from legiq_torch.deep.settings import DISTANCE_SOURCES, check_choice
from legiq_torch.envs.transforms import CellFeatures


def network_distances(
    goal_action_value: torch.Tensor, gamma: float, max_distance: float, reward: float = GOAL_REWARD
) -> torch.Tensor:
    """``[*, G, A]`` ``D̂_g(s, a) = log_gamma(Q_g(s, a) / R)``, clipped to ``[0, max_distance]``.

    Args:
        goal_action_value: ``[*, G, A]`` ``Q_g(s, a)``.
        gamma: the discount the network was trained with, in ``(0, 1)``.
        max_distance: the largest distance the estimate may take.
        reward: ``R``, the reward on entering a goal.
    """
    ratio = (goal_action_value / reward).clamp(min=gamma**max_distance, max=1.0)  # Q <= 0 included
    return (ratio.log() / math.log(gamma)).abs()  # abs: log 1 / log gamma is -0.0


class NetworkLegibilityFeatures(TensorDictModuleBase):
    """The legibility features of :class:`~legiq_torch.agents.policy_modules.LegibilityFeatures`
    from a goal-conditioned network's distances (:func:`network_distances`).

    Reads ``goal_action_value`` ``[*, G, A]`` (the current cell's, written by
    the policy's network), and evaluates ``heads`` once more on the features
    of ``start_cell`` for ``D̂_g(S')``.

    Args:
        agent: the modified agent (its feedback table gives ``next_cells``; its
            options give ``normalize``). Held, not registered.
        heads: the network's goal heads (writes ``goal_action_value`` from
            ``heads.in_keys[0]``). Held, not registered: the policy registers it.
        features: the :class:`~legiq_torch.envs.transforms.CellFeatures` the heads read.
        gamma: the discount the network is trained with, in ``(0, 1)``.
        max_distance: the clip of :func:`network_distances`; default ``S - 1``.

    Raises:
        ValueError: the agent's ``legibility_score`` is not ``"paper"`` (the
            direction-aware scores are computed from the tables only).
    """

    def __init__(
        self, agent, heads: TensorDictModule, features: CellFeatures, gamma: float, max_distance: float | None = None
    ) -> None:
        super().__init__()
        check_real("gamma", gamma, 0.0, 1.0)
        if not 0.0 < gamma < 1.0:
            raise ValueError(f"gamma: network distances need a discount in (0, 1), got {gamma}")
        if not agent.options.paper_score:
            raise ValueError(f"legibility_score: network distances score the paper's legibility only, "
                             f"got {agent.options.legibility_score!r}; use distances='tables'")
        max_distance = agent.num_states - 1 if max_distance is None else check_real("max_distance", max_distance, 0.0)
        object.__setattr__(self, "agent", agent)  # registered once, by the policy
        object.__setattr__(self, "heads", heads)
        self.features, self.gamma, self.max_distance = features, gamma, max_distance
        self.in_keys = ["goal_action_value", "observation", "step_count", "target_goal", "known_goals",
                        "start_cell", "task_id"]
        self.out_keys = list(LegibilityInputs._fields)

    def _start_distances(self, start: torch.Tensor, task: torch.Tensor) -> torch.Tensor:
        """``[R, G]`` ``D̂_g(S') = 1 + min_a D̂_g(S', a)``."""
        inputs = TensorDict({self.heads.in_keys[0]: self.features.encode(start, task)}, batch_size=start.shape)
        values = self.heads(inputs).get(self.heads.out_keys[0])  # [R, G, A]
        return 1.0 + network_distances(values, self.gamma, self.max_distance).amin(dim=-1)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        agent = self.agent
        runs, goals, index = agent.runs, agent.num_goals, agent.step_params().index
        values = tensordict.get("goal_action_value")
        values = values.reshape(runs, goals, values.shape[-1])  # [R, G, A]
        cell, start = flat_runs(tensordict, "observation", runs), flat_runs(tensordict, "start_cell", runs)
        target, known = flat_runs(tensordict, "target_goal", runs), flat_runs(tensordict, "known_goals", runs, goals)
        steps = flat_runs(tensordict, "step_count", runs)
        next_distance = network_distances(values, self.gamma, self.max_distance)  # [R, G, A] D̂_g(s, a)
        start_distance = self._start_distances(start, flat_runs(tensordict, "task_id", runs))  # [R, G] D̂_g(S')
        gain = start_distance[:, :, None] - next_distance  # [R, G, A]
        target_column = target.clamp(min=0)[:, None, None].expand(runs, 1, values.shape[-1])
        gain_target = gain.gather(1, target_column).squeeze(1)  # [R, A]
        computable = (target >= 0)[:, None].expand_as(gain_target)
        normalize = agent.options.normalize
        per_run = isinstance(normalize, torch.Tensor)
        if per_run or not normalize:
            log_prior = agent.step_params().log_prior.index_select(0, known.sum(dim=-1))
            log_leg = log_legibility(gain_target, steps + 1, log_prior)
        if per_run or normalize:
            usable = known[:, :, None].expand_as(gain)
            normalized = log_legibility_normalized(gain, gain_target, usable)
            log_leg = torch.where(normalize[:, None], normalized, log_leg) if per_run else normalized
        next_cells = agent.feedback.view(-1, agent.feedback.shape[-1]).index_select(0, index.cell_rows + cell)
        for key, value in zip(self.out_keys, LegibilityInputs(next_cells, next_cells >= 0, log_leg, computable)):
            set_runs(tensordict, key, value)
        return tensordict


def legibility_features(
    source: str, agent, heads: TensorDictModule, features: CellFeatures, gamma: float
) -> NetworkLegibilityFeatures | None:
    """The legibility-features module of legible DQN for ``source``: ``None``
    for ``"tables"`` (the policy's default :class:`~legiq_torch.agents.policy_modules.LegibilityFeatures`),
    a :class:`NetworkLegibilityFeatures` for ``"network"``."""
    check_choice("distances", source, DISTANCE_SOURCES)
    return NetworkLegibilityFeatures(agent, heads, features, gamma) if source == "network" else None
