"""Checkpoints of the experiment's batched loops: each finished loop's output as one JSON record that
proves what it holds, so that only identical, intact work is reused.

A record (``loop-{index:03d}.json`` in the spec's folder) holds

* ``format``: :data:`FORMAT`;
* ``spec_key``: the sha256 of the spec and the package's code (the folder is named by its first 16 digits);
* ``code`` and ``version``: the sha256 of the package's source files (:func:`code_digest`) and its version;
* ``loop``: the loop's identity, as the caller gives it (its index; for the experiment also its size,
  algorithm, configurations, the ids of its cells and the stream ids of its runs);
* ``sha256``: the sha256 of the output's canonical JSON (:func:`content_digest`);
* ``output``: the loop's output.

:meth:`Checkpoints.load` returns an output only when every field matches what this spec, this code and
this loop expect, and the output's digest its own; otherwise it raises :class:`CheckpointError`
saying why (another spec's or another loop's record, an edited value, a file that is no record).

Examples:
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as root:
    ...     checkpoints = Checkpoints(root, {"runs": 2})
    ...     checkpoints.save(1, ["cells", 0.5])
    ...     checkpoints.finished([{"index": i} for i in range(3)])
    {1: ['cells', 0.5]}
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Callable, Sequence

from legiq_torch.core.version import package_version
from legiq_torch.experiment.json_files import write_json_atomic

FORMAT = "legiq-loop-checkpoint/1"
_FIELDS = ("format", "spec_key", "code", "version", "loop", "sha256", "output")


class CheckpointError(ValueError):
    """A checkpoint that is missing or does not prove it holds the loop asked for (the message says why)."""


def code_digest() -> str:
    """The sha256 of the package's source files: checkpoints of other code are not reused."""
    digest = hashlib.sha256()
    package = Path(__file__).resolve().parent.parent
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def _as_read_back(document):
    """``document`` as JSON gives it back (tuples as lists, NaN kept)."""
    return json.loads(json.dumps(document, allow_nan=True))


def content_digest(document) -> str:
    """The sha256 of ``document``'s canonical JSON (sorted keys, no spaces, NaN as ``NaN``).

    Examples:
        >>> content_digest([1, 0.5]) == hashlib.sha256(b"[1,0.5]").hexdigest()
        True
    """
    text = json.dumps(_as_read_back(document), sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


class Checkpoints:
    """The finished loops of one spec, one record each, under ``root / key[:16]``.

    Args:
        root: the work folder (beside the output folder).
        spec: the JSON-able description of what is run; with the package's
            code it gives the key, so only identical work is reused.
    """

    def __init__(self, root: str | os.PathLike, spec: dict) -> None:
        self.code = code_digest()
        self.key = hashlib.sha256((json.dumps(spec, sort_keys=True, default=repr) + self.code).encode()).hexdigest()
        self.folder = Path(root) / self.key[:16]

    def path(self, index: int) -> Path:
        return self.folder / f"loop-{index:03d}.json"

    def save(self, index: int, output, loop: dict | None = None) -> None:
        """Writes the record of loop ``index`` (identity ``loop``; by default ``{"index": index}``)."""
        output = _as_read_back(output)
        write_json_atomic({"format": FORMAT, "spec_key": self.key, "code": self.code, "version": package_version(),
                           "loop": _as_read_back(loop or {"index": index}), "sha256": content_digest(output),
                           "output": output}, self.path(index))

    def load(self, index: int, loop: dict | None = None):
        """The output of loop ``index``'s record, after checking all of it against this spec, this code and
        ``loop`` (by default ``{"index": index}``).

        Raises:
            CheckpointError: no record (a ``FileNotFoundError`` cause), or one that fails a check.
        """
        path = self.path(index)
        try:
            record = json.loads(path.read_text())
        except FileNotFoundError as error:
            raise CheckpointError(f"{path.name} is missing") from error
        except OSError as error:
            raise CheckpointError(f"{path.name} cannot be read ({error.strerror})") from None
        except ValueError:
            raise CheckpointError(f"{path.name} is not JSON (torn or edited)") from None
        problem = _record_problem(record, self.key, self.code, _as_read_back(loop or {"index": index}))
        if problem:
            raise CheckpointError(f"{path.name} {problem}")
        return record["output"]

    def finished(self, loops: Sequence[dict], rejected: Callable[[int, str], None] | None = None) -> dict[int, object]:
        """The outputs of the records that pass :meth:`load` among loops ``0 .. len(loops) - 1`` (identities
        ``loops``), by index; ``rejected(index, reason)`` is called for each record present that fails."""
        done = {}
        for index, loop in enumerate(loops):
            try:
                done[index] = self.load(index, loop)
            except CheckpointError as error:
                if rejected is not None and not isinstance(error.__cause__, FileNotFoundError):
                    rejected(index, str(error))
        return done

    def remove(self) -> None:
        """Deletes this spec's checkpoints, with any temporary file a killed writer left
        among them (the folder is this spec's alone), and the work folder when it is left empty."""
        shutil.rmtree(self.folder, ignore_errors=True)
        try:
            self.folder.parent.rmdir()
        except OSError:
            pass


def _record_problem(record, key: str, code: str, loop: dict) -> str | None:
    """Why ``record`` is not the checkpoint of ``loop`` under ``key`` and ``code``; ``None`` when it is."""
    if not isinstance(record, dict) or sorted(record) != sorted(_FIELDS) or record["format"] != FORMAT:
        return f"is not a checkpoint record (expected an object with format {FORMAT!r} and fields {', '.join(_FIELDS)})"
    if record["spec_key"] != key:
        return "was written for another spec (its spec key differs)"
    if record["code"] != code:
        return "was written by other code (its code digest differs)"
    if record["loop"] != loop:
        other = record["loop"] if isinstance(record["loop"], dict) else {}
        differ = sorted(k for k in set(loop) | set(other) if other.get(k) != loop.get(k))
        return f"holds another loop (its {', '.join(differ) or 'identity'} differ)"
    if record["sha256"] != content_digest(record["output"]):
        return "does not match its sha256 (edited or corrupted)"
    return _output_problem(record["output"], loop)


def _output_problem(output, loop: dict) -> str | None:
    """Why ``output`` is not the ``[cells, wall seconds]`` of an experiment loop whose identity names its
    ``cells`` (ids, in order); ``None`` when it is, or when the identity names none."""
    if "cells" not in loop:
        return None
    valid = (isinstance(output, list) and len(output) == 2 and isinstance(output[0], list)
             and all(isinstance(cell, dict) for cell in output[0]) and isinstance(output[1], (int, float)))
    if not valid or [cell.get("id") for cell in output[0]] != loop["cells"]:
        return "does not hold the loop's cells"
    return None
