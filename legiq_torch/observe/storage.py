"""The study's database (SQLAlchemy Core): the frozen study, the participants and their answers.

Any SQLAlchemy URL works (``postgresql+psycopg://...`` for a study shared on a server, with the
``postgres`` extra's driver); a plain path is a SQLite file, the embedded default, opened in WAL
mode with ``synchronous=FULL`` and a busy timeout, so readers never block the writer and a committed answer survives a killed server.
Every answer is one transaction that checks it against the participant's plan and writes it, or
writes nothing. Opening a database migrates it to the current schema
(:mod:`legiq_torch.observe.migrations`).

Examples:
    >>> storage = Storage("sqlite://")  # in memory
    >>> storage.create({"seed": 0, "stimuli": []}, {"per_group": 1, "pauses": 1})
    >>> storage.design()
    {'per_group': 1, 'pauses': 1}
"""

from __future__ import annotations

import json
import secrets
import time
from pathlib import Path

from sqlalchemy import (Column, Engine, Float, ForeignKey, Integer, MetaData, PrimaryKeyConstraint, String, Table,
                        Text, create_engine, event, func, select)
from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError, IntegrityError

from legiq_torch.observe.design import Question
from legiq_torch.observe.migrations import migrate

PARTICIPANT_ID_BYTES = 8  # 16 hex digits

# The current schema (migrations.SCHEMA_VERSION), as the queries see it.
_schema = MetaData()
study_table = Table("study", _schema, Column("key", String(16), primary_key=True), Column("document", Text))
participants = Table("participants", _schema, Column("id", String(32), primary_key=True),
                     Column("number", Integer, unique=True), Column("joined", Float))
answers = Table("answers", _schema, Column("participant", String(32), ForeignKey("participants.id")),
                Column("trial", Integer), Column("step", Integer), Column("stimulus", String(32)),
                Column("goal", Integer), Column("confidence", Float), Column("mode", String(8)),
                Column("answered", Float), Column("mode_confidence", Float), Column("response_ms", Integer),
                PrimaryKeyConstraint("participant", "trial", "step"))
ANSWER_COLUMNS = ("participant", "number", "trial", "step", "stimulus", "goal", "confidence", "mode",
                  "mode_confidence", "answered", "response_ms")


class UnknownParticipant(LookupError):
    """No participant of that id."""


class AnswerRefused(ValueError):
    """An answer that does not fit the participant's plan (already given, or for a step not shown)."""

    def __init__(self, message: str, duplicate: bool) -> None:
        super().__init__(message)
        self.duplicate = duplicate


def database_url(where: str | Path) -> str:
    """``where`` as a SQLAlchemy URL: a URL as given, a path as a SQLite file (a one-line
    ``ValueError`` for neither)."""
    text = str(where)
    if "://" not in text:
        return f"sqlite:///{Path(text).resolve()}"
    try:
        make_url(text)
    except ArgumentError as error:
        raise ValueError(f"--db: {text!r} is neither a file path nor a SQLAlchemy URL ({error})") from None
    return text


def shown_database(where: str | Path) -> str:
    """``where`` to print: a path as given, a URL with its password masked (``***``)."""
    text = str(where)
    return make_url(database_url(text)).render_as_string(hide_password=True) if "://" in text else text


def _sqlite_pragmas(connection, _record) -> None:
    cursor = connection.cursor()
    cursor.execute("PRAGMA journal_mode=WAL")
    cursor.execute("PRAGMA synchronous=FULL")
    cursor.execute("PRAGMA busy_timeout=10000")
    cursor.execute("PRAGMA foreign_keys=ON")
    cursor.close()


def open_engine(where: str | Path) -> Engine:
    """A SQLAlchemy engine on ``where`` (:func:`database_url`), SQLite in WAL mode."""
    url = database_url(where)
    try:
        engine = create_engine(url)
    except ImportError as error:  # the URL names a driver that is not installed
        raise ValueError(f"--db: {make_url(url).drivername}: the database driver is missing ({error}); for "
                         "postgresql+psycopg:// pip install 'legiq_torch[postgres]'") from None
    if engine.dialect.name == "sqlite":
        event.listen(engine, "connect", _sqlite_pragmas)
    return engine


