"""The garbage collector around a command's heavy imports: paused while torch, the learners and scipy load
(every object they make survives, so each collection among them is wasted work), then every object alive
frozen (the command's own collections skip them). Measured on ``legiq reproduce --no-ablation
--no-controls --no-figures`` here: 1.2 to 1.8 s less CPU of about 8 s, the same peak memory.
The command unfreezes them when it ends (:func:`thawed_after`), so that a caller of it in its own
process (the tests) finds the collector as it was.

Examples:
    >>> import gc
    >>> gc.unfreeze()  # a collector with nothing frozen, as a command's process starts
    >>> with thawed_after():
    ...     with imports_frozen():
    ...         gc.isenabled()
    ...     gc.isenabled(), gc.get_freeze_count() > 0
    False
    (True, True)
    >>> gc.get_freeze_count()
    0
"""

from __future__ import annotations

import contextlib
import gc


@contextlib.contextmanager
def imports_frozen():
    """Runs the block (imports) with the collector paused, as it was before after it, then ``gc.freeze()``."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()
    gc.freeze()


@contextlib.contextmanager
def thawed_after():
    """Runs the block (a command), then unfreezes what it froze, unless objects were frozen before it (a
    caller's own freeze stays as it is)."""
    frozen_before = gc.get_freeze_count()
    try:
        yield
    finally:
        if not frozen_before:
            gc.unfreeze()
