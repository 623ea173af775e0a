"""The TorchRL environment over the grid tasks, its env-level transforms, and the Gymnasium env
(``gymnasium_env``, optional: it needs ``gymnasium``)."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "CellFeatures": "transforms",
    "GridGymEnv": "gymnasium_env",
    "GridWorldEnv": "grid_world",
    "env_id": "gymnasium_env",
    "feature_width": "feature_encodings",
    "register_envs": "gymnasium_env",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
