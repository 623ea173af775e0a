"""The network must matter: legible DQN's shaped policy with its trained, a random and a zero network.

Legible DQN's exploit choice is the shaper's argmax over the network's ``Q`` and the legibility
read from the agent's tables (:class:`~legiq_torch.agents.policy_modules.LegibilityShaper`).
If the tables decide alone, swapping the network changes nothing. :func:`network_ablation` keeps
the trained agent's policy modules and tables and swaps only the network, three ways (the
*arms*, :data:`ARMS`):

* ``"trained"``: the trained goal-conditioned network;
* ``"random"``: a freshly initialised one of the same architecture, member ``m`` (seed ``s_m``)
  under ``torch.manual_seed(random_seed + s_m)`` (default :data:`RANDOM_NETWORK_SEED`, apart from
  the training's initialisations, the seed itself);
* ``"zero"``: every weight and bias 0, so ``Q = 0`` everywhere.

**The probe set** (:func:`probe_states`) is fixed by the training's records: every distinct
``(run, step, cell, target)`` of the steps taken in the last 20% of the scheduled episodes
(episode ``>= E * 4 // 5``, the last slice of :mod:`legiq_torch.results.metrics`) with every goal
known and a target set, sorted in that order. Its start cell is the task's start and its known
goals all of them, so a probe is a whole state of the policy. Each probe's decision is the policy's
action under ``ExplorationType.DETERMINISTIC`` with ``torch.no_grad()``: the exploit choice, ties to
the lowest action index (fixed keys, :meth:`~legiq_torch.agents.tabular_agent.TabularAgent.deterministic_draws`),
the policy built with ``target`` the probe's (:func:`probe_decisions`).

**Measures** over the probes ``P``, ``a_n(p)`` arm ``n``'s action and ``B(p)`` the best set of the
zero network's exploit scores (the actions that the legibility term alone ranks first, as ``Q = 0``
adds the same to every action):

* ``disagreement``: ``d(n) = (1 / |P|) * sum_{p in P} 1[a_n(p) != a_trained(p)]`` for the random and
  the zero arm;
* ``legibility_ties``: ``(1 / |P|) * sum_p 1[|B(p)| > 1]``, the probes where the legibility term
  leaves the choice to the network;
* ``overrides``: ``(1 / |P|) * sum_p 1[a_trained(p) not in B(p)]``, the probes where the trained
  network overrode the legibility term. ``d(zero)`` counts these and the ties the network breaks
  otherwise than the keys: ``d(zero) <= legibility_ties + overrides``.

**Greedy evaluation** of each arm: one deterministic episode per run and known goal from the
task's start, scored by the observer
(:func:`~legiq_torch.deep.greedy_evaluation.greedy_evaluation`): reward and observer legibility.

**What it found** (classic 5 and 9, 3 to 10 seeds, the paper's episodes, ``beta = tau = 1``): with
the default, un-normalised legibility the network never overrides the legibility term, under either
``exploit_score`` (0 of 73 to 860 probes): ``log L(x, E) = D[E, S'] - D[E, x] - (t + 1) + log P(E)``
orders the moves as ``-D[E, x]``, the order the target head's Q learns, so the network only breaks
ties (0.44 to 0.67 of the probes; ``d(zero)`` 0.22 to 0.38). With ``normalize`` (the Dragan
posterior over the known goals) it does override (classic 5, 10 seeds: 0.23 of the probes under
``"policy"``, 0.13 under ``"paper"``), and the random and zero networks then mostly fail to reach
the target greedily (reward 0 to 2.5 against 8.5 to 10).

Examples:
    >>> zero_scores = torch.tensor([[-1.0, -1.0, -2.0, -2.0], [-1.0, -2.0, -2.0, -2.0]])  # probe 0: a tie
    >>> decisions = {"trained": (torch.tensor([1, 3]), None), "random": (torch.tensor([1, 0]), None),
    ...              "zero": (zero_scores.argmax(dim=1), zero_scores)}  # argmax: ties to the lowest index
    >>> disagreements(decisions)
    {'disagreement': {'random': 0.5, 'zero': 1.0}, 'legibility_ties': 0.5, 'overrides': 0.5}
"""

from __future__ import annotations

import copy

import numpy as np
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

