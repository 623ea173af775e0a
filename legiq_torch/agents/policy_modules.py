"""The agents' policy as TorchRL modules, one piece of the step rule each.

The policy is a ``TensorDictSequential`` of small modules with explicit keys,
in the order of :func:`legiq_torch.core.step_rule.choose_action`, each calling one
function of the step rule:

* :class:`EpisodeContextModule`: the episode's target goal and known goals at
  its first step, the explore draw and the tie-break keys;
* :class:`QTable`: ``action_value`` ``Q[target_goal, observation, :]``;
* :class:`LegibilityFeatures`: each action's known next cell and its legibility;
* :class:`~legiq_torch.agents.score_modules.LegibilityShaper` and
  :class:`~legiq_torch.agents.score_modules.LeastLegibleExplorer` (modified), or
  :class:`~legiq_torch.agents.score_modules.GreedyExploit` and
  :class:`~legiq_torch.agents.score_modules.UniformExplorer` (original): the exploit
  and explore scores;
* :class:`~legiq_torch.agents.score_modules.ExploreOrExploit`: the ``action``.

The first three (this module's) read the agent's tables; the scoring modules
(:mod:`legiq_torch.agents.score_modules`, importable from here too) are pure: they
know nothing of where ``action_value`` came from, so any module writing
``action_value`` ``[*, A]`` (a Q-network) can replace :class:`QTable`. The
shaper acts greedily, or by sampling where it is built with ``sample=True``
(passed to :func:`make_policy` as ``shaper``). The modules that read the agent's
tables hold it without registering it; the policy registers it once as
``policy.agent``, so ``policy.state_dict()`` and ``policy.to(device)`` cover
the tables. No module changes a table.

**Exploration type.** Under ``ExplorationType.RANDOM`` (TorchRL's default) the
policy draws from the agent's decision streams and advances their counter
``agent.decision_step``; under ``DETERMINISTIC``, ``MODE`` or ``MEAN`` it never
explores and draws nothing: ties go to the lowest action index and a new
episode targets the lowest-index known goal.

Inputs with any batch shape whose number of elements is the agent's number of
runs are accepted (``[B]``, or ``[workers, B]`` from a batched env;
:mod:`legiq_torch.agents.run_keys`).

Examples:
    >>> from legiq_torch import LegibleAgent, GridWorldEnv, paper_config, paper_task
    >>> env = GridWorldEnv(paper_task("classic", 3), batch_size=4, max_steps=25)
    >>> agent = LegibleAgent.from_env(env, paper_config("modified", 3))
    >>> env = env.append_transform(agent.env_transforms())
    >>> rollout = env.rollout(10, agent.policy(), break_when_any_done=False)
    >>> sorted(k for k in ("action_value", "exploit_score", "explore") if k in rollout.keys())
    ['action_value', 'exploit_score', 'explore']
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.data import Composite, Unbounded
from torchrl.envs.utils import ExplorationType, exploration_type, set_exploration_type

from legiq_torch.core.scores import LegibilityInputs, legibility_inputs, q_values
from legiq_torch.core.step_rule import EpisodeContext, active_runs, begin_step, exploring
from legiq_torch.agents.checks import cells_in_grid, require, same_task
from legiq_torch.agents.run_keys import flat_runs, set_runs
from legiq_torch.agents.score_modules import (
    ExploreOrExploit,
    GreedyExploit,
    LeastLegibleExplorer,
    LegibilityShaper,
    UniformExplorer,
)


class _ReadsAgent(TensorDictModuleBase):
    """A module that reads an agent's tables; the agent is held, not registered."""

    def __init__(self, agent, in_keys: list, out_keys: list) -> None:
        super().__init__()
        object.__setattr__(self, "agent", agent)  # registered once, by the policy
        self.in_keys, self.out_keys = in_keys, out_keys


