"""Policy shaping from human feedback (Advise): both algorithms shaped by simulated teachers on the paper's tasks.

``legiq advise`` (``python scripts/advise.py``): one flag per field of
:class:`~legiq_torch.advise.settings.AdviseArgs`; :func:`advise_main` runs :func:`legiq_torch.advise.run.run`,
which writes ``results.json`` and ``ADVISE.md`` into ``--out``, and prints one line per size and
algorithm. The flags and ``--out`` are checked before torch loads (one line, status 2, in a fraction
of a second).

Examples:
    $ legiq advise --quick --out my-advise
"""

from __future__ import annotations

from pathlib import Path

from legiq_torch.advise.settings import AdviseArgs
from legiq_torch.cli.arguments import Parser, add_dataclass_flags
from legiq_torch.experiment.output_folders import check_target

# What the run writes into --out, with whether each is a folder.
ADVISE_ENTRIES = {"results.json": False, "ADVISE.md": False}


def advise_main(argv: list[str] | None = None) -> int:
    """The command line of the Advise experiment (``python scripts/advise.py --quick``)."""
    parser = Parser(prog="legiq advise", description=__doc__.splitlines()[0])
    add_dataclass_flags(parser, AdviseArgs)
    given = {k: v for k, v in vars(parser.parse_args(argv)).items() if v is not None}
    try:
        args = AdviseArgs(**given)
        check_target(args.out, ADVISE_ENTRIES, swapped=False)
    except ValueError as error:  # an OutputError among them
        parser.error(str(error))
    import torch  # deferred: torch and the learners load only after the checks above (seconds)

    from legiq_torch.advise.run import run  # deferred with torch: it loads the learners and the metrics

    torch.set_num_threads(1)  # one core: the run's wall time in ADVISE.md is a one-core time
    document = run(args)
    for batch in document["batches"]:
        print(f"{batch['algorithm']} {batch['size']} seed {batch['seed']}: {batch['runs']} runs, {batch['batched_steps']} batched steps "
              f"in {batch['wall_seconds']:.0f} s")
    print(f"whole run {document['wall_seconds']:.0f} s; wrote {Path(args.resolved().out) / 'results.json'}")
    return 0
