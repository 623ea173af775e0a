"""The learning loop's backends: which one runs (:mod:`~legiq_torch.backends.selection`, numba-free), the
compiled step rule (:mod:`~legiq_torch.backends.cpu_kernel`, numba) and its CPU and CUDA launchers
(:mod:`~legiq_torch.backends.cpu`, :mod:`~legiq_torch.backends.cuda`), numba's environment checked before
it loads (:mod:`~legiq_torch.backends.numba_environment`), and the bench's plain Q-learning speed anchor
(:mod:`~legiq_torch.backends.bench_anchor`). Takes arrays, never a learner;
imports only :mod:`legiq_torch.core`."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "agent_score": "step_tally",
    "anchor_q_learning": "bench_anchor",
    "as_arrays": "cpu_kernel",
    "cache_folder": "numba_environment",
    "check_numba_threads": "numba_environment",
    "compiled_available": "selection",
    "compiled_unsupported": "selection",
    "cuda_available": "selection",
    "cuda_simulated": "selection",
    "grid_moves": "bench_anchor",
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
    "score_actions": "step_scores",
    "select_backend": "selection",
    "set_threads": "selection",
    "smaller": "step_scores",
    "tally_step": "step_tally",
    "thread_count": "selection",
    "threads": "selection",
    "unreadable_cache_files": "numba_environment",
    "walk_over_threads": "metrics_walk",
    "walk_records": "metrics_walk",
    "word": "step_scores",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
