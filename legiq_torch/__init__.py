"""legiq_torch: legible tabular Q-learning (policy shaping with legibility scores) on TorchRL.

Examples:
    >>> from legiq_torch import LegibleQLearner, paper_config, paper_task
    >>> learner = LegibleQLearner(paper_task("classic", 3), paper_config("modified", 3), runs=4, seed=0)
    >>> learner.run(progress=False).records.batch_size[1]
    4
"""

from importlib import import_module

from .agent import LegibleAgent, OriginalAgent, TabularAgent
from .config import LearnerConfig, paper_config
from .kernels import GridParams, grid_step
from .learners import LegibleQLearner, OriginalQLearner, make_learner
from .update import TabularUpdate
from .tasks import PAPER_SIZES, PAPER_TASKS, LayoutError, Task, layout_task, load_task, paper_task, parse_layout

__version__ = "0.1.0"

# The TorchRL classes, imported on first use (PEP 562): the fast loop and the
# reproduction never load TorchRL.
_TORCHRL_EXPORTS = {"GridWorldEnv": ".env", "CellFeatures": ".transforms", "EpisodePath": ".transforms",
                    "OnlineUpdate": ".transforms"}


def __getattr__(name: str):
    if name in _TORCHRL_EXPORTS:
        return getattr(import_module(_TORCHRL_EXPORTS[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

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
    "layout_task",
    "load_task",
    "make_learner",
    "paper_config",
    "paper_task",
    "parse_layout",
]
