"""TorchRL modules of the learners' policy, and the learning-update transform.

The policy is a ``TensorDictSequential`` of small modules with explicit keys:

======================  =================================================  ===============================================
module                  reads                                              writes
======================  =================================================  ===============================================
``EpisodeContext``      ``observation``                                    ``target_goal``, ``known_goals``, ``explore``,
                                                                           ``action_keys`` (the run's random draws)
``QTable``              ``observation``, ``target_goal``                   ``action_value``
``LegibilityFeatures``  ``observation``, ``step_count``, ``target_goal``,  ``next_cells``, ``feedback_known``,
                        ``known_goals``                                    ``log_legibility``, ``legibility_known``
``LegibilityShaper``    ``action_value``, ``log_legibility``,              ``exploit_score``, ``exploit_action``
                        ``legibility_known``, ``known_goals``,
                        ``action_keys``
``LeastLegibleExplorer`` ``feedback_known``, ``log_legibility``,           ``explore_score``, ``explore_action``
                        ``legibility_known``, ``target_goal``,
                        ``action_keys``
``GreedyExploit``       ``action_value``, ``action_keys``                  ``exploit_action``
``UniformExplorer``     ``action_keys``                                    ``explore_action``
``EpsilonGreedyChoice`` ``explore``, ``explore_action``, ``exploit_action``  ``action``
======================  =================================================  ===============================================

The shaper and the explorers are pure: they know nothing of where
``action_value`` came from, so a neural Q-network (any module writing
``action_value`` ``[B, A]``) can replace :class:`QTable`. The modules that read
the agent's tables (:class:`EpisodeContext`, :class:`QTable`,
:class:`LegibilityFeatures`) hold the learner. :class:`LearningUpdate` is an
env transform that applies the learner's updates on every ``env.step``.

Examples:
    >>> from legiq_torch import LegibleQLearner, paper_config, paper_task
    >>> learner = LegibleQLearner(paper_task("classic", 3), paper_config("modified", 3), runs=4)
    >>> env, policy = learner.make_env(), learner.policy()
    >>> rollout = env.rollout(100, policy=policy, break_when_any_done=False)
    >>> sorted(k for k in ("action_value", "exploit_score", "explore") if k in rollout.keys())
    ['action_value', 'exploit_score', 'explore']
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.envs import Transform

from .kernels import tie_break_argmax
from .policy import (
    LegibilityInputs,
    ShapingOptions,
    exploit_scores,
    explore_scores,
    legibility_inputs,
    log_uniform_prior,
    q_values,
)


class EpisodeContext(TensorDictModuleBase):
    """Draws the step's random decisions and sets each new episode's target goal.

    Writes ``target_goal`` ``[B]``, ``known_goals`` ``[B, G]`` bool,
    ``explore`` ``[B]`` bool and ``action_keys`` ``[B, A]`` (tie-break keys).
    """

    def __init__(self, learner) -> None:
        super().__init__()
        self.learner = learner
        self.in_keys = ["observation"]
        self.out_keys = ["target_goal", "known_goals", "explore", "action_keys"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        learner = self.learner
        draws = learner.stream.draws(learner.global_step)
        explore, _ = learner.begin_step(draws)
        tensordict.set("target_goal", learner.state.target.clone())
        tensordict.set("known_goals", learner.state.known.clone())
        tensordict.set("explore", explore)
        tensordict.set("action_keys", draws.action_keys)
        return tensordict


class QTable(TensorDictModuleBase):
    """``action_value`` ``[B, A]``: the learner's ``Q[target_goal, observation, :]``."""

    def __init__(self, learner) -> None:
        super().__init__()
        self.learner = learner
        self.in_keys = ["observation", "target_goal"]
        self.out_keys = ["action_value"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        learner = self.learner
        values = q_values(learner.state.q, tensordict.get("observation"), tensordict.get("target_goal"), learner.index)
        tensordict.set("action_value", values)
        return tensordict


class LegibilityFeatures(TensorDictModuleBase):
    """Each action's known next cell and its legibility, from the agent's F and D tables."""

    def __init__(self, learner) -> None:
        super().__init__()
        self.learner = learner
        self.in_keys = ["observation", "step_count", "target_goal", "known_goals"]
        self.out_keys = list(LegibilityInputs._fields)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        learner = self.learner
        known = tensordict.get("known_goals")
        inputs = legibility_inputs(
            learner.state.feedback,
            learner.state.distances,
            known,
            tensordict.get("target_goal"),
            tensordict.get("observation"),
            tensordict.get("step_count").reshape(-1),
            learner.params.start,
            learner.log_prior.index_select(0, known.sum(dim=-1)),
            learner.options.normalize,
            learner.index,
        )
        for key, value in zip(self.out_keys, inputs):
            tensordict.set(key, value)
        return tensordict


class LegibilityShaper(TensorDictModuleBase):
    """Legibility policy shaping of the exploit choice (DESIGN.md section 3, Algorithm 1).

    Reads ``action_value`` ``[B, A]`` from any source (a Q-table, a network)
    and writes ``exploit_score`` ``[B, A]`` (``log(L * squash(Q))`` or the
    prior where legibility is unknown; plain ``Q`` below ``min_goals`` known
    goals) and ``exploit_action`` ``[B]`` (its argmax, random ties).

    Args:
        options: the :class:`~legiq_torch.policy.ShapingOptions`.

    Examples:
        >>> from tensordict import TensorDict
        >>> shaper = LegibilityShaper(ShapingOptions())
        >>> td = TensorDict(action_value=torch.zeros(1, 4), log_legibility=torch.tensor([[-1.0, -2.0, -3.0, -4.0]]),
        ...     legibility_known=torch.ones(1, 4, dtype=torch.bool), known_goals=torch.ones(1, 2, dtype=torch.bool),
        ...     action_keys=torch.arange(4)[None], batch_size=[1])
        >>> shaper(td)["exploit_action"]
        tensor([0])
    """

    def __init__(self, options: ShapingOptions) -> None:
        super().__init__()
        self.options = options
        self.in_keys = ["action_value", "log_legibility", "legibility_known", "known_goals", "action_keys"]
        self.out_keys = ["exploit_score", "exploit_action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action_value = tensordict.get("action_value")
        inputs = LegibilityInputs(
            next_cells=None,
            feedback_known=None,
            log_legibility=tensordict.get("log_legibility").to(action_value.dtype),
            legibility_known=tensordict.get("legibility_known"),
        )
        num_known = tensordict.get("known_goals").sum(dim=-1)
        prior = log_uniform_prior(num_known, action_value.dtype)
        score = exploit_scores(action_value, inputs, num_known, prior, self.options)
        tensordict.set("exploit_score", score)
        tensordict.set("exploit_action", tie_break_argmax(score, tensordict.get("action_keys")))
        return tensordict


class LeastLegibleExplorer(TensorDictModuleBase):
    """The modified algorithm's exploration: untried actions, then unknown
    distances, then the least legible action (ties at random)."""

    def __init__(self) -> None:
        super().__init__()
        self.in_keys = ["feedback_known", "log_legibility", "legibility_known", "target_goal", "action_keys"]
        self.out_keys = ["explore_score", "explore_action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        inputs = LegibilityInputs(
            next_cells=None,
            feedback_known=tensordict.get("feedback_known"),
            log_legibility=tensordict.get("log_legibility"),
            legibility_known=tensordict.get("legibility_known"),
        )
        score = explore_scores(inputs, tensordict.get("target_goal") >= 0)
        tensordict.set("explore_score", score)
        tensordict.set("explore_action", tie_break_argmax(score, tensordict.get("action_keys")))
        return tensordict


class GreedyExploit(TensorDictModuleBase):
    """The original algorithm's exploitation: ``argmax action_value``, random ties."""

    def __init__(self) -> None:
        super().__init__()
        self.in_keys = ["action_value", "action_keys"]
        self.out_keys = ["exploit_action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tie_break_argmax(tensordict.get("action_value"), tensordict.get("action_keys"))
        tensordict.set("exploit_action", action)
        return tensordict


class UniformExplorer(TensorDictModuleBase):
    """The original algorithm's exploration: a uniformly random action."""

    def __init__(self) -> None:
        super().__init__()
        self.in_keys = ["action_keys"]
        self.out_keys = ["explore_action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        keys = tensordict.get("action_keys")
        tensordict.set("explore_action", tie_break_argmax(torch.zeros_like(keys, dtype=torch.float32), keys))
        return tensordict


class EpsilonGreedyChoice(TensorDictModuleBase):
    """``action = explore_action if explore else exploit_action``."""

    def __init__(self) -> None:
        super().__init__()
        self.in_keys = ["explore", "explore_action", "exploit_action"]
        self.out_keys = ["action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = torch.where(
            tensordict.get("explore"), tensordict.get("explore_action"), tensordict.get("exploit_action")
        )
        tensordict.set("action", action)
        return tensordict


def learner_policy(learner, q_module: TensorDictModuleBase | None = None) -> TensorDictSequential:
    """The policy of ``learner`` as a ``TensorDictSequential``.

    Args:
        learner: an ``OriginalQLearner`` or ``LegibleQLearner``.
        q_module: a module writing ``action_value`` to use instead of the
            learner's :class:`QTable` (e.g. a Q-network).
    """
    q_module = q_module if q_module is not None else QTable(learner)
    if learner.modified:
        parts = [
            EpisodeContext(learner),
            q_module,
            LegibilityFeatures(learner),
            LegibilityShaper(learner.options),
            LeastLegibleExplorer(),
            EpsilonGreedyChoice(),
        ]
    else:
        parts = [EpisodeContext(learner), q_module, GreedyExploit(), UniformExplorer(), EpsilonGreedyChoice()]
    return TensorDictSequential(*parts)


class LearningUpdate(Transform):
    """An env transform that applies the learner's updates on every step.

    On ``env.step`` it reads the transition (``observation``, ``action`` and
    the next ``observation`` and ``goal_id``) and calls the learner's
    ``observe``: the Q-tables, feedback and optimal-steps tables, and the
    episode counters. Runs that have finished their episodes are frozen.
    """

    def __init__(self, learner) -> None:
        super().__init__(in_keys=[], out_keys=[])
        self.learner = learner

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        self.learner.observe(
            tensordict.get("action").long(), next_tensordict.get("observation"), next_tensordict.get("goal_id")
        )
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return tensordict_reset
