import pytest
from sqlalchemy import inspect, text

from legiq_torch.observe.migrations import SCHEMA_VERSION, current_version, migrate
from legiq_torch.observe.storage import Storage, open_engine


def test_a_new_database_is_migrated_to_the_current_version(database):
    engine = open_engine(database)
    assert current_version(engine) == 0
    assert migrate(engine) == 0 and current_version(engine) == SCHEMA_VERSION == 4
    assert migrate(engine) == 4  # nothing left to do
    columns = {c["name"] for c in inspect(engine).get_columns("answers")}
    assert {"mode_confidence", "response_ms"} <= columns


def test_a_version_one_database_keeps_its_answers_through_the_migration(database):
    engine = open_engine(database)
    migrate(engine, target=1)
    with engine.begin() as connection:
        connection.execute(text("INSERT INTO participants VALUES ('00000000000000aa', 0, 1.0)"))
        connection.execute(text("INSERT INTO answers VALUES ('00000000000000aa', 0, 1, 's000', 1, 0.5, 'explore', 2.0)"))
    assert current_version(engine) == 1
    rows = Storage(database).answer_rows()  # opening migrates
    assert current_version(engine) == 4
    assert rows == [{"participant": "00000000000000aa", "number": 0, "trial": 0, "step": 1, "stimulus": "s000",
                     "goal": 1, "confidence": 0.5, "mode": "explore", "mode_confidence": None, "answered": 2.0,
                     "response_ms": None}]


def test_a_database_of_a_later_version_is_refused(database):
    engine = open_engine(database)
    migrate(engine)
    with engine.begin() as connection:
        connection.execute(text("UPDATE schema_version SET version = 9"))
    with pytest.raises(ValueError, match="schema version 9, newer than this legiq's 4"):
        migrate(engine)


def test_a_version_three_database_keeps_its_teach_sessions_and_takes_64_bit_seeds(database):
    engine = open_engine(database)
    migrate(engine, target=3)
    with engine.begin() as connection:
        connection.execute(text("INSERT INTO teach_sessions VALUES ('00000000000000aa', 'classic', 3, 'original', "
                                "7, 0.9, 1.0)"))
    migrate(engine)
    with engine.begin() as connection:
        connection.execute(text("INSERT INTO teach_sessions VALUES ('00000000000000ab', 'classic', 3, 'original', "
                                "4294967295, 0.9, 2.0)"))  # 2**32 - 1, over PostgreSQL's 32-bit INTEGER
        seeds = connection.execute(text("SELECT seed FROM teach_sessions ORDER BY started")).scalars().all()
    assert seeds == [7, 4294967295]
