"""The study page and its JSON API, one page of the web app (:mod:`legiq_torch.observe.app`).

* ``GET /`` the page, ``/static/...`` its script and style;
* ``POST /api/participants``: a new anonymous participant, ``{"participant": id}``;
* ``GET /api/participants/{id}/next``: the participant's next question (the layout without its
  goal distances, the cells shown so far, the trial and step) or ``{"done": true}``;
* ``POST /api/participants/{id}/answers``: one answer (:mod:`legiq_torch.observe.answer_checks`),
  written in one transaction if it answers the question shown.

What a participant is shown is blind: no algorithm, phase, exploration flag or goal. A refused
request is a 4xx with ``{"error": one line}`` and writes nothing: 400 not JSON, 404 an unknown
participant or stimulus, 409 a question already answered or not shown, 413 a body too large,
422 a bad field.
"""

from __future__ import annotations

from functools import lru_cache
from importlib.resources import files

from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse
from starlette.routing import BaseRoute, Mount, Route
from starlette.staticfiles import StaticFiles

from legiq_torch.observe.answer_checks import MAX_BODY_BYTES, PARTICIPANT_ID, BadAnswer, parse_answer
from legiq_torch.observe.design import StudyDesign
from legiq_torch.observe.storage import AnswerRefused, Storage, UnknownParticipant

STATIC = files("legiq_torch.observe") / "static"


def refused(status: int, message: str) -> JSONResponse:
    """A refusal: ``status`` with ``{"error": message}``."""
    return JSONResponse({"error": message}, status_code=status)


async def limited_body(request: Request) -> bytes:
    """The request's body, or a :class:`BadAnswer` (413) once it passes ``MAX_BODY_BYTES``."""
    declared = request.headers.get("content-length", "0")
    if not declared.isdigit() or int(declared) > MAX_BODY_BYTES:
        raise BadAnswer(f"body: content-length {declared[:20]}, expected at most {MAX_BODY_BYTES} bytes", status=413)
    body = b""
    async for chunk in request.stream():
        body += chunk
        if len(body) > MAX_BODY_BYTES:
            raise BadAnswer(f"body: over {MAX_BODY_BYTES} bytes", status=413)
    return body


class StudyPage:
    """The study page's handlers over ``storage``'s study (its plans cached per participant number)."""

    def __init__(self, storage: Storage) -> None:
        self.storage, self.study = storage, storage.study()
        self.design = StudyDesign(**storage.design())
        self.stimuli = {s["id"]: s for s in self.study["stimuli"]}
        self.layouts = {name: {k: layout[k] for k in ("size", "start", "goals", "walls")}
                        for name, layout in self.study["layouts"].items()}  # shown: no distances, no posterior
        self.plan = lru_cache(maxsize=4096)(lambda number: self.design.plan(self.study, number))

    def participant(self, request: Request) -> tuple[str, int]:
        """The id and number of the request's participant, or :class:`UnknownParticipant`."""
        ident = request.path_params["participant"]
        if not PARTICIPANT_ID.fullmatch(ident):
            raise UnknownParticipant(f"participant: expected 16 hex digits, got {ident[:40]!r}")
        return ident, self.storage.participant_number(ident)

    async def page(self, request: Request) -> FileResponse:
        return FileResponse(str(STATIC / "study.html"), media_type="text/html")

    async def join(self, request: Request) -> JSONResponse:
        ident, _ = await run_in_threadpool(self.storage.join)
        return JSONResponse({"participant": ident}, status_code=201)

    def question(self, request: Request) -> JSONResponse:
        """The participant's next question, or ``done``."""
        try:
            ident, number = self.participant(request)
        except UnknownParticipant as error:
            return refused(404, str(error))
        questions = self.plan(number)
        given = self.storage.answered(ident)
        if given >= len(questions):
            return JSONResponse({"done": True, "questions": len(questions)})
        question = questions[given]
        stimulus = self.stimuli[question.stimulus]
        return JSONResponse({"done": False, "question": given, "questions": len(questions),
                             "trial": question.trial, "trials": questions[-1].trial + 1,
                             "stimulus": question.stimulus, "step": question.step,
                             "layout": self.layouts[stimulus["layout"]],
                             "cells": stimulus["cells"][: question.step + 1]})

    async def next_question(self, request: Request) -> JSONResponse:
        return await run_in_threadpool(self.question, request)

    async def answer(self, request: Request) -> JSONResponse:
        try:
            ident, number = await run_in_threadpool(self.participant, request)
            given = parse_answer(await limited_body(request), self.study)
            count = await run_in_threadpool(self.storage.record, ident, self.plan(number), given)
        except UnknownParticipant as error:
            return refused(404, str(error))
        except BadAnswer as error:
            return refused(error.status, str(error))
        except AnswerRefused as error:
            return refused(409, str(error))
        return JSONResponse({"answered": count}, status_code=201)


def study_routes(storage: Storage) -> list[BaseRoute]:
    """The routes of the study page over ``storage``'s study."""
    page = StudyPage(storage)
    return [Route("/", page.page), Mount("/static", StaticFiles(directory=str(STATIC)), name="static"),
            Route("/api/participants", page.join, methods=["POST"]),
            Route("/api/participants/{participant}/next", page.next_question),
            Route("/api/participants/{participant}/answers", page.answer, methods=["POST"])]
