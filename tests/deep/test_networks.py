"""Goal-conditioned Q-networks: heads per goal, the target goal's head, the policy with a network in it,
and the all-goals loss's TD target."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.envs.utils import ExplorationType, set_exploration_type

from support_agents import agent_env
from legiq_torch import CellFeatures, LegibleAgent
from legiq_torch.deep.losses import AllGoalsDQNLoss
from legiq_torch.deep.networks import GoalHeadsMLP, TargetGoalSelect, goal_q_module
from legiq_torch.core.scores import LegibilityInputs, ShapingOptions, exploit_scores


def test_goal_heads_shape_is_goals_by_actions():
    net = GoalHeadsMLP(num_features=7, num_goals=3, hidden=(5,))
    assert net(torch.zeros(2, 6, 7)).shape == (2, 6, 3, 4)


def test_goal_heads_rejects_zero_goals():
    with pytest.raises(ValueError, match="num_goals"):
        GoalHeadsMLP(num_features=7, num_goals=0)


def test_target_goal_select_takes_the_target_head_and_head_zero_without_target():
    values = torch.arange(2 * 2 * 4, dtype=torch.float32).view(2, 2, 4)  # run b, goal g: 8b + 4g + a
    chosen = TargetGoalSelect()(values, torch.tensor([-1, 1]))
    assert chosen.tolist() == [[0.0, 1.0, 2.0, 3.0], [12.0, 13.0, 14.0, 15.0]]


def test_network_in_the_policy_writes_both_value_keys():
    env, agent = agent_env("modified", runs=4, size=3)
    env = env.append_transform(CellFeatures(3, 1))
    q = goal_q_module(CellFeatures(3, 1).num_features, agent.num_goals, hidden=(8,))
    rollout = env.rollout(6, agent.policy(q_module=q), break_when_any_done=False)
    assert rollout["goal_action_value"].shape == (4, 6, 2, 4)
    assert rollout["action_value"].shape == (4, 6, 4)


class _Fixed(nn.Module):
    """Values ``[*, G=2, A=4]`` read from the first feature: ``q(s, g, a) = scale * f0 * (g + 1) * (a + 1)``."""

    def __init__(self) -> None:
        super().__init__()
        self.scale = nn.Parameter(torch.ones(()))

    def forward(self, features):
        base = features[..., :1, None] * self.scale  # [*, 1, 1]
        return base * torch.tensor([1.0, 2.0])[:, None] * torch.tensor([1.0, 2.0, 3.0, 4.0])


def test_all_goals_target_bootstraps_every_head_unless_terminated():
    heads = TensorDictModule(_Fixed(), in_keys=["cell_features"], out_keys=["goal_action_value"])
    loss = AllGoalsDQNLoss(heads, gamma=0.5, loss_function="l2")
    batch = TensorDict(
        cell_features=torch.tensor([[1.0], [1.0]]),
        action=torch.tensor([0, 0]),
        next=TensorDict(
            cell_features=torch.tensor([[4.0], [4.0]]),
            goal_reward=torch.tensor([[0.0, 0.0], [10.0, 0.0]]),
            terminated=torch.tensor([[False], [True]]),
            batch_size=[2],
        ),
        batch_size=[2],
    )
    # Row 0: y_g = 0 + 0.5 * max_a 4 (g + 1)(a + 1) = 0.5 * 16 (g + 1) = [8, 16]; Q(a=0) = [1, 2] -> errors [-7, -14].
    # Row 1 entered goal 0 (terminated): y = [10, 0], Q = [1, 2] -> errors [-9, 2].
    out = loss(batch)
    assert out["td_error"].tolist() == [[-7.0, -14.0], [-9.0, 2.0]]
    assert out["loss"].item() == pytest.approx((49 + 196 + 81 + 4) / 4)  # mean of (Q - y)^2


def test_double_dqn_takes_the_online_argmax_valued_by_the_target():
    heads = TensorDictModule(_Fixed(), in_keys=["cell_features"], out_keys=["goal_action_value"])
    loss = AllGoalsDQNLoss(heads, gamma=0.5, loss_function="l2", double_dqn=True)
    with torch.no_grad():
        loss.target_value_network_params["module", "scale"].fill_(-1.0)  # the target network's values flip sign
    batch = TensorDict(
        cell_features=torch.tensor([[1.0]]),
        action=torch.tensor([0]),
        next=TensorDict(cell_features=torch.tensor([[2.0]]), goal_reward=torch.zeros(1, 2),
                        terminated=torch.tensor([[False]]), batch_size=[1]),
        batch_size=[1],
    )
    # The online argmax at s' is a = 3; the target values it -2 (g + 1) 4, so y = 0.5 * [-8, -16] = [-4, -8]
    # and Q(s, a=0) = [1, 2] -> errors [5, 10]. (Plain DQN would take the target's own max, at a = 0:
    # y = 0.5 * [-2, -4] -> errors [2, 4].)
    assert loss(batch)["td_error"].tolist() == [[5.0, 10.0]]


def test_loss_rejects_unknown_loss_function():
    with pytest.raises(ValueError, match="loss_function"):
        AllGoalsDQNLoss(goal_q_module(3, 2, (4,))[0], gamma=0.9, loss_function="huber")


def _trained_tables(seed=5):
    """A modified agent on classic 3 after 300 steps of 4 runs (both goals known, most moves seen)."""
    env, agent = agent_env("modified", runs=4, size=3, seed=seed, episodes=50)
    for _ in range(3):
        agent.update(env.rollout(100, agent.policy(), break_when_any_done=False))
    return agent


def _probes(agent):
    """Every (cell, target goal) as a policy input of the agent's 4 runs, mid-episode with both goals known."""
    features = CellFeatures(3, 1)
    for cell in range(agent.num_states):
        for goal in range(agent.num_goals):
            observation = torch.full((agent.runs,), cell)
            yield TensorDict(
                observation=observation,
                step_count=torch.ones(agent.runs, 1, dtype=torch.int64),
                target_goal=torch.full((agent.runs,), goal),
                known_goals=torch.ones(agent.runs, agent.num_goals, dtype=torch.bool),
                start_cell=torch.full((agent.runs,), 1),  # classic 3 starts at cell 1
                cell_features=features.encode(observation, torch.zeros_like(observation)),
                task_signature=agent.task_signature.clone(),  # what the env writes: the policy checks it
                batch_size=[agent.runs],
            )


