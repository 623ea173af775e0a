"""The learning loop's backends: which one runs (:mod:`~legiq_torch.backends.selection`, numba-free), the
compiled step rule (:mod:`~legiq_torch.backends.cpu_kernel`, numba) and its CPU and CUDA launchers
(:mod:`~legiq_torch.backends.cpu`, :mod:`~legiq_torch.backends.cuda`), and numba's environment checked before
it loads (:mod:`~legiq_torch.backends.numba_environment`). Takes arrays, never a learner;
imports only :mod:`legiq_torch.core`."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "agent_score": "step_tally",
    "as_arrays": "cpu_kernel",
    "cache_folder": "numba_environment",
    "check_numba_threads": "numba_environment",
    "compiled_available": "selection",
    "compiled_unsupported": "selection",
    "cuda_available": "selection",
    "cuda_simulated": "selection",
    "larger": "step_scores",
    "over_threads": "cpu",
    "pick": "step_scores",
    "prepare_numba": "numba_environment",
    "repair_cache": "numba_environment",
    "rounded_product": "step_scores",
    "run_compiled": "cpu",
    "run_cuda": "cuda",
    "run_kernel": "cpu_kernel",
    "run_one": "cpu_kernel",
    "select_backend": "selection",
    "score_actions": "step_scores",
    "set_threads": "selection",
    "thread_count": "selection",
    "smaller": "step_scores",
    "threads": "selection",
    "tally_step": "step_tally",
    "unreadable_cache_files": "numba_environment",
    "walk_over_threads": "metrics_walk",
    "walk_records": "metrics_walk",
    "word": "step_scores",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