from legiq_torch.agents.score_modules import LegibilityShaper
from legiq_torch.deep.greedy_evaluation import evaluation_summary, greedy_evaluation
from legiq_torch.deep.network_distances import NetworkLegibilityFeatures
from legiq_torch.deep.networks import GoalHeadsMLP, SeedBatchedLinear, goal_heads, target_goal_value
from legiq_torch.core.tasks import NUM_ACTIONS
from legiq_torch.envs.transforms import CellFeatures

ARMS = ("trained", "random", "zero")
RANDOM_NETWORK_SEED = 1 << 22  # the random arm's networks: seed s's under torch.manual_seed(this + s)
LATE_SLICE = 5  # the probes come from the last 1 / LATE_SLICE of the scheduled episodes


def trained_network(agent) -> GoalHeadsMLP:
    """The goal-conditioned network of a shaped DQN agent (the module its policy runs first)."""
    modules = list(agent.policy.module)
    if not any(isinstance(m, LegibilityShaper) for m in modules):
        raise ValueError(f"agent: expected a shaped agent (legible DQN), got {agent.name!r}")
    network = getattr(modules[0], "module", None)
    if not isinstance(network, GoalHeadsMLP):
        raise ValueError(f"agent: expected its policy to run a GoalHeadsMLP first, got {type(network).__name__}")
    return network


def ablation_networks(network: GoalHeadsMLP, seeds, random_seed: int = RANDOM_NETWORK_SEED) -> dict[str, nn.Module]:
    """The networks of :data:`ARMS`: ``network`` itself, a random one of its architecture (seed
    ``s``'s member under ``torch.manual_seed(random_seed + s)``) and a copy with every parameter 0."""
    linear = [layer for layer in network.body.layers if isinstance(layer, SeedBatchedLinear)]
    hidden = tuple(layer.weight.shape[-1] for layer in linear[:-1])  # weight [S, in, out]
    random = GoalHeadsMLP(linear[0].weight.shape[1], network.num_goals, network.num_actions, hidden,
                          seeds=[random_seed + int(s) for s in seeds])
    zero = copy.deepcopy(network)
    with torch.no_grad():
        for parameter in zero.parameters():
            parameter.zero_()
    return {"trained": network, "random": random, "zero": zero}


def shaped_policy(agent, network: nn.Module, target: int | None = None):
    """The agent's policy (its tabular agent's modules and tables, its own shaper) over ``network``
    instead of its own network; legibility distances from ``network`` where the agent's came from its
    network; each new episode's target ``target`` where known."""
    trained_network(agent)  # checks that the agent is shaped, its network first
    tabular, heads = agent.tabular, goal_heads(network, agent.policy.module[0].in_keys[0])
    own = next((m for m in agent.policy.module if isinstance(m, NetworkLegibilityFeatures)), None)
    features = None if own is None else NetworkLegibilityFeatures(tabular, heads, own.features, own.gamma,
                                                                  own.max_distance)
    shaper = next(m for m in agent.policy.module if isinstance(m, LegibilityShaper))  # the agent's own
    return tabular.policy(q_module=target_goal_value(), network=heads, features=features, target=target,
                          shaper=shaper)


