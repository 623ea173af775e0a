"""The one step rule: the fast loop's choice (step_rule.choose_action) is the policy
modules' choice, piece for piece, on the same tables, context and draws."""

from __future__ import annotations

import pytest
import torch

from support_agents import ALGORITHMS, agent_env
from legiq_torch import OnlineUpdate
from legiq_torch.core.step_rule import EpisodeContext, choose_action


@pytest.mark.parametrize("algorithm, options", [
    ("original", {}),
    ("modified", {}),
    ("modified", {"exploit_score": "policy", "legibility_weight": 0.3, "q_temperature": 0.5}),
    ("modified", {"explore_rule": "uniform", "legibility_weight": 3.0}),
])
def test_choose_action_equals_the_policy_modules_on_the_same_inputs(algorithm, options):
    # Learn a while online so that the tables hold goals, distances and Q; then take one
    # tensordict mid-run and compare the composed rule with the module chain.
    env, agent = agent_env(algorithm, runs=6, episodes=40, **options)
    env = env.append_transform(OnlineUpdate(agent))
    rollout = env.rollout(150, agent.policy(), break_when_any_done=False)
    td = env.step_mdp(rollout[:, -1])
    k = int(agent.decision_step)
    out = agent.policy()(td.clone())
    context = EpisodeContext(td["target_goal"], td["known_goals"], td["start_cell"])
    context, decision = choose_action(agent.step_params(), agent.tables(), context, td["observation"],
                                      td["step_count"].squeeze(-1), agent.draws(k))
    assert torch.equal(decision.action, out["action"])
    assert torch.equal(decision.explore, out["explore"])
    assert torch.equal(context.target, out["target_goal"])
    assert torch.equal(context.known, out["known_goals"])
    assert agent.known.all(dim=1).any() and int(agent.clock[0]) == 150  # learned; the shaped branch was live
