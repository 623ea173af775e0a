"""Train the DQN baseline and legible DQN on the paper's tasks into reports/dqn/results.json.

    python scripts/dqn.py [--quick] [--tasks classic,behind,between] [--sizes 9,15] [--seeds 20]
                          [--envs 4] [--out reports/dqn] [--double-dqn] [--learning-rate 0.001] ...

The hyperparameters are the fields of legiq_torch.deep.run.DQNRunArgs (what is run) and
legiq_torch.deep.training.DQNConfig (the agents), one flag each; ``--help`` lists them.
"""

import sys

from legiq_torch.cli.dqn_command import main

if __name__ == "__main__":
    sys.exit(main())
