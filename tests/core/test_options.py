"""The options registry: one entry per option, from which config, flags and the ablation are built."""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import pytest

from legiq_torch.core.config import CHOICES, LearnerConfig
from legiq_torch.core.options import (
    OPTIONS,
    SHAPING_OPTIONS,
    SPEC_OPTIONS,
    ablation_alternatives,
    add_option_arguments,
    check_integer,
    check_real,
    option,
    options_from_arguments,
)
from legiq_torch.core.scores import ShapingOptions

ROOT = Path(__file__).resolve().parents[2]


class _Raising(argparse.ArgumentParser):
    """A parser whose errors raise instead of exiting, with argparse's message."""

    def error(self, message: str):
        raise ValueError(message)


def _parser() -> argparse.ArgumentParser:
    parser = _Raising(prog="test")
    add_option_arguments(parser)
    return parser


def test_every_option_is_a_config_field_with_the_registry_default():
    defaults = {f.name: f.default for f in dataclasses.fields(LearnerConfig)}
    assert {o.name: o.default for o in OPTIONS} == {o.name: defaults[o.name] for o in OPTIONS}


def test_spec_options_are_the_six_recorded_options_and_shaping_the_five_of_the_action_choice():
    assert SPEC_OPTIONS == ("distances", "normalize", "q_squash", "unknown_score", "min_goals", "legibility_score")
    assert SHAPING_OPTIONS == ("normalize", "q_squash", "unknown_score", "min_goals", "legibility_score")
    assert tuple(LearnerConfig().options()) == SPEC_OPTIONS
    assert tuple(LearnerConfig().shaping()) == SHAPING_OPTIONS


def test_config_shaping_builds_the_policys_shaping_options():
    cfg = LearnerConfig(normalize=True, q_squash="paper", unknown_score="prior_times_q", min_goals=1,
                        legibility_score="progress")
    assert ShapingOptions(**cfg.shaping()) == ShapingOptions(True, "paper", "prior_times_q", 1,
                                                             legibility_score="progress")


def test_every_default_and_alternative_passes_its_own_check():
    for o in OPTIONS:
        assert o.check(o.default) == o.default
        if o.alternative is not None:
            assert o.check(o.alternative) == o.alternative
            assert o.alternative != o.default


def test_ablation_runs_each_spec_option_once_at_a_valid_alternative():
    assert ablation_alternatives() == (
        ("distances", "relaxed"),
        ("normalize", True),
        ("q_squash", "paper"),
        ("unknown_score", "prior_times_q"),
        ("min_goals", 1),
    )
    for name, value in ablation_alternatives():
        assert getattr(LearnerConfig(**{name: value}), name) == value


def test_config_choices_are_the_registry_choices():
    assert CHOICES == {
        "algorithm": ("original", "modified"),
        "distances": ("paper", "relaxed"),
        "q_squash": ("logistic", "paper"),
        "unknown_score": ("prior", "prior_times_q"),
        "legibility_score": ("paper", "progress", "posterior_ratio"),
        "dtype": ("float32", "float64"),
    }


def test_unknown_option_name_raises_key_error_listing_the_known_ones():
    with pytest.raises(KeyError, match=r"unknown option 'sigmoid'; expected one of algorithm, distances"):
        option("sigmoid")


def test_flags_parse_every_option_and_leave_absent_ones_out():
    args = _parser().parse_args(
        ["--distances", "relaxed", "--normalize", "yes", "--q-squash", "paper", "--unknown-score", "prior_times_q",
         "--min-goals", "3", "--legibility-score", "posterior_ratio", "--dtype", "float64"]
    )
    assert options_from_arguments(args) == {
        "distances": "relaxed",
        "normalize": True,
        "q_squash": "paper",
        "unknown_score": "prior_times_q",
        "min_goals": 3,
        "legibility_score": "posterior_ratio",
        "dtype": "float64",
    }
    assert options_from_arguments(_parser().parse_args([])) == {}


def test_every_flagged_option_shows_its_default_in_help():
    text = " ".join(_parser().format_help().split())  # argparse wraps lines
    for o in OPTIONS:
        if o.flag is not None:
            assert o.flag in text
    assert "default: logistic" in text and "default: false" in text and "default: 2" in text


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--distances", "exact"], "argument --distances: invalid choice: 'exact'"),
        (["--normalize", "maybe"], "argument --normalize: expected true or false, got 'maybe'"),
        (["--min-goals", "0"], "argument --min-goals: expected an integer >= 1, got '0'"),
        (["--min-goals", "1.5"], "argument --min-goals: expected an integer >= 1, got '1.5'"),
    ],
)
def test_bad_flag_value_gives_a_one_line_error_naming_the_flag(argv, message):
    with pytest.raises(ValueError) as info:
        _parser().parse_args(argv)
    assert str(info.value).startswith(message) and "\n" not in str(info.value)


@pytest.mark.parametrize(
    "value, ok",
    [(1, True), (0, False), (True, False), (1.0, False), (1.5, False), (math.inf, False), ("1", False)],
)
def test_check_integer_accepts_only_true_integers_at_or_above_the_minimum(value, ok):
    if ok:
        assert check_integer("n", value, minimum=1) == value
    else:
        with pytest.raises(ValueError, match=r"^n: expected an integer >= 1, got "):
            check_integer("n", value, minimum=1)


@pytest.mark.parametrize(
    "value, low_open, ok",
    [(0.0, False, True), (0.0, True, False), (1, True, True), (1.0001, False, False), (math.nan, False, False),
     (math.inf, False, False), (False, False, False)],
)
def test_check_real_accepts_finite_numbers_in_the_interval(value, low_open, ok):
    if ok:
        assert check_real("x", value, 0.0, 1.0, low_open=low_open) == value
    else:
        interval = "(0, 1]" if low_open else "[0, 1]"
        with pytest.raises(ValueError, match=rf"^x: expected a finite number in \{interval[0]}0, 1\], got "):
            check_real("x", value, 0.0, 1.0, low_open=low_open)


def test_the_specification_documents_every_option_and_its_values():
    text = (ROOT / "docs" / "algorithms.md").read_text()
    for o in OPTIONS:
        assert f"`{o.name}" in text, o.name
        for value in o.choices if not o.is_bool else ():
            assert f"{value}" in text, (o.name, value)
