import json
import re

import pytest

from legiq_torch.observe.answer_checks import MAX_BODY_BYTES, BadAnswer, parse_answer
from support_observe import tiny_study

GOOD = {"trial": 0, "step": 1, "stimulus": "s000", "goal": 1, "confidence": 0.5, "mode": "explore",
        "mode_confidence": 1}


def _refused(body, study=None) -> BadAnswer:
    with pytest.raises(BadAnswer) as error:
        parse_answer(body if isinstance(body, bytes) else json.dumps(body).encode(), study or tiny_study())
    return error.value


def test_a_good_answer_becomes_the_storage_s_columns():
    assert parse_answer(json.dumps({**GOOD, "response_ms": 900}).encode(), tiny_study()) == {
        "trial": 0, "step": 1, "stimulus": "s000", "goal": 1, "confidence": 0.5, "mode": "explore",
        "mode_confidence": 1.0, "response_ms": 900}
    assert parse_answer(json.dumps(GOOD).encode(), tiny_study())["response_ms"] is None


@pytest.mark.parametrize("body, status, message", [
    (b"{not json", 400, "body: expected a JSON object, got text that does not parse"),
    (b"\xff\xfe", 400, "does not parse"),
    (b"[1, 2]", 400, "body: expected a JSON object, got a list"),
    ({**GOOD, "stimulus": "../../etc/passwd"}, 422, "stimulus: expected an id of 1 to 32 lowercase"),
    ({**GOOD, "stimulus": "s000/../s001"}, 422, "stimulus: expected an id"),
    ({**GOOD, "stimulus": 3}, 422, "stimulus: expected an id"),
    ({**GOOD, "stimulus": "s999"}, 404, "stimulus: 's999' is not a stimulus of this study"),
    ({k: v for k, v in GOOD.items() if k != "mode"}, 422, "missing mode"),
    ({**GOOD, "admin": True}, 422, "unknown admin"),
    ({**GOOD, "goal": 2}, 422, r"goal: expected an integer in \[0, 1\], got 2"),  # classic 3 has 2 goals
    ({**GOOD, "goal": True}, 422, "goal: expected an integer"),
    ({**GOOD, "step": 0}, 422, "step: expected an integer in"),
    ({**GOOD, "confidence": 1.5}, 422, r"confidence: expected a number in \[0, 1\], got 1.5"),
    ({**GOOD, "mode_confidence": "high"}, 422, "mode_confidence: expected a number"),
    ({**GOOD, "mode": "both"}, 422, 'mode: expected one of explore, exploit, got "both"'),
    ({**GOOD, "response_ms": -1}, 422, "response_ms: expected an integer"),
])
def test_each_bad_body_is_refused_with_its_status_and_one_line(body, status, message):
    error = _refused(body)
    assert error.status == status and "\n" not in str(error)
    assert re.search(message, str(error)), str(error)


def test_an_oversized_body_is_413_before_it_is_parsed():
    error = _refused(b" " * (MAX_BODY_BYTES + 1))
    assert error.status == 413 and str(error) == f"body: {MAX_BODY_BYTES + 1} bytes, expected at most {MAX_BODY_BYTES}"
