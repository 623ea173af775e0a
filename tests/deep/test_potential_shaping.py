"""Potential-based reward shaping with the observer's posterior (Ng, Harada, Russell 1999):
the potential, the shaped goal rewards of a hand-walked episode, their telescoping sum, and
the potential_dqn agent under TorchRL's trainer."""

from __future__ import annotations

import math

import pytest
import torch

from legiq_torch import GridWorldEnv, LegibleAgent, paper_task
from legiq_torch.core.config import paper_config
from legiq_torch.deep.settings import POTENTIAL_DQN, DQNConfig
from legiq_torch.deep.training import make_agent
from legiq_torch.deep.potential_dqn import with_potential_shaping
from legiq_torch.deep.potential_shaping import LegibilityPotentialShaping, observer_potential
from legiq_torch.deep.torchrl_trainer import make_trainer

TASK = paper_task("classic", 3)  # .S. / ... / G.G: start 1, goal 0 at cell 6, goal 1 at cell 8
GAMMA = 0.85
BOTH = torch.ones(1, 2, dtype=torch.bool)
E2 = math.exp(2) / (math.exp(2) + 1)  # 0.880797: the posterior of a goal 2 steps ahead in gain


def _agent_with_true_distances() -> LegibleAgent:
    agent = LegibleAgent.from_env(GridWorldEnv(TASK, batch_size=1), paper_config("modified", 3, dtype="float64"))
    agent.distances.copy_(TASK.distances[None])
    return agent


@pytest.mark.parametrize("cell, known, expected", [
    (1, [True, True], [0.5, 0.5]),  # the start: gains 0 and 0
    (4, [True, True], [0.5, 0.5]),  # D = 2, 2 from D(S') = 3, 3: gains 1 and 1
    (3, [True, True], [E2, 1 - E2]),  # D = 1, 3: gains 2 and 0 -> e^2 / (e^2 + 1)
    (6, [True, True], [1.0, 0.0]),  # goal 0's cell: D[1, 6] = inf (through a goal), goal 1 drops out
    (3, [False, True], [0.0, 1.0]),  # only goal 1 known: all the posterior on it
    (3, [False, False], [0.0, 0.0]),  # none known: no potential
])
def test_observer_potential_is_the_posterior_from_the_agents_distances(cell, known, expected):
    potential = observer_potential(_agent_with_true_distances(), torch.tensor([known]), torch.tensor([1]),
                                   torch.tensor([cell]))
    torch.testing.assert_close(potential[0], torch.tensor(expected, dtype=torch.float64))


def test_shaped_goal_rewards_of_an_episode_follow_the_formula_and_telescope():
    agent = _agent_with_true_distances()
    env = GridWorldEnv(TASK, batch_size=1).append_transform(agent.env_transforms())
    env.append_transform(LegibilityPotentialShaping(agent, GAMMA, weight=10.0))
    td = env.reset()
    rewards = []
    for action in (1, 2, 1):  # down 1 -> 4, left 4 -> 3, down 3 -> 6 (goal 0, terminated)
        td["known_goals"] = BOTH
        td["action"] = torch.tensor([action])
        td = env.step(td)
        rewards.append(td["next", "goal_reward"][0].to(torch.float64))
        td = td["next"]
    # r_g + 10 * (0.85 * Phi_g(s') - Phi_g(s)), Phi(1) = Phi(4) = (0.5, 0.5), Phi(3) = (0.8808, 0.1192), Phi(end) = 0:
    expected = torch.tensor([
        [10 * (0.85 * 0.5 - 0.5)] * 2,  # -0.75 each
        [10 * (0.85 * E2 - 0.5), 10 * (0.85 * (1 - E2) - 0.5)],  # 2.4868, -3.9868
        [10.0 - 10 * E2, 0.0 - 10 * (1 - E2)],  # goal 0 entered: 1.1920, -1.1920
    ], dtype=torch.float64)
    torch.testing.assert_close(torch.stack(rewards), expected, rtol=0, atol=1e-5)
    # Policy invariance's reason: the discounted shaping sums to -weight * Phi(S') = -5 per goal, whatever the path.
    shaping = torch.stack(rewards) - torch.tensor([[0.0, 0.0], [0.0, 0.0], [10.0, 0.0]], dtype=torch.float64)
    discounted = (GAMMA ** torch.arange(3, dtype=torch.float64))[:, None] * shaping
    torch.testing.assert_close(discounted.sum(0), torch.tensor([-5.0, -5.0], dtype=torch.float64), rtol=0, atol=1e-5)


def test_bad_shaping_arguments_are_rejected():
    agent = _agent_with_true_distances()
    with pytest.raises(ValueError, match="weight: expected a finite number >= 0"):
        LegibilityPotentialShaping(agent, GAMMA, weight=-1.0)
    with pytest.raises(ValueError, match="gamma"):
        LegibilityPotentialShaping(agent, 1.5)


@pytest.mark.filterwarnings("ignore:DQNTrainer is an experimental:UserWarning")
def test_potential_dqn_trains_under_torchrls_trainer_on_shaped_goal_rewards():
    dqn = DQNConfig(hidden=(32,), batch_size=32)
    config = paper_config("modified", 3, episodes=20)
    built = with_potential_shaping(make_agent(TASK, config, dqn, "legible_dqn", seeds=(0,), envs=4), dqn.gamma)
    assert built.name == POTENTIAL_DQN and built.egreedy is None
    trainer = make_trainer(built, dqn, total_frames=320)
    losses, shaped = [], []

    def record(sub_batch, losses_td):
        losses.append(float(losses_td["loss"].detach()))
        shaped.append(sub_batch["next", "goal_reward"])
        return losses_td

    trainer.register_op("process_loss", record)
    trainer.train()
    assert len(losses) == 20 * dqn.updates_per_batch and all(math.isfinite(v) for v in losses)
    rewards = torch.cat(shaped)
    assert bool(((rewards != 0) & (rewards != 10)).any())  # the buffer holds shaped, not plain, goal rewards
    assert int(built.tabular.episode.min()) > 0


def test_only_a_legible_dqn_agent_is_shaped():
    dqn = DQNConfig(hidden=(8,))
    baseline = make_agent(TASK, paper_config("modified", 3), dqn, "dqn", seeds=(0,), envs=1)
    with pytest.raises(ValueError, match="legible: expected a legible_dqn agent to shape, got 'dqn'"):
        with_potential_shaping(baseline, GAMMA)
