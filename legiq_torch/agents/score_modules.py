"""The policy's scoring modules: pure TorchRL modules of explicit keys, which know nothing
of where ``action_value`` came from and read no agent.

* :class:`LegibilityShaper` (modified algorithm): the exploit score, greedy or sampled;
* :class:`LeastLegibleExplorer` (modified): the explore score of option ``explore_rule``;
* :class:`GreedyExploit` and :class:`UniformExplorer` (original): ``Q`` itself, and equal scores;
* :class:`ExploreOrExploit`: the ``action``.

Each calls one function of :mod:`legiq_torch.core.scores`, so any module writing
``action_value`` ``[*, A]`` (a Q-network) can feed them; the policy that composes them
with the modules reading the agent's tables is :mod:`legiq_torch.agents.policy_modules`'.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, exploration_type

from legiq_torch.core.options import option_names
from legiq_torch.core.scores import (
    LegibilityInputs,
    ShapingOptions,
    exploit_scores,
    explore_or_exploit,
    explore_scores,
    log_uniform_prior,
    uniform_explore_scores,
)
from legiq_torch.agents.checks import finite, require
from legiq_torch.agents.run_keys import set_runs


class _HoldsOptions(TensorDictModuleBase):
    """A module that holds the shaping options ``names`` of ``options``: per-run ``[R]``
    tensors as buffers (so they move with the module), one value as it is."""

    def __init__(self, options: ShapingOptions, names: tuple[str, ...]) -> None:
        super().__init__()
        self._names, self._scalars = names, {}
        for name in names:
            value = getattr(options, name)
            if isinstance(value, torch.Tensor):
                self.register_buffer(name, value, persistent=False)
            else:
                self._scalars[name] = value

    @property
    def options(self) -> ShapingOptions:
        """The options it holds (the others at their defaults)."""
        return ShapingOptions(**{n: self._scalars[n] if n in self._scalars else getattr(self, n) for n in self._names})


# The shaping options the exploit score reads: the registry's "exploit" role (the "legibility"
# ones, normalize and legibility_score, act in LegibilityFeatures; the "explore" one in the explorer).
_SHAPER_OPTIONS = option_names("exploit")
_EXPLORER_OPTIONS = option_names("explore")


class LegibilityShaper(_HoldsOptions):
    """Legibility policy shaping of the exploit choice (docs/algorithms.md section 3).

    Reads ``action_value`` ``[*, A]`` from any source (a Q-table, a network)
    and writes ``exploit_score`` ``[*, A]``, :func:`~legiq_torch.core.scores.exploit_scores`:
    with ``exploit_score="paper"`` ``log(L * squash(Q))`` (Algorithm 1), or the prior
    where legibility is unknown; with ``"policy"`` ``log pi_leg = log_softmax(Q / tau) +
    beta * log L``; plain ``Q`` below ``min_goals`` known goals, and zeros (a uniform
    choice) while none is known. A NaN or infinite ``action_value``, or
    ``log_legibility`` where ``legibility_known``, raises.

    Args:
        options: the :class:`~legiq_torch.core.scores.ShapingOptions` (per-run ``[R]``
            tensors are held as buffers, so they move with the module).
        sample: act by sampling instead of greedily. Under ``ExplorationType.RANDOM``
            (TorchRL's default), in the runs whose score is shaped (``min_goals`` known
            goals), ``exploit_score`` is the shaped score plus Gumbel noise, so that its
            argmax (:class:`ExploreOrExploit`) is a draw of ``a ~ softmax_a(score)`` (the
            Gumbel-max trick); the choice stays greedy otherwise (and in the learners' fast
            loop and the oracle, which always act greedily).
        seed: the seed of the sampling's ``torch.Generator``, whose state is the buffer
            ``sample_state`` (in the state dict: a checkpoint resumes the draws).

    Examples:
        >>> from tensordict import TensorDict
        >>> shaper = LegibilityShaper(ShapingOptions())
        >>> td = TensorDict(action_value=torch.zeros(1, 4), log_legibility=torch.tensor([[-1.0, -2.0, -3.0, -4.0]]),
        ...     legibility_known=torch.ones(1, 4, dtype=torch.bool), known_goals=torch.ones(1, 2, dtype=torch.bool),
        ...     batch_size=[1])
        >>> shaper(td)["exploit_score"]
        tensor([[-1.6931, -2.6931, -3.6931, -4.6931]])
        >>> LegibilityShaper(ShapingOptions(exploit_score="policy"))(td)["exploit_score"]
        tensor([[-2.3863, -3.3863, -4.3863, -5.3863]])
    """

    def __init__(self, options: ShapingOptions, sample: bool = False, seed: int = 0) -> None:
        super().__init__(options, _SHAPER_OPTIONS)
        self.sample = sample
        if sample:
            self.register_buffer("sample_state", torch.Generator().manual_seed(seed).get_state())
        self.in_keys = ["action_value", "log_legibility", "legibility_known", "known_goals"]
        self.out_keys = ["exploit_score"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action_value = tensordict.get("action_value")
        num_actions = action_value.shape[-1]
        action_value = action_value.reshape(-1, num_actions)
        inputs = LegibilityInputs(
            next_cells=None,
            feedback_known=None,
            log_legibility=tensordict.get("log_legibility").reshape(-1, num_actions).to(action_value.dtype),
            legibility_known=tensordict.get("legibility_known").reshape(-1, num_actions),
        )
        require([finite("action_value", action_value),
                  finite("log_legibility", inputs.log_legibility, where=inputs.legibility_known)])
        known = tensordict.get("known_goals")
        num_known = known.reshape(-1, known.shape[-1]).sum(dim=-1)
        prior = log_uniform_prior(num_known, action_value.dtype)
        options = self.options
        scores = exploit_scores(action_value, inputs, num_known, prior, options)
        if self.sample and exploration_type() in (ExplorationType.RANDOM, None):
            shaped = (num_known >= options.min_goals)[:, None]  # [R, 1] the runs whose score is shaped
            scores = scores + torch.where(shaped, self._gumbel_noise(scores), 0.0)
        set_runs(tensordict, "exploit_score", scores)
        return tensordict

    def _gumbel_noise(self, scores: torch.Tensor) -> torch.Tensor:
        """``[R, A]`` standard Gumbel draws ``-log(-log U)`` from the module's generator (on the
        CPU, then on ``scores``' device and dtype), advancing ``sample_state``."""
        generator = torch.Generator().set_state(self.sample_state.cpu())
        uniform = torch.rand(scores.shape, generator=generator, dtype=torch.float64)
        self.sample_state.copy_(generator.get_state())
        return (-torch.log(-torch.log(uniform))).to(scores)


