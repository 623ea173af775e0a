"""Lazy package exports (PEP 562): a package names its public names and the module of
each, and a name's module is imported on first use, so importing a package costs
only what is used (the reproduction never loads TorchRL, ``import legiq_torch``
never loads numba).

Examples:
    >>> getattr_, dir_ = lazy_exports("legiq_torch.core", {"paper_task": "tasks"})
    >>> getattr_("paper_task").__module__
    'legiq_torch.core.tasks'
    >>> getattr_("nothing")
    Traceback (most recent call last):
    ...
    AttributeError: module 'legiq_torch.core' has no attribute 'nothing'
"""

from __future__ import annotations

from importlib import import_module
from typing import Callable


def lazy_exports(package: str, exports: dict[str, str]) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` of ``package`` whose name ``n`` lives in its module ``exports[n]``."""

    def getattr_(name: str) -> object:
        if name in exports:
            return getattr(import_module(f"{package}.{exports[name]}"), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def dir_() -> list[str]:
        return sorted(exports)

    return getattr_, dir_
