"""The options registry: one entry per option, from which config, flags, the ablation, the
result record, the per-run encoding and the compiled kernel's support are built."""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import pytest
import torch

from legiq_torch.core.config import CHOICES, LearnerConfig
from legiq_torch.core.options import (
    OPTIONS,
    SHAPING_OPTIONS,
    SHAPING_ROLES,
    SPEC_OPTIONS,
    Option,
    ablation_alternatives,
    add_option_arguments,
    check_integer,
    check_options,
    check_real,
    kernel_refusal,
    option,
    option_names,
    option_record,
    options_from_arguments,
)
from legiq_torch.core.scores import ShapingOptions

ROOT = Path(__file__).resolve().parents[2]


class _Raising(argparse.ArgumentParser):
    """A parser whose errors raise instead of exiting, with argparse's message."""

    def error(self, message: str):
        raise ValueError(message)


def _parser(options: tuple[Option, ...] = OPTIONS) -> argparse.ArgumentParser:
    parser = _Raising(prog="test")
    add_option_arguments(parser, options)
    return parser


def test_every_option_is_a_config_field_with_the_registry_default():
    defaults = {f.name: f.default for f in dataclasses.fields(LearnerConfig)}
    assert {o.name: o.default for o in OPTIONS} == {o.name: defaults[o.name] for o in OPTIONS}


def test_spec_options_are_the_ten_recorded_options_and_shaping_the_nine_of_the_action_choice():
    assert SPEC_OPTIONS == ("distances", "normalize", "q_squash", "unknown_score", "min_goals", "legibility_score",
                            "legibility_weight", "q_temperature", "exploit_score", "explore_rule")
    assert SHAPING_OPTIONS == ("normalize", "q_squash", "unknown_score", "min_goals", "legibility_score",
                               "legibility_weight", "q_temperature", "exploit_score", "explore_rule")
    assert option_names("exploit") == ("q_squash", "unknown_score", "min_goals", "legibility_weight",
                                       "q_temperature", "exploit_score")
    assert option_names("explore") == ("explore_rule",)
    assert tuple(LearnerConfig().options()) == SPEC_OPTIONS
    assert tuple(LearnerConfig().shaping()) == SHAPING_OPTIONS


def test_shaping_options_fields_are_the_registrys_shaping_options_with_its_defaults():
    held = {f.name: f.default for f in dataclasses.fields(ShapingOptions)}
    assert held == {name: option(name).default for name in SHAPING_OPTIONS}


def test_cell_record_holds_the_legibility_weight_and_the_q_temperature():
    record = option_record(LearnerConfig(legibility_weight=0.5, q_temperature=2.0))
    assert record == LearnerConfig(legibility_weight=0.5, q_temperature=2.0).options()
    assert (record["legibility_weight"], record["q_temperature"]) == (0.5, 2.0)
    # After the six recorded before them, before the exploit score and the explore rule added after them.
    assert list(record)[6:8] == ["legibility_weight", "q_temperature"]


def test_config_shaping_builds_the_policys_shaping_options():
    cfg = LearnerConfig(normalize=True, q_squash="paper", unknown_score="prior_times_q", min_goals=1,
                        legibility_score="progress", legibility_weight=0.5)
    assert ShapingOptions(**cfg.shaping()) == ShapingOptions(True, "paper", "prior_times_q", 1,
                                                             legibility_score="progress", legibility_weight=0.5)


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
    # Not ablated: beta and tau are swept, and the exploit score and the explore rule are the factors of
    # a 2 x 2 of their own, not readings of the paper (docs/options.md).
    for name in ("legibility_weight", "q_temperature", "exploit_score", "explore_rule"):
        assert option(name).alternative is None, name