class EpisodeContextModule(_ReadsAgent):
    """The step's context: at a run's first step (``step_count == 0``) its
    ``target_goal`` and ``known_goals``; the ``explore`` flag and the
    ``action_keys`` (tie-break keys) of the step's random decisions; and
    ``schedule_done``, the runs that had completed their episode schedule.

    A run past its schedule still starts each episode with a target among the
    known goals, as during learning (the fast loop's frozen runs never act, so
    this is the TorchRL path's rule alone; see
    :class:`~legiq_torch.agents.tabular_agent.TabularAgent`). It checks each step's
    cells against the agent's grid and the env's ``task_signature`` against the
    agent's (one fused check, :mod:`legiq_torch.agents.checks`).

    Args:
        agent: the agent.
        target: every new episode targets this goal where it is known (an evaluation of
            one goal); ``None``: drawn among the known goals (the lowest-index one when
            deterministic).
    """

    def __init__(self, agent, target: int | None = None) -> None:
        signature = ["task_signature"] if agent.task_signature is not None else []
        super().__init__(
            agent,
            ["observation", "step_count", "target_goal", "known_goals", "start_cell", *signature],
            ["target_goal", "known_goals", "explore", "action_keys", "schedule_done"],
        )
        if target is not None and (isinstance(target, bool) or not isinstance(target, int)
                                   or not 0 <= target < agent.num_goals):
            raise ValueError(f"target: expected a goal index in 0..{agent.num_goals - 1} or None, got {target!r}")
        self.target = target

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        agent = self.agent
        runs, goals = agent.runs, agent.num_goals
        params, tables = agent.step_params(), agent.tables()
        cell = flat_runs(tensordict, "observation", runs)
        checks = [cells_in_grid("observation", cell, agent.num_states)]
        if agent.task_signature is not None:
            signature = flat_runs(tensordict, "task_signature", runs)
            checks.append(same_task(signature, agent.task_signature, agent.num_states, goals))
        require(checks)
        if exploration_type() in (ExplorationType.RANDOM, None):
            draws = agent.draws(int(agent.decision_step))
            agent.decision_step += 1
            explore = exploring(params, tables, draws.explore_uniform)
        else:
            draws = agent.deterministic_draws()
            explore = torch.zeros(runs, dtype=torch.bool, device=agent.q.device)
        goal_keys = draws.goal_keys
        if self.target is not None:  # the target's key above every drawn one
            goal_keys = goal_keys.masked_fill(params.index.goal_range == self.target, torch.iinfo(torch.int64).max)
        context = EpisodeContext(
            flat_runs(tensordict, "target_goal", runs),
            flat_runs(tensordict, "known_goals", runs, goals),
            flat_runs(tensordict, "start_cell", runs),
        )
        step = flat_runs(tensordict, "step_count", runs)
        learning = active_runs(params, tables)
        # Every run, finished ones included, starts its episodes as during learning.
        context = begin_step(params, tables, context, cell, step, goal_keys, torch.ones_like(learning))
        set_runs(tensordict, "target_goal", context.target)
        set_runs(tensordict, "known_goals", context.known)
        set_runs(tensordict, "explore", explore)
        set_runs(tensordict, "action_keys", draws.action_keys)
        set_runs(tensordict, "schedule_done", ~learning)
        return tensordict


class QTable(_ReadsAgent):
    """``action_value`` ``[*, A]``: the agent's ``Q[target_goal, observation, :]``."""

    def __init__(self, agent) -> None:
        super().__init__(agent, ["observation", "target_goal"], ["action_value"])

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        agent = self.agent
        cell, target = flat_runs(tensordict, "observation", agent.runs), flat_runs(tensordict, "target_goal", agent.runs)
        set_runs(tensordict, "action_value", q_values(agent.q, cell, target, agent.step_params().index))
        return tensordict


class LegibilityFeatures(_ReadsAgent):
    """Each action's known next cell and its legibility, from the agent's F and D tables."""

    def __init__(self, agent) -> None:
        super().__init__(
            agent,
            ["observation", "step_count", "target_goal", "known_goals", "start_cell"],
            list(LegibilityInputs._fields),
        )

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        agent = self.agent
        runs, params = agent.runs, agent.step_params()
        known = flat_runs(tensordict, "known_goals", runs, agent.num_goals)
        inputs = legibility_inputs(
            agent.feedback,
            agent.distances,
            known,
            flat_runs(tensordict, "target_goal", runs),
            flat_runs(tensordict, "observation", runs),
            flat_runs(tensordict, "step_count", runs),
            flat_runs(tensordict, "start_cell", runs),
            params.log_prior.index_select(0, known.sum(dim=-1)),
            params.options.normalize,
            params.index,
            params.options.legibility_score,
        )
        for key, value in zip(self.out_keys, inputs):
            set_runs(tensordict, key, value)
        return tensordict


