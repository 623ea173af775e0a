"""The Q-observer as TorchRL modules (docs/algorithms.md section 7): the goal posterior of an
observer who knows the agent's per-goal Q, beside the policy.

* :class:`GoalQTable`: ``goal_action_value`` ``[*, G, A]``, the modified agent's Q rows of
  every goal at the ``observation`` cell (what the UVFA heads of
  :func:`legiq_torch.deep.networks.goal_heads` write for a network);
* :class:`QObserver`: from ``goal_action_value`` and ``known_goals``, the per-goal policies'
  log-probabilities, ``log P(g | s, a)`` for every action, and the target goal's row.

Both only read; appended to the agent's policy (or a network's) they add the observer's view
of every step, and the path posterior of a rollout follows from
:func:`legiq_torch.core.q_observer.path_log_posterior`.

Examples:
    >>> from tensordict import TensorDict
    >>> observer = QObserver(tau_obs=1.0)
    >>> td = TensorDict(goal_action_value=torch.tensor([[[0.0, 1.0, 1.0, 0.0], [0.0, 1.0, 0.0, 1.0]]]),
    ...     known_goals=torch.tensor([[True, True]]), target_goal=torch.tensor([0]), batch_size=[1])
    >>> observer(td)["observer_target_log_posterior"].exp()  # P(goal 0 | s, a) for a = up, down, left, right
    tensor([[0.5000, 0.5000, 0.7311, 0.2689]])
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from legiq_torch.core.q_observer import (
    OBSERVER_TEMPERATURE,
    check_observer_temperature,
    goal_log_policy,
    goal_q_rows,
    step_log_posterior,
)
from legiq_torch.agents.checks import finite, require
from legiq_torch.agents.policy_modules import flat_runs, set_runs


class GoalQTable(TensorDictModuleBase):
    """``goal_action_value`` ``[*, G, A]``: the agent's ``Q[g, observation, :]`` for every goal ``g``.

    Needs one Q table per goal (a ``LegibleAgent``); an ``OriginalAgent`` of a task with several
    goals has a single table, no per-goal policies, and is refused. The agent is held, not
    registered (the policy registers it).

    Args:
        agent: the agent whose tables are read.
        observation_key: the cell ``[*]``.
        out_key: where the Q rows go.
    """

    def __init__(self, agent, observation_key: str = "observation", out_key: str = "goal_action_value") -> None:
        super().__init__()
        if agent.q.shape[1] != agent.num_goals:
            raise ValueError(f"agent: the Q-observer needs one Q table per goal, got {type(agent).__name__} with "
                             f"{agent.q.shape[1]} table for {agent.num_goals} goals")
        object.__setattr__(self, "agent", agent)  # registered once, by the policy
        self.in_keys, self.out_keys = [observation_key], [out_key]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        agent = self.agent
        cell = flat_runs(tensordict, self.in_keys[0], agent.runs)
        set_runs(tensordict, self.out_keys[0], goal_q_rows(agent.q, cell, agent.num_goals))
        return tensordict


class QObserver(TensorDictModuleBase):
    """The Q-observer's posterior of every goal after every action.

    Reads ``goal_action_value`` ``[*, G, A]`` and ``known_goals`` ``[*, G]`` (and ``target_goal``
    ``[*]``, ``log_prior`` ``[*, G]`` where their keys are given); writes

    * ``observer_goal_log_policy`` ``[*, G, A]``: ``log pi_g(a | s) = log_softmax_a(Q_g(s, .) / tau_obs)``;
    * ``observer_log_posterior`` ``[*, G, A]``: ``log P(g | s, a)`` over the known goals (``-inf``
      for the others, and for every goal while none is known);
    * ``observer_target_log_posterior`` ``[*, A]``: the target goal's row (``-inf`` while the target
      is ``-1``).

    A NaN or infinite ``goal_action_value`` raises.

    Args:
        tau_obs: the observer's temperature, a finite real ``> 0``.
        goal_action_value_key: the goals' Q rows.
        known_goals_key: the goals the observer considers.
        target_goal_key: the target goal; ``None``: no target row is written.
        log_prior_key: ``log P(g)``; ``None``: uniform over the known goals.
        log_policy_key: where ``log pi_g(a | s)`` goes.
        log_posterior_key: where ``log P(g | s, a)`` goes.
        target_log_posterior_key: where the target's row goes.
    """

    def __init__(
        self,
        tau_obs: float = OBSERVER_TEMPERATURE,
        goal_action_value_key: str = "goal_action_value",
        known_goals_key: str = "known_goals",
        target_goal_key: str | None = "target_goal",
        log_prior_key: str | None = None,
        log_policy_key: str = "observer_goal_log_policy",
        log_posterior_key: str = "observer_log_posterior",
        target_log_posterior_key: str = "observer_target_log_posterior",
    ) -> None:
        super().__init__()
        self.tau_obs = check_observer_temperature(tau_obs)
        self.goal_action_value_key, self.known_goals_key = goal_action_value_key, known_goals_key
        self.target_goal_key, self.log_prior_key = target_goal_key, log_prior_key
        self.log_policy_key, self.log_posterior_key = log_policy_key, log_posterior_key
        self.target_log_posterior_key = target_log_posterior_key
        optional = [key for key in (target_goal_key, log_prior_key) if key is not None]
        self.in_keys = [goal_action_value_key, known_goals_key, *optional]
        self.out_keys = [log_policy_key, log_posterior_key] + ([target_log_posterior_key] if target_goal_key else [])

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        goal_q = tensordict.get(self.goal_action_value_key)  # [*, G, A]
        require([finite(self.goal_action_value_key, goal_q)])
        log_policy = goal_log_policy(goal_q, self.tau_obs)  # [*, G, A]
        log_prior = tensordict.get(self.log_prior_key) if self.log_prior_key is not None else None
        log_posterior = step_log_posterior(log_policy, tensordict.get(self.known_goals_key), log_prior)
        tensordict.set(self.log_policy_key, log_policy)
        tensordict.set(self.log_posterior_key, log_posterior)
        if self.target_goal_key is not None:
            target = tensordict.get(self.target_goal_key).reshape(goal_q.shape[:-2])  # [*]
            index = target.clamp(min=0).long()[..., None, None].expand(*target.shape, 1, goal_q.shape[-1])
            row = log_posterior.gather(-2, index).squeeze(-2)  # [*, A]
            tensordict.set(self.target_log_posterior_key, torch.where(target[..., None] >= 0, row, -math.inf))
        return tensordict
