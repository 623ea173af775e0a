"""People in the loop: an observer study of legibility in the browser, with human or simulated observers.

Stimuli frozen from recorded learning episodes (:mod:`~legiq_torch.observe.stimuli`), a blinded,
balanced design (:mod:`~legiq_torch.observe.design`), a database that loses nothing
(:mod:`~legiq_torch.observe.storage`, :mod:`~legiq_torch.observe.migrations`), the web app
(:mod:`~legiq_torch.observe.app`, :mod:`~legiq_torch.observe.study_routes`), the teach mode in which a
person gives an agent feedback live while it learns (:mod:`~legiq_torch.observe.teach_routes`), simulated
Boltzmann-rational observers (:mod:`~legiq_torch.observe.observer_model`,
:mod:`~legiq_torch.observe.simulated`), the analysis, the power analysis and ``STUDY.md``.
"""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "answer_records": "analysis",
    "AnswerRefused": "storage",
    "BadAnswer": "answer_checks",
    "calibration": "analysis",
    "cell_stimuli": "stimuli",
    "current_version": "migrations",
    "database_url": "storage",
    "effect_estimates": "analysis",
    "estimate": "analysis",
    "fraction_field": "answer_checks",
    "free_port": "server",
    "fresh_cells": "stimuli",
    "group_key": "design",
    "integer_field": "answer_checks",
    "interval": "study_report",
    "json_object": "answer_checks",
    "LabelRefused": "teach_log",
    "layout_record": "stimuli",
    "make_app": "app",
    "make_study_figures": "figures",
    "migrate": "migrations",
    "observer_probabilities": "observer_model",
    "ObserverModel": "observer_model",
    "open_engine": "storage",
    "parse_answer": "answer_checks",
    "parse_label": "teach_checks",
    "parse_session": "teach_checks",
    "parse_steps": "teach_checks",
    "participant_rng": "observer_model",
    "ParticipantBootstrap": "analysis",
    "phase_of": "stimuli",
    "plot_calibration": "figures",
    "plot_explore_exploit": "figures",
    "plot_goal_accuracy": "figures",
    "plot_power": "figures",
    "power_analysis": "power",
    "Question": "design",
    "question_features": "observer_model",
    "refused": "study_routes",
    "render_study_report": "study_report",
    "results_cells": "stimuli",
    "serve": "server",
    "served": "server",
    "shown_database": "storage",
    "simulate_participant": "simulated",
    "simulate_study": "simulated",
    "SimulatedStudies": "power",
    "Storage": "storage",
    "study_document": "stimuli",
    "study_results": "analysis",
    "StudyDesign": "design",
    "StudyPage": "study_routes",
    "TeachingSession": "teach_sessions",
    "TeachLog": "teach_log",
    "TeachPage": "teach_routes",
    "TeachRefused": "teach_checks",
    "UnknownParticipant": "storage",
    "UnknownSession": "teach_routes",
    "write_study_report": "study_report",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
