"""What the networks read, without torch: the encodings of :class:`~legiq_torch.envs.transforms.CellFeatures`
and their widths, so that the DQN settings (:mod:`legiq_torch.deep.settings`) check and size them before
torch loads.

Examples:
    >>> feature_width(9, 3, "one_hot_and_coordinates"), feature_width(9, 3, "coordinates")
    (86, 5)
"""

from __future__ import annotations

# What CellFeatures writes: the one-hot cell beside its coordinates (a table in disguise, one
# input per cell), or the coordinates alone (a network that can generalise across cells).
FEATURE_ENCODINGS = ("one_hot_and_coordinates", "coordinates")


def feature_width(size: int, num_tasks: int, encoding: str) -> int:
    """``F``, the features of one cell: ``N * N`` one-hot cells (``"one_hot_and_coordinates"`` only), its two
    coordinates and the one-hot task of ``num_tasks``."""
    if encoding not in FEATURE_ENCODINGS:
        raise ValueError(f"encoding: expected one of {', '.join(FEATURE_ENCODINGS)}, got {encoding!r}")
    cells = size * size if encoding == "one_hot_and_coordinates" else 0
    return cells + 2 + num_tasks
