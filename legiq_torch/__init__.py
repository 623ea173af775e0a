"""legiq_torch: legible tabular Q-learning (policy shaping with legibility scores) on TorchRL."""

from .env import GridWorldEnv, make_grid_env
from .kernels import GridParams, grid_step
from .tasks import PAPER_SIZES, PAPER_TASKS, LayoutError, Task, load_task, paper_task, parse_layout

__version__ = "0.1.0"

__all__ = [
    "GridParams",
    "GridWorldEnv",
    "LayoutError",
    "PAPER_SIZES",
    "PAPER_TASKS",
    "Task",
    "grid_step",
    "load_task",
    "make_grid_env",
    "paper_task",
    "parse_layout",
]
