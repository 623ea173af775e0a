"""The scaling study and the reading search into reports/ (scaling.json, SCALING.md, figures/scaling_*.png).

    python scripts/scaling.py [--quick] [--sizes 3,5,9,15,25,51] [--runs 100,100,100,50,30,16]
                              [--readings 240] [--reading-runs 20] [--seed 0] [--out reports] [--no-progress]

Same as the console command ``legiq scaling``. The hyperparameters are the fields of
legiq_torch.study.scaling_args.ScalingArgs, one flag each; ``--help`` lists them.
"""

import sys

from legiq_torch.cli.scaling_command import main

if __name__ == "__main__":
    sys.exit(main())
