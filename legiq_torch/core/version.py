"""The package's version: its installed distribution's, or ``"unknown"`` in a source tree that was
never installed (run from a checkout on ``sys.path``).

Examples:
    >>> package_version() != ""
    True
"""

from __future__ import annotations


def package_version() -> str:
    """The version of the ``legiq-torch`` distribution, ``"unknown"`` where none is installed."""
    from importlib import metadata  # on use: 0.1 s to import, which the commands' --help would pay

    try:
        return metadata.version("legiq-torch")
    except metadata.PackageNotFoundError:
        return "unknown"