def probe_states(records: TensorDict, episodes: int, num_goals: int) -> dict[str, torch.Tensor]:
    """The probe set (module docstring): ``[P]`` int64 ``run``, ``step``, ``cell``, ``target``."""
    taken = records["active"] & (records["episode"] >= episodes * (LATE_SLICE - 1) // LATE_SLICE)
    taken &= (records["known_goals"] == num_goals) & (records["target_goal"] >= 0)
    columns = [records[key][taken].long() for key in ("run", "step", "cell", "target_goal")]
    unique = torch.unique(torch.stack(columns, dim=1), dim=0)  # [P, 4], sorted lexicographically
    return dict(zip(("run", "step", "cell", "target"), unique.unbind(1)))


def _cell_features(agent) -> CellFeatures:
    return next(t for t in agent.env.transform if isinstance(t, CellFeatures))


def probe_decisions(agent, network: nn.Module, probes: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
    """``[P]`` the deterministic action and ``[P, A]`` the exploit scores of the shaped policy over
    ``network`` at each probe.

    The policy acts on every run at once, so the probes go in rounds: round ``k`` holds each run's
    ``k``-th probe of target ``g`` (the other runs wait at their start, their outputs unread)."""
    tabular, params = agent.tabular, agent.env.base_env.params
    features, runs = _cell_features(agent), tabular.runs
    actions = torch.full_like(probes["run"], -1)
    scores = torch.full((len(actions), NUM_ACTIONS), torch.nan, dtype=tabular.q.dtype)
    for goal in probes["target"].unique().tolist():
        policy = shaped_policy(agent, network, target=goal)
        mine = (probes["target"] == goal).nonzero().squeeze(1)  # sorted by run
        run = probes["run"][mine]
        rank = torch.arange(len(mine)) - torch.searchsorted(run, run)  # the probe's place among its run's
        for k in range(int(rank.max()) + 1):
            chosen = mine[rank == k]
            state = _probe_tensordict(tabular, params, features, probes, chosen, goal)
            with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
                out = policy(state)
            where = probes["run"][chosen]
            actions[chosen] = out.get("action").reshape(runs)[where]
            scores[chosen] = out.get("exploit_score").reshape(runs, -1)[where].to(scores.dtype)
    return actions, scores


def _probe_tensordict(tabular, params, features: CellFeatures, probes, chosen: torch.Tensor, goal: int) -> TensorDict:
    """``[R]`` the policy's input: the ``chosen`` probes at their runs, the other runs at their start."""
    cell, step = params.start.clone(), torch.zeros(tabular.runs, dtype=torch.int64)
    target = torch.full_like(step, goal)
    where = probes["run"][chosen]
    cell[where], step[where] = probes["cell"][chosen], probes["step"][chosen]
    state = TensorDict(observation=cell, step_count=step[:, None], target_goal=target, known_goals=tabular.known.clone(),
                       start_cell=params.start.clone(), task_id=params.task_id.clone(),
                       cell_features=features.encode(cell, params.task_id), batch_size=[tabular.runs])
    if tabular.task_signature is not None:
        state.set("task_signature", tabular.task_signature.clone())
    return state


def disagreements(decisions: dict[str, tuple[torch.Tensor, torch.Tensor]], where: torch.Tensor | None = None) -> dict:
    """Over the probes (``where`` ``[P]`` bool: a subset), from :func:`probe_decisions` of every arm:
    each arm's ``disagreement`` with the trained network, ``legibility_ties`` (the zero network's best
    set holds several actions: the network only breaks a tie) and ``overrides`` (the trained network's
    choice lies outside that set: it overrode the legibility term) (module docstring)."""
    trained, _ = decisions["trained"]
    where = torch.ones_like(trained, dtype=torch.bool) if where is None else where
    _, zero_score = decisions["zero"]
    best = zero_score == zero_score.amax(dim=1, keepdim=True)  # [P, A] the zero network's best set
    return {"disagreement": {arm: _share((decisions[arm][0] != trained)[where]) for arm in ARMS[1:]},
            "legibility_ties": _share((best.sum(dim=1) > 1)[where]),
            "overrides": _share(~best.gather(1, trained[:, None]).squeeze(1)[where])}


def network_ablation(training, random_seed: int = RANDOM_NETWORK_SEED) -> dict:
    """The ablation section of a legible DQN ``training`` (a :class:`~legiq_torch.deep.training.Training`):
    the probe set's size, each arm's disagreements with the trained network over it and each arm's greedy
    evaluation (module docstring), overall and per task, with the shaping options it ran."""
    agent = training.agent
    tabular, params = agent.tabular, agent.env.base_env.params
    networks = ablation_networks(trained_network(agent), agent.members, random_seed)
    probes = probe_states(training.records, tabular.config.episodes, tabular.num_goals)
    decisions = {arm: probe_decisions(agent, network, probes) for arm, network in networks.items()}
    evaluations = {}
    for arm, network in networks.items():
        policies = [(shaped_policy(agent, network, target=g), tabular.known[:, g]) for g in range(tabular.num_goals)]
        evaluations[arm] = greedy_evaluation(agent.env, policies)
    probe_task, run_task = params.task_id[probes["run"]], params.task_id.numpy()
    by_task = {task.name: {"probes": int((probe_task == t).sum()), **disagreements(decisions, probe_task == t),
                           "evaluation": {arm: evaluation_summary(evaluations[arm], np.flatnonzero(run_task == t))
                                          for arm in ARMS}}
               for t, task in enumerate(params.tasks)}
    return {"arms": list(ARMS), "random_seed": random_seed, "probes": len(probes["run"]),
            "shaping": tabular.config.shaping(), **disagreements(decisions),
            "evaluation": {arm: evaluation_summary(evaluations[arm]) for arm in ARMS}, "by_task": by_task}


def _share(flags: torch.Tensor) -> float:
    return float(flags.double().mean()) if flags.numel() else float("nan")