class AgentPolicy(TensorDictSequential):
    """A ``TensorDictSequential`` of policy modules with the agent registered
    once as ``agent`` (its tables are the policy's buffers).

    Its :attr:`spec` describes every output, those of a replaced ``q_module``
    or ``network`` included, so a TorchRL collector learns the output keys from
    it instead of calling the policy once on a dummy input (which would advance
    the decision streams).
    """

    def __init__(self, agent, *modules: TensorDictModuleBase) -> None:
        super().__init__(*modules)
        self.agent = agent

    @property
    def spec(self) -> Composite | None:
        """The specs of the policy's outputs, found by running it once, drawing
        nothing, on zeros shaped as the env's: the env the agent's transforms
        are in (:meth:`~legiq_torch.agents.tabular_agent.TabularAgent.attached_env`),
        so a module reading any of its keys (``cell_features``, ...) runs; else
        the keys the agent knows. ``None`` where a module needs a key neither has."""
        agent = self.agent
        shape, device = agent.batch_shape, agent.q.device
        long = dict(dtype=torch.int64, device=device)
        env = agent.attached_env()
        if env is not None and env.batch_size == shape:
            probe = env.fake_tensordict().exclude("next").to(device)
        else:
            probe = TensorDict(
                observation=torch.zeros(shape, **long),
                step_count=torch.zeros(*shape, 1, **long),
                target_goal=torch.full(shape, -1, **long),
                known_goals=torch.zeros(*shape, agent.num_goals, dtype=torch.bool, device=device),
                start_cell=torch.zeros(shape, **long),
                batch_size=shape,
                device=device,
            )
        if agent.task_signature is not None:
            probe.set("task_signature", agent.task_signature.reshape(shape))
        try:
            with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():  # draws nothing
                out = self(probe)
        except KeyError:
            return None
        return Composite(
            {key: Unbounded(shape=value.shape, dtype=value.dtype, device=device)
             for key, value in out.items() if key in self.out_keys},
            shape=shape,
            device=device,
        )


def make_policy(
    agent,
    q_module: TensorDictModuleBase | None = None,
    features: TensorDictModuleBase | None = None,
    network: TensorDictModuleBase | None = None,
    target: int | None = None,
    shaper: TensorDictModuleBase | None = None,
) -> AgentPolicy:
    """The policy of ``agent`` (an ``OriginalAgent`` or ``LegibleAgent``).

    Args:
        agent: the agent whose tables the policy reads.
        q_module: a module writing ``action_value`` to use instead of the
            agent's :class:`QTable` (e.g. a Q-network).
        features: a module writing the :class:`LegibilityFeatures` keys to use
            instead of it (modified agent), e.g. distances from a network.
        network: a module run first, before the episode context (so it may
            read only the env's keys), e.g. the goal heads of a Q-network that
            ``q_module`` reads. Its parameters are then the policy's
            ``module.0``, where TorchRL's weight sync looks for a value
            network laid out as ``TensorDictSequential(network)``.
        target: every new episode targets this goal where it is known (see
            :class:`EpisodeContextModule`), e.g. to evaluate the path to each goal.
        shaper: a module writing ``exploit_score`` to use instead of the agent's
            :class:`LegibilityShaper` (modified agent), e.g. one that acts by sampling
            (``LegibilityShaper(agent.options, sample=True)``).
    """
    q_module = q_module if q_module is not None else QTable(agent)
    if agent.modified:
        features = features if features is not None else LegibilityFeatures(agent)
        shaper = shaper if shaper is not None else LegibilityShaper(agent.options)
        scoring = [features, shaper, LeastLegibleExplorer(agent.options)]
    else:
        scoring = [GreedyExploit(), UniformExplorer()]
    first = [network] if network is not None else []
    return AgentPolicy(agent, *first, EpisodeContextModule(agent, target), q_module, *scoring, ExploreOrExploit())