def _weighted(agent, legibility_weight):
    """An agent with the same tables and a legibility weight ``beta``."""
    weighted = LegibleAgent(agent.config.replace(legibility_weight=legibility_weight), agent.batch_shape,
                            agent.num_states, agent.num_goals, seed=agent.seed)
    weighted.load_state_dict(agent.state_dict())
    return weighted


def _loud_network():
    """A random goal-conditioned network whose values spread over about +-100 (so log sigma(Q) matters)."""
    q = goal_q_module(CellFeatures(3, 1).num_features, 2, (16,))
    with torch.no_grad():
        for p in q[0].module.body.layers[-1].parameters():
            p.mul_(200.0)
    return q


@pytest.mark.parametrize("legibility_weight, agrees", [(1.0e4, True), (1.0, False)])
def test_large_legibility_weight_makes_the_network_choose_as_the_tabular_shaper(legibility_weight, agrees):
    torch.manual_seed(0)
    agent = _trained_tables()
    assert bool(agent.known.all())
    tabular = agent.policy()
    network = _weighted(agent, legibility_weight).policy(q_module=_loud_network())
    decided = differ = 0
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        for probe in _probes(agent):
            table_td, net_td = tabular(probe.clone()), network(probe.clone())
            # Where legibility decides the tabular choice: its action's log L beats every other action's
            # by more than log 2, the most that log sigma(Q) in [-log 2, 0] (table Q >= 0) can make up.
            leg = torch.where(table_td["legibility_known"], table_td["log_legibility"], table_td["exploit_score"])
            best = leg.gather(1, table_td["action"][:, None]).squeeze(1)
            others = leg.scatter(1, table_td["action"][:, None], -math.inf).amax(dim=1)
            mask = table_td["legibility_known"].all(dim=1) & (best - others > math.log(2))
            decided += int(mask.sum())
            differ += int((net_td["action"][mask] != table_td["action"][mask]).sum())
    assert decided >= 10
    # beta large: the network's large Q cannot overturn legibility; beta = 1 (Algorithm 1): it can.
    assert (differ == 0) == agrees


def test_zero_legibility_weight_is_greedy_on_the_network_where_legibility_is_known():
    torch.manual_seed(0)
    agent = _trained_tables()
    q = goal_q_module(CellFeatures(3, 1).num_features, 2, (16,))
    policy = _weighted(agent, 0.0).policy(q_module=q)
    checked = 0
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        for probe in _probes(agent):
            td = policy(probe)
            mask = td["legibility_known"].all(dim=1)
            checked += int(mask.sum())
            assert torch.equal(td["action"][mask], td["action_value"][mask].argmax(dim=1))
    assert checked >= 10


def test_legibility_weight_and_temperature_scale_the_shaped_score():
    q = torch.tensor([[2.0, 0.0]])
    inputs = LegibilityInputs(None, None, torch.tensor([[-1.0, -3.0]]), torch.tensor([[True, False]]))
    prior = torch.tensor([-math.log(2)])
    got = exploit_scores(q, inputs, torch.tensor([2]), prior, ShapingOptions(legibility_weight=0.5, q_temperature=4.0))
    # action 0: 0.5 * -1 + log sigma(2 / 4) = -0.5 - 0.4741; action 1 (L unknown): 0.5 * -log 2
    assert got[0].tolist() == pytest.approx([-0.5 - math.log1p(math.exp(-0.5)), -0.5 * math.log(2)])


def test_a_batch_may_mix_legibility_weights_one_per_run():
    # Before, a batch refused a mix (batch="shared"); a beta sweep now fits in one batch.
    batch = ShapingOptions.per_run([ShapingOptions(), ShapingOptions(legibility_weight=2.0)])
    assert batch.legibility_weight.tolist() == [1.0, 2.0]
