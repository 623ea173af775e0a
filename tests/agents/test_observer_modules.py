"""The Q-observer's TorchRL modules: the tabular agent's goal Q rows, the posterior keys, and the
observer beside the agent's policy in a rollout (the network case is in tests/deep/test_networks.py)."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential

from support_agents import agent_env, config
from legiq_torch import GridWorldEnv, LegibleAgent, OriginalAgent, paper_task
from legiq_torch.agents.observer_modules import GoalQTable, QObserver
from legiq_torch.core.q_observer import goal_log_policy, path_log_posterior, step_log_posterior, taken_log_policy

F64 = torch.float64
E = math.e


def _classic5_agent(runs=2):
    """A ``LegibleAgent`` on classic 5 whose goal tables hold the Q rows of tests/core/test_q_observer.py at cell 2."""
    env = GridWorldEnv(paper_task("classic", 5), runs, max_steps=50)
    agent = LegibleAgent.from_env(env, config("modified", 5))
    agent.q[:, 0, 2] = torch.tensor([0.0, 1.0, 1.0, 0.0])
    agent.q[:, 1, 2] = torch.tensor([0.0, 1.0, 0.0, 1.0])
    return env, agent


def _observer_td(goal_q, known, target):
    return TensorDict(goal_action_value=goal_q, known_goals=known, target_goal=target, batch_size=target.shape)


def test_the_tabular_agents_goal_rows_give_the_hand_posterior_on_classic_5():
    _, agent = _classic5_agent()
    td = TensorDict(observation=torch.tensor([2, 7]), known_goals=torch.tensor([[True, True], [True, False]]),
                    target_goal=torch.tensor([1, 0]), batch_size=[2])
    out = TensorDictSequential(GoalQTable(agent), QObserver(tau_obs=0.5))(td)
    assert torch.equal(out["goal_action_value"][0], agent.q[0, :, 2])
    # Run 0 at cell 2, tau_obs = 1/2: P(goal 1 | 2, a) for up, down, left, right is 1/2, 1/2, 1/(e^2+1), e^2/(e^2+1).
    want = torch.tensor([0.5, 0.5, 1 / (E**2 + 1), E**2 / (E**2 + 1)], dtype=F64)
    torch.testing.assert_close(out["observer_target_log_posterior"][0].exp(), want, rtol=0.0, atol=1e-12)
    # Run 1 knows goal 0 alone: certain of it, whatever the action.
    assert out["observer_log_posterior"][1].exp().tolist() == [[1.0] * 4, [0.0] * 4]


def test_the_original_agents_single_table_is_refused():
    env = GridWorldEnv(paper_task("classic", 5), 2, max_steps=50)
    with pytest.raises(ValueError, match="one Q table per goal, got OriginalAgent with 1 table for 2 goals"):
        GoalQTable(OriginalAgent.from_env(env, config("original", 5)))


def test_the_observer_module_writes_the_core_functions_values_and_minus_infinity_without_a_target():
    goal_q = torch.randn(3, 2, 4, generator=torch.Generator().manual_seed(0), dtype=F64)
    known = torch.tensor([[True, True], [False, True], [False, False]])
    out = QObserver(tau_obs=0.7)(_observer_td(goal_q, known, torch.tensor([0, 1, -1])))
    log_policy = goal_log_policy(goal_q, 0.7)
    assert torch.equal(out["observer_goal_log_policy"], log_policy)
    assert torch.equal(out["observer_log_posterior"], step_log_posterior(log_policy, known))
    target = out["observer_target_log_posterior"]  # [B, A]
    assert torch.equal(target[0], out["observer_log_posterior"][0, 0])
    assert target[1].tolist() == [0.0] * 4  # the one known goal is certain
    assert bool(torch.isneginf(target[2]).all())  # no target (and no known goal): probability 0, not NaN


def test_the_observer_modules_keys_are_its_constructor_arguments():
    observer = QObserver(1.0, goal_action_value_key="q_rows", known_goals_key="seen", target_goal_key=None,
                         log_prior_key="prior", log_posterior_key="post", log_policy_key="pi")
    assert observer.in_keys == ["q_rows", "seen", "prior"] and observer.out_keys == ["pi", "post"]
    td = TensorDict(q_rows=torch.zeros(1, 2, 4), seen=torch.ones(1, 2, dtype=torch.bool),
                    prior=torch.tensor([[0.25, 0.75]]).log(), batch_size=[1])
    out = observer(td)
    assert set(out.keys()) == {"q_rows", "seen", "prior", "pi", "post"}
    torch.testing.assert_close(out["post"].exp()[0, :, 0], torch.tensor([0.25, 0.75]))  # equal rows: the prior


def test_the_observer_module_checks_its_temperature_and_its_q_values():
    with pytest.raises(ValueError, match="tau_obs: expected a finite number > 0, got 0"):
        QObserver(tau_obs=0)
    goal_q = torch.tensor([[[0.0, math.nan, 0.0, 0.0], [0.0] * 4]])
    with pytest.raises(ValueError, match=r"goal_action_value: expected finite values, got \[nan\]"):
        QObserver()(_observer_td(goal_q, torch.ones(1, 2, dtype=torch.bool), torch.tensor([0])))


def test_beside_the_agents_policy_the_observer_scores_every_step_and_the_rollouts_path():
    env, agent = agent_env("modified", runs=3, size=3, episodes=30)
    agent.update(env.rollout(120, agent.policy(), break_when_any_done=False))  # some learned Q
    watched = TensorDictSequential(agent.policy(), GoalQTable(agent), QObserver(tau_obs=0.5))
    rollout = env.rollout(12, watched, break_when_any_done=False)  # [B, T]
    cells = rollout["observation"]
    assert torch.equal(rollout["goal_action_value"], agent.q[torch.arange(3)[:, None], :, cells])  # [B, T, G, A]
    known = rollout["known_goals"]
    want = step_log_posterior(goal_log_policy(rollout["goal_action_value"], 0.5), known)
    assert torch.equal(rollout["observer_log_posterior"], want)
    # The path posterior of each run's episodes, time first: restarting at each episode's first step.
    taken = taken_log_policy(rollout["observer_goal_log_policy"], rollout["action"]).transpose(0, 1)  # [T, B, G]
    path = path_log_posterior(taken, known.transpose(0, 1), rollout["step_count"][..., 0].transpose(0, 1) == 0)
    path = path.transpose(0, 1)  # [B, T, G]
    step = rollout["observer_log_posterior"].gather(-1, rollout["action"][..., None, None].expand(-1, -1, 2, 1))
    step = step.squeeze(-1)  # [B, T, G] log P(g | s_t, a_t)
    first_steps = rollout["step_count"][..., 0] == 0
    assert bool(known.all()) and 0 < int(first_steps.sum()) < first_steps.numel()
    assert torch.equal(path[first_steps], step[first_steps])
    # Later steps update by Bayes' rule (both goals known, uniform prior): path_t ∝ path_{t-1} * step_t.
    later = ~first_steps[:, 1:]
    bayes = torch.log_softmax(path[:, :-1] + step[:, 1:], dim=-1)
    torch.testing.assert_close(path[:, 1:][later], bayes[later], rtol=0.0, atol=1e-12)
