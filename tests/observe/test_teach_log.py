"""The teach log: a session's row, one transaction per label, a second label of a move refused."""

import pytest
from sqlalchemy import inspect, text

from legiq_torch.observe.storage import Storage
from legiq_torch.observe.teach_checks import MAX_SEED
from legiq_torch.observe.teach_log import LabelRefused, TeachLog

SETTINGS = {"task": "classic", "size": 3, "algorithm": "modified", "seed": 3, "consistency": 0.9}
LABEL = {"move": 4, "episode": 1, "step": 2, "cell": 3, "action": 1, "goal": 0, "right": True}


def test_labels_are_kept_in_move_order_and_survive_a_new_storage(database):
    log = TeachLog(Storage(database))
    log.start("00000000000000aa", SETTINGS)
    assert log.record("00000000000000aa", LABEL) == 1
    assert log.record("00000000000000aa", {**LABEL, "move": 2, "right": False, "goal": None}) == 2
    rows = TeachLog(Storage(database)).labels("00000000000000aa")  # a new connection reads them back
    assert [(r["move"], r["goal"], r["right"]) for r in rows] == [(2, None, False), (4, 0, True)]
    assert set(rows[0]) == {"session", "move", "episode", "step", "cell", "action", "goal", "right", "labelled"}
    assert {"teach_sessions", "teach_labels"} <= set(inspect(log.engine).get_table_names())


def test_a_second_label_of_a_move_is_refused_and_writes_nothing(database):
    log = TeachLog(Storage(database))
    log.start("00000000000000aa", SETTINGS)
    log.record("00000000000000aa", LABEL)
    with pytest.raises(LabelRefused, match=r"^move 4: already labelled \(a move is labelled once\)$"):
        log.record("00000000000000aa", {**LABEL, "right": False})
    assert [r["right"] for r in log.labels("00000000000000aa")] == [True]


def test_a_session_keeps_the_largest_seed_the_checks_allow(database):
    # MAX_SEED = 2**32 - 1 = 4294967295 needs more than PostgreSQL's 32-bit INTEGER (at most 2147483647).
    log = TeachLog(Storage(database))
    log.start("00000000000000ab", {**SETTINGS, "seed": MAX_SEED})
    with log.engine.connect() as connection:
        assert connection.execute(text("SELECT seed FROM teach_sessions")).scalar_one() == 4294967295
