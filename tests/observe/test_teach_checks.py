"""The teach mode's bodies: a session's settings, the steps, a label; each bad one a 4xx with one line."""

import pytest

from legiq_torch.observe.answer_checks import BadAnswer
from legiq_torch.observe.teach_checks import parse_label, parse_session, parse_steps


def test_good_bodies_parse_with_the_default_consistency():
    assert parse_session(b'{"task": "behind", "size": 5, "algorithm": "modified", "seed": 7}') == {
        "task": "behind", "size": 5, "algorithm": "modified", "seed": 7, "consistency": 0.8}
    assert parse_session(b'{"task": "classic", "size": 3, "algorithm": "original", "seed": 0, "consistency": 1}')[
        "consistency"] == 1.0
    assert parse_steps(b'{"steps": 200}') == 200
    assert parse_label(b'{"move": 0, "right": true}') == {"move": 0, "right": True}


@pytest.mark.parametrize(("body", "status", "message"), [
    (b"{not json", 400, "body: expected a JSON object, got text that does not parse"),
    (b"[1, 2]", 400, "body: expected a JSON object, got a list"),
    (b'{"task": "classic"}', 422, "body: expected the fields task, size, algorithm, seed (and consistency), "
                                  "missing size, algorithm, seed"),
    (b'{"task": "classic", "size": 3, "algorithm": "original", "seed": 0, "C": 1}', 422,
     "body: expected the fields task, size, algorithm, seed (and consistency), unknown C"),
    (b'{"task": "../x", "size": 3, "algorithm": "original", "seed": 0}', 422,
     'task: expected one of classic, behind, between, got "../x"'),
    (b'{"task": "classic", "size": 51, "algorithm": "original", "seed": 0}', 422,
     "size: expected one of 3, 5, 9, 15 for task classic, got 51"),
    (b'{"task": "classic", "size": 3.0, "algorithm": "original", "seed": 0}', 422,
     "size: expected one of 3, 5, 9, 15 for task classic, got 3.0"),
    (b'{"task": "classic", "size": 3, "algorithm": "dqn", "seed": 0}', 422,
     'algorithm: expected one of original, modified, got "dqn"'),
    (b'{"task": "classic", "size": 3, "algorithm": "original", "seed": -1}', 422,
     "seed: expected an integer in [0, 4294967295], got -1"),
    (b'{"task": "classic", "size": 3, "algorithm": "original", "seed": 0, "consistency": 0}', 422,
     "consistency: expected a number in (0, 1] (0 would make every label meaningless), got 0"),
    (b'{"task": "classic", "size": 3, "algorithm": "original", "seed": 0, "consistency": 1.5}', 422,
     "consistency: expected a number in [0, 1], got 1.5"),
    (b" " * 1025, 413, "body: 1025 bytes, expected at most 1024"),
])
def test_a_bad_session_body_is_refused_in_one_line(body, status, message):
    with pytest.raises(BadAnswer) as refused:
        parse_session(body)
    assert (refused.value.status, str(refused.value)) == (status, message)


@pytest.mark.parametrize(("parse", "body", "message"), [
    (parse_steps, b'{"steps": 201}', "steps: expected an integer in [1, 200], got 201"),
    (parse_steps, b'{"steps": true}', "steps: expected an integer in [1, 200], got true"),
    (parse_label, b'{"move": 1, "right": "yes"}', 'right: expected true or false, got "yes"'),
    (parse_label, b'{"move": -1, "right": false}', "move: expected an integer in [0, 10000000], got -1"),
    (parse_label, b'{"move": 1}', "body: expected the fields move, right, missing right"),
])
def test_bad_steps_and_labels_are_refused_in_one_line(parse, body, message):
    with pytest.raises(BadAnswer, match="^" + message.replace("[", r"\[").replace("(", r"\(") + "$") as refused:
        parse(body)
    assert refused.value.status == 422
