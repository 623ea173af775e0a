"""The DQN run: legible DQN's arms (the 2x2, the beta sweep, the paper's algorithm) on the paper's tasks, beside the tabular algorithms.

``legiq dqn`` (``python scripts/dqn.py``): one flag per field of
:class:`~legiq_torch.deep.settings.DQNRunArgs` (what is run) and of
:class:`~legiq_torch.deep.settings.DQNConfig` (the agents); :func:`main` runs
:func:`legiq_torch.deep.run.run`, which writes ``results.json``, ``DQN.md`` and
the figure, and prints one line per cell. The flags, ``--out``, ``--bench``,
``--tabular-reference``, ``NUMBA_NUM_THREADS`` and the trainings' memory
(:mod:`legiq_torch.deep.run_memory`) are checked before torch loads (one line,
status 2, in a fraction of a second).

Examples:
    $ legiq dqn --quick --out my-dqn
"""

from __future__ import annotations

import json
from dataclasses import fields
from pathlib import Path

from legiq_torch.backends.numba_environment import check_numba_threads
from legiq_torch.cli.arguments import Parser, add_dataclass_flags
from legiq_torch.deep.run_memory import training_peaks
from legiq_torch.deep.settings import DQNConfig, DQNRunArgs
from legiq_torch.experiment.local_engine import available_bytes, fit_workers
from legiq_torch.experiment.output_folders import check_target

# What the run writes into --out, with whether each is a folder (the figures lie beside them).
DQN_ENTRIES = {"results.json": False, "DQN.md": False}


def main(argv: list[str] | None = None) -> int:
    """The command line of the DQN run (``python scripts/dqn.py --quick``)."""
    parser = Parser(prog="legiq dqn", description=__doc__.splitlines()[0])
    add_dataclass_flags(parser, DQNRunArgs)
    add_dataclass_flags(parser, DQNConfig)
    given = {k: v for k, v in vars(parser.parse_args(argv)).items() if v is not None}
    try:
        args, dqn = check_dqn_arguments(given)
    except ValueError as error:  # NotEnoughMemory among them
        parser.error(str(error))
    from legiq_torch.deep.run import run  # deferred: loads torch, TorchRL and the learners (seconds), after the checks

    document = run(args, dqn)
    for cell in document["cells"]:
        leg = cell["metrics"]["observer/exploit_legibility"]
        print(f"{cell['id']}: exploit legibility {leg['mean']:.3f} [{leg['ci95'][0]:.3f}, {leg['ci95'][1]:.3f}], "
              f"reward last 20% {cell['metrics']['reward_slice_5']['mean']:.2f}")
    print(f"DQN: {document['dqn_frames']} frames in {document['dqn_wall_seconds']:.0f} s "
          f"({document['dqn_frames_per_second']:.0f} frames/s); tabular {document['tabular_wall_seconds']:.0f} s; "
          f"whole run {document['wall_seconds']:.0f} s")
    print(f"wrote {Path(document['args']['out']) / 'results.json'}")
    return 0


def check_dqn_arguments(given: dict) -> tuple[DQNRunArgs, DQNConfig]:
    """The run's arguments and the agents' hyperparameters from the flags ``given`` (field: value), checked
    without torch; each problem raises a one-line ``ValueError`` (an
    :class:`~legiq_torch.experiment.output_folders.OutputError`, a
    :class:`~legiq_torch.experiment.local_engine.NotEnoughMemory`).

    Examples:
        >>> check_dqn_arguments({"seeds": 1})
        Traceback (most recent call last):
        ValueError: seeds: expected an integer >= 2, got 1
    """
    args = DQNRunArgs(**{k: v for k, v in given.items() if k in {f.name for f in fields(DQNRunArgs)}})
    dqn = DQNConfig(**{k: v for k, v in given.items() if k in {f.name for f in fields(DQNConfig)}})
    check_numba_threads()
    check_target(args.out, DQN_ENTRIES, swapped=False)
    run = args.resolved()
    if run.bench and Path(run.bench).is_dir():
        raise ValueError(f"--bench: {run.bench} is a folder; expected the markdown file the frames/s section goes to")
    if run.tabular_runs:
        check_reference(run.tabular_reference)
    peaks = training_peaks(run, dqn)
    fit_workers([peak for _, peak in peaks], 1, available_bytes(), [label for label, _ in peaks], fewer="--seeds")
    return args, dqn


def check_reference(path: str) -> None:
    """Raises a one-line ``ValueError`` unless ``path`` is absent (the tabular cells are then run here) or a
    readable JSON object (the experiment's ``results.json``).

    Examples:
        >>> check_reference("/nonexistent/results.json")
        >>> check_reference("/")
        Traceback (most recent call last):
        ValueError: --tabular-reference: / is not a readable results document (Is a directory)
    """
    if not Path(path).exists():
        return
    try:
        document = json.loads(Path(path).read_text())
    except OSError as error:
        raise ValueError(f"--tabular-reference: {path} is not a readable results document ({error.strerror})") from None
    except ValueError as error:  # not JSON, or not UTF-8
        raise ValueError(f"--tabular-reference: {path} is not a results document (not JSON: {error})") from None
    if not isinstance(document, dict):
        raise ValueError(f"--tabular-reference: {path} is not a results document (a JSON {type(document).__name__}, "
                         f"expected an object)")
