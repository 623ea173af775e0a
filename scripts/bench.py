"""Benchmark the learners (throughput, scaling, memory, ratios) into reports/BENCH.md.

    python scripts/bench.py [--quick] [--out reports] [--device cpu]

Same as the console command ``legiq bench``.
"""

import sys

from legiq_torch.cli.bench_command import main

if __name__ == "__main__":
    sys.exit(main())