class Storage:
    """The database of one study (:func:`open_engine` on ``where``, migrated on opening)."""

    def __init__(self, where: str | Path) -> None:
        self.engine = open_engine(where)
        migrate(self.engine)

    def check_empty(self) -> None:
        """A one-line ``ValueError`` if the database already holds a study."""
        with self.engine.connect() as connection:
            if connection.execute(select(func.count()).where(study_table.c.key == "study")).scalar_one():
                raise ValueError("--db: this database already holds a study; give a new file or URL")

    def create(self, study: dict, design: dict) -> None:
        """Freezes ``study`` and its ``design`` into a database that holds no study yet."""
        self.check_empty()
        with self.engine.begin() as connection:
            connection.execute(study_table.insert(), [{"key": "study", "document": json.dumps(study)},
                                                      {"key": "design", "document": json.dumps(design)}])

    def _document(self, key: str) -> dict:
        with self.engine.connect() as connection:
            text = connection.execute(select(study_table.c.document).where(study_table.c.key == key)).scalar()
        if text is None:
            raise ValueError("--db: this database holds no study (legiq observe create makes one)")
        return json.loads(text)

    def study(self) -> dict:
        return self._document("study")

    def design(self) -> dict:
        return self._document("design")

    def add_simulation(self, run: dict) -> None:
        """Records a run of simulated observers (its parameters), so the report says whose answers it holds."""
        with self.engine.begin() as connection:
            found = connection.execute(select(study_table.c.document).where(study_table.c.key == "simulations"))
            runs = json.loads(found.scalar() or "[]") + [run]
            connection.execute(study_table.delete().where(study_table.c.key == "simulations"))
            connection.execute(study_table.insert().values(key="simulations", document=json.dumps(runs)))

    def simulations(self) -> list[dict]:
        """The runs of simulated observers recorded so far (:meth:`add_simulation`)."""
        with self.engine.connect() as connection:
            found = connection.execute(select(study_table.c.document).where(study_table.c.key == "simulations"))
            return json.loads(found.scalar() or "[]")

    def join(self) -> tuple[str, int]:
        """A new anonymous participant: ``(id, number)``, the number counting from 0 in joining order."""
        while True:
            ident = secrets.token_hex(PARTICIPANT_ID_BYTES)
            try:
                with self.engine.begin() as connection:
                    number = connection.execute(select(func.coalesce(func.max(participants.c.number) + 1, 0)))
                    number = number.scalar_one()
                    connection.execute(participants.insert().values(id=ident, number=number, joined=time.time()))
                return ident, number
            except IntegrityError:  # another participant took the number at the same moment: draw again
                continue

    def participant_number(self, ident: str) -> int:
        with self.engine.connect() as connection:
            number = connection.execute(select(participants.c.number).where(participants.c.id == ident)).scalar()
        if number is None:
            raise UnknownParticipant(f"participant {ident!r}: no such participant in this study")
        return number

    def answered(self, ident: str) -> int:
        """How many questions participant ``ident`` has answered."""
        with self.engine.connect() as connection:
            return connection.execute(select(func.count()).where(answers.c.participant == ident)).scalar_one()

    def record(self, ident: str, plan: list[Question], answer: dict) -> int:
        """Writes ``answer`` (``trial``, ``step``, ``stimulus``, ``goal``, ``confidence``, ``mode``,
        ``mode_confidence``, ``response_ms``) of participant ``ident`` in one transaction, if it answers the participant's
        next question of ``plan``; else raises :class:`AnswerRefused` and writes nothing. The number of
        answers the participant has given, this one included."""
        with self.engine.begin() as connection:
            given = connection.execute(select(answers.c.trial, answers.c.step)
                                       .where(answers.c.participant == ident)).all()
            if (answer["trial"], answer["step"]) in {tuple(row) for row in given}:
                raise AnswerRefused(f"trial {answer['trial']} step {answer['step']}: already answered "
                                    "(an answer is given once)", duplicate=True)
            pending = plan[len(given)] if len(given) < len(plan) else None
            asked = Question(answer["trial"], answer["stimulus"], answer["step"])
            if asked != pending:
                expected = "none (the study is complete)" if pending is None else \
                    f"trial {pending.trial} step {pending.step} of stimulus {pending.stimulus}"
                raise AnswerRefused(f"trial {asked.trial} step {asked.step} of stimulus {asked.stimulus}: not the "
                                    f"question shown; the next question is {expected}", duplicate=False)
            try:
                connection.execute(answers.insert().values(participant=ident, answered=time.time(), **answer))
            except IntegrityError:  # the same answer in a concurrent request that committed first
                raise AnswerRefused(f"trial {asked.trial} step {asked.step}: already answered", duplicate=True) from None
        return len(given) + 1

    def answer_rows(self) -> list[dict]:
        """Every answer with its participant's number (``ANSWER_COLUMNS``), in participant and question order."""
        query = (select(answers.c.participant, participants.c.number, answers.c.trial, answers.c.step,
                        answers.c.stimulus, answers.c.goal, answers.c.confidence, answers.c.mode,
                        answers.c.mode_confidence, answers.c.answered, answers.c.response_ms)
                 .join(participants, participants.c.id == answers.c.participant)
                 .order_by(participants.c.number, answers.c.trial, answers.c.step))
        with self.engine.connect() as connection:
            return [dict(row._mapping) for row in connection.execute(query)]
