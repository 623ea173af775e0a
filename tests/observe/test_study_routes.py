import json

import httpx
import pytest

from legiq_torch.observe.app import make_app
from legiq_torch.observe.answer_checks import MAX_BODY_BYTES
from legiq_torch.observe.server import served
from support_observe import stored_study


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """One server for the module's tests (each joins as its own participants)."""
    storage = stored_study(tmp_path_factory.mktemp("routes") / "s.db", per_group=1, pauses=2)
    with served(make_app(storage)) as url, httpx.Client(base_url=url) as client:  # uvicorn on 127.0.0.1
        yield storage, client


def _answer(question: dict, **changes) -> dict:
    return {"trial": question["trial"], "step": question["step"], "stimulus": question["stimulus"], "goal": 0,
            "confidence": 0.5, "mode": "explore", "mode_confidence": 0.5, **changes}


def _join(client) -> str:
    response = client.post("/api/participants")
    assert response.status_code == 201
    return response.json()["participant"]


def test_the_page_and_its_script_are_served(study):
    _, client = study
    page = client.get("/")
    assert page.status_code == 200 and "Where is the robot going?" in page.text and "static/study.js" in page.text
    assert client.get("/static/study.js").status_code == 200
    assert client.get("/static/../storage.py").status_code == 404


def test_a_question_shows_the_grid_and_the_cells_so_far_and_nothing_blind(study):
    storage, client = study
    ident = _join(client)
    question = client.get(f"/api/participants/{ident}/next").json()
    assert set(question) == {"done", "question", "questions", "trial", "trials", "stimulus", "step", "layout", "cells"}
    assert set(question["layout"]) == {"size", "start", "goals", "walls"}
    stimulus = next(s for s in storage.study()["stimuli"] if s["id"] == question["stimulus"])
    assert question["cells"] == stimulus["cells"][: question["step"] + 1]
    assert (question["question"], question["questions"], question["trials"]) == (0, 8, 4)  # 4 groups x 2 pauses


def test_a_participant_answers_every_question_and_a_new_request_resumes(study):
    storage, client = study
    ident = _join(client)
    seen = []
    while True:
        question = client.get(f"/api/participants/{ident}/next").json()
        if question["done"]:
            break
        again = client.get(f"/api/participants/{ident}/next").json()  # a reload: the same question
        assert again == question
        response = client.post(f"/api/participants/{ident}/answers", json=_answer(question))
        assert response.status_code == 201 and response.json() == {"answered": len(seen) + 1}
        seen.append((question["trial"], question["step"]))
    assert question == {"done": True, "questions": 8}
    assert [(r["trial"], r["step"]) for r in storage.answer_rows() if r["participant"] == ident] == seen


def _refusal(client, ident: str, body: bytes, status: int, message: str, storage) -> None:
    before = storage.answer_rows()
    response = client.post(f"/api/participants/{ident}/answers", content=body,
                           headers={"content-type": "application/json"})
    assert response.status_code == status, response.text
    assert message in response.json()["error"]
    assert storage.answer_rows() == before  # nothing written


def test_bad_requests_are_4xx_with_one_line_and_write_nothing(study):
    storage, client = study
    ident = _join(client)
    question = client.get(f"/api/participants/{ident}/next").json()
    good = _answer(question)
    _refusal(client, ident, b'{"trial": 0, "step":', 400, "does not parse", storage)
    _refusal(client, ident, json.dumps({**good, "goal": 5}).encode(), 422, "goal: expected an integer in [0, 1]", storage)
    _refusal(client, ident, json.dumps({**good, "pad": "x" * MAX_BODY_BYTES}).encode(), 413, "expected at most", storage)
    _refusal(client, ident, json.dumps({**good, "stimulus": "../s000"}).encode(), 422, "stimulus: expected an id", storage)
    _refusal(client, "0123456789abcdef", json.dumps(good).encode(), 404, "no such participant", storage)
    _refusal(client, "not-an-id", json.dumps(good).encode(), 404, "expected 16 hex digits", storage)
    later = {**good, "step": good["step"] + 1}
    _refusal(client, ident, json.dumps(later).encode(), 409, "not the question shown", storage)
    other = next(s["id"] for s in storage.study()["stimuli"] if s["id"] != good["stimulus"])
    _refusal(client, ident, json.dumps({**good, "stimulus": other}).encode(), 409, "not the question shown", storage)
    assert client.post(f"/api/participants/{ident}/answers", json=good).status_code == 201
    _refusal(client, ident, json.dumps(good).encode(), 409, "already answered", storage)  # the same answer again
    assert client.get("/api/participants/0123456789abcdef/next").status_code == 404


def test_two_participants_get_their_own_plans(study):
    _, client = study
    a, b = _join(client), _join(client)
    qa = client.get(f"/api/participants/{a}/next").json()
    client.post(f"/api/participants/{a}/answers", json=_answer(qa))
    assert client.get(f"/api/participants/{b}/next").json()["question"] == 0
    assert client.get(f"/api/participants/{a}/next").json()["question"] == 1
