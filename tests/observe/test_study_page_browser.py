"""The study page in headless Chromium (Playwright): a participant completes a short study, the
answers land in the database, a reload resumes, two participants at once, a killed server."""

import os
import signal

import pytest
from playwright.sync_api import sync_playwright

from legiq_torch.observe.storage import Storage
from support_browser import answer_shown_question, chromium, serving, start_server
from support_observe import stored_study

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def browser():
    with sync_playwright() as playwright:
        launched = chromium(playwright)
        yield launched
        launched.close()


def _open(browser, url):
    context = browser.new_context()
    page = context.new_page()
    page.goto(f"{url}/?step_ms=0")
    return context, page


def test_a_participant_completes_a_study_and_the_answers_land_in_the_database(tmp_path, browser):
    storage = stored_study(tmp_path / "s.db", per_group=1, pauses=1)  # 4 episodes, one question each
    with serving(tmp_path / "s.db") as (url, _):
        context, page = _open(browser, url)
        page.wait_for_selector("#grid .cell.robot")
        assert page.locator("#grid .cell").count() == 9 and page.locator("#grid .goal").all_inner_texts() == ["A", "B"]
        asked = [answer_shown_question(page, goal=g % 2, mode=("explore", "exploit")[g % 2]) for g in range(4)]
        assert asked[0] == "Episode 1 of 4 · question 1 of 4" and asked[3] == "Episode 4 of 4 · question 4 of 4"
        page.wait_for_selector("#done:not([hidden])")
        context.close()
    rows = storage.answer_rows()
    assert [(r["trial"], r["goal"], r["mode"], r["confidence"]) for r in rows] == [
        (0, 0, "explore", 0.8), (1, 1, "exploit", 0.8), (2, 0, "explore", 0.8), (3, 1, "exploit", 0.8)]
    assert all(r["response_ms"] is not None and r["mode_confidence"] == 0.5 for r in rows)


def test_a_reload_resumes_at_the_next_question_and_two_participants_answer_at_once(tmp_path, browser):
    storage = stored_study(tmp_path / "s.db", per_group=1, pauses=1)
    with serving(tmp_path / "s.db") as (url, _):
        (first, a), (second, b) = _open(browser, url), _open(browser, url)  # two contexts: two participants
        answer_shown_question(a)
        answer_shown_question(b, goal=1)
        answer_shown_question(a)
        a.reload()
        a.wait_for_selector("#question:not([hidden])")
        assert a.inner_text("#progress").endswith("question 3 of 4")
        for page in (a, b, a, b, b):
            answer_shown_question(page)
        for page in (a, b):
            page.wait_for_selector("#done:not([hidden])")
        first.close()
        second.close()
    rows = storage.answer_rows()
    assert sorted({r["number"] for r in rows}) == [0, 1] and len(rows) == 8
    assert [r["trial"] for r in rows if r["number"] == 0] == [0, 1, 2, 3]


def test_a_killed_server_loses_no_committed_answer(tmp_path, browser):
    storage = stored_study(tmp_path / "s.db", per_group=1, pauses=1)
    with serving(tmp_path / "s.db") as (url, server):
        context, page = _open(browser, url)
        answer_shown_question(page)
        answer_shown_question(page)
        os.kill(server.pid, signal.SIGKILL)  # no shutdown, no checkpoint of the WAL
        server.wait(10)
        assert [r["trial"] for r in Storage(tmp_path / "s.db").answer_rows()] == [0, 1]
        port = int(url.rsplit(":", 1)[1])
        again = start_server(tmp_path / "s.db", port)  # the same origin: the page keeps its participant
        try:
            page.reload()
            page.wait_for_selector("#question:not([hidden])")
            assert page.inner_text("#progress").endswith("question 3 of 4")
            answer_shown_question(page)
        finally:
            again.kill()
            again.wait(10)
        context.close()
    assert [r["trial"] for r in storage.answer_rows()] == [0, 1, 2]
