"""Policy shaping from human feedback (Advise): both algorithms shaped by simulated teachers of consistency C
and likelihood L on the paper's tasks, against no feedback, into reports/advise/ (results.json, ADVISE.md).

    python scripts/advise.py [--quick] [--tasks classic,behind,between] [--sizes 5,9] [--runs 20]
                             [--consistencies 0.55,0.8,1.0] [--likelihoods 0.01,0.1,1.0] [--seed 0]
                             [--out reports/advise]

Same as the console command ``legiq advise``. The hyperparameters are the fields of one dataclass,
legiq_torch.advise.settings.AdviseArgs, one flag each; ``--help`` lists them.
"""

import sys

from legiq_torch.cli.advise_command import advise_main

if __name__ == "__main__":
    sys.exit(advise_main())
