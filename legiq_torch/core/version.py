"""The package's version: its installed distribution's, or ``"unknown"`` in a source tree that was
never installed (run from a checkout on ``sys.path``).

Examples:
    >>> package_version() != ""
    True
"""

from __future__ import annotations

from importlib import metadata


def package_version() -> str:
    """The version of the ``legiq-torch`` distribution, ``"unknown"`` where none is installed."""
    try:
        return metadata.version("legiq-torch")
    except metadata.PackageNotFoundError:
        return "unknown"
