"""The environment side of the library in one import: tasks, layouts and the TorchRL env.

Examples:
    >>> from legiq_torch.envs import load_task, make_grid_env
"""

from .env import GridWorldEnv, make_grid_env
from .tasks import LayoutError, Task, available_sizes, envs_dir, load_task, paper_task, parse_layout

__all__ = [
    "GridWorldEnv",
    "LayoutError",
    "Task",
    "available_sizes",
    "envs_dir",
    "load_task",
    "make_grid_env",
    "paper_task",
    "parse_layout",
]
