"""Progress bars: shown when asked or on a terminal, silent otherwise."""

from __future__ import annotations

import sys

from legiq_torch.core.progress import progress_bar


def test_a_bar_that_is_not_shown_does_nothing_and_imports_no_tqdm(monkeypatch):
    monkeypatch.delitem(sys.modules, "tqdm.auto", raising=False)
    bar = progress_bar(10, show=False, label="steps")
    bar.update(5)
    bar.close()
    assert "tqdm.auto" not in sys.modules


def test_show_none_follows_whether_stderr_is_a_terminal(monkeypatch):
    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    assert type(progress_bar(3, show=None, label="x")).__name__ == "_NoBar"


def test_a_shown_bar_counts_its_total(capsys):
    bar = progress_bar(4, show=True, label="loops", unit="loop")
    bar.update(4)
    assert bar.n == 4 and bar.total == 4
    bar.close()
