"""The console commands (``legiq ...``) and their argument handling. Nothing imports this package."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "Parser": "arguments",
    "add_dataclass_flags": "arguments",
    "add_engine_arguments": "arguments",
    "add_overwrite_argument": "arguments",
    "advise": "commands",
    "advise_main": "advise_command",
    "bench": "commands",
    "check_device": "arguments",
    "check_dqn_arguments": "dqn_command",
    "check_reference": "dqn_command",
    "check_reproduce_arguments": "commands",
    "compile_kernels": "commands",
    "dqn": "commands",
    "exit_process": "process_end",
    "field_docs": "arguments",
    "holds_a_study": "scaling_command",
    "imports_frozen": "collector",
    "legiq": "process_end",
    "main": "bench_command",
    "observe": "commands",
    "report": "commands",
    "reproduce": "commands",
    "reproduce_parser": "commands",
    "scaling": "commands",
    "thawed_after": "collector",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
