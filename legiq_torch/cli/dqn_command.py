"""The DQN run: legible DQN's arms (the 2x2, the beta sweep, the paper's algorithm) on the paper's tasks, beside the tabular algorithms.

``legiq dqn`` (``python scripts/dqn.py``): one flag per field of
:class:`~legiq_torch.deep.run.DQNRunArgs` (what is run) and of
:class:`~legiq_torch.deep.training.DQNConfig` (the agents); :func:`main` runs
:func:`legiq_torch.deep.run.run`, which writes ``results.json``, ``DQN.md`` and
the figure, and prints one line per cell.

Examples:
    $ legiq dqn --quick --out my-dqn
"""

from __future__ import annotations

import argparse
from dataclasses import fields
from pathlib import Path

from legiq_torch.cli.arguments import add_dataclass_flags
from legiq_torch.deep.run import DQNRunArgs, run
from legiq_torch.deep.training import DQNConfig


def main(argv: list[str] | None = None) -> int:
    """The command line of the DQN run (``python scripts/dqn.py --quick``)."""
    parser = argparse.ArgumentParser(prog="legiq dqn", description=__doc__.splitlines()[0])
    add_dataclass_flags(parser, DQNRunArgs)
    add_dataclass_flags(parser, DQNConfig)
    given = {k: v for k, v in vars(parser.parse_args(argv)).items() if v is not None}
    try:
        args = DQNRunArgs(**{k: v for k, v in given.items() if k in {f.name for f in fields(DQNRunArgs)}})
        dqn = DQNConfig(**{k: v for k, v in given.items() if k in {f.name for f in fields(DQNConfig)}})
    except ValueError as error:
        parser.error(str(error))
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
