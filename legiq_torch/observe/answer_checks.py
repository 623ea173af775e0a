"""The checks of a submitted answer, before anything is written: each bad body is a
:class:`BadAnswer` with its HTTP status and one line naming the value and what was expected.

An answer is a JSON object of exactly ``trial``, ``step``, ``stimulus``, ``goal``, ``confidence``
(of the goal, in [0, 1]), ``mode``, ``mode_confidence`` (in [0, 1]: 0 a guess, 1 sure) and
optionally ``response_ms``, at most ``MAX_BODY_BYTES``. Whether it answers the
question the participant was shown is the storage's check, in the transaction that writes it.

Examples:
    >>> study = {"stimuli": [{"id": "s000", "layout": "classic_3"}], "layouts": {"classic_3": {"goals": [6, 8]}}}
    >>> body = (b'{"trial": 0, "step": 1, "stimulus": "s000", "goal": 1, "confidence": 0.5, "mode": "explore", '
    ...         b'"mode_confidence": 1}')
    >>> parse_answer(body, study)["goal"]
    1
    >>> parse_answer(b'{"trial": 0, "step": 1, "stimulus": "../etc", "goal": 1}', study)
    Traceback (most recent call last):
    ...
    legiq_torch.observe.answer_checks.BadAnswer: stimulus: expected an id of 1 to 32 lowercase letters, digits or '-', got "../etc"
"""

from __future__ import annotations

import json
import re

MAX_BODY_BYTES = 1024
STIMULUS_ID = re.compile(r"[a-z0-9][a-z0-9-]{0,31}")
PARTICIPANT_ID = re.compile(r"[0-9a-f]{16}")
MODES = ("explore", "exploit")
_REQUIRED = ("trial", "step", "stimulus", "goal", "confidence", "mode", "mode_confidence")
_MAX_RESPONSE_MS = 24 * 3600 * 1000


class BadAnswer(ValueError):
    """A refused body: ``status`` (400 not JSON, 413 too large, 422 a bad field) and the message."""

    def __init__(self, message: str, status: int = 422) -> None:
        super().__init__(message)
        self.status = status


def integer_field(body: dict, name: str, low: int, high: int) -> int:
    """``body[name]``, an integer in ``[low, high]``, or a :class:`BadAnswer` naming it."""
    value = body[name]
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise BadAnswer(f"{name}: expected an integer in [{low}, {high}], got {json.dumps(value)[:40]}")
    return value


def fraction_field(body: dict, name: str) -> float:
    """``body[name]``, a number in ``[0, 1]``, as a float, or a :class:`BadAnswer` naming it."""
    value = body[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
        raise BadAnswer(f"{name}: expected a number in [0, 1], got {json.dumps(value)[:40]}")
    return float(value)


def json_object(body: bytes) -> dict:
    """``body`` (at most ``MAX_BODY_BYTES``) parsed as a JSON object, or a :class:`BadAnswer` (413, 400)."""
    if len(body) > MAX_BODY_BYTES:
        raise BadAnswer(f"body: {len(body)} bytes, expected at most {MAX_BODY_BYTES}", status=413)
    try:
        parsed = json.loads(body)
    except (ValueError, UnicodeDecodeError):
        raise BadAnswer("body: expected a JSON object, got text that does not parse", status=400) from None
    if not isinstance(parsed, dict):
        raise BadAnswer(f"body: expected a JSON object, got a {type(parsed).__name__}", status=400)
    return parsed


def parse_answer(body: bytes, study: dict) -> dict:
    """The answer in ``body`` as a dict of the storage's columns, or a :class:`BadAnswer`."""
    answer = json_object(body)
    stimulus = answer.get("stimulus")
    if not isinstance(stimulus, str) or not STIMULUS_ID.fullmatch(stimulus):
        raise BadAnswer(f"stimulus: expected an id of 1 to 32 lowercase letters, digits or '-', "
                        f"got {json.dumps(stimulus)[:40]}")
    missing = [name for name in _REQUIRED if name not in answer]
    unknown = sorted(set(answer) - {*_REQUIRED, "response_ms"})
    if missing or unknown:
        raise BadAnswer(f"body: expected the fields {', '.join(_REQUIRED)} (and response_ms), "
                        f"{'missing ' + ', '.join(missing) if missing else 'unknown ' + ', '.join(unknown)}")
    found = {s["id"]: s for s in study["stimuli"]}.get(stimulus)
    if found is None:
        raise BadAnswer(f"stimulus: {stimulus!r} is not a stimulus of this study", status=404)
    goals = len(study["layouts"][found["layout"]]["goals"])
    if answer["mode"] not in MODES:
        raise BadAnswer(f"mode: expected one of {', '.join(MODES)}, got {json.dumps(answer['mode'])[:40]}")
    response = answer.get("response_ms")
    return {"trial": integer_field(answer, "trial", 0, 10_000), "step": integer_field(answer, "step", 1, 10_000),
            "stimulus": stimulus, "goal": integer_field(answer, "goal", 0, goals - 1),
            "confidence": fraction_field(answer, "confidence"), "mode": answer["mode"],
            "mode_confidence": fraction_field(answer, "mode_confidence"),
            "response_ms": None if response is None else integer_field(answer, "response_ms", 0, _MAX_RESPONSE_MS)}
