"""LearnerConfig validation and the paper's schedule (docs/algorithms.md sections 2-4).

A bad value must raise ``ValueError`` whose message starts with the field's
name, so a user sees at once which setting is wrong.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from legiq_torch.core.config import CHOICES, LearnerConfig, paper_config


# --------------------------------------------------------------------------- bad values


@pytest.mark.parametrize(
    "field, value",
    [
        ("alpha", 0.0),  # alpha in (0, 1]: 0 excluded
        ("alpha", 1.5),
        ("alpha", -0.2),
        ("gamma", -0.1),  # gamma in [0, 1]
        ("gamma", 1.1),
        ("decay", -1.0),  # decay >= 0
        ("epsilon_start", -0.01),  # epsilon_start in [0, 1]
        ("epsilon_start", 1.01),
        ("min_goals", 0),  # min_goals >= 1
        ("episodes", 0),  # episodes >= 1
        ("episodes", -3),
        ("max_steps", 0),  # max_steps >= 1
    ],
)
def test_config_out_of_range_value_raises_value_error_naming_the_field(field, value):
    with pytest.raises(ValueError, match=rf"^{field}: expected .*got {value!r}"):
        LearnerConfig(**{field: value})


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("legibility_weight", -1, "legibility_weight: expected a finite number >= 0, got -1"),
        ("q_temperature", 0, "q_temperature: expected a finite number > 0, got 0"),
        ("q_temperature", math.inf, "q_temperature: expected a finite number > 0, got inf"),
        ("legibility_weight", True, "legibility_weight: expected a finite number >= 0, got True"),
    ],
)
def test_config_beta_and_tau_are_checked_by_the_registry_with_a_one_line_error(field, value, message):
    with pytest.raises(ValueError) as info:
        LearnerConfig(**{field: value})
    assert str(info.value) == message


def test_config_accepts_beta_zero_and_any_positive_tau():
    cfg = LearnerConfig(legibility_weight=0.0, q_temperature=0.1)
    assert (cfg.legibility_weight, cfg.q_temperature) == (0.0, 0.1)
    assert cfg.options()["legibility_weight"] == 0.0 and cfg.options()["q_temperature"] == 0.1


@pytest.mark.parametrize(
    "field, value",
    [
        ("algorithm", "dqn"),
        ("algorithm", "Original"),  # case matters
        ("distances", "exact"),
        ("q_squash", "sigmoid"),
        ("unknown_score", "zero"),
        ("dtype", "float16"),
    ],
)
def test_config_unknown_option_value_raises_value_error_naming_field_and_choices(field, value):
    allowed = ", ".join(map(repr, CHOICES[field]))
    with pytest.raises(ValueError, match=rf"^{field}: expected one of {allowed}, got {value!r}"):
        LearnerConfig(**{field: value})


@pytest.mark.parametrize("field", ["episodes", "max_steps", "min_goals"])
@pytest.mark.parametrize("value", [1.5, 2.0, math.inf, True, "3", None])
def test_config_integer_field_rejects_non_integers_naming_the_field(field, value):
    # A bool is an int to Python, and 2.0 equals 2, but neither is an integer setting.
    with pytest.raises(ValueError, match=rf"^{field}: expected an integer >= 1, got {re.escape(repr(value))}$"):
        LearnerConfig(**{field: value})


@pytest.mark.parametrize("field", ["alpha", "gamma", "epsilon_start", "decay"])
@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, True, "0.5", None])
def test_config_real_field_rejects_non_finite_and_non_numbers_naming_the_field(field, value):
    # decay = inf would make epsilon_e = 0.7 * exp(-inf * 0) = 0.7 * exp(nan) = nan in episode 0.
    with pytest.raises(ValueError, match=rf"^{field}: expected a finite number .*got {re.escape(repr(value))}$"):
        LearnerConfig(**{field: value})


def test_config_error_is_one_line():
    with pytest.raises(ValueError) as info:
        LearnerConfig(decay=math.inf)
    assert str(info.value) == "decay: expected a finite number >= 0, got inf"


def test_config_accepts_integer_valued_reals_and_numpy_integers():
    cfg = LearnerConfig(alpha=1, decay=0, episodes=np.int64(3))
    assert (cfg.alpha, cfg.decay, cfg.episodes) == (1, 0, 3)


def test_config_normalize_must_be_a_bool_not_a_truthy_string():
    with pytest.raises(ValueError, match=r"^normalize: expected True or False, got 'yes'"):
        LearnerConfig(normalize="yes")


@pytest.mark.parametrize(
    "field, value",
    [("alpha", 1.0), ("gamma", 0.0), ("gamma", 1.0), ("decay", 0.0), ("epsilon_start", 0.0), ("epsilon_start", 1.0),
     ("min_goals", 1), ("episodes", 1), ("max_steps", 1)],
)
def test_config_accepts_the_closed_ends_of_each_range(field, value):
    assert getattr(LearnerConfig(**{field: value}), field) == value


def test_config_replace_validates_the_new_value():
    cfg = LearnerConfig()
    assert cfg.replace(alpha=0.5).alpha == 0.5
    with pytest.raises(ValueError, match=r"^alpha:"):
        cfg.replace(alpha=0.0)


def test_paper_config_unknown_algorithm_raises_value_error_naming_algorithm():
    with pytest.raises(ValueError, match=r"^algorithm: expected one of 'original', 'modified', got 'legible'"):
        paper_config("legible", 3)


@pytest.mark.parametrize("size", [1, 0, 9.0, 9.5, True])
def test_paper_config_size_that_is_not_an_integer_of_at_least_two_raises(size):
    with pytest.raises(ValueError, match=rf"^size: expected an integer >= 2, got {size!r}$"):
        paper_config("original", size)


def test_paper_config_override_is_validated():
    with pytest.raises(ValueError, match=r"^gamma:"):
        paper_config("modified", 5, gamma=2.0)


# --------------------------------------------------------------------------- the paper's schedule


@pytest.mark.parametrize(
    "algorithm, size, episodes, max_steps, decay",
    [
        # The paper's table: episodes 50/100/200, steps 25/50/100, decay original 0.025/0.05/0, modified 0.05/0.05/0.01.
        ("original", 3, 50, 25, 0.025),
        ("original", 5, 100, 50, 0.05),
        ("original", 9, 200, 100, 0.0),
        ("modified", 3, 50, 25, 0.05),
        ("modified", 5, 100, 50, 0.05),
        ("modified", 9, 200, 100, 0.01),
        # Beyond the paper: ceil(200 * 11 / 9) = ceil(244.4) = 245, ceil(1100 / 9) = ceil(122.2) = 123, size-9 decay.
        ("original", 11, 245, 123, 0.0),
        ("modified", 11, 245, 123, 0.01),
    ],
)
def test_paper_config_follows_the_papers_schedule(algorithm, size, episodes, max_steps, decay):
    cfg = paper_config(algorithm, size)
    assert (cfg.algorithm, cfg.episodes, cfg.max_steps, cfg.decay) == (algorithm, episodes, max_steps, decay)
    # Section 2: alpha 0.7, gamma 0.85, epsilon_0 0.7 for both algorithms.
    assert (cfg.alpha, cfg.gamma, cfg.epsilon_start) == (0.7, 0.85, 0.7)


def test_config_defaults_are_the_design_defaults():
    cfg = LearnerConfig()
    assert cfg.options() == {
        "distances": "paper",
        "normalize": False,
        "q_squash": "logistic",
        "unknown_score": "prior",
        "min_goals": 2,
        "legibility_score": "paper",
        "legibility_weight": 1.0,
        "q_temperature": 1.0,
        "exploit_score": "paper",
        "explore_rule": "least_legible",
    }
    assert cfg.dtype == "float32"


def test_config_to_dict_round_trips_every_field():
    cfg = paper_config("modified", 5, distances="relaxed", normalize=True, q_squash="paper", min_goals=1)
    assert LearnerConfig(**cfg.to_dict()) == cfg
    assert cfg.to_dict()["q_squash"] == "paper"


def test_config_is_frozen():
    cfg = LearnerConfig()
    with pytest.raises(Exception):
        cfg.alpha = 0.1  # type: ignore[misc]
    assert cfg.alpha == 0.7
