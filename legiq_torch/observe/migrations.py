"""The study database's schema versions and the migrations between them.

``schema_version`` holds one row, the version the database is at; :func:`migrate` applies each
later migration in its own transaction, the version row with it, so a database is always at one
whole version. A migration spells out the schema of its own version (never the current table
definitions of :mod:`legiq_torch.observe.storage`), so an old database migrates the same way
whatever the code defines now.

* 1: the study document, the participants (random id, join number), the answers (one row per
  question, keyed by participant, trial and step);
* 2: how sure the participant is of the mode, ``mode_confidence`` (what makes the mode answers
  a graded score, for an AUC), and the answer's response time in the browser, ``response_ms``
  (both ``NULL`` for answers of version 1);
* 3: the teach mode's log (:mod:`legiq_torch.observe.teach_log`): its sessions (random id, task,
  size, algorithm, seed, the consistency the agent assumes) and each label a person gave (keyed by
  session and move: the move's episode, step, cell, action, the goal it was judged by, right or wrong);
* 4: a teach session's ``seed`` as a 64-bit integer, since the checks allow seeds up to ``2**32 - 1``
  (:data:`legiq_torch.observe.teach_checks.MAX_SEED`) and PostgreSQL's ``INTEGER`` holds 32 bits; SQLite's
  ``INTEGER`` holds 64 bits already, so there it changes nothing.
"""

from __future__ import annotations

import time

from sqlalchemy import (Column, Connection, Engine, Float, ForeignKey, Integer, MetaData, PrimaryKeyConstraint,
                        String, Table, Text, inspect, select, text, update)


def _version_one(connection: Connection) -> None:
    schema = MetaData()
    Table("study", schema, Column("key", String(16), primary_key=True), Column("document", Text, nullable=False))
    Table("participants", schema, Column("id", String(32), primary_key=True),
          Column("number", Integer, nullable=False, unique=True), Column("joined", Float, nullable=False))
    Table("answers", schema, Column("participant", String(32), ForeignKey("participants.id"), nullable=False),
          Column("trial", Integer, nullable=False), Column("step", Integer, nullable=False),
          Column("stimulus", String(32), nullable=False), Column("goal", Integer, nullable=False),
          Column("confidence", Float, nullable=False), Column("mode", String(8), nullable=False),
          Column("answered", Float, nullable=False), PrimaryKeyConstraint("participant", "trial", "step"))
    schema.create_all(connection)


def _version_two(connection: Connection) -> None:
    connection.execute(text("ALTER TABLE answers ADD COLUMN mode_confidence FLOAT"))
    connection.execute(text("ALTER TABLE answers ADD COLUMN response_ms INTEGER"))


def _version_three(connection: Connection) -> None:
    schema = MetaData()
    Table("teach_sessions", schema, Column("id", String(32), primary_key=True),
          Column("task", String(32), nullable=False), Column("size", Integer, nullable=False),
          Column("algorithm", String(16), nullable=False), Column("seed", Integer, nullable=False),
          Column("consistency", Float, nullable=False), Column("started", Float, nullable=False))
    Table("teach_labels", schema, Column("session", String(32), ForeignKey("teach_sessions.id"), nullable=False),
          Column("move", Integer, nullable=False), Column("episode", Integer, nullable=False),
          Column("step", Integer, nullable=False), Column("cell", Integer, nullable=False),
          Column("action", Integer, nullable=False), Column("goal", Integer), Column("right", Integer, nullable=False),
          Column("labelled", Float, nullable=False), PrimaryKeyConstraint("session", "move"))
    schema.create_all(connection)


def _version_four(connection: Connection) -> None:
    if connection.dialect.name != "sqlite":  # SQLite has no ALTER COLUMN, and needs none
        connection.execute(text("ALTER TABLE teach_sessions ALTER COLUMN seed TYPE BIGINT"))


# Version -> the migration that brings version - 1 to it.
MIGRATIONS = {1: _version_one, 2: _version_two, 3: _version_three, 4: _version_four}
SCHEMA_VERSION = max(MIGRATIONS)

_versions = MetaData()
schema_version = Table("schema_version", _versions, Column("version", Integer, nullable=False),
                       Column("migrated", Float, nullable=False))


def current_version(engine: Engine) -> int:
    """The version the database of ``engine`` is at (0: a new database)."""
    if not inspect(engine).has_table("schema_version"):
        return 0
    with engine.connect() as connection:
        return connection.execute(select(schema_version.c.version)).scalar_one()


def migrate(engine: Engine, target: int = SCHEMA_VERSION) -> int:
    """Brings the database of ``engine`` to version ``target``, one transaction per migration; the
    version it was at. A database of a later version than this code knows is refused (one line)."""
    began = current_version(engine)
    if began > SCHEMA_VERSION:
        raise ValueError(f"database: schema version {began}, newer than this legiq's {SCHEMA_VERSION}; "
                         "upgrade legiq_torch to open it")
    for version in range(began + 1, target + 1):
        with engine.begin() as connection:
            if version == 1:
                _versions.create_all(connection)
                connection.execute(schema_version.insert().values(version=0, migrated=time.time()))
            MIGRATIONS[version](connection)
            connection.execute(update(schema_version).values(version=version, migrated=time.time()))
    return began
