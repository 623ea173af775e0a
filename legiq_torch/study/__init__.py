"""Beyond the paper's design: the scaling study and the search for the reading that reproduces the paper."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "ScalingArgs": "scaling_args",
    "check_plan": "scaling_run",
    "difference_rows": "scaling",
    "make_scaling_figures": "scaling_report",
    "numeric_claims": "scaling",
    "option_differences": "scaling",
    "option_jobs": "scaling",
    "pack_jobs": "scaling",
    "paper_distance": "scaling",
    "plot_cost": "scaling_report",
    "plot_differences": "scaling_report",
    "plot_direction": "scaling_report",
    "plot_goals": "scaling_report",
    "plot_readings": "scaling_report",
    "rank_readings": "scaling",
    "reading_document": "scaling",
    "reading_jobs": "scaling",
    "reading_space": "scaling",
    "reading_variant": "scaling",
    "render_scaling_report": "scaling_report",
    "restricted": "scaling",
    "run": "scaling_run",
    "run_jobs": "scaling",
    "sample_readings": "scaling",
    "scaled_schedule": "scaling",
    "scaling_config": "scaling",
    "scaling_configurations": "scaling",
    "scaling_costs": "scaling",
    "scaling_differences": "scaling",
    "scaling_jobs": "scaling",
    "schedule_decay": "scaling",
    "score_reading": "scaling",
    "section_direction": "scaling_report",
    "section_goals": "scaling_report",
    "section_readings": "scaling_report",
    "section_sizes": "scaling_report",
    "section_study_run": "scaling_report",
    "slim_cell": "scaling",
    "unreproduced_claims": "scaling",
    "write_scaling_report": "scaling_report",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
