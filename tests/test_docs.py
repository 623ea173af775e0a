"""The documentation: every relative link in the README and docs/ leads to a file of the repository."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest
import torch
from torchrl.collectors import BaseCollector
from torchrl.envs import EnvBase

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


# A block preceded by this comment is shown, not run; the comment says why.
_NOT_RUN = re.compile(r"<!-- not run: (.+?) -->")


def _examples(document: Path) -> tuple[list[str], list[str]]:
    """The ``python`` blocks of ``document`` in order, and the reasons of those marked not run."""
    blocks, reasons, lines = [], [], document.read_text(encoding="utf-8").splitlines()
    for number, line in enumerate(lines):
        if line.strip() != "```python":
            continue
        end = lines.index("```", number + 1)
        marker = _NOT_RUN.search(lines[number - 1]) if number else None
        (reasons.append(marker.group(1)) if marker else blocks.append("\n".join(lines[number + 1:end])))
    return blocks, reasons


@pytest.mark.slow
@pytest.mark.parametrize("name", [p.relative_to(ROOT).as_posix() for p in _documents() if _examples(p)[0]])
def test_every_example_of_a_document_runs_in_order(name, tmp_path, monkeypatch):
    # The blocks of one document run top to bottom in one namespace (a later block may use an
    # earlier one's names), in a scratch folder for the files they write.
    monkeypatch.chdir(tmp_path)
    torch.manual_seed(0)
    namespace: dict = {"__name__": "__docs__"}
    try:
        for number, block in enumerate(_examples(ROOT / name)[0]):
            with contextlib.redirect_stdout(io.StringIO()):
                exec(compile(block, f"{name} example {number + 1}", "exec"), namespace)
    finally:  # a failing block must not leave a ParallelEnv's workers holding the test run open
        for value in namespace.values():
            if isinstance(value, BaseCollector):
                value.shutdown()
            elif isinstance(value, EnvBase) and not value.is_closed:
                value.close()


def test_every_example_shown_but_not_run_says_why():
    for document in _documents():
        for reason in _examples(document)[1]:
            assert len(reason.split()) >= 3, (document.name, reason)
