"""The teach page's API over a real uvicorn: sessions, moves, labels into the log and the learner, and the
refusals (4xx, one line, nothing written)."""

import httpx
import pytest

from legiq_torch.observe.app import make_app
from legiq_torch.observe.server import served
from legiq_torch.observe.teach_log import TeachLog
from support_observe import stored_study

START = {"task": "classic", "size": 3, "algorithm": "original", "seed": 0}


@pytest.fixture(scope="module")
def teach(tmp_path_factory):
    """One server for the module's tests (each starts its own sessions)."""
    storage = stored_study(tmp_path_factory.mktemp("teach") / "s.db")
    with served(make_app(storage)) as url, httpx.Client(base_url=f"{url}/teach") as client:
        yield TeachLog(storage), client


def _start(client, **changes) -> dict:
    response = client.post("/api/sessions", json={**START, **changes})
    assert response.status_code == 201, response.text
    return response.json()


def _steps(client, session: str, steps: int) -> list[dict]:
    response = client.post(f"/api/sessions/{session}/steps", json={"steps": steps})
    assert response.status_code == 200, response.text
    return response.json()["moves"]


def test_the_page_its_scripts_and_the_options_are_served(teach):
    _, client = teach
    bare = client.get(str(client.base_url).rstrip("/"))  # /teach, an absolute URL
    assert bare.status_code == 307 and bare.headers["location"].endswith("/teach/")
    page = client.get("/")
    assert page.status_code == 200 and "Teach the robot" in page.text and "static/teach.js" in page.text
    assert [client.get(f"/static/{name}").status_code for name in ("teach.js", "api.js", "study.css")] == [200] * 3
    assert client.get("/api/options").json() == {
        "tasks": {"classic": [3, 5, 9, 15], "behind": [3, 5, 9, 15], "between": [3, 5, 9, 15]},
        "algorithms": ["original", "modified"], "consistency": 0.8, "max_steps": 200}


def test_a_session_starts_moves_and_logs_each_label(teach):
    log, client = teach
    started = _start(client, consistency=0.9)
    ident = started["session"]
    assert started["layout"] == {"size": 3, "start": 1, "goals": [6, 8], "walls": []}
    assert started["settings"] == {**START, "consistency": 0.9}
    assert (started["state"]["moves"], started["state"]["labels"], started["state"]["cell"]) == (0, 0, 1)
    moves = _steps(client, ident, 4)
    assert [m["move"] for m in moves] == [0, 1, 2, 3] and moves[0]["cell"] == 1
    assert set(moves[0]) == {"move", "episode", "step", "cell", "action", "next_cell", "explore", "target",
                             "goal_entered"}
    response = client.post(f"/api/sessions/{ident}/labels", json={"move": 1, "right": False})
    assert response.status_code == 201 and response.json()["labels"] == 1
    assert response.json()["state"]["advice"][0][moves[1]["cell"]][moves[1]["action"]] == -1
    rows = log.labels(ident)
    assert [{k: r[k] for k in ("move", "episode", "step", "cell", "action", "goal", "right")} for r in rows] == [
        {"move": 1, "episode": 0, "step": 1, "cell": moves[1]["cell"], "action": moves[1]["action"], "goal": None,
         "right": False}]
    shown = client.get(f"/api/sessions/{ident}").json()  # a reload: the moves and their labels
    assert [m["labelled"] for m in shown["moves"]] == [None, False, None, None]
    assert shown["state"]["labels"] == 1 and shown["settings"] == started["settings"]


def test_wrong_labels_change_the_moves_from_the_first_labelled_cell_on(teach):
    _, client = teach
    taught, plain = _start(client)["session"], _start(client)["session"]  # the same seed
    taught_moves, plain_moves, advised_cells, first_advised = [], [], set(), None
    for batch in range(6):
        moves = _steps(client, taught, 5)
        if first_advised is None:
            first_advised = next((m["move"] for m in moves if m["cell"] in advised_cells), None)
        taught_moves += moves
        plain_moves += _steps(client, plain, 5)
        if batch < 2:  # the first ten moves labelled wrong
            for move in moves:
                assert client.post(f"/api/sessions/{taught}/labels", json={"move": move["move"],
                                                                          "right": False}).status_code == 201
                advised_cells.add(move["cell"])
    pairs = [((a["cell"], a["action"]), (b["cell"], b["action"])) for a, b in zip(taught_moves, plain_moves)]
    differs = next(k for k, (a, b) in enumerate(pairs) if a != b)
    # the same moves until the agent stands in a cell it was taught about; there it chooses otherwise
    assert first_advised is not None and differs == first_advised
    taught_state = client.get(f"/api/sessions/{taught}").json()["state"]
    plain_state = client.get(f"/api/sessions/{plain}").json()["state"]
    assert sum(d for row in taught_state["advice"][0] for d in row) == -10 and taught_state["labels"] == 10
    assert plain_state["advice"] == [[[0] * 4] * 9] and plain_state["labels"] == 0


def test_bad_requests_are_4xx_with_one_line_and_change_nothing(teach):
    log, client = teach
    ident = _start(client)["session"]
    _steps(client, ident, 3)
    assert client.post(f"/api/sessions/{ident}/labels", json={"move": 0, "right": True}).status_code == 201
    cases = [
        (f"/api/sessions/{ident}/labels", b"{x", 400, "body: expected a JSON object, got text that does not parse"),
        (f"/api/sessions/{ident}/labels", b'{"move": 3, "right": true}', 409,
         "move 3: not shown (the session has shown moves 0 to 2)"),
        (f"/api/sessions/{ident}/labels", b'{"move": 0, "right": false}', 409,
         "move 0: already labelled (a move is labelled once)"),
        (f"/api/sessions/{ident}/labels", b'{"move": 1, "right": 1}', 422, "right: expected true or false, got 1"),
        (f"/api/sessions/{ident}/labels", b" " * 2000, 413, "body: content-length 2000, expected at most 1024 bytes"),
        ("/api/sessions/00000000000000ff/labels", b'{"move": 0, "right": true}', 404,
         "session '00000000000000ff': no such teaching session on this server (sessions live in its memory); "
         "start a new one"),
        ("/api/sessions/..etc/steps", b'{"steps": 1}', 404, "session: expected 16 hex digits, got '..etc'"),
        (f"/api/sessions/{ident}/steps", b'{"steps": 0}', 422, "steps: expected an integer in [1, 200], got 0"),
        ("/api/sessions", b'{"task": "classic", "size": 4, "algorithm": "original", "seed": 0}', 422,
         "size: expected one of 3, 5, 9, 15 for task classic, got 4"),
    ]
    for path, body, status, message in cases:
        response = client.post(path, content=body, headers={"content-type": "application/json"})
        assert (response.status_code, response.json()) == (status, {"error": message}), path
    assert [(r["move"], r["right"]) for r in log.labels(ident)] == [(0, True)]
    state = client.get(f"/api/sessions/{ident}").json()["state"]
    assert (state["moves"], state["labels"], sum(abs(d) for row in state["advice"][0] for d in row)) == (3, 1, 1)
    assert client.get("/api/sessions/00000000000000ff").status_code == 404
