"""The DQN run's arms: config variants of legible DQN that differ exactly in the options they state."""

from __future__ import annotations

from dataclasses import fields

import pytest

from legiq_torch.core.config import LearnerConfig, paper_config
from legiq_torch.deep.arms import ARM_OPTIONS, PAPER_ARM, arm_of, factorial_arms, pareto_arms, run_arms
from legiq_torch.deep.settings import DQNRunArgs

BASE = paper_config("modified", 9).replace(episodes=200)


def _differences(a: LearnerConfig, b: LearnerConfig) -> set[str]:
    return {f.name for f in fields(LearnerConfig) if getattr(a, f.name) != getattr(b, f.name)}


def test_the_2x2_arms_differ_only_in_their_factor():
    greedy_uniform, greedy_ll, shaped_uniform, shaped_ll = (arm.config(BASE) for arm in factorial_arms(2.0))
    # exploitation: greedy is beta = 0, shaped the run's beta; exploration: the explore rule
    assert _differences(greedy_uniform, shaped_uniform) == _differences(greedy_ll, shaped_ll) == {"legibility_weight"}
    assert _differences(greedy_uniform, greedy_ll) == _differences(shaped_uniform, shaped_ll) == {"explore_rule"}
    assert _differences(greedy_uniform, shaped_ll) == {"legibility_weight", "explore_rule"}
    assert (greedy_uniform.exploit_score, greedy_uniform.legibility_weight, greedy_uniform.explore_rule) == (
        "policy", 0.0, "uniform")
    assert (shaped_ll.exploit_score, shaped_ll.legibility_weight, shaped_ll.explore_rule) == (
        "policy", 2.0, "least_legible")


def test_every_arm_keeps_the_runs_schedule_network_options_and_names_the_same_options():
    for arm in run_arms(1.0, (0.0, 0.1, 3.0)):
        config = arm.config(BASE)
        assert _differences(config, BASE) <= set(ARM_OPTIONS)  # episodes, decay, epsilon, tau untouched
        assert tuple(arm.variant) == ARM_OPTIONS
    assert _differences(PAPER_ARM.config(BASE), BASE) == set()  # the paper's algorithm is the default config


def test_the_run_has_each_arm_once_the_2x2_first_and_the_paper_arm_last():
    arms = run_arms(1.0, (0.0, 0.1, 1.0, 3.0))
    assert [arm.label for arm in arms] == [
        "greedy, uniform", "greedy, least-legible", "shaped, uniform", "shaped, least-legible",
        "policy, beta=0.1, least-legible", "policy, beta=3, least-legible", "paper, beta=1, least-legible"]
    assert [arm.legibility_weight for arm in pareto_arms((0.0, 3.0))] == [0.0, 3.0]
    assert run_arms(1.0, (), paper=False) == factorial_arms(1.0)


def test_a_cells_variant_gives_back_its_arm():
    arms = run_arms(0.5, (0.0, 0.3, 0.5, 10.0))
    assert len(arms) == 7 and [arm_of(arm.variant, 0.5) for arm in arms] == arms  # the 2x2 with its levels
    assert arm_of(factorial_arms(0.5)[3].variant, 0.5).exploitation == "shaped"
    assert arm_of(pareto_arms((0.3,))[0].variant, 0.5).exploitation == ""


def test_the_shaped_arm_needs_a_weight_above_the_greedy_arms():
    with pytest.raises(ValueError, match="legibility_weight: the shaped arm's beta must differ from the greedy"):
        factorial_arms(0.0)
    with pytest.raises(ValueError, match="legibility_weight: the shaped arm's beta"):
        DQNRunArgs(legibility_weight=0.0)


@pytest.mark.parametrize("changes, message", [
    ({"pareto_weights": (1.0, 1.0)}, "pareto_weights: expected each beta once"),
    ({"pareto_weights": (-1.0,)}, "legibility_weight: expected a finite number >= 0"),
    ({"agents": ("legible_dqn",)}, "agents: expected some of dqn, potential_dqn (legible DQN runs as the arms)"),
    ({"q_temperature": 0.0}, "q_temperature: expected a finite number > 0"),
])
def test_bad_run_arguments_are_refused(changes, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        DQNRunArgs(**changes)
