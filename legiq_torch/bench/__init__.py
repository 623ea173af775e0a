"""The benchmark: throughput, scaling and memory of the learners, with every ratio measured in one run."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "BenchSpec": "throughput",
    "fast_loop_throughput": "throughput",
    "gpu_rows": "throughput",
    "import_seconds": "throughput",
    "jit_seconds": "throughput",
    "kept_dqn_section": "throughput",
    "main": "throughput",
    "ratios": "throughput",
    "reference_reproduction_seconds": "throughput",
    "reference_throughput": "throughput",
    "reproduce_process_seconds": "throughput",
    "rollout_throughput": "throughput",
    "run_bench": "throughput",
    "state_bytes_per_run": "throughput",
    "torch_compile_step": "throughput",
    "write_bench_report": "throughput",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
