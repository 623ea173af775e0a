"""legiq_torch: legible tabular Q-learning (policy shaping with legibility scores) on TorchRL.

Examples:
    >>> from legiq_torch import LegibleQLearner, paper_config, paper_task
    >>> learner = LegibleQLearner(paper_task("classic", 3), paper_config("modified", 3), runs=4, seed=0)
    >>> learner.run(progress=False).records.batch_size[1]
    4
"""

from .agent import LegibleAgent, OriginalAgent, TabularAgent
from .config import LearnerConfig, paper_config
from .env import GridWorldEnv
from .kernels import GridParams, grid_step
from .learners import LegibleQLearner, OriginalQLearner, make_learner
from .transforms import CellFeatures, EpisodePath, OnlineUpdate
from .update import TabularUpdate
from .tasks import PAPER_SIZES, PAPER_TASKS, LayoutError, Task, layout_task, load_task, paper_task, parse_layout

__version__ = "0.1.0"

__all__ = [
    "CellFeatures",
    "EpisodePath",
    "GridParams",
    "GridWorldEnv",
    "LayoutError",
    "LearnerConfig",
    "LegibleAgent",
    "LegibleQLearner",
    "OnlineUpdate",
    "OriginalAgent",
    "OriginalQLearner",
    "PAPER_SIZES",
    "PAPER_TASKS",
    "TabularAgent",
    "TabularUpdate",
    "Task",
    "grid_step",
    "load_task",
    "make_learner",
    "paper_config",
    "paper_task",
    "parse_layout",
]
