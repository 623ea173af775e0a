"""The options registry: every specification option and configuration choice, once.

Each :class:`Option` holds a :class:`~legiq_torch.core.config.LearnerConfig`
field's name, its allowed values (choices, an integer minimum or a real
interval), default, command-line flag, help text, the alternative the ablation
runs, how a batch of runs holds it and the values the compiled kernel runs.
Everything else is derived from :data:`OPTIONS`: the config's validation
(:func:`check_options`), the command-line flags (:func:`add_option_arguments`),
the ablation (:func:`ablation_alternatives`), the option record of every result
(:func:`option_record`), the field lists of the agent and its shaper
(:func:`option_names`), the per-run encoding of
:meth:`~legiq_torch.core.scores.ShapingOptions.per_run` (:attr:`Option.batch`,
:meth:`Option.encode`) and what the compiled kernel cannot run
(:func:`kernel_refusal`). Each derivation takes the registry as an
argument (``OPTIONS`` by default). The rules behind each option are in
``docs/algorithms.md``, the registry's fields and the recipe for a new option
in ``docs/options.md``, why each default was chosen in ``docs/readings.md``.

The checks :func:`check_integer` and :func:`check_real` also validate the
numeric hyperparameters of the config; every check raises a one-line
``ValueError`` that starts with the field's name.

Examples:
    >>> option("q_squash").choices, option("q_squash").alternative
    (('logistic', 'paper'), 'paper')
    >>> ablation_alternatives()[0]
    ('distances', 'relaxed')
    >>> option("q_temperature").check(0)
    Traceback (most recent call last):
    ...
    ValueError: q_temperature: expected a finite number > 0, got 0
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
# configuration choice); "update" changes how the agent's tables learn;
# "legibility" how the legibility of a move is scored (LegibilityFeatures, read
# by the exploit and the explore choice); "exploit" how the exploit score
# combines legibility and Q (LegibilityShaper); "explore" how the modified
# algorithm's explore step picks an action (LeastLegibleExplorer). All but
# "learner" are specification options: recorded in every result and passed to
# both algorithms.
OPTION_ROLES = ("learner", "update", "legibility", "exploit", "explore")
# The roles of the specification options, and of the options of the action choice.
SPEC_ROLES = ("update", "legibility", "exploit", "explore")
SHAPING_ROLES = ("legibility", "exploit", "explore")
# How ShapingOptions.per_run holds an option of the action choice (SHAPING_ROLES) over a batch:
# "per_run" a [B] tensor of every run's value; "per_run_if_mixed" the one value
# where every run has it (so the batch computes only that value's rule), else a
# [B] tensor; "shared" one value for the whole batch (a batch mixing values is refused).
BATCH_MODES = ("per_run", "per_run_if_mixed", "shared")
# The command-line metavar of the options that are not a choice, by kind.
_METAVARS = {"bool": "{true,false}", "integer": "N", "real": "X"}


def check_integer(name: str, value: Any, minimum: int) -> int:
    """``value`` as an ``int`` if it is an integer ``>= minimum`` (not a bool, not a float), else a ``ValueError``."""
    try:
        number = operator.index(value)
    except TypeError:
        number = None
    if number is None or isinstance(value, bool) or number < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return number


def interval_text(low: float, high: float = math.inf, low_open: bool = False, high_open: bool = False) -> str:
    """The interval from ``low`` to ``high`` as the checks name it: ``">= 0"``, ``"> 0"``, ``"in (0, 1]"``."""
    if high == math.inf:
        return f"> {low:g}" if low_open else f">= {low:g}"
    return f"in {'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"


def check_real(name: str, value: Any, low: float, high: float = math.inf, low_open: bool = False,
               high_open: bool = False) -> float:
    """``value`` as a ``float`` if it is a finite real number in ``[low, high]`` (an end left out where it is open)."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (low < value if low_open else low <= value) and (value < high if high_open else value <= high)
    if not ok:
        raise ValueError(f"{name}: expected a finite number {interval_text(low, high, low_open, high_open)}, "
                         f"got {value!r}")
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
    """One config field that is an option: its values, default, flag, ablation, batching and compiled support.

    Attributes:
        name: the :class:`~legiq_torch.core.config.LearnerConfig` field.
        default: the default value.
        help: one line for ``--help`` and the docs.
        role: where it acts, one of :data:`OPTION_ROLES`.
        choices: the allowed values of a choice; ``(False, True)`` for a
            boolean; empty for an integer or a real option.
        minimum: an integer option's smallest value.
        bounds: a real option's ``(low, high)`` (``high`` may be ``math.inf``).
        open_ends: whether ``low`` and ``high`` are left out of a real option's interval.
        flag: the command-line flag, ``None`` for none.
        alternative: the value the ablation runs instead of the default,
            ``None`` where the option is not ablated.
        batch: how a batch of runs holds the option, one of :data:`BATCH_MODES`
            (read for the roles of :data:`SHAPING_ROLES`).
        compiled: the values the compiled kernel runs; ``None``: every value.
        compiled_note: what the compiled kernel does instead, completing
            "the compiled loop ..." in :func:`kernel_refusal`'s reason.
    """

    name: str
    default: Any
    help: str
    role: str
    choices: tuple = ()
    minimum: int | None = None
    bounds: tuple[float, float] | None = None
    open_ends: tuple[bool, bool] = (False, False)
    flag: str | None = None
    alternative: Any = None
    batch: str = "per_run"
    compiled: tuple | None = None
    compiled_note: str = ""

    def __post_init__(self) -> None:
        if self.role not in OPTION_ROLES:
            raise ValueError(f"role: expected one of {', '.join(OPTION_ROLES)}, got {self.role!r} for {self.name!r}")
        if self.batch not in BATCH_MODES:
            raise ValueError(f"batch: expected one of {', '.join(BATCH_MODES)}, got {self.batch!r} for {self.name!r}")
        if bool(self.choices) + (self.minimum is not None) + (self.bounds is not None) != 1:
            raise ValueError(f"{self.name}: expected exactly one of choices, minimum and bounds")

    @property
    def is_bool(self) -> bool:
        return self.choices == (False, True)

    @property
    def kind(self) -> str:
        """``"bool"``, ``"integer"``, ``"real"`` or ``"choice"``."""
        if self.is_bool:
            return "bool"
        if self.minimum is not None:
            return "integer"
        return "real" if self.bounds is not None else "choice"

    @property
    def expected(self) -> str:
        """What a value must be, as the one-line errors say it (a number option's)."""
        if self.kind == "integer":
            return f"an integer >= {self.minimum}"
        return f"a finite number {interval_text(*self.bounds, *self.open_ends)}"

    def check(self, value: Any) -> Any:
        """``value`` if it is allowed, else a one-line ``ValueError`` naming the field."""
        kind = self.kind
        if kind == "integer":
            return check_integer(self.name, value, self.minimum)
        if kind == "real":
            return check_real(self.name, value, *self.bounds, *self.open_ends)
        if kind == "bool":
            if not isinstance(value, bool):
                raise ValueError(f"{self.name}: expected True or False, got {value!r}")
            return value
        if not isinstance(value, str) or value not in self.choices:
            raise ValueError(f"{self.name}: expected one of {', '.join(map(repr, self.choices))}, got {value!r}")
        return value

    def parse(self, text: str) -> Any:
        """The option's value from command-line ``text`` (an ``argparse`` type)."""
        kind = self.kind
        if kind == "bool":
            return parse_bool(text)
        if kind in ("integer", "real"):
            try:
                return self.check(int(text) if kind == "integer" else float(text))
            except ValueError:
                raise argparse.ArgumentTypeError(f"expected {self.expected}, got {text!r}") from None
        return text

    def encode(self, value: Any) -> bool | int | float:
        """The number a per-run ``[B]`` tensor holds for ``value``: a boolean,
        integer or real value itself (as a Python ``bool``, ``int`` or ``float``);
        a choice its index in :attr:`choices`, as a bool where there are two
        (True for the second)."""
        kind = self.kind
        if kind != "choice":
            return {"bool": bool, "integer": operator.index, "real": float}[kind](value)
        index = self.choices.index(value)
        return bool(index) if len(self.choices) == 2 else index

    def decode(self, number: bool | int | float) -> Any:
        """The value a per-run entry ``number`` stands for (the inverse of :meth:`encode`)."""
        return self.choices[int(number)] if self.kind == "choice" else number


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
        "legibility", choices=(False, True), flag="--normalize", alternative=True,
    ),
    Option(
        "q_squash", "logistic", "squash of Q in the exploit score: 1/(1+e^-q), or the literal 1/(1+e^q) of Algorithm 1",
        "exploit", choices=("logistic", "paper"), flag="--q-squash", alternative="paper",
    ),
    Option(
        "unknown_score", "prior", "exploit score of an action without a legibility: P(E), or P(E) * squash(Q)",
        "exploit", choices=("prior", "prior_times_q"), flag="--unknown-score", alternative="prior_times_q",
    ),
    Option(
        "min_goals", 2, "known goals from which legibility shapes the exploit choice",
        "exploit", minimum=1, flag="--min-goals", alternative=1,
    ),
    Option(
        "legibility_score", "paper",
        "score of a move s -> x: the paper's legibility of the cell x, or a direction-aware score of the move: "
        "progress (the target's share of the move's progress over the known goals) or posterior_ratio "
        "(the change of the observer's posterior of the target, P(E|path+x) / P(E|path))",
        "legibility", choices=("paper", "progress", "posterior_ratio"), flag="--legibility-score",
        batch="per_run_if_mixed", compiled=("paper",), compiled_note="scores the paper's legibility",
    ),
    Option(
        "dtype", "float32", "float type of the Q and optimal-steps tables", "learner",
        choices=("float32", "float64"), flag="--dtype",
    ),
    # beta and tau of either exploit score (exploit_score); beta = tau = 1 is Algorithm 1. Not ablated
    # (docs/options.md); a batch may mix them (a [B] float64 tensor per run), e.g. a beta sweep.
    Option(
        "legibility_weight", 1.0,
        "weight beta of the legibility term of the exploit score: beta * log L (beta * log P(E) where L is "
        "unknown); 1 is Algorithm 1",
        "exploit", bounds=(0.0, math.inf), flag="--legibility-weight", batch="per_run_if_mixed",
    ),
    Option(
        "q_temperature", 1.0,
        "temperature tau of Q in the exploit score: squash(Q / tau), or softmax(Q / tau) of the policy score; "
        "1 is Algorithm 1",
        "exploit", bounds=(0.0, math.inf), open_ends=(True, False), flag="--q-temperature", batch="per_run_if_mixed",
    ),
    Option(
        "exploit_score", "paper",
        "exploit score where legibility shapes: the paper's beta * log L + log squash(Q / tau), or the shaped "
        "policy log softmax(Q / tau) + beta * log L, whose two terms are on one scale",
        "exploit", choices=("paper", "policy"), flag="--exploit-score", batch="per_run_if_mixed",
    ),
    Option(
        "explore_rule", "least_legible",
        "explore step of the modified algorithm: untried moves, unknown distances, then the least legible move; "
        "or a uniformly random move (the original algorithm's)",
        "explore", choices=("least_legible", "uniform"), flag="--explore-rule", batch="per_run_if_mixed",
    ),
)
_BY_NAME = {o.name: o for o in OPTIONS}


