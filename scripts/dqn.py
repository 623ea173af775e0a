"""Train legible DQN's arms (the 2x2 of exploitation x exploration, the beta sweep of the policy score, the
paper's algorithm) on the paper's tasks into reports/dqn/results.json, beside the tabular algorithms.

    python scripts/dqn.py [--quick] [--tasks classic,behind,between] [--sizes 9,15] [--seeds 20]
                          [--pareto-weights 0,0.1,0.3,1,3,10] [--out reports/dqn] [--learning-rate 0.001] ...

The hyperparameters are the fields of legiq_torch.deep.settings.DQNRunArgs (what is run) and
legiq_torch.deep.settings.DQNConfig (the agents), one flag each; ``--help`` lists them.
"""

import sys

from legiq_torch.cli.dqn_command import main

if __name__ == "__main__":
    sys.exit(main())
