"""The checks of the teach mode's request bodies, before anything runs or is written: each bad body
is a :class:`~legiq_torch.observe.answer_checks.BadAnswer` with its HTTP status (400 not a JSON
object, 413 too large, 422 a bad field) and one line naming the value and what was expected.

* a new session: ``task`` (a paper task), ``size`` (one of its layouts' sizes, at most
  ``MAX_TEACH_SIZE``), ``algorithm``, ``seed`` and optionally ``consistency``, the ``C`` in
  ``(0, 1]`` the agent assumes of the person (default ``DEFAULT_CONSISTENCY``);
* steps: ``steps``, how many moves the agent makes before it waits (1 to ``MAX_STEPS``);
* a label: ``move`` (the number of a move shown) and ``right`` (``true`` or ``false``).

Examples:
    >>> parse_label(b'{"move": 3, "right": false}')
    {'move': 3, 'right': False}
    >>> parse_steps(b'{"steps": 0}')
    Traceback (most recent call last):
    ...
    legiq_torch.observe.answer_checks.BadAnswer: steps: expected an integer in [1, 200], got 0
"""

from __future__ import annotations

import json

from legiq_torch.core.config import ALGORITHMS
from legiq_torch.core.layout_files import PAPER_TASKS, available_sizes
from legiq_torch.observe.answer_checks import BadAnswer, fraction_field, integer_field, json_object

MAX_TEACH_SIZE = 15  # the largest grid a person teaches by hand (225 cells)
MAX_STEPS = 200  # moves per request: a few episodes of the small grids
DEFAULT_CONSISTENCY = 0.8
MAX_SEED = 2**32 - 1


class TeachRefused(ValueError):
    """A request a session cannot take now (HTTP 409): a label for a move not shown, already labelled or
    with no goal to judge by, or steps after the last episode."""


def _fields(body: bytes, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict:
    """``body`` as a JSON object of the ``required`` fields and perhaps the ``optional`` ones, or a
    :class:`BadAnswer`."""
    fields = json_object(body)
    missing, unknown = [n for n in required if n not in fields], sorted(set(fields) - {*required, *optional})
    if missing or unknown:
        extra = f" (and {', '.join(optional)})" if optional else ""
        raise BadAnswer(f"body: expected the fields {', '.join(required)}{extra}, "
                        f"{'missing ' + ', '.join(missing) if missing else 'unknown ' + ', '.join(unknown)}")
    return fields


def _choice(fields: dict, name: str, choices) -> str:
    value = fields[name]
    if not isinstance(value, str) or value not in choices:
        raise BadAnswer(f"{name}: expected one of {', '.join(choices)}, got {json.dumps(value)[:40]}")
    return value


def parse_session(body: bytes) -> dict:
    """A new session's settings: ``task``, ``size``, ``algorithm``, ``seed``, ``consistency``."""
    fields = _fields(body, ("task", "size", "algorithm", "seed"), ("consistency",))
    task = _choice(fields, "task", PAPER_TASKS)
    sizes = [size for size in available_sizes(task) if size <= MAX_TEACH_SIZE]
    size = fields["size"]
    if isinstance(size, bool) or not isinstance(size, int) or size not in sizes:
        raise BadAnswer(f"size: expected one of {', '.join(map(str, sizes))} for task {task}, "
                        f"got {json.dumps(size)[:40]}")
    consistency = fraction_field({"consistency": fields.get("consistency", DEFAULT_CONSISTENCY)}, "consistency")
    if consistency == 0:
        raise BadAnswer("consistency: expected a number in (0, 1] (0 would make every label meaningless), got 0")
    return {"task": task, "size": size, "algorithm": _choice(fields, "algorithm", ALGORITHMS),
            "seed": integer_field(fields, "seed", 0, MAX_SEED), "consistency": consistency}


def parse_steps(body: bytes) -> int:
    """How many moves to make."""
    return integer_field(_fields(body, ("steps",)), "steps", 1, MAX_STEPS)


def parse_label(body: bytes) -> dict:
    """A label: ``move`` and ``right``."""
    fields = _fields(body, ("move", "right"))
    if not isinstance(fields["right"], bool):
        raise BadAnswer(f"right: expected true or false, got {json.dumps(fields['right'])[:40]}")
    return {"move": integer_field(fields, "move", 0, 10_000_000), "right": fields["right"]}
