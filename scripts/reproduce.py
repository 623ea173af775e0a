"""Reproduce the paper's whole experiment (docs/algorithms.md sections 4-5) into reports/.

    python scripts/reproduce.py [--runs 150] [--tasks classic behind between] [--sizes 3 5 9]
                                [--seed 0] [--device cpu] [--out reports] [--quiet] ...

Same as the console command ``legiq reproduce``; ``--help`` lists every option.
"""

import sys

from legiq_torch.cli.commands import reproduce

if __name__ == "__main__":
    sys.exit(reproduce())
