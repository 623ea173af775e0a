"""The teach mode, one page of the web app (:mod:`legiq_torch.observe.app`), mounted at ``/teach``:
a person gives the agent feedback live while it learns (policy shaping, docs/advise.md).

* ``GET /`` the page, ``/static/...`` its script and style;
* ``GET /api/options``: the tasks and sizes a session can teach, the algorithms, the defaults;
* ``POST /api/sessions``: a new session (:func:`~legiq_torch.observe.teach_checks.parse_session`),
  ``{"session": id, "layout", "settings", "state"}``;
* ``GET /api/sessions/{id}``: the session's layout, settings, state and the moves shown (each with
  ``labelled``: ``null`` or the label given), for a reload;
* ``POST /api/sessions/{id}/steps`` ``{"steps": n}``: the agent's next ``n`` moves and its state;
* ``POST /api/sessions/{id}/labels`` ``{"move": m, "right": bool}``: a label for a move shown,
  written to the log (:mod:`legiq_torch.observe.teach_log`) in one transaction, then given to the learner.

The sessions live in the server's memory (the oldest is dropped past ``MAX_SESSIONS``); the log keeps
each session and its labels. A refused request is a 4xx with ``{"error": one line}`` and changes
nothing: 400 not JSON, 404 an unknown session, 409 a move not shown, already labelled or with no
goal to judge by, or steps after the last episode, 413 a body too large, 422 a bad field.
"""

from __future__ import annotations

import functools
import secrets
import threading
from collections import OrderedDict

from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse
from starlette.routing import BaseRoute, Mount, Route
from starlette.staticfiles import StaticFiles

from legiq_torch.core.config import ALGORITHMS
from legiq_torch.core.layout_files import PAPER_TASKS, available_sizes
from legiq_torch.observe.answer_checks import PARTICIPANT_ID, BadAnswer
from legiq_torch.observe.storage import Storage
from legiq_torch.observe.study_routes import STATIC, limited_body, refused
from legiq_torch.observe.teach_checks import (DEFAULT_CONSISTENCY, MAX_STEPS, MAX_TEACH_SIZE, TeachRefused,
                                              parse_label, parse_session, parse_steps)
from legiq_torch.observe.teach_log import LabelRefused, TeachLog

MAX_SESSIONS = 64  # the sessions kept in memory (each a learner of one run: tables of a few kB)
SESSION_ID_BYTES = 8  # 16 hex digits, as a participant's


class UnknownSession(LookupError):
    """No session of that id in this server's memory."""


def _refusals(handler):
    """``handler`` with its refusals as 4xx answers: a bad body, an unknown session, a refused label or step."""

    @functools.wraps(handler)
    async def answered(self, request: Request) -> JSONResponse:
        try:
            return await handler(self, request)
        except BadAnswer as error:
            return refused(error.status, str(error))
        except UnknownSession as error:
            return refused(404, str(error))
        except (TeachRefused, LabelRefused) as error:
            return refused(409, str(error))

    return answered


class TeachPage:
    """The teach page's handlers: the sessions in memory and the log in ``storage``'s database."""

    def __init__(self, storage: Storage) -> None:
        self.log = TeachLog(storage)
        self.sessions: OrderedDict[str, object] = OrderedDict()  # id -> TeachingSession, oldest first
        self.guard = threading.Lock()  # over self.sessions

    def session(self, request: Request):
        """The ``(id, TeachingSession)`` of the request, or :class:`UnknownSession`."""
        ident = request.path_params["session"]
        if not PARTICIPANT_ID.fullmatch(ident):
            raise UnknownSession(f"session: expected 16 hex digits, got {ident[:40]!r}")
        with self.guard:
            found = self.sessions.get(ident)
        if found is None:
            raise UnknownSession(f"session {ident!r}: no such teaching session on this server (sessions live in "
                                 "its memory); start a new one")
        return ident, found

    async def page(self, request: Request) -> FileResponse:
        return FileResponse(str(STATIC / "teach.html"), media_type="text/html")

    async def options(self, request: Request) -> JSONResponse:
        sizes = {task: [size for size in available_sizes(task) if size <= MAX_TEACH_SIZE] for task in PAPER_TASKS}
        return JSONResponse({"tasks": sizes, "algorithms": list(ALGORITHMS), "consistency": DEFAULT_CONSISTENCY,
                             "max_steps": MAX_STEPS})

    def open(self, settings: dict) -> tuple[str, object]:
        """A new session of ``settings``, logged, kept in memory: ``(id, session)``."""
        from legiq_torch.observe.teach_sessions import TeachingSession  # deferred: torch loads on the first session

        made, ident = TeachingSession(settings), secrets.token_hex(SESSION_ID_BYTES)
        self.log.start(ident, settings)
        with self.guard:
            self.sessions[ident] = made
            if len(self.sessions) > MAX_SESSIONS:
                self.sessions.popitem(last=False)
        return ident, made

    @_refusals
    async def start(self, request: Request) -> JSONResponse:
        settings = parse_session(await limited_body(request))
        ident, made = await run_in_threadpool(self.open, settings)
        return JSONResponse({"session": ident, "layout": made.layout(), "settings": made.settings,
                             "state": made.view()}, status_code=201)

    @_refusals
    async def show(self, request: Request) -> JSONResponse:
        ident, found = self.session(request)
        labels = {row["move"]: row["right"] for row in await run_in_threadpool(self.log.labels, ident)}
        with found.lock:
            moves = [{**move, "labelled": labels.get(move["move"])} for move in found.moves]
            return JSONResponse({"session": ident, "layout": found.layout(), "settings": found.settings,
                                 "state": found.view(), "moves": moves})

    def _advance(self, found, steps: int) -> dict:
        with found.lock:
            return {"moves": found.advance(steps), "state": found.view()}

    @_refusals
    async def steps(self, request: Request) -> JSONResponse:
        steps = parse_steps(await limited_body(request))
        _, found = self.session(request)
        return JSONResponse(await run_in_threadpool(self._advance, found, steps))

    def _label(self, ident: str, found, given: dict) -> dict:
        with found.lock:
            label = found.label(given["move"], given["right"])
            count = self.log.record(ident, label)  # written before the learner takes it: a failure changes nothing
            found.take(label)
            return {"labels": count, "state": found.view()}

    @_refusals
    async def label(self, request: Request) -> JSONResponse:
        given = parse_label(await limited_body(request))
        ident, found = self.session(request)
        return JSONResponse(await run_in_threadpool(self._label, ident, found, given), status_code=201)


def teach_routes(storage: Storage) -> list[BaseRoute]:
    """The routes of the teach page, its labels logged in ``storage``'s database."""
    page = TeachPage(storage)
    return [Route("/", page.page), Mount("/static", StaticFiles(directory=str(STATIC)), name="static"),
            Route("/api/options", page.options),
            Route("/api/sessions", page.start, methods=["POST"]),
            Route("/api/sessions/{session}", page.show),
            Route("/api/sessions/{session}/steps", page.steps, methods=["POST"]),
            Route("/api/sessions/{session}/labels", page.label, methods=["POST"])]
