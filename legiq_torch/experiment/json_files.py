"""JSON documents as the commands write them: one space per level, each list of scalars on one line,
NaN as ``NaN``, written through a temporary file and a rename so that a reader never sees half a file.

Examples:
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     write_json_atomic({"values": [1.5, float("nan")]}, Path(folder) / "results.json")
    ...     print((Path(folder) / "results.json").read_text(), end="")
    {
     "values": [1.5, NaN]
    }
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from legiq_torch.experiment.output_folders import file_mode


def json_text(document, level: int = 0) -> str:
    """``document`` as JSON indented by one space per level, but a list of
    scalars (the per-run values) on one line; NaN as ``NaN``.

    Examples:
        >>> print(json_text({"values": [1.5, float("nan")], "cells": [{"id": "a"}]}))
        {
         "values": [1.5, NaN],
         "cells": [
          {
           "id": "a"
          }
         ]
        }
    """
    inner = " " * (level + 1)
    if isinstance(document, dict) and document:
        items = (f"{inner}{json.dumps(k if isinstance(k, str) else json.dumps(k))}: {json_text(v, level + 1)}"
                 for k, v in document.items())
    elif isinstance(document, (list, tuple)) and any(isinstance(v, (dict, list, tuple)) for v in document):
        items = (f"{inner}{json_text(v, level + 1)}" for v in document)
    else:
        return json.dumps(document, allow_nan=True)
    brackets = "{}" if isinstance(document, dict) else "[]"
    return f"{brackets[0]}\n" + ",\n".join(items) + f"\n{' ' * level}{brackets[1]}"


def write_json_atomic(document, path: str | os.PathLike) -> None:
    """Writes ``document`` to ``path`` (as :func:`json_text`) through a unique temporary file and a rename.

    NaN is written as JSON ``NaN`` (Python's ``json`` reads it back). The
    file gets the umask's ordinary mode (``0o644`` under ``022``), not
    ``mkstemp``'s ``0o600``. A failed write (a full disk, a file-size limit)
    raises an ``OSError`` naming ``path`` and leaves no temporary file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as handle:
            handle.write(json_text(document) + "\n")
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException as error:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(error, OSError) and error.filename is None:  # a write's ENOSPC or EFBIG names no file
            raise OSError(error.errno, error.strerror, str(path)) from error
        raise
