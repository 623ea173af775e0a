"""The options registry: every specification option and configuration choice, once.

Each :class:`Option` holds a :class:`~legiq_torch.core.config.LearnerConfig`
field's name, its allowed values, default, command-line flag, help text and
the alternative the ablation runs. The config's validation, the command-line
flags (:func:`add_option_arguments`), the ablation
(:func:`ablation_alternatives`) and the option record of every result
(:data:`SPEC_OPTIONS`) are built from :data:`OPTIONS`. The rules behind each
option are in ``docs/algorithms.md``; why each default was chosen is in
``docs/readings.md``.

The checks :func:`check_integer` and :func:`check_real` also validate the
numeric hyperparameters of the config; every check raises a one-line
``ValueError`` that starts with the field's name.

Examples:
    >>> option("q_squash").choices, option("q_squash").alternative
    (('logistic', 'paper'), 'paper')
    >>> ablation_alternatives()[0]
    ('distances', 'relaxed')
    >>> check_integer("episodes", 1.5, minimum=1)
    Traceback (most recent call last):
    ...
    ValueError: episodes: expected an integer >= 1, got 1.5
"""

from __future__ import annotations

import argparse
import math
import numbers
import operator
from dataclasses import dataclass
from typing import Any

# Where an option acts: "learner" picks the learner or its number type (a
# configuration choice); "update" changes how the agent's tables learn and
# "shaping" how it chooses actions (both are specification options, recorded
# in every result and ablated).
ROLES = ("learner", "update", "shaping")


def check_integer(name: str, value: Any, minimum: int) -> int:
    """``value`` as an ``int`` if it is an integer ``>= minimum`` (not a bool, not a float), else a ``ValueError``."""
    try:
        number = operator.index(value)
    except TypeError:
        number = None
    if number is None or isinstance(value, bool) or number < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return number


def check_real(name: str, value: Any, low: float, high: float = math.inf, low_open: bool = False) -> float:
    """``value`` as a ``float`` if it is a finite real number in ``[low, high]`` (``(low, high]`` with ``low_open``)."""
    if low_open:
        interval = f"in ({low:g}, {high:g}]" if high < math.inf else f"> {low:g}"
    else:
        interval = f"in [{low:g}, {high:g}]" if high < math.inf else f">= {low:g}"
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (low < value if low_open else low <= value) and value <= high
    if not ok:
        raise ValueError(f"{name}: expected a finite number {interval}, got {value!r}")
    return float(value)


