"""The docs' screenshot of the teach page (docs/images/observe_teach_page.png).

    python scripts/teach_screenshot.py [--images docs/images]

Serves the teach page alone (it needs no study) on 127.0.0.1 over a scratch database, and with
Playwright in headless Chromium (Debian's ``chromium``) starts a session (classic 3, original, seed 0),
lets the agent make 40 moves, then 6 more, labels three of those (two wrong, one right) and
photographs the page.
"""

import argparse
import sys
import tempfile
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"]
BATCHES = (40, 6)  # the moves the agent makes before each look
# move -> the label the screenshot gives: moves 41 and 44 leave goal B's neighbour (1, 2), move 45 steps to it
LABELS = {41: "wrong", 44: "wrong", 45: "right"}


def screenshot(db: Path, images: Path) -> Path:
    """The teach page after a few moves and labels, as a PNG in ``images``."""
    from playwright.sync_api import sync_playwright

    from legiq_torch.observe import Storage, make_app, served
    from legiq_torch.observe.teach_routes import teach_routes

    images.mkdir(parents=True, exist_ok=True)
    out = images / "observe_teach_page.png"
    with served(make_app(Storage(db), pages=(("/teach", teach_routes),))) as url, sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
        page = browser.new_page(viewport={"width": 760, "height": 900})
        page.goto(f"{url}/teach/")
        page.wait_for_selector("#start:not([disabled])")
        page.click("#start")  # the defaults: classic, 3 x 3, original, seed 0
        page.wait_for_selector("#teaching:not([hidden])")
        for moves in BATCHES:
            shown = page.locator("#moves li").count()
            page.fill("#steps", str(moves))
            page.click("#advance")
            page.wait_for_selector(f"#moves li[data-move='{shown + moves - 1}']")
        for move, verdict in LABELS.items():
            page.click(f"#moves li[data-move='{move}'] button.{verdict}")
            page.wait_for_selector(f"#moves li[data-move='{move}'][data-labelled='{verdict}']")
        page.screenshot(path=str(out), full_page=True)
        browser.close()
    return out


def run(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=Path, default=Path("docs/images"))
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        db = Path(scratch) / "teach.db"
        print(f"wrote {screenshot(db, args.images)}")
    return 0


if __name__ == "__main__":
    sys.exit(run())
