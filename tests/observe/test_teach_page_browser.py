"""The teach page in headless Chromium (Playwright), served by ``legiq observe serve``: a person labels the
agent's moves wrong, and the agent learns otherwise than in a session of the same seed without labels."""

import pytest
from playwright.sync_api import sync_playwright

from legiq_torch.observe.storage import Storage
from legiq_torch.observe.teach_log import TeachLog
from support_browser import chromium, serving
from support_observe import stored_study

pytestmark = pytest.mark.slow
BATCHES, STEPS, TAUGHT = 4, 5, 2  # moves in batches of 5; the first 2 batches labelled wrong


def _teach(browser, url: str, label_wrong: bool) -> tuple[list[tuple[int, int]], list[tuple[int, int, int]], str]:
    """A session of classic 3, original, seed 0, stepped BATCHES times: its moves ``(cell, action)``, the advice
    table the page shows ``(cell, action, delta)`` and the session id."""
    context = browser.new_context()
    page = context.new_page()
    page.goto(f"{url}/teach/")
    page.wait_for_selector("#start:not([disabled])")
    page.select_option("#task", "classic")
    page.select_option("#size", "3")
    page.select_option("#algorithm", "original")
    page.fill("#seed", "0")
    page.click("#start")
    page.wait_for_selector("#teaching:not([hidden])")
    page.fill("#steps", str(STEPS))
    for batch in range(BATCHES):
        page.click("#advance")
        page.wait_for_function("n => document.querySelectorAll('#moves li').length === n", arg=(batch + 1) * STEPS)
        page.wait_for_selector("#advance:not([disabled])")
        if label_wrong and batch < TAUGHT:
            for move in range(batch * STEPS, (batch + 1) * STEPS):
                page.click(f"#moves li[data-move='{move}'] button.wrong")
                page.wait_for_selector(f"#moves li[data-move='{move}'][data-labelled='wrong']")
    moves = [(int(li.get_attribute("data-cell")), int(li.get_attribute("data-action")))
             for li in page.locator("#moves li").all()]
    advice = [(int(tr.get_attribute("data-cell")), int(tr.get_attribute("data-action")),
               int(tr.locator("td").last.inner_text())) for tr in page.locator("#advice tbody tr").all()]
    session = page.evaluate("sessionStorage.getItem('legiq-teach-session')")
    assert page.inner_text("#message") == ""
    context.close()
    return moves, advice, session


def test_wrong_labels_given_in_the_page_change_what_the_agent_learns(tmp_path):
    stored_study(tmp_path / "s.db")
    with serving(tmp_path / "s.db") as (url, _), sync_playwright() as playwright:
        browser = chromium(playwright)
        taught, taught_advice, session = _teach(browser, url, label_wrong=True)
        plain, plain_advice, _ = _teach(browser, url, label_wrong=False)
        browser.close()
    assert len(taught) == len(plain) == BATCHES * STEPS
    wrong = {}
    for cell, action in taught[: TAUGHT * STEPS]:
        wrong[cell, action] = wrong.get((cell, action), 0) - 1
    assert sorted(taught_advice) == sorted((c, a, d) for (c, a), d in wrong.items()) and plain_advice == []
    # the same moves until the taught agent stands in a cell it was taught about (by the labels of the batches
    # before the move's); there it moves otherwise
    first_taught = next(k for k in range(len(taught))
                        if taught[k][0] in {cell for cell, _ in taught[: min(k // STEPS, TAUGHT) * STEPS]})
    assert taught[:first_taught] == plain[:first_taught] and taught[first_taught] != plain[first_taught]
    labels = TeachLog(Storage(tmp_path / "s.db")).labels(session)  # each label in the log
    assert [(r["move"], r["cell"], r["action"], r["right"]) for r in labels] == [
        (k, *taught[k], False) for k in range(TAUGHT * STEPS)]
