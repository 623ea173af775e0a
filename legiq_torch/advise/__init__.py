"""Policy shaping from human feedback (Griffith et al., 2013, "Advise") with simulated teachers: the
experiment's arguments (checked without torch), its run and ``ADVISE.md``."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "AdviseArgs": "settings",
    "Arm": "settings",
    "arm_cell": "report",
    "batch_layout": "run",
    "render_advise_report": "report",
    "replication": "run",
    "run": "run",
    "run_batch": "run",
    "run_cells": "run",
    "section_held_out": "report",
    "section_per_task": "report",
    "section_pooled": "report",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
