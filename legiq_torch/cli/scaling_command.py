"""The scaling study as a command (``legiq scaling``, ``python scripts/scaling.py``).

One flag per field of :class:`~legiq_torch.study.scaling_args.ScalingArgs`;
:func:`main` runs :func:`~legiq_torch.study.scaling_run.run` and writes
``scaling.json``, ``SCALING.md`` and the figures (:mod:`legiq_torch.study.scaling_report`).
The flags, ``--out`` (a folder of no earlier run or study only with ``--overwrite``) and
``NUMBA_NUM_THREADS`` are checked before torch loads (one line, status 2,
in a fraction of a second); every part's loops are planned and checked (the specs, the memory)
before any work.

Examples:
    $ legiq scaling --quick --out my-reports
"""

from __future__ import annotations

import json
from pathlib import Path

from legiq_torch.backends.numba_environment import check_numba_threads
from legiq_torch.cli.arguments import Parser, add_dataclass_flags, add_overwrite_argument
from legiq_torch.experiment.json_files import write_json_atomic
from legiq_torch.experiment.output_folders import check_target, refuse_foreign
from legiq_torch.experiment.ray_engine import ClusterUnreachable
from legiq_torch.study.scaling_args import ScalingArgs

# What the study writes into --out, with whether each is a folder.
SCALING_ENTRIES = {"scaling.json": False, "SCALING.md": False, "figures": True}


def main(argv: list[str] | None = None) -> int:
    """The command line (``legiq scaling``, ``python scripts/scaling.py --quick``)."""
    parser = Parser(prog="legiq scaling", description=__doc__.splitlines()[0])
    add_dataclass_flags(parser, ScalingArgs)
    add_overwrite_argument(parser, "scaling.json, SCALING.md and figures/scaling_*.png")
    given = {k: v for k, v in vars(parser.parse_args(argv)).items() if v is not None}
    overwrite = given.pop("overwrite")
    try:
        check_numba_threads()
        target = check_target(given.get("out", ScalingArgs.out), SCALING_ENTRIES, swapped=False)
        args = ScalingArgs(**given)
        args.resolved()
        # A folder legiq wrote (a run's, or an earlier study's) or a new one; any other only with --overwrite.
        refuse_foreign(target, overwrite, also_ours=holds_a_study)
    except ValueError as error:
        parser.error(str(error))
    # torch, the learners and matplotlib load only now, after the checks above (seconds).
    import torch

    from legiq_torch.study.scaling_report import write_scaling_report  # deferred: loads matplotlib
    from legiq_torch.study.scaling_run import check_plan, run  # deferred: loads torch and the learners

    try:
        plan = check_plan(args)
    except ValueError as error:  # NotEnoughMemory among them
        parser.error(str(error))
    torch.set_num_threads(1)
    try:
        document = run(args, plan)
    except ClusterUnreachable as error:
        parser.error(str(error))
    out = Path(args.out)
    write_json_atomic(document, out / "scaling.json")
    report = write_scaling_report(document, out)
    timing = document["timing"]
    print(f"wrote {out / 'scaling.json'}, {report} and its figures; {timing['wall_seconds']:.0f} s "
          f"(load average {timing['loadavg_start'][0]:.2f} -> {timing['loadavg_end'][0]:.2f} on {timing['cpus']} cores)")
    return 0


def holds_a_study(folder: Path) -> bool:
    """Whether ``folder/scaling.json`` is the document of an earlier ``legiq scaling``.

    Examples:
        >>> holds_a_study(Path("/nonexistent"))
        False
    """
    try:
        document = json.loads((folder / "scaling.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(document, dict) and {"args", "costs", "timing"} <= set(document)