def test_config_choices_are_the_registry_choices():
    assert CHOICES == {
        "algorithm": ("original", "modified"),
        "distances": ("paper", "relaxed"),
        "q_squash": ("logistic", "paper"),
        "unknown_score": ("prior", "prior_times_q"),
        "legibility_score": ("paper", "progress", "posterior_ratio"),
        "dtype": ("float32", "float64"),
        "exploit_score": ("paper", "policy"),
        "explore_rule": ("least_legible", "uniform"),
    }


def test_unknown_option_name_raises_key_error_listing_the_known_ones():
    with pytest.raises(KeyError, match=r"unknown option 'sigmoid'; expected one of algorithm, distances"):
        option("sigmoid")


def test_flags_parse_every_option_and_leave_absent_ones_out():
    args = _parser().parse_args(
        ["--distances", "relaxed", "--normalize", "yes", "--q-squash", "paper", "--unknown-score", "prior_times_q",
         "--min-goals", "3", "--legibility-score", "posterior_ratio", "--dtype", "float64",
         "--legibility-weight", "0.5", "--q-temperature", "2"]
    )
    assert options_from_arguments(args) == {
        "distances": "relaxed",
        "normalize": True,
        "q_squash": "paper",
        "unknown_score": "prior_times_q",
        "min_goals": 3,
        "legibility_score": "posterior_ratio",
        "dtype": "float64",
        "legibility_weight": 0.5,
        "q_temperature": 2.0,
    }
    assert options_from_arguments(_parser().parse_args([])) == {}


def test_legibility_weight_flag_parses_a_real_number():
    assert _parser().parse_args(["--legibility-weight", "0.5"]).legibility_weight == 0.5
    assert _parser().parse_args(["--legibility-weight", "0"]).legibility_weight == 0.0  # beta = 0 is allowed


def test_every_flagged_option_shows_its_default_in_help():
    text = " ".join(_parser().format_help().split())  # argparse wraps lines
    for o in OPTIONS:
        if o.flag is not None:
            assert o.flag in text
    assert "default: logistic" in text and "default: false" in text and "default: 2" in text
    assert "--legibility-weight X" in text and "--q-temperature X" in text and "default: 1.0" in text


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--distances", "exact"], "argument --distances: invalid choice: 'exact'"),
        (["--normalize", "maybe"], "argument --normalize: expected true or false, got 'maybe'"),
        (["--min-goals", "0"], "argument --min-goals: expected an integer >= 1, got '0'"),
        (["--min-goals", "1.5"], "argument --min-goals: expected an integer >= 1, got '1.5'"),
        (["--legibility-weight", "-1"], "argument --legibility-weight: expected a finite number >= 0, got '-1'"),
        (["--legibility-weight", "inf"], "argument --legibility-weight: expected a finite number >= 0, got 'inf'"),
        (["--q-temperature", "0"], "argument --q-temperature: expected a finite number > 0, got '0'"),
        (["--q-temperature", "warm"], "argument --q-temperature: expected a finite number > 0, got 'warm'"),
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


@pytest.mark.parametrize(
    "low_open, high_open, interval", [(False, True, "[0, 1)"), (True, True, "(0, 1)")],
)
def test_check_real_leaves_out_an_open_upper_end(low_open, high_open, interval):
    assert check_real("x", 0.5, 0.0, 1.0, low_open, high_open) == 0.5
    with pytest.raises(ValueError, match=rf"^x: expected a finite number in \{interval[0]}0, 1\), got 1.0$"):
        check_real("x", 1.0, 0.0, 1.0, low_open, high_open)


