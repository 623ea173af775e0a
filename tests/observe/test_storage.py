import threading

import pytest
from sqlalchemy import text

from legiq_torch.observe.design import Question
from legiq_torch.observe.storage import (AnswerRefused, Storage, UnknownParticipant, database_url, open_engine,
                                         shown_database)
from support_observe import stored_study

PLAN = [Question(0, "s003", 1), Question(1, "s005", 2)]


def _answer(question: Question, goal: int = 0) -> dict:
    return {"trial": question.trial, "step": question.step, "stimulus": question.stimulus, "goal": goal,
            "confidence": 0.75, "mode": "exploit", "mode_confidence": 0.5, "response_ms": 1200}


def test_a_path_is_a_sqlite_file_and_a_url_is_kept(tmp_path):
    assert database_url(tmp_path / "a.db") == f"sqlite:///{tmp_path / 'a.db'}"
    assert database_url("postgresql://user@localhost/study") == "postgresql://user@localhost/study"
    with pytest.raises(ValueError, match="neither a file path nor a SQLAlchemy URL"):
        database_url("no such://thing")


def test_a_url_is_shown_without_its_password_and_a_missing_driver_is_named(tmp_path):
    assert shown_database("postgresql+psycopg://study:secret@db.lab/study") == "postgresql+psycopg://study:***@db.lab/study"
    assert shown_database(tmp_path / "a.db") == str(tmp_path / "a.db")
    with pytest.raises(ValueError, match=r"^--db: mysql\+mysqldb: the database driver is missing \(No module named "
                                         r"'MySQLdb'\); for postgresql\+psycopg:// pip install 'legiq_torch\[postgres\]'$"):
        open_engine("mysql+mysqldb://study@db.lab/study")


def test_sqlite_runs_in_wal_mode_with_full_sync(tmp_path):
    storage = stored_study(tmp_path / "s.db")
    with storage.engine.connect() as connection:
        assert connection.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert connection.execute(text("PRAGMA synchronous")).scalar() == 2  # FULL


def test_a_database_holds_one_study(database):
    with pytest.raises(ValueError, match="holds no study"):
        Storage(database).study()
    storage = stored_study(database)
    with pytest.raises(ValueError, match="already holds a study"):
        storage.create(storage.study(), storage.design())


def test_participants_are_random_ids_numbered_in_joining_order(database):
    storage = stored_study(database)
    (a, na), (b, nb) = storage.join(), storage.join()
    assert (na, nb) == (0, 1) and a != b and len(a) == 16 and int(a, 16) >= 0
    assert storage.participant_number(b) == 1
    with pytest.raises(UnknownParticipant, match="no such participant"):
        storage.participant_number("0" * 16)


def test_an_answer_is_written_once_and_only_for_the_question_shown(database):
    storage = stored_study(database)
    ident, _ = storage.join()
    with pytest.raises(AnswerRefused, match="trial 1 step 2 of stimulus s005: not the question shown; the next "
                                            "question is trial 0 step 1 of stimulus s003") as refused:
        storage.record(ident, PLAN, _answer(PLAN[1]))
    assert not refused.value.duplicate and storage.answered(ident) == 0
    assert storage.record(ident, PLAN, _answer(PLAN[0])) == 1
    with pytest.raises(AnswerRefused, match="already answered") as refused:
        storage.record(ident, PLAN, _answer(PLAN[0], goal=1))
    assert refused.value.duplicate
    assert storage.record(ident, PLAN, _answer(PLAN[1])) == 2
    with pytest.raises(AnswerRefused, match="the next question is none .the study is complete."):
        storage.record(ident, PLAN, _answer(Question(2, "s001", 1)))
    rows = storage.answer_rows()
    assert [(r["trial"], r["step"], r["goal"], r["response_ms"]) for r in rows] == [(0, 1, 0, 1200), (1, 2, 0, 1200)]


def test_concurrent_submissions_of_one_answer_write_one_row(database):
    storage = stored_study(database)
    ident, _ = storage.join()
    outcomes, barrier = [], threading.Barrier(4)

    def submit():
        barrier.wait()
        try:
            outcomes.append(storage.record(ident, PLAN, _answer(PLAN[0])))
        except AnswerRefused as error:
            outcomes.append(error.duplicate)

    threads = [threading.Thread(target=submit) for _ in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sorted(outcomes, key=str) == sorted([1, True, True, True], key=str)
    assert storage.answered(ident) == 1


def test_simulations_are_recorded_in_order(database):
    storage = stored_study(database)
    assert storage.simulations() == []
    storage.add_simulation({"participants": 2})
    storage.add_simulation({"participants": 3})
    assert storage.simulations() == [{"participants": 2}, {"participants": 3}]


def test_a_participant_resumes_from_a_new_connection(database):
    first = stored_study(database)
    ident, _ = first.join()
    first.record(ident, PLAN, _answer(PLAN[0]))
    first.engine.dispose()  # the server stopped: its connections are gone
    again = Storage(database)
    assert (again.participant_number(ident), again.answered(ident)) == (0, 1)  # resumes at PLAN[1]
    assert again.record(ident, PLAN, _answer(PLAN[1], goal=1)) == 2
    assert [(r["trial"], r["goal"]) for r in again.answer_rows()] == [(0, 0), (1, 1)]
