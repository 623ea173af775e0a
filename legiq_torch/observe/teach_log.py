"""The teach mode's log in the study database: each teaching session and each label a person gave.

A session's row is written when it starts, each label in its own transaction before the learner
takes it (:mod:`legiq_torch.observe.teach_routes`), so the log holds what a person taught even
when the server's sessions, which live in its memory, are gone. The tables are schema version 3,
the seed 64 bits from version 4 (:mod:`legiq_torch.observe.migrations`).

Examples:
    >>> from legiq_torch.observe.storage import Storage
    >>> log = TeachLog(Storage("sqlite://"))
    >>> log.start("00000000000000aa", {"task": "classic", "size": 3, "algorithm": "original", "seed": 0,
    ...                                "consistency": 0.9})
    >>> log.record("00000000000000aa", {"move": 0, "episode": 0, "step": 0, "cell": 1, "action": 2, "goal": None,
    ...                                 "right": False})
    1
    >>> [(row["move"], row["action"], row["right"]) for row in log.labels("00000000000000aa")]
    [(0, 2, False)]
"""

from __future__ import annotations

import time

from sqlalchemy import BigInteger, Column, Float, ForeignKey, Integer, MetaData, PrimaryKeyConstraint, String, Table, func, select
from sqlalchemy.exc import IntegrityError

from legiq_torch.observe.storage import Storage

# The schema of migrations.SCHEMA_VERSION's teach tables, as the queries see them.
_schema = MetaData()
teach_sessions = Table("teach_sessions", _schema, Column("id", String(32), primary_key=True),
                       Column("task", String(32)), Column("size", Integer), Column("algorithm", String(16)),
                       Column("seed", BigInteger), Column("consistency", Float), Column("started", Float))
teach_labels = Table("teach_labels", _schema, Column("session", String(32), ForeignKey("teach_sessions.id")),
                     Column("move", Integer), Column("episode", Integer), Column("step", Integer),
                     Column("cell", Integer), Column("action", Integer), Column("goal", Integer),
                     Column("right", Integer), Column("labelled", Float), PrimaryKeyConstraint("session", "move"))
LABEL_COLUMNS = ("session", "move", "episode", "step", "cell", "action", "goal", "right", "labelled")


class LabelRefused(ValueError):
    """A label the log already holds (the same session and move)."""


class TeachLog:
    """The teach tables of ``storage``'s database."""

    def __init__(self, storage: Storage) -> None:
        self.engine = storage.engine

    def start(self, session: str, settings: dict) -> None:
        """Writes a new session ``session`` of ``settings`` (``task``, ``size``, ``algorithm``, ``seed``,
        ``consistency``), one transaction."""
        with self.engine.begin() as connection:
            connection.execute(teach_sessions.insert().values(id=session, started=time.time(), **settings))

    def record(self, session: str, label: dict) -> int:
        """Writes ``label`` (``move``, ``episode``, ``step``, ``cell``, ``action``, ``goal``, ``right``) of
        ``session`` in one transaction, or raises :class:`LabelRefused` (that move is labelled already)
        and writes nothing: the session's labels so far, this one included."""
        with self.engine.begin() as connection:
            try:
                connection.execute(teach_labels.insert().values(session=session, labelled=time.time(),
                                                                **{**label, "right": int(label["right"])}))
            except IntegrityError:
                raise LabelRefused(f"move {label['move']}: already labelled (a move is labelled once)") from None
            return connection.execute(select(func.count()).where(teach_labels.c.session == session)).scalar_one()

    def labels(self, session: str) -> list[dict]:
        """The labels of ``session`` (``LABEL_COLUMNS``, ``right`` a bool), in move order."""
        query = select(*(teach_labels.c[name] for name in LABEL_COLUMNS)).where(teach_labels.c.session == session)
        with self.engine.connect() as connection:
            rows = [dict(row._mapping) for row in connection.execute(query.order_by(teach_labels.c.move))]
        return [{**row, "right": bool(row["right"])} for row in rows]