def test_compiled_unsupported_names_the_first_option_the_kernel_lacks():
    assert kernel_refusal(LearnerConfig().shaping()) is None
    # The kernel runs every beta, tau, exploit score and explore rule (before, it refused beta, tau != 1).
    assert kernel_refusal(LearnerConfig(legibility_weight=2.0, q_temperature=0.5, exploit_score="policy",
                                        explore_rule="uniform").shaping()) is None
    assert kernel_refusal({"legibility_score": "progress", "q_temperature": 0.5}) == (
        "the compiled loop scores the paper's legibility, got legibility_score='progress'")
    assert kernel_refusal({"legibility_score": ["paper", "paper"], "normalize": [True, False]}) is None


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(role="shaping"), "role: expected one of learner, update, legibility, exploit, explore, got 'shaping' for 'toy'"),
        (dict(batch="mixed"), "batch: expected one of per_run, per_run_if_mixed, shared, got 'mixed' for 'toy'"),
        (dict(minimum=1), "toy: expected exactly one of choices, minimum and bounds"),
        (dict(bounds=None), "toy: expected exactly one of choices, minimum and bounds"),
    ],
)
def test_a_malformed_registry_entry_raises_naming_it(changes, message):
    entry = dict(name="toy", default=0.0, help="a toy", role="exploit", bounds=(0.0, 1.0))
    with pytest.raises(ValueError, match=rf"^{message}$"):
        Option(**{**entry, **changes})


def test_the_recipe_a_toy_option_reaches_every_derivation():
    """docs/options.md's recipe followed once, for an option that is not shipped: its registry
    entry, its LearnerConfig and ShapingOptions fields (here subclasses), and the registry passed
    to the same functions the shipped options go through."""
    toy = Option("toy_bonus", 0.0, "a toy exploit bonus", "exploit", bounds=(0.0, 1.0), flag="--toy-bonus",
                 alternative=0.5, compiled=(0.0,), compiled_note="scores no toy bonus")
    registry = OPTIONS + (toy,)

    @dataclasses.dataclass(frozen=True)
    class ToyConfig(LearnerConfig):
        toy_bonus: float = toy.default

    @dataclasses.dataclass(frozen=True)
    class ToyShaping(ShapingOptions):
        toy_bonus: float | torch.Tensor = toy.default

    # The derived field lists: the agent's (ShapingOptions'), the shaper's, the result record's.
    assert option_names(*SHAPING_ROLES, options=registry) == SHAPING_OPTIONS + ("toy_bonus",)
    assert option_names("exploit", options=registry)[-1] == "toy_bonus"
    assert option_record(ToyConfig(toy_bonus=0.25), registry) == {**LearnerConfig().options(), "toy_bonus": 0.25}
    assert ablation_alternatives(registry)[-1] == ("toy_bonus", 0.5)
    # The flag, and its one-line error.
    args = _parser(registry).parse_args(["--toy-bonus", "0.25", "--min-goals", "1"])
    assert options_from_arguments(args, registry) == {"min_goals": 1, "toy_bonus": 0.25}
    with pytest.raises(ValueError, match=r"^argument --toy-bonus: expected a finite number in \[0, 1\], got '2'$"):
        _parser(registry).parse_args(["--toy-bonus", "2"])
    # The config's validation.
    check_options(ToyConfig(toy_bonus=1.0), registry)
    with pytest.raises(ValueError, match=r"^toy_bonus: expected a finite number in \[0, 1\], got 2$"):
        check_options(ToyConfig(toy_bonus=2), registry)
    # The per-run encoding (batch "per_run": a [B] float64 tensor) and the compiled kernel's support.
    batch = ToyShaping.per_run([ToyShaping(toy_bonus=0.0), ToyShaping(toy_bonus=0.5)], registry=registry)
    assert batch.toy_bonus.dtype == torch.float64 and batch.toy_bonus.tolist() == [0.0, 0.5]
    assert kernel_refusal(batch.run_values(registry), registry) == (
        "the compiled loop scores no toy bonus, got toy_bonus=[0.0, 0.5] per run")
    assert kernel_refusal(ToyShaping.per_run([ToyShaping()] * 2, registry=registry).run_values(registry),
                                registry) is None


def test_the_specification_documents_every_option_and_its_values():
    text = (ROOT / "docs" / "algorithms.md").read_text()
    for o in OPTIONS:
        assert f"`{o.name}" in text, o.name
        for value in o.choices if not o.is_bool else ():
            assert f"{value}" in text, (o.name, value)
