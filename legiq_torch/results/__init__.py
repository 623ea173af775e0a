"""What a run yields: step records, the paper's metrics, the statistics, the result cells and the
results document's schema."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "Cell": "schema",
    "Comparison": "schema",
    "ComparisonSet": "schema",
    "Document": "schema",
    "StepRecords": "step_records",
    "StepTally": "metrics",
    "Summary": "schema",
    "Survival": "schema",
    "algorithm_label": "schema",
    "cell_id": "schema",
    "cell_values": "result_cells",
    "compare_cells": "result_cells",
    "compare_survival": "statistics",
    "compiled_tally": "metrics",
    "episode_goals": "metrics",
    "equivalence": "statistics",
    "find_cell": "schema",
    "find_comparison": "schema",
    "holm": "statistics",
    "legibility_trend": "metrics",
    "main_comparison": "schema",
    "masked_group_sums": "metrics",
    "merge_cells": "result_cells",
    "metrics_of_tally": "metrics",
    "one_sample": "statistics",
    "paired": "statistics",
    "ratio_of_estimates": "statistics",
    "run_episodes": "metrics",
    "records_tally": "metrics",
    "run_metrics": "metrics",
    "slice_means": "metrics",
    "short": "result_cells",
    "step_legibility": "metrics",
    "summarize": "statistics",
    "summarize_cell": "result_cells",
    "survival": "statistics",
    "t_quantile": "statistics",
    "taken_steps": "metrics",
    "tasks_and_sizes": "schema",
    "vectorized_tally": "metrics",
    "welch": "statistics",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
