"""The documentation: every relative link in the README and docs/ leads to a file of the repository."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# [text](target) with a relative target (no scheme, no pure #anchor).
_LINK = re.compile(r"\]\((?!https?:|mailto:|#)([^)\s#]+)(?:#[^)]*)?\)")


def _documents() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def test_docs_folder_holds_the_specification_readings_metrics_and_index():
    names = {p.name for p in _documents()}
    assert {"README.md", "algorithms.md", "readings.md", "metrics.md", "reproduction.md"} <= names


def test_every_relative_link_resolves_to_a_file():
    broken = []
    for document in _documents():
        for number, line in enumerate(document.read_text(encoding="utf-8").splitlines(), start=1):
            for target in _LINK.findall(line):
                if not (document.parent / target).exists():
                    broken.append(f"{document.relative_to(ROOT)}:{number}: {target}")
    assert not broken, "links to missing files:\n" + "\n".join(broken)


def test_readme_stays_short():
    assert len((ROOT / "README.md").read_text(encoding="utf-8").splitlines()) <= 200