class LeastLegibleExplorer(_HoldsOptions):
    """The modified algorithm's exploration scores, :func:`~legiq_torch.core.scores.explore_scores`
    with the options' ``explore_rule``: ``"least_legible"`` untried actions first, then unknown
    distances, then the least legible action (ties at random); ``"uniform"`` every action alike
    (the original algorithm's explore step).

    Args:
        options: the :class:`~legiq_torch.core.scores.ShapingOptions` whose ``explore_rule``
            it follows (a per-run ``[R]`` tensor is a buffer); the default explores the least legible.
    """

    def __init__(self, options: ShapingOptions | None = None) -> None:
        super().__init__(options or ShapingOptions(), _EXPLORER_OPTIONS)
        self.in_keys = ["feedback_known", "log_legibility", "legibility_known", "target_goal"]
        self.out_keys = ["explore_score"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        feedback_known = tensordict.get("feedback_known")
        num_actions = feedback_known.shape[-1]
        inputs = LegibilityInputs(
            next_cells=None,
            feedback_known=feedback_known.reshape(-1, num_actions),
            log_legibility=tensordict.get("log_legibility").reshape(-1, num_actions),
            legibility_known=tensordict.get("legibility_known").reshape(-1, num_actions),
        )
        has_target = tensordict.get("target_goal").reshape(-1) >= 0
        set_runs(tensordict, "explore_score", explore_scores(inputs, has_target, self.options.explore_rule))
        return tensordict


class GreedyExploit(TensorDictModuleBase):
    """The original algorithm's exploit scores: ``action_value`` itself (greedy, random ties;
    a NaN or infinite value raises)."""

    def __init__(self) -> None:
        super().__init__()
        self.in_keys = ["action_value"]
        self.out_keys = ["exploit_score"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action_value = tensordict.get("action_value")
        require([finite("action_value", action_value)])
        tensordict.set("exploit_score", action_value)
        return tensordict


class UniformExplorer(TensorDictModuleBase):
    """The original algorithm's explore scores: all equal (a uniformly random action)."""

    def __init__(self) -> None:
        super().__init__()
        self.in_keys = ["action_value"]
        self.out_keys = ["explore_score"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict.set("explore_score", uniform_explore_scores(tensordict.get("action_value")))
        return tensordict


class ExploreOrExploit(TensorDictModuleBase):
    """``action``: the best ``explore_score`` where ``explore``, else the best
    ``exploit_score``, ties to the largest of ``action_keys``."""

    def __init__(self) -> None:
        super().__init__()
        self.in_keys = ["explore", "explore_score", "exploit_score", "action_keys"]
        self.out_keys = ["action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        score = tensordict.get("exploit_score")
        num_actions = score.shape[-1]
        action = explore_or_exploit(
            tensordict.get("explore").reshape(-1),
            tensordict.get("explore_score").reshape(-1, num_actions),
            score.reshape(-1, num_actions),
            tensordict.get("action_keys").reshape(-1, num_actions),
        )
        set_runs(tensordict, "action", action)
        return tensordict
