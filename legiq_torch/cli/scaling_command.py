"""The scaling study as a command (``legiq scaling``, ``python scripts/scaling.py``).

One flag per field of :class:`~legiq_torch.study.scaling_run.ScalingArgs`;
:func:`main` runs :func:`~legiq_torch.study.scaling_run.run` and writes
``scaling.json``, ``SCALING.md`` and the figures (:mod:`legiq_torch.study.scaling_report`).

Examples:
    $ legiq scaling --quick --out my-reports
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from legiq_torch.cli.arguments import Parser, add_dataclass_flags, add_overwrite_argument
from legiq_torch.experiment.output_folders import check_target, refuse_foreign, write_json_atomic
from legiq_torch.study.scaling_report import write_scaling_report
from legiq_torch.study.scaling_run import ScalingArgs, run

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
        args = ScalingArgs(**given)
        args.resolved()
        # A folder legiq wrote (a run's, or an earlier study's) or a new one; any other only with --overwrite.
        refuse_foreign(check_target(args.out, SCALING_ENTRIES, swapped=False), overwrite, also_ours=holds_a_study)
    except ValueError as error:
        parser.error(str(error))
    torch.set_num_threads(1)
    document = run(args)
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
