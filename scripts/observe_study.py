"""The committed simulated observer study (reports/study/) and the docs' screenshots (docs/images/).

    python scripts/observe_study.py [--participants 40] [--seed 0] [--out reports/study] [--images docs/images]

Runs ``legiq observe create --runs 3`` (fresh runs of both algorithms on the paper's tasks at sizes 3
and 5), ``simulate`` (simulated observers through a server on 127.0.0.1) and ``report`` into a
scratch database, then photographs with Playwright in headless Chromium (Debian's ``chromium``)
the study page at its first question and the report's main figure. Prints each step's seconds.
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

from legiq_torch.cli.commands import main as legiq

CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run"]


def screenshots(db: Path, figure: Path, images: Path) -> None:
    """The study page (a new participant's first question) and ``figure``, as PNGs in ``images``."""
    from playwright.sync_api import sync_playwright

    from legiq_torch.observe import Storage, make_app, served

    images.mkdir(parents=True, exist_ok=True)
    with served(make_app(Storage(db))) as url, sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_FLAGS)
        page = browser.new_page(viewport={"width": 760, "height": 900})
        page.goto(f"{url}/?step_ms=0")
        page.wait_for_selector("#question:not([hidden])")
        page.check("input[name=goal][value='1']")
        page.check("input[name=mode][value='exploit']")
        page.screenshot(path=str(images / "observe_study_page.png"), full_page=True)
        page.set_viewport_size({"width": 1040, "height": 460})
        page.goto(figure.resolve().as_uri())
        page.locator("img").screenshot(path=str(images / "observe_goal_accuracy.png"))
        browser.close()


def run(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--participants", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("reports/study"))
    parser.add_argument("--images", type=Path, default=Path("docs/images"))
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        db = Path(scratch) / "study.db"
        steps = [["create", "--db", db, "--runs", 3, "--seed", args.seed],
                 ["simulate", "--db", db, "--participants", args.participants, "--seed", args.seed],
                 ["report", "--db", db, "--out", args.out]]
        for step in steps:
            began = time.perf_counter()
            if legiq(["observe", *map(str, step)]):
                return 1
            print(f"  observe {step[0]}: {time.perf_counter() - began:.1f} s")
        screenshots(db, args.out / "figures" / "goal_accuracy.png", args.images)
    return 0


if __name__ == "__main__":
    sys.exit(run())