def option_names(*roles: str, options: tuple[Option, ...] = OPTIONS) -> tuple[str, ...]:
    """The names of the options of ``roles`` (:data:`OPTION_ROLES`), in registry order.

    Examples:
        >>> option_names("exploit")
        ('q_squash', 'unknown_score', 'min_goals', 'legibility_weight', 'q_temperature', 'exploit_score')
    """
    return tuple(o.name for o in options if o.role in roles)


# The specification options: recorded in every result, passed to both algorithms.
SPEC_OPTIONS = option_names(*SPEC_ROLES)
# The options of the action choice (the fields of ShapingOptions; a batch holds each as its batch mode says).
SHAPING_OPTIONS = option_names(*SHAPING_ROLES)


def option(name: str) -> Option:
    """The registry entry of ``name``; a ``KeyError`` naming the known options otherwise."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"unknown option {name!r}; expected one of {', '.join(_BY_NAME)}") from None


def check_options(config: Any, options: tuple[Option, ...] = OPTIONS) -> None:
    """Checks ``config``'s field of every option (:meth:`Option.check`): a one-line
    ``ValueError`` naming the first bad one."""
    for o in options:
        o.check(getattr(config, o.name))


def option_record(config: Any, options: tuple[Option, ...] = OPTIONS) -> dict[str, Any]:
    """The specification options of ``config`` by name, in registry order (the ``options`` record of every result)."""
    return {name: getattr(config, name) for name in option_names(*SPEC_ROLES, options=options)}


def ablation_alternatives(options: tuple[Option, ...] = OPTIONS) -> tuple[tuple[str, Any], ...]:
    """``(name, alternative)`` of each ablated option, in registry order.

    Examples:
        >>> [name for name, _ in ablation_alternatives()]
        ['distances', 'normalize', 'q_squash', 'unknown_score', 'min_goals']
    """
    return tuple((o.name, o.alternative) for o in options if o.alternative is not None)


def kernel_refusal(values: dict[str, Any], options: tuple[Option, ...] = OPTIONS) -> str | None:
    """Why the compiled kernel cannot run ``values`` (``None``: it can): the one-line reason
    naming the first option, in registry order, with a value outside its :attr:`Option.compiled`.

    ``values`` maps option names to a value, or to the list of every run's value
    of a batch that mixes them (:meth:`~legiq_torch.core.scores.ShapingOptions.run_values`);
    names outside the registry are ignored.

    Examples:
        >>> kernel_refusal({"legibility_score": "paper", "legibility_weight": 0.5}) is None
        True
        >>> kernel_refusal({"legibility_score": "progress"})
        "the compiled loop scores the paper's legibility, got legibility_score='progress'"
        >>> kernel_refusal({"legibility_score": ["paper", "posterior_ratio"]})
        "the compiled loop scores the paper's legibility, got legibility_score=indices [0, 2] per run"
    """
    for o in options:
        if o.compiled is None or o.name not in values:
            continue
        value = values[o.name]
        per_run = isinstance(value, list)
        if all(v in o.compiled for v in (value if per_run else [value])):
            continue
        note = o.compiled_note or f"runs only {o.name} in {o.compiled}"
        if per_run:
            shown = f"{'indices ' if o.kind == 'choice' else ''}{[o.encode(v) for v in value]} per run"
        else:
            shown = repr(value)
        return f"the compiled loop {note}, got {o.name}={shown}"
    return None


def add_option_arguments(parser: argparse.ArgumentParser, options: tuple[Option, ...] = OPTIONS) -> None:
    """Adds a flag for each option that has one; an absent flag leaves its value ``None``.

    Examples:
        >>> parser = argparse.ArgumentParser()
        >>> add_option_arguments(parser)
        >>> options_from_arguments(parser.parse_args(["--normalize", "true", "--legibility-weight", "0.5"]))
        {'normalize': True, 'legibility_weight': 0.5}
    """
    for o in options:
        if o.flag is None:
            continue
        kind = "specification option" if o.role in SPEC_ROLES else "configuration"
        text = f"{o.help} ({kind}; default: {str(o.default).lower() if o.is_bool else o.default})"
        if o.kind == "choice":
            parser.add_argument(o.flag, dest=o.name, choices=o.choices, default=None, help=text)
        else:
            parser.add_argument(o.flag, dest=o.name, type=o.parse, default=None, metavar=_METAVARS[o.kind], help=text)


def options_from_arguments(args: argparse.Namespace, options: tuple[Option, ...] = OPTIONS) -> dict[str, Any]:
    """The options given on the command line (flags added by :func:`add_option_arguments`)."""
    return {o.name: getattr(args, o.name) for o in options if o.flag is not None and getattr(args, o.name) is not None}
