"""Legibility features from a Q-network's own distances: with the exact optimal Q of a
task they equal the tables' distances, and the shaped choice equals the tabular one
wherever the tables know every move's distance."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from legiq_torch import GridWorldEnv, LegibleAgent, paper_task
from legiq_torch.core.config import paper_config
from legiq_torch.deep.settings import DQNConfig
from legiq_torch.deep.training import train
from legiq_torch.core.grid import GOAL_REWARD
from legiq_torch.agents.policy_modules import LegibilityFeatures, LegibilityShaper
from legiq_torch.deep.network_distances import NetworkLegibilityFeatures, legibility_features, network_distances
from legiq_torch.core.scores import explore_or_exploit
from legiq_torch.envs.transforms import CellFeatures

GAMMA = 0.85
TASK = paper_task("classic", 3)  # .S. / ... / G.G: start 1, goal 0 at cell 6, goal 1 at cell 8
CELLS = [0, 1, 2, 3, 4, 5, 7]  # the cells that are not goals


def optimal_q() -> torch.Tensor:
    """``[G, S, A]`` float64 ``Q*_g(s, a) = R * gamma ** d_g(T[s, a])`` (0 where ``d`` is inf)."""
    next_cells = TASK.transitions()  # [S, A]
    return GOAL_REWARD * GAMMA ** TASK.distances[:, next_cells]  # gamma ** inf = 0


class HandSetHeads(nn.Module):
    """``[*, G, A]`` the rows of a fixed Q table, looked up by the one-hot cell of the features."""

    def __init__(self, table: torch.Tensor) -> None:
        super().__init__()
        self.register_buffer("table", table.transpose(0, 1))  # [S, G, A]

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        return self.table[features[..., : self.table.shape[0]].argmax(dim=-1)]


def test_distances_of_the_optimal_q_are_the_true_next_cell_distances():
    # Q*_g(s, a) = 10 * 0.85 ** d  ->  log_0.85(Q / 10) = d; d = inf (into the other goal) gives Q = 0 -> S - 1 = 8.
    got = network_distances(optimal_q().transpose(0, 1), GAMMA, max_distance=TASK.num_states - 1)  # [S, G, A]
    expected = TASK.distances[:, TASK.transitions()].transpose(0, 1).clamp(max=TASK.num_states - 1)
    torch.testing.assert_close(got[CELLS], expected[CELLS], rtol=0, atol=1e-12)


def test_distances_are_clipped_to_the_documented_range():
    # Q >= R -> 0; R * 0.85 ** 8 = 2.72 -> 8; below it, 0 and negative Q -> 8 too (far, never unknown).
    q = torch.tensor([15.0, 10.0, 10 * GAMMA**8, 10 * GAMMA**8 - 1e-3, 0.0, -1.0], dtype=torch.float64)
    got = network_distances(q, GAMMA, max_distance=8)
    torch.testing.assert_close(got, torch.tensor([0.0, 0.0, 8.0, 8.0, 8.0, 8.0], dtype=torch.float64))


def _agent_with_true_tables(runs: int, normalize: bool) -> LegibleAgent:
    env = GridWorldEnv(TASK, batch_size=runs)
    agent = LegibleAgent.from_env(env, paper_config("modified", 3, normalize=normalize, dtype="float64"))
    agent.feedback.copy_(TASK.transitions().expand(runs, -1, -1))
    agent.distances.copy_(TASK.distances.expand(runs, -1, -1))
    agent.known.fill_(True)
    return agent


@pytest.mark.parametrize("normalize", [False, True])
def test_exact_q_gives_the_tabular_legibility_and_shaped_choice(normalize):
    # Every non-goal cell, both targets, at episode step t = 2, both goals known, start S' = 1.
    cells = torch.tensor(CELLS).repeat(2)
    target = torch.arange(2).repeat_interleave(len(CELLS))
    runs = cells.numel()
    agent = _agent_with_true_tables(runs, normalize)
    q = optimal_q()  # [G, S, A]
    goal_action_value = q[:, cells].transpose(0, 1)  # [R, G, A]
    td = TensorDict(observation=cells, step_count=torch.full((runs, 1), 2), target_goal=target,
                    known_goals=torch.ones(runs, 2, dtype=torch.bool), start_cell=torch.full((runs,), TASK.start),
                    task_id=torch.zeros(runs, dtype=torch.int64), goal_action_value=goal_action_value,
                    action_value=goal_action_value[torch.arange(runs), target], batch_size=[runs])
    features = CellFeatures(3, 1)
    heads = TensorDictModule(HandSetHeads(q), in_keys=["cell_features"], out_keys=["goal_action_value"])
    tabular = LegibilityFeatures(agent)(td.clone())
    network = NetworkLegibilityFeatures(agent, heads, features, GAMMA)(td.clone())
    assert bool(network["legibility_known"].all())  # a network has a distance for every move
    assert torch.equal(network["next_cells"], tabular["next_cells"])
    known = tabular["legibility_known"]
    # Where the tables know every goal's distance of the move (normalize sums over the goals), the same number.
    every_goal_finite = torch.isfinite(TASK.distances[:, TASK.transitions()[cells]]).all(dim=0)  # [R, A]
    torch.testing.assert_close(network["log_legibility"][every_goal_finite],
                               tabular["log_legibility"][every_goal_finite], rtol=0, atol=1e-9)
    shaper = LegibilityShaper(agent.options)
    keys = torch.randint(0, 2**31, (runs, 4), generator=torch.Generator().manual_seed(0))
    no_explore = torch.zeros(runs, dtype=torch.bool)
    scores = [shaper(td_)["exploit_score"] for td_ in (tabular, network)]
    every_move_known = known.all(dim=1)  # all but the cells beside the other goal (5 and 7; 3 and 7)
    assert int(every_move_known.sum()) == runs - 4
    choices = [explore_or_exploit(no_explore, torch.zeros_like(score), score, keys) for score in scores]
    assert torch.equal(choices[0][every_move_known], choices[1][every_move_known])
    # Beside the other goal the tables know no distance for the move into it, and Algorithm 1's score for
    # an unknown legibility, P(E), beats every known one. Cell 7, target 0 (cell 6), t = 2:
    # left enters goal 0: gain 3 - 0 = 3, log L = 3 - 3 + log(1/2), plus log sigma(Q = 10) = -4.5e-5;
    # right enters goal 1: unknown, log(1/2). The tables go right, into the wrong goal; the network
    # gives that move D̂ = 8 (Q*_0 = 0): log L = (3 - 8) - 3 + log(1/2), so it goes left, into its target.
    # (normalize=True: left's posterior of goal 0 is 1, log L = 0 > log(1/2), and both go left.)
    beside = CELLS.index(7)
    assert (choices[0][beside], choices[1][beside]) == ((2, 2) if normalize else (3, 2))  # 2 left, 3 right
    # Written out (normalize=False) for the centre, cell 4, target goal 0 (cell 6), t = 2:
    # up -> 1, down -> 7, left -> 3, right -> 5, d_0 = 3, 1, 1, 3, so Q*_0 = 10 * 0.85 ** d = 6.141, 8.5, 8.5, 6.141;
    # D̂_0(S') = 1 + min over the start's moves (up 1: 3, down 4: 2, left 0: 2, right 2: 4) = 3;
    # log L = (3 - d) - (t + 1) + log(1/2) = -3.693, -1.693, -1.693, -3.693.
    centre = CELLS.index(4)
    if not normalize:
        torch.testing.assert_close(network["log_legibility"][centre],
                                   torch.tensor([-3.0, -1.0, -1.0, -3.0], dtype=torch.float64) - math.log(2))


def test_distance_source_is_selectable_and_checked():
    agent = _agent_with_true_tables(1, False)
    heads = TensorDictModule(HandSetHeads(optimal_q()), in_keys=["cell_features"], out_keys=["goal_action_value"])
    assert legibility_features("tables", agent, heads, CellFeatures(3, 1), GAMMA) is None
    assert isinstance(legibility_features("network", agent, heads, CellFeatures(3, 1), GAMMA), NetworkLegibilityFeatures)
    with pytest.raises(ValueError, match="distances: expected one of tables, network, got 'model'"):
        legibility_features("model", agent, heads, CellFeatures(3, 1), GAMMA)
    with pytest.raises(ValueError, match=r"gamma: network distances need a discount in \(0, 1\), got 1.0"):
        NetworkLegibilityFeatures(agent, heads, CellFeatures(3, 1), 1.0)


def test_network_distances_refuse_a_direction_aware_legibility_score():
    env = GridWorldEnv(TASK, batch_size=1)
    agent = LegibleAgent.from_env(env, paper_config("modified", 3, legibility_score="progress"))
    heads = TensorDictModule(HandSetHeads(optimal_q()), in_keys=["cell_features"], out_keys=["goal_action_value"])
    with pytest.raises(ValueError, match="legibility_score: network distances score the paper's legibility only, "
                                         "got 'progress'"):
        NetworkLegibilityFeatures(agent, heads, CellFeatures(3, 1), GAMMA)


def test_legible_dqn_trains_through_the_collector_with_the_networks_distances():
    dqn = DQNConfig(hidden=(32,), batch_size=32, learning_starts=32, distances="network")
    training = train(TASK, paper_config("modified", 3, episodes=20), dqn, agent="legible_dqn", seeds=(0,), envs=4,
                     max_frames=400)
    types = [type(m) for m in training.agent.policy.module]
    assert NetworkLegibilityFeatures in types and LegibilityFeatures not in types
    assert len(training.losses) > 20 and all(math.isfinite(v) for v in training.losses)


def test_an_unknown_distance_source_is_rejected_by_the_config():
    with pytest.raises(ValueError, match="distances: expected one of tables, network, got 'model'"):
        DQNConfig(distances="model")

