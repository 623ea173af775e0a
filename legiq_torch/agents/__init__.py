"""The tabular agents: their learning state as an ``nn.Module``, the TorchRL policy modules (those reading the
agent's tables, and the pure scoring modules), the Q-observer's modules, the update, the agents' env
transforms, the checkpoints of TorchRL runs, the fast-loop learners (and the one shaped by human feedback),
what a fast-loop run records, the compiled backends' inputs from a learner and the warm-up that fills numba's cache."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "AdvisedLearner": "advised_learners",
    "AgentPolicy": "policy_modules",
    "EpisodeContextModule": "policy_modules",
    "EpisodePath": "transforms",
    "ExploreOrExploit": "score_modules",
    "GoalQTable": "observer_modules",
    "GreedyExploit": "score_modules",
    "LearningResult": "learners",
    "LeastLegibleExplorer": "score_modules",
    "LegibilityFeatures": "policy_modules",
    "LegibilityShaper": "score_modules",
    "LegibleAgent": "tabular_agent",
    "LegibleQLearner": "learners",
    "OnlineUpdate": "transforms",
    "OriginalAgent": "tabular_agent",
    "OriginalQLearner": "learners",
    "QObserver": "observer_modules",
    "QTable": "policy_modules",
    "ResumableCollector": "checkpoints",
    "TabularAgent": "tabular_agent",
    "TabularLearner": "learners",
    "TabularUpdate": "update",
    "UniformExplorer": "score_modules",
    "agent_class": "tabular_agent",
    "carry_tensordict": "checkpoints",
    "cells_in_grid": "checks",
    "collector_state": "checkpoints",
    "finite": "checks",
    "flat_runs": "run_keys",
    "kernel_arguments": "kernel_inputs",
    "load_collector_state": "checkpoints",
    "make_learner": "learners",
    "record_buffers": "record_buffers",
    "recorded_runs": "record_buffers",
    "make_policy": "policy_modules",
    "per_run_rates": "advised_learners",
    "plain_state": "checkpoints",
    "require": "checks",
    "resume_run": "checkpoints",
    "same_task": "checks",
    "save_run": "checkpoints",
    "set_runs": "run_keys",
    "warm_up_compiled": "compile_cache",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
