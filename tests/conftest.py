"""Shared fixtures of the tests."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest
import torch

from legiq_torch import Task, load_task

# A 4x4 layout whose wall row forces a detour: the goal (2, 0) is two rows
# below the start (0, 0) but eight steps away (right, down round the wall's
# end, left again).
DETOUR_LAYOUT = """\
# detour 4x4: a wall row between the start and the goal.
S...
###.
G...
....
"""

_database_numbers = itertools.count()  # names the databases of the fixture database, one per test


@pytest.fixture
def write_layout(tmp_path: Path):
    """Writes a layout text to ``tmp_path / name`` and returns the path."""

    def write(text: str, name: str = "layout.txt") -> Path:
        path = tmp_path / name
        path.write_text(text)
        return path

    return write


@pytest.fixture
def detour_task(write_layout) -> Task:
    """The :data:`DETOUR_LAYOUT` task: start 0, goal 8, walls 4, 5, 6."""
    return load_task(write_layout(DETOUR_LAYOUT, "detour_4.txt"))


@pytest.fixture(autouse=True, scope="session")
def _single_thread():
    """Runs the suite with one intra-op thread, as the CLI does: the learners step tiny
    tensors, where a second thread only waits (on a loaded 2-core machine, milliseconds
    per op for some kernels). It changes no result."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(scope="session")
def small_report_results() -> dict:
    """:func:`support_results.small_results`, run once for the report tests (tests/report/test_markdown.py and
    test_figures.py, one xdist group so that one worker runs it)."""
    from support_results import small_results  # deferred: the experiment's modules load only for these tests

    return small_results()


@pytest.fixture(scope="session")
def small_report_figures(small_report_results, tmp_path_factory) -> tuple[Path, list[Path]]:
    """``(folder, figures)``: every figure of :func:`small_report_results` drawn in this process (classic 5 in
    detail, its GIF included) into ``folder/figures``, where a report written into ``folder`` links them."""
    from legiq_torch.report.figures import make_figures  # deferred: matplotlib loads only for these tests

    folder = tmp_path_factory.mktemp("reports")
    return folder, make_figures(small_report_results, folder / "figures", detail_task=("classic", 5))


@pytest.fixture(scope="session")
def postgres_server_url():
    """One throwaway PostgreSQL server for the session (:func:`support_postgres.postgres_server`): its URL
    without a database. Where PostgreSQL is missing the tests that need it fail, naming the package."""
    from support_postgres import postgres_server  # deferred: only the tests of a database start it

    with postgres_server() as url:
        yield url


@pytest.fixture(params=["sqlite", "postgresql"])
def database(request, tmp_path) -> str:
    """A new empty database of each backend the study's storage supports: a SQLite file's path, or a
    ``postgresql+psycopg://`` URL of a database of its own on the session's server."""
    if request.param == "sqlite":
        return str(tmp_path / "study.db")
    from support_postgres import create_database  # deferred: as postgres_server_url

    server = request.getfixturevalue("postgres_server_url")
    return create_database(server, f"test_{next(_database_numbers)}")
