"""The TorchRL environment over the grid tasks and its env-level transforms."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "CellFeatures": "transforms",
    "GridWorldEnv": "grid_world",
    "task_signature": "grid_world",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