def parse_bool(text: str) -> bool:
    """A command-line boolean: ``true/1/yes`` or ``false/0/no`` (any case)."""
    lowered = text.lower()
    if lowered in ("true", "1", "yes"):
        return True
    if lowered in ("false", "0", "no"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


@dataclass(frozen=True)
class Option:
    """One config field that is a choice: its values, default, flag and ablation alternative.

    Attributes:
        name: the :class:`~legiq_torch.core.config.LearnerConfig` field.
        default: the default value.
        help: one line for ``--help`` and the docs.
        role: where it acts, one of :data:`ROLES`.
        choices: the allowed values; ``(False, True)`` for a boolean, empty
            for an integer option.
        minimum: an integer option's smallest value.
        flag: the command-line flag, ``None`` for none.
        alternative: the value the ablation runs instead of the default,
            ``None`` where the option is not ablated.
    """

    name: str
    default: Any
    help: str
    role: str
    choices: tuple = ()
    minimum: int | None = None
    flag: str | None = None
    alternative: Any = None

    @property
    def is_bool(self) -> bool:
        return self.choices == (False, True)

    def check(self, value: Any) -> Any:
        """``value`` if it is allowed, else a one-line ``ValueError`` naming the field."""
        if self.minimum is not None:
            return check_integer(self.name, value, self.minimum)
        if self.is_bool:
            if not isinstance(value, bool):
                raise ValueError(f"{self.name}: expected True or False, got {value!r}")
            return value
        if not isinstance(value, str) or value not in self.choices:
            raise ValueError(f"{self.name}: expected one of {', '.join(map(repr, self.choices))}, got {value!r}")
        return value

    def parse(self, text: str) -> Any:
        """The option's value from command-line ``text`` (an ``argparse`` type)."""
        if self.is_bool:
            return parse_bool(text)
        if self.minimum is not None:
            try:
                return check_integer(self.name, int(text), self.minimum)
            except ValueError:
                raise argparse.ArgumentTypeError(f"expected an integer >= {self.minimum}, got {text!r}") from None
        return text


OPTIONS: tuple[Option, ...] = (
    Option(
        "algorithm", "modified", "the learner: plain Q-learning or legibility shaping", "learner",
        choices=("original", "modified"),
    ),
    Option(
        "distances", "paper",
        "optimal-steps table D: the paper's backward and forward propagation, "
        "or exact shortest paths on the transitions seen",
        "update", choices=("paper", "relaxed"), flag="--distances", alternative="relaxed",
    ),
    Option(
        "normalize", False, "divide the legibility score by its sum over the known goals (Dragan et al.)",
        "shaping", choices=(False, True), flag="--normalize", alternative=True,
    ),
    Option(
        "q_squash", "logistic", "squash of Q in the exploit score: 1/(1+e^-q), or the literal 1/(1+e^q) of Algorithm 1",
        "shaping", choices=("logistic", "paper"), flag="--q-squash", alternative="paper",
    ),
    Option(
        "unknown_score", "prior", "exploit score of an action without a legibility: P(E), or P(E) * squash(Q)",
        "shaping", choices=("prior", "prior_times_q"), flag="--unknown-score", alternative="prior_times_q",
    ),
    Option(
        "min_goals", 2, "known goals from which legibility shapes the exploit choice",
        "shaping", minimum=1, flag="--min-goals", alternative=1,
    ),
    Option(
        "legibility_score", "paper",
        "score of a move s -> x: the paper's legibility of the cell x, or a direction-aware score of the move: "
        "progress (the target's share of the move's progress over the known goals) or posterior_ratio "
        "(the change of the observer's posterior of the target, P(E|path+x) / P(E|path))",
        "shaping", choices=("paper", "progress", "posterior_ratio"), flag="--legibility-score",
    ),
    Option(
        "dtype", "float32", "float type of the Q and optimal-steps tables", "learner",
        choices=("float32", "float64"), flag="--dtype",
    ),
)
_BY_NAME = {o.name: o for o in OPTIONS}
# The specification options: recorded in every result, ablated, passed to both algorithms.
SPEC_OPTIONS = tuple(o.name for o in OPTIONS if o.role != "learner")
# The options that change only the action choice (per-run shaping options).
SHAPING_OPTIONS = tuple(o.name for o in OPTIONS if o.role == "shaping")


def option(name: str) -> Option:
    """The registry entry of ``name``; a ``KeyError`` naming the known options otherwise."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown option {name!r}; expected one of {', '.join(_BY_NAME)}") from None


def ablation_alternatives() -> tuple[tuple[str, Any], ...]:
    """``(name, alternative)`` of each ablated option, in registry order.

    Examples:
        >>> [name for name, _ in ablation_alternatives()]
        ['distances', 'normalize', 'q_squash', 'unknown_score', 'min_goals']
    """
    return tuple((o.name, o.alternative) for o in OPTIONS if o.alternative is not None)


def add_option_arguments(parser: argparse.ArgumentParser) -> None:
    """Adds a flag for each option that has one; an absent flag leaves its value ``None``.

    Examples:
        >>> parser = argparse.ArgumentParser()
        >>> add_option_arguments(parser)
        >>> options_from_arguments(parser.parse_args(["--normalize", "true", "--min-goals", "1"]))
        {'normalize': True, 'min_goals': 1}
    """
    for o in OPTIONS:
        if o.flag is None:
            continue
        kind = "specification option" if o.role != "learner" else "configuration"
        text = f"{o.help} ({kind}; default: {str(o.default).lower() if o.is_bool else o.default})"
        if o.is_bool or o.minimum is not None:
            metavar = "{true,false}" if o.is_bool else "N"
            parser.add_argument(o.flag, dest=o.name, type=o.parse, default=None, metavar=metavar, help=text)
        else:
            parser.add_argument(o.flag, dest=o.name, choices=o.choices, default=None, help=text)


def options_from_arguments(args: argparse.Namespace) -> dict[str, Any]:
    """The options given on the command line (flags added by :func:`add_option_arguments`)."""
    return {o.name: getattr(args, o.name) for o in OPTIONS if o.flag is not None and getattr(args, o.name) is not None}
