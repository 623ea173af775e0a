"""The paper's experiment: its spec, run and comparisons, the engines that run its loops (local
processes, Ray), checkpoints and the output folders."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "CheckpointError": "checkpoints",
    "Checkpoints": "checkpoints",
    "Configuration": "spec",
    "ExperimentSpec": "spec",
    "Interrupted": "local_engine",
    "NotEnoughMemory": "local_engine",
    "OutputError": "output_folders",
    "OutputFolder": "output_folders",
    "RayEngine": "ray_engine",
    "WorkerDied": "local_engine",
    "available_bytes": "local_engine",
    "check_target": "output_folders",
    "checkpoint_spec": "spec",
    "code_digest": "checkpoints",
    "compare_all": "comparisons",
    "content_digest": "checkpoints",
    "earlier_run": "output_folders",
    "experiment_jobs": "spec",
    "file_mode": "output_folders",
    "fit_workers": "local_engine",
    "init_one_core_worker": "run",
    "init_worker": "run",
    "json_text": "output_folders",
    "loop_engine": "run",
    "loop_identity": "run",
    "loop_label": "run",
    "loop_peak_bytes": "run",
    "loop_run_ids": "run",
    "raise_on_sigterm": "local_engine",
    "read_manifest": "output_folders",
    "refuse_foreign": "output_folders",
    "remove_stale_temps": "output_folders",
    "require_ray": "ray_engine",
    "run_experiment": "run",
    "run_id": "spec",
    "run_loops": "local_engine",
    "run_size": "run",
    "verify_output": "output_folders",
    "versions": "run",
    "what_ran": "run",
    "work_dir": "output_folders",
    "write_json_atomic": "output_folders",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
