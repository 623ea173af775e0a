"""Console commands: ``legiq reproduce`` (the paper's experiment) and ``legiq bench``.

Bad arguments exit with status 2 and a one-line error, before anything is written.

Examples:
    $ legiq reproduce --runs 8 --sizes 3 5 --out /tmp/reports --quiet
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from .config import BACKENDS, CHOICES
from .tasks import PAPER_SIZES, PAPER_TASKS


class _Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr, status 2."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse's hook
        self.exit(2, f"{self.prog}: error: {message}\n")


def _positive(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def _bool(text: str) -> bool:
    lowered = text.lower()
    if lowered in ("true", "1", "yes"):
        return True
    if lowered in ("false", "0", "no"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def reproduce_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="legiq reproduce", description="Run the paper's experiment and write reports/.")
    parser.add_argument("--runs", type=_positive, default=150, help="learning runs per task, size and algorithm")
    parser.add_argument("--tasks", nargs="+", default=list(PAPER_TASKS), help="task names (layouts envs/{task}_{size}.txt)")
    parser.add_argument("--sizes", nargs="+", type=_positive, default=list(PAPER_SIZES), help="grid sizes")
    parser.add_argument("--seed", type=int, default=0, help="experiment seed")
    parser.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    parser.add_argument("--out", type=Path, default=Path("reports"), help="output folder")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.add_argument("--workers", type=int, default=0, help="worker processes (0: one per core, at most 4)")
    parser.add_argument("--no-ablation", dest="ablation", action="store_false", help="skip the option ablation")
    parser.add_argument("--no-figures", dest="figures", action="store_false", help="write results.json only")
    parser.add_argument("--distances", choices=CHOICES["distances"], help="DESIGN option (default: paper)")
    parser.add_argument("--normalize", type=_bool, help="DESIGN option: Dragan normalisation (default: false)")
    parser.add_argument("--q-squash", dest="q_squash", choices=CHOICES["q_squash"], help="DESIGN option (default: logistic)")
    parser.add_argument(
        "--unknown-score", dest="unknown_score", choices=CHOICES["unknown_score"], help="DESIGN option (default: prior)"
    )
    parser.add_argument("--min-goals", dest="min_goals", type=_positive, help="DESIGN option (default: 2)")
    parser.add_argument("--dtype", choices=CHOICES["dtype"], help="table float type (default: float32)")
    parser.add_argument("--backend", choices=BACKENDS, default="auto", help="learning loop (auto: compiled on the CPU when numba imports)")
    return parser


def reproduce(argv: list[str] | None = None) -> int:
    """``legiq reproduce``: runs the experiment, writes results.json, figures and REPORT.md."""
    parser = reproduce_parser()
    args = parser.parse_args(argv)
    from .experiment import ExperimentSpec, run_experiment, write_json_atomic
    from .tasks import LayoutError

    options = {
        key: getattr(args, key)
        for key in ("distances", "normalize", "q_squash", "unknown_score", "min_goals", "dtype")
        if getattr(args, key) is not None
    }
    try:
        spec = ExperimentSpec(
            runs=args.runs,
            tasks=tuple(args.tasks),
            sizes=tuple(args.sizes),
            seed=args.seed,
            device=args.device,
            options=options,
            ablation=args.ablation,
            workers=args.workers,
            backend=args.backend,
        )
        _check_device(args.device)
    except (LayoutError, ValueError) as error:
        parser.error(str(error))
    import torch

    torch.set_num_threads(1)  # the batched step is overhead-bound; threads only contend
    began = time.perf_counter()
    progress = False if args.quiet else None
    results = run_experiment(spec, progress=progress)
    out = args.out
    write_json_atomic(results, out / "results.json")
    if args.figures:
        from .plots import make_figures
        from .report import write_report

        figures = make_figures(results, out / "figures")
        write_report(results, out, figures)
    print(f"wrote {out / 'results.json'}; experiment {results['wall_seconds']:.1f} s, "
          f"total {time.perf_counter() - began:.1f} s")
    return 0


def _check_device(device: str) -> None:
    import torch

    try:
        torch.empty(1, device=device)
    except (RuntimeError, AssertionError) as error:
        raise ValueError(f"--device: cannot use {device!r} ({str(error).splitlines()[0]})") from None


def main(argv: list[str] | None = None) -> int:
    """``legiq {reproduce,bench} ...``."""
    argv = sys.argv[1:] if argv is None else argv
    commands = {"reproduce": reproduce, "bench": _bench}
    if not argv or argv[0] not in commands:
        sys.stderr.write("usage: legiq {reproduce,bench} [options]; see legiq reproduce --help\n")
        return 2
    return commands[argv[0]](argv[1:])


def _bench(argv: list[str]) -> int:
    from .bench import main as bench_main

    return bench_main(argv)
