"""Progress bars for long loops: tqdm on a terminal, nothing elsewhere.

Examples:
    >>> bar = progress_bar(10, show=False, label="steps")
    >>> bar.update(5); bar.close()
"""

from __future__ import annotations

import sys


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(total: int, show: bool | None, label: str, unit: str = "step", leave: bool = False):
    """A tqdm bar of ``total`` ``unit``; ``show=None`` shows it only when stderr is a terminal."""
    if not (sys.stderr.isatty() if show is None else show):
        return _NoBar()
    from tqdm.auto import tqdm  # tqdm costs ~0.1 s to import; only a shown bar needs it

    return tqdm(total=total, desc=label, unit=unit, leave=leave)
