"""The network ablation: the measures written out by hand, the three networks, the probe set, the
rebuilt policy's fidelity, and the finding on a small training (classic 5)."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from legiq_torch import paper_task
from legiq_torch.core.config import paper_config
from legiq_torch.deep.network_ablation import (
    RANDOM_NETWORK_SEED,
    ablation_networks,
    disagreements,
    network_ablation,
    probe_decisions,
    probe_states,
    trained_network,
)
from legiq_torch.deep.settings import DQNConfig
from legiq_torch.deep.training import make_agent, train

TINY = DQNConfig(hidden=(8,), learning_starts=16)


def _decisions(trained, zero_scores, random):
    zero_scores = torch.tensor(zero_scores)
    return {"trained": (torch.tensor(trained), None), "random": (torch.tensor(random), None),
            "zero": (zero_scores.argmax(dim=1), zero_scores)}  # argmax: ties to the lowest index


def test_the_measures_count_changed_choices_ties_and_overrides():
    decisions = _decisions(
        trained=[0, 1, 3],
        # probe 0: actions 0 and 1 tie, zero picks 0 = trained; probe 1: the same tie, zero picks 0, trained 1;
        # probe 2: 0 is best alone, trained chose 3 outside the best set (it overrode the legibility term)
        zero_scores=[[-1.0, -1.0, -2.0, -2.0], [-1.0, -1.0, -3.0, -3.0], [-1.0, -2.0, -2.0, -2.0]],
        random=[0, 1, 2])
    measures = disagreements(decisions)
    assert measures["disagreement"] == {"random": pytest.approx(1 / 3), "zero": pytest.approx(2 / 3)}
    assert measures["legibility_ties"] == pytest.approx(2 / 3) and measures["overrides"] == pytest.approx(1 / 3)
    first_two = disagreements(decisions, torch.tensor([True, True, False]))
    assert first_two["disagreement"]["zero"] == 0.5 and first_two["overrides"] == 0.0


def test_a_zero_network_that_chooses_as_the_trained_one_disagrees_nowhere():
    decisions = _decisions(trained=[0, 0], zero_scores=[[-1.0, -2.0, -2.0, -2.0]] * 2, random=[0, 0])
    assert disagreements(decisions)["disagreement"] == {"random": 0.0, "zero": 0.0}


def test_the_random_and_zero_networks_have_the_trained_ones_architecture():
    agent = make_agent(paper_task("classic", 3), paper_config("modified", 3), DQNConfig(hidden=(8, 4)),
                       "legible_dqn", seeds=(0, 1), envs=1)
    network = trained_network(agent)
    arms = ablation_networks(network, agent.members)
    assert arms["trained"] is network
    shapes = [[p.shape for p in arms[arm].parameters()] for arm in ("trained", "random", "zero")]
    assert shapes[0] == shapes[1] == shapes[2]
    features = torch.rand(2 * 3, network.body.layers[0].weight.shape[1])  # 3 rows per member
    assert bool((arms["zero"](features) == 0).all())
    again = ablation_networks(network, agent.members)["random"]
    assert torch.equal(arms["random"](features), again(features))  # seeded: the same every time
    assert not torch.allclose(arms["random"](features), network(features))  # not the training's initialisation
    other = ablation_networks(network, agent.members, random_seed=RANDOM_NETWORK_SEED + 7)["random"]
    assert not torch.allclose(arms["random"](features), other(features))


def test_a_baseline_without_a_shaper_is_refused():
    agent = make_agent(paper_task("classic", 3), paper_config("modified", 3), TINY, "dqn", seeds=(0,), envs=1)
    with pytest.raises(ValueError, match="expected a shaped agent"):
        trained_network(agent)


def test_the_probe_set_is_each_late_state_once_with_every_goal_known_and_a_target():
    # 2 runs, 10 episodes: the late ones are episodes 8 and 9 (the last fifth)
    rows = [  # run, episode, step, cell, target, known goals, active
        (0, 8, 1, 5, 0, 2, True), (0, 8, 2, 6, 0, 2, True), (0, 9, 1, 5, 0, 2, True),  # (0, 1, 5, 0) twice
        (0, 7, 1, 4, 0, 2, True),  # too early
        (1, 9, 0, 1, 1, 2, True), (1, 9, 3, 2, 1, 1, True),  # one goal known
        (1, 9, 4, 3, -1, 2, True), (1, 9, 5, 3, 1, 2, False)]  # no target; not taken
    columns = dict(zip(("run", "episode", "step", "cell", "target_goal", "known_goals", "active"), zip(*rows)))
    records = TensorDict({k: torch.tensor(v)[:, None] for k, v in columns.items()}, batch_size=[len(rows), 1])
    probes = probe_states(records, episodes=10, num_goals=2)
    assert torch.stack([probes[k] for k in ("run", "step", "cell", "target")], 1).tolist() == [
        [0, 1, 5, 0], [0, 2, 6, 0], [1, 0, 1, 1]]


@pytest.mark.slow
def test_the_rebuilt_trained_policy_chooses_as_the_agents_own():
    training = train(paper_task("classic", 3), paper_config("modified", 3, episodes=10), TINY, "legible_dqn",
                     seeds=(0, 1), envs=1)
    agent = training.agent
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        rollout = agent.env.rollout(6, agent.policy, break_when_any_done=False)  # [R, T]
    later = (rollout["step_count"].squeeze(-1) > 0) & (rollout["target_goal"] >= 0)
    run = torch.arange(agent.tabular.runs)[:, None].expand_as(later)
    probes = {"run": run[later], "step": rollout["step_count"].squeeze(-1)[later],
              "cell": rollout["observation"][later], "target": rollout["target_goal"][later]}
    order = torch.argsort(probes["run"], stable=True)
    probes = {k: v[order] for k, v in probes.items()}
    actions, _ = probe_decisions(agent, trained_network(agent), probes)
    assert len(actions) >= 4 and actions.tolist() == rollout["action"][later][order].tolist()


def _ablation(exploit_score: str, normalize: bool) -> dict:
    """Classic 5, 3 seeds, the paper's 100 episodes: about 10 s a training (25 s on 2 busy cores)."""
    config = paper_config("modified", 5, exploit_score=exploit_score, normalize=normalize)
    training = train(paper_task("classic", 5), config, DQNConfig(), "legible_dqn", seeds=range(3), envs=1)
    section = network_ablation(training)
    assert section["shaping"]["exploit_score"] == exploit_score and section["shaping"]["normalize"] == normalize
    return section


