"""The tabular agents: their learning state as an ``nn.Module``, the TorchRL policy modules, the update,
the agents' env transforms, the fast-loop learners, the compiled backends' inputs from a learner and the
warm-up that fills numba's cache."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "AgentPolicy": "policy_modules",
    "EpisodeContextModule": "policy_modules",
    "EpisodePath": "transforms",
    "ExploreOrExploit": "policy_modules",
    "GreedyExploit": "policy_modules",
    "LearningResult": "learners",
    "LeastLegibleExplorer": "policy_modules",
    "LegibilityFeatures": "policy_modules",
    "LegibilityShaper": "policy_modules",
    "LegibleAgent": "tabular_agent",
    "LegibleQLearner": "learners",
    "OnlineUpdate": "transforms",
    "OriginalAgent": "tabular_agent",
    "OriginalQLearner": "learners",
    "QTable": "policy_modules",
    "TabularAgent": "tabular_agent",
    "TabularLearner": "learners",
    "TabularUpdate": "update",
    "UniformExplorer": "policy_modules",
    "agent_class": "tabular_agent",
    "cells_in_grid": "checks",
    "finite": "checks",
    "flat_runs": "policy_modules",
    "kernel_arguments": "kernel_inputs",
    "make_learner": "learners",
    "make_policy": "policy_modules",
    "require": "checks",
    "same_task": "checks",
    "set_runs": "policy_modules",
    "warm_up_compiled": "compile_cache",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
