"""The garbage collector around a command's heavy imports: paused while torch, the learners and scipy load
(every object they make survives, so each collection among them is wasted work), then every object alive
frozen (the command's own collections skip them). Measured on ``legiq reproduce --no-ablation
--no-controls --no-figures`` here: 1.2 to 1.8 s less CPU of about 8 s, the same peak memory.

Examples:
    >>> import gc
    >>> with imports_frozen():
    ...     gc.isenabled()
    False
    >>> gc.isenabled(), gc.get_freeze_count() > 0
    (True, True)
    >>> gc.unfreeze()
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