SHARE = 0.10  # the stated share of probes


@pytest.mark.slow
@pytest.mark.parametrize("exploit_score", ["policy", "paper"])
def test_with_the_default_legibility_the_networks_only_break_its_ties(exploit_score):
    """Measured (policy, paper): probes 101, 73; the zero network disagrees with the trained one on 0.23,
    0.38 of them, all in ties of the legibility term, and the trained network never chooses outside its
    best set: the un-normalised ``log L`` orders the moves as ``-D[E, x]``, the target head's own order.
    So the stated share holds for the disagreement and fails for the overrides."""
    section = _ablation(exploit_score, normalize=False)
    assert section["probes"] >= 50 and section["evaluation"]["trained"]["reward"]["mean"] == 10.0
    assert section["disagreement"]["zero"] >= SHARE  # the network decides the ties
    assert section["overrides"] == 0.0 < SHARE  # and nothing more
    assert section["legibility_ties"] >= section["disagreement"]["zero"]


@pytest.mark.slow
def test_with_the_normalised_legibility_the_policy_scores_network_overrides_it():
    """Measured: 59 probes, overrides 0.19, d(zero) 0.29; greedy reward 10 (trained), 1.7 (zero), 0 (random).
    (The paper score with normalize, not asserted: 108 probes, overrides 0.11; reward 10, 3.3, 0.)"""
    section = _ablation("policy", normalize=True)
    assert section["overrides"] >= SHARE and section["disagreement"]["zero"] >= SHARE
    reward = {arm: section["evaluation"][arm]["reward"]["mean"] for arm in ("trained", "random", "zero")}
    assert reward["trained"] > max(reward["random"], reward["zero"])
