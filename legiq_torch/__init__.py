"""legiq_torch: legible tabular Q-learning (policy shaping with legibility scores) on TorchRL.

The public names of the subpackages most users start from; each loads on first use,
so ``import legiq_torch`` costs little (no TorchRL, no numba). The layers and what each
package owns are in ``docs/architecture.md``.

Examples:
    >>> from legiq_torch import LegibleQLearner, paper_config, paper_task
    >>> learner = LegibleQLearner(paper_task("classic", 3), paper_config("modified", 3), runs=4, seed=0)
    >>> learner.run(progress=False).records.batch_size[1]
    4
"""

from legiq_torch.core.exports import lazy_exports
from legiq_torch.core.version import package_version

# Each name and the module (under legiq_torch) that defines it.
_EXPORTS = {
    "AdvisedLearner": "agents.advised_learners",
    "CellFeatures": "envs.transforms",
    "EpisodePath": "agents.transforms",
    "GridParams": "core.grid",
    "GridWorldEnv": "envs.grid_world",
    "LayoutError": "core.layout_files",
    "LearnerConfig": "core.config",
    "LegibleAgent": "agents.tabular_agent",
    "LegibleQLearner": "agents.learners",
    "OnlineUpdate": "agents.transforms",
    "OriginalAgent": "agents.tabular_agent",
    "OriginalQLearner": "agents.learners",
    "PAPER_SIZES": "core.layout_files",
    "PAPER_TASKS": "core.layout_files",
    "TabularAgent": "agents.tabular_agent",
    "TabularUpdate": "agents.update",
    "Task": "core.tasks",
    "grid_step": "core.grid",
    "layout_task": "core.tasks",
    "load_task": "core.tasks",
    "make_learner": "agents.learners",
    "paper_config": "core.config",
    "paper_task": "core.tasks",
    "parse_layout": "core.tasks",
}
__all__ = sorted(_EXPORTS)
_export, __dir__ = lazy_exports(__name__, _EXPORTS)


def __getattr__(name: str) -> object:
    """An export (:data:`_EXPORTS`) or ``__version__``, each read on first use: the version comes from the
    installed distribution's metadata, whose reader (``importlib.metadata``) takes longer to import than
    the rest of ``import legiq_torch``, which ``legiq --help`` pays."""
    if name == "__version__":
        return package_version()
    return _export(name)
