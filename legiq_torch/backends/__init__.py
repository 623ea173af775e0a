"""The learning loop's backends: which one runs (selection), the compiled step rule (numba) and its CPU
and CUDA launchers. Takes arrays, never a learner; imports only :mod:`legiq_torch.core`."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "available": "cpu",
    "cuda_available": "cpu",
    "kernel_arguments": "cpu",
    "over_threads": "cpu",
    "rounded_product": "cpu",
    "run_compiled": "cpu",
    "run_cuda": "cuda",
    "run_kernel": "cpu",
    "select_backend": "cpu",
    "set_threads": "cpu",
    "simulated": "cuda",
    "thread_count": "cpu",
    "threads": "cpu",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
