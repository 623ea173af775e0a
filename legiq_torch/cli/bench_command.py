"""The benchmark as a command (``legiq bench``, ``python scripts/bench.py``): the measurements of
:func:`legiq_torch.bench.measure.run_bench` written into ``bench.json``, and from it ``BENCH.md`` and a plot
(:func:`legiq_torch.bench.report.write_bench_report`), the ratios printed. ``--out`` and
``NUMBA_NUM_THREADS`` are checked before torch loads, the device and the backend after.

Examples:
    $ legiq bench --quick --out my-bench
"""

from __future__ import annotations

import json
from pathlib import Path

from legiq_torch.backends.numba_environment import check_numba_threads
from legiq_torch.cli.arguments import Parser, check_device
from legiq_torch.core.config import BACKENDS
from legiq_torch.experiment.json_files import write_json_atomic
from legiq_torch.experiment.output_folders import check_target


def main(argv: list[str] | None = None) -> int:
    """The command line (``legiq bench``, ``python scripts/bench.py --quick``)."""
    parser = Parser(prog="legiq bench", description="Benchmark the learners.")
    parser.add_argument("--quick", action="store_true", help="a small run for the tests")
    parser.add_argument("--targets-only", action="store_true",
                        help="only the performance targets' figures (the compiled learners beside the anchor, the "
                             "18 cells, the processes, the memory, N = 51): a few minutes, not the whole bench")
    parser.add_argument("--out", type=Path, default=Path("reports"), help="folder of BENCH.md")
    parser.add_argument("--device", default="cpu", help="torch device")
    parser.add_argument("--backend", choices=BACKENDS, default="auto",
                        help="learning loops to measure (auto: every one that runs here)")
    args = parser.parse_args(argv)
    try:
        check_numba_threads()
        check_target(args.out, {"BENCH.md": False, "bench.json": False, "figures": True}, swapped=False)
    except ValueError as error:
        parser.error(str(error))
    # torch, the learners and matplotlib load only now, after the checks above (seconds).
    import torch

    from legiq_torch.backends import selection  # deferred: loads torch
    from legiq_torch.bench.measure import QUICK, BenchSpec, run_bench  # deferred: loads the learners
    from legiq_torch.bench.report import write_bench_report  # deferred: loads matplotlib
    from legiq_torch.bench.targets import measure_targets  # deferred: loads the learners, as measure

    try:
        check_device(args.device)
        selected = selection.select_backend(args.backend, args.device)
    except ValueError as error:
        parser.error(str(error))
    torch.set_num_threads(1)  # as the reproduction does: the batched step is overhead-bound
    spec = QUICK if args.quick else BenchSpec()
    if args.backend == "auto":
        backends = ("torch", selected) if selected != "torch" else ("torch",)
    else:
        backends = (selected,)
    spec = BenchSpec(**{**spec.__dict__, "device": args.device, "backends": backends, "targets_only": args.targets_only})
    # First: the headline figures, on the machine as the run found it; they measure the compiled learners.
    targets = measure_targets(spec) if selection.compiled_available() else None
    write_json_atomic({**run_bench(spec), "targets": targets}, args.out / "bench.json")
    # The report reads the document it wrote, as every report does: no figure but the document's.
    out = json.loads((args.out / "bench.json").read_text())
    path = write_bench_report(out, args.out)
    print()
    for name, value in out["ratios"]:
        print(f"{name:60s} {value:10.2f}")
    print(f"wrote {path}")
    return 0
