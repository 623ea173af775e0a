"""The benchmark: throughput, scaling and memory of the learners, with every ratio measured in one run, and the
figures of the performance targets beside a lean plain Q-learning anchor (:mod:`~legiq_torch.bench.targets`)."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "BenchSpec": "measure",
    "anchor_ratios": "targets",
    "anchor_throughput": "targets",
    "cells_warm_seconds": "targets",
    "fast_loop_throughput": "measure",
    "fastest": "targets",
    "fastest_in_turn": "targets",
    "find_row": "measure",
    "gpu_rows": "measure",
    "import_seconds": "measure",
    "jit_seconds": "measure",
    "kept_dqn_section": "report",
    "measure_targets": "targets",
    "memory_row": "targets",
    "one_large_run": "targets",
    "process_seconds": "targets",
    "ratios": "measure",
    "reference_reproduction_seconds": "measure",
    "reference_throughput": "measure",
    "reproduce_process_seconds": "measure",
    "reproduction_rows": "measure",
    "rollout_throughput": "measure",
    "run_bench": "measure",
    "state_bytes_per_run": "measure",
    "target_rows": "targets",
    "torch_compile_step": "measure",
    "write_bench_report": "report",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
