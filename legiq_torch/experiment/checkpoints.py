"""Checkpoints of the experiment's batched loops: each finished loop's output as one JSON file, under a
key made of the spec and the package's code, so that only identical work is reused.

Examples:
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as root:
    ...     checkpoints = Checkpoints(root, {"runs": 2})
    ...     checkpoints.save(1, ["cells", 0.5])
    ...     checkpoints.finished(3)
    {1: ['cells', 0.5]}
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

from legiq_torch.experiment.output_folders import write_json_atomic


def code_digest() -> str:
    """The sha256 of the package's source files: checkpoints of other code are not reused."""
    digest = hashlib.sha256()
    package = Path(__file__).resolve().parent.parent
    for path in sorted(package.rglob("*.py")):
        digest.update(path.relative_to(package).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


class Checkpoints:
    """The finished loops of one spec, one JSON file each, under ``root / key``.

    Args:
        root: the work folder (beside the output folder).
        spec: the JSON-able description of what is run; with the package's
            code it gives the key, so only identical work is reused.
    """

    def __init__(self, root: str | os.PathLike, spec: dict) -> None:
        text = json.dumps(spec, sort_keys=True, default=repr) + code_digest()
        self.folder = Path(root) / hashlib.sha256(text.encode()).hexdigest()[:16]

    def path(self, index: int) -> Path:
        return self.folder / f"loop-{index:03d}.json"

    def finished(self, count: int) -> dict[int, object]:
        """The readable checkpoints among loops ``0 .. count - 1``, by index."""
        done = {}
        for index in range(count):
            try:
                done[index] = json.loads(self.path(index).read_text())
            except (OSError, ValueError):
                continue
        return done

    def save(self, index: int, output) -> None:
        write_json_atomic(output, self.path(index))

    def remove(self) -> None:
        """Deletes this spec's checkpoints, with any temporary file a killed writer left
        among them (the folder is this spec's alone), and the work folder when it is left empty."""
        shutil.rmtree(self.folder, ignore_errors=True)
        try:
            self.folder.parent.rmdir()
        except OSError:
            pass
