"""The plain-Python oracle that the tensor code is tested against."""

from legiq_torch.core.exports import lazy_exports

# Each public name and the module that defines it, imported on first use.
_EXPORTS = {
    "ReferenceAgent": "oracle_step_rule",
    "ReferenceConfig": "oracle_config",
    "ReferenceGrid": "oracle_step_rule",
    "ReferenceRun": "oracle",
    "reference_decisions": "oracle",
    "run_reference": "oracle",
    "run_reference_batch": "oracle",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
