"""Console commands: ``legiq reproduce`` (the paper's experiment), ``legiq report`` (its figures and
``REPORT.md`` again from its ``results.json``), ``legiq compile`` (the compiled
backend's kernels into numba's on-disk cache) and the ``legiq`` dispatcher, which also runs
``legiq bench``, ``legiq dqn``, ``legiq scaling``, ``legiq advise`` and ``legiq observe``
(:mod:`legiq_torch.cli.bench_command`, :mod:`legiq_torch.cli.dqn_command`, :mod:`legiq_torch.cli.scaling_command`,
:mod:`legiq_torch.cli.advise_command`, :mod:`legiq_torch.cli.observe_command`).

Bad arguments (the output folder and the device included) exit with status 2
and a one-line error, before any work and before anything is written; the
checks that need no torch (the flags, ``--out``, the layouts, the run ids,
``NUMBA_NUM_THREADS``, a Ray address's form) come before torch loads, so they
answer in a fraction of a second. A closed stdout (``legiq ... | head -0``) is one
line on stderr, status 1; warnings are one line each (``legiq: UserWarning: ...``).
``reproduce`` builds its folder aside and swaps it in whole (see
:mod:`legiq_torch.experiment.output_folders`); finished loops are checkpointed beside it, so an
interrupt (status 130, SIGTERM 143) or a dead worker (status 1) loses only
the loops that were running, and ``--resume`` picks them up.

Examples:
    $ legiq reproduce --runs 8 --sizes 3 5 --out my-reports --quiet
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
import time
import warnings
from pathlib import Path

from legiq_torch.backends.numba_environment import check_numba_threads
from legiq_torch.cli.arguments import Parser, add_engine_arguments, add_overwrite_argument, check_device
from legiq_torch.cli.collector import imports_frozen, thawed_after
from legiq_torch.core.config import BACKENDS, LearnerConfig
from legiq_torch.core.layout_files import PAPER_SIZES, PAPER_TASKS, LayoutError, layout_path
from legiq_torch.core.options import add_option_arguments, options_from_arguments
from legiq_torch.experiment.checkpoints import Checkpoints
from legiq_torch.experiment.local_engine import Interrupted, NotEnoughMemory, WorkerDied, raise_on_sigterm
from legiq_torch.experiment.json_files import write_json_atomic
from legiq_torch.experiment.output_folders import OutputError, OutputFolder, check_target, earlier_run, work_dir
from legiq_torch.experiment.ray_engine import ClusterUnreachable, check_address
from legiq_torch.experiment.run_ids import check_run_ids
from legiq_torch.experiment.work_folders import STALE_DAYS, check_work_dir, hold, remove_stale


def _integer(low: int, high: int | None, expected: str):
    """An argparse type: an integer ``low <= value`` (``< high`` when given), else ``expected`` in the error."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text!r}") from None
        if value < low or (high is not None and value >= high):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {value}")
        return value

    return parse


_positive = _integer(1, None, "an integer >= 1")
_count = _integer(0, None, "an integer >= 0")
_seed = _integer(0, 1 << 32, "an integer in [0, 2**32)")


def reproduce_parser() -> argparse.ArgumentParser:
    """The argument parser of ``legiq reproduce``: the experiment's flags and every option's
    (docs/reproduction.md lists them)."""
    parser = Parser(prog="legiq reproduce", description="Run the paper's experiment and write reports/.")
    parser.add_argument("--runs", type=_positive, default=150, help="learning runs per task, size and algorithm")
    parser.add_argument("--tasks", nargs="+", default=list(PAPER_TASKS), help="task names (layouts legiq_torch/core/layouts/{task}_{size}.txt)")
    parser.add_argument("--sizes", nargs="+", type=_positive, default=list(PAPER_SIZES), help="grid sizes")
    parser.add_argument("--seed", type=_seed, default=0, help="experiment seed, 0 <= seed < 2**32")
    parser.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda")
    parser.add_argument("--out", type=Path, default=Path("reports"),
                        help="output folder: new, empty, or an earlier run's (its MANIFEST.json verifies)")
    add_overwrite_argument(parser, "results.json, REPORT.md, figures/ and MANIFEST.json")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.add_argument("--workers", type=_count, default=0, help="worker processes (0: one per core, at most 4)")
    parser.add_argument("--resume", action="store_true", help="reuse the loops an interrupted run of the same spec finished")
    parser.add_argument("--no-ablation", dest="ablation", action="store_false", help="skip the option ablation")
    parser.add_argument("--no-controls", dest="controls", action="store_false",
                        help="skip the controls (2x2 algorithm x decay, normalize at every size, the decay sweep)")
    parser.add_argument("--replicates", type=_count, default=0,
                        help="extra replicates of the paper's cells on disjoint runs, for verdict stability")
    parser.add_argument("--no-figures", dest="figures", action="store_false", help="write results.json only")
    add_option_arguments(parser)  # --distances ... --q-temperature, from the options registry
    parser.add_argument("--backend", choices=BACKENDS, default="auto",
                        help="learning loop (auto: compiled on the CPU when numba imports, cuda on a GPU "
                             "when numba's CUDA target finds it)")
    add_engine_arguments(parser)
    return parser


# The layouts make_figures reads besides the experiment's: the optimal paths
# (classic 5) and the trajectories (classic 9).
FIGURE_LAYOUTS = (("classic", 5), ("classic", 9))
EXIT_SIGNALLED = {"SIGINT": 130, "SIGTERM": 143}


def _duplicates(values: list) -> list:
    return sorted({v for v in values if values.count(v) > 1}, key=values.index)


def check_reproduce_arguments(args: argparse.Namespace) -> None:
    """The checks of ``legiq reproduce``'s arguments that need no torch, in the order a user would
    fix them; each raises a one-line ``ValueError`` (:class:`~legiq_torch.core.layout_files.LayoutError`,
    :class:`~legiq_torch.experiment.output_folders.OutputError`). The experiment's spec checks them
    all again, with what needs torch (the device, the tasks' goal counts)."""
    for flag, values in (("--tasks", args.tasks), ("--sizes", args.sizes)):
        if _duplicates(values):
            raise ValueError(f"{flag}: {', '.join(map(str, _duplicates(values)))} given more than once")
    check_numba_threads()
    LearnerConfig(**options_from_arguments(args))
    for name in args.tasks:
        for size in args.sizes:
            layout_path(name, size)
    if args.figures:
        _check_figure_layouts()
    runs = (args.replicates + 1) * args.runs
    check_run_ids(tuple(args.tasks), tuple(args.sizes), runs, "--runs x (1 + --replicates)")
    if args.engine == "ray":
        check_address(args.ray_address)
    target = check_target(args.out)
    earlier_run(target, args.overwrite)  # a folder of no earlier run, refused before torch too
    check_work_dir(work_dir(target))


def reproduce(argv: list[str] | None = None) -> int:
    """``legiq reproduce``: runs the experiment, writes results.json, figures and REPORT.md.

    What its imports froze (:func:`~legiq_torch.cli.collector.imports_frozen`) is unfrozen when it ends,
    so that a caller in its own process (the tests) finds the collector as it was."""
    with thawed_after():
        return _reproduce(argv)


def _reproduce(argv: list[str] | None) -> int:
    """The body of :func:`reproduce`."""
    parser = reproduce_parser()
    args = parser.parse_args(argv)
    try:
        check_reproduce_arguments(args)
    except ValueError as error:
        parser.error(str(error))
    # torch, the learners and the experiment load only now, after the checks above (3 to 10 s here),
    # with the collector paused, then frozen (imports_frozen: over a second less here).
    with imports_frozen():
        import torch

        from legiq_torch.experiment.run import run_experiment  # deferred: loads torch, the learners and scipy
        from legiq_torch.experiment.spec import ExperimentSpec, checkpoint_spec  # deferred: as run_experiment

    options = options_from_arguments(args)
    try:
        spec = ExperimentSpec(
            runs=args.runs,
            tasks=tuple(args.tasks),
            sizes=tuple(args.sizes),
            seed=args.seed,
            device=args.device,
            options=options,
            ablation=args.ablation,
            controls=args.controls,
            workers=args.workers,
            replicates=args.replicates,
            backend=args.backend,
            engine=args.engine,
            ray_address=args.ray_address,
        )
        check_device(args.device)
        folder = OutputFolder(args.out, overwrite=args.overwrite)
    except ValueError as error:
        parser.error(str(error))
    except OSError as error:
        parser.error(f"--out: cannot write beside {args.out} ({error.strerror})")
    torch.set_num_threads(1)  # the batched step is overhead-bound; threads only contend
    raise_on_sigterm()
    with folder:
        return _run_reproduce(parser, folder, Checkpoints(work_dir(folder.target), checkpoint_spec(spec)), spec, args,
                              run_experiment)


def _run_reproduce(parser, folder, checkpoints, spec, args, run_experiment) -> int:
    """The run of ``legiq reproduce`` into ``folder``, its spec's checkpoints held, by ``run_experiment``
    (:func:`legiq_torch.experiment.run.run_experiment`): the exit status."""
    stale = remove_stale(checkpoints.folder.parent, keep=checkpoints.folder)
    if stale:
        sys.stderr.write(f"legiq reproduce: removed {len(stale)} stale work folder(s) of runs that never finished "
                         f"(untouched for {STALE_DAYS}+ days, held by no run) from {checkpoints.folder.parent}\n")
    with contextlib.ExitStack() as held:
        try:
            held.enter_context(hold(checkpoints.folder))
        except OSError as error:
            parser.error(f"--out: cannot keep checkpoints in {checkpoints.folder} ({error.strerror})")
        try:
            return _reproduce_into(folder, checkpoints, spec, args, run_experiment)
        except (NotEnoughMemory, ClusterUnreachable) as error:
            parser.error(str(error))
        except BrokenPipeError:  # stdout's reader went away: main says so
            raise
        # OSError: a full disk, a file-size limit, ...; OutputError: the target changed under the run
        except (KeyboardInterrupt, WorkerDied, OSError, OutputError) as error:
            return _stopped(error, folder, checkpoints)


def _check_figure_layouts() -> None:
    for name, size in FIGURE_LAYOUTS:
        try:
            layout_path(name, size)
        except LayoutError as error:
            raise LayoutError(f"{error} (the figures need it; --no-figures skips them)") from None


def _reproduce_into(folder, checkpoints, spec, args, run_experiment) -> int:
    began = time.perf_counter()
    results = run_experiment(spec, progress=False if args.quiet else None, checkpoints=checkpoints,
                             resume=args.resume, notice=lambda line: print(line, file=sys.stderr))
    write_json_atomic(results, folder.path / "results.json")
    figures, failed = _report_and_figures(results, folder.path) if args.figures else ([], {})
    folder.commit({"schema": 1, "seed": spec.seed, "spec": results["spec"], "figures_failed": failed})
    checkpoints.remove()
    print(f"wrote {args.out}: results.json{', REPORT.md' if args.figures else ''}, {len(figures)} figures"
          f"{f' ({len(failed)} failed)' if failed else ''}, {folder.target.name}/MANIFEST.json; "
          f"experiment {results['wall_seconds']:.1f} s, total {time.perf_counter() - began:.1f} s")
    return 0


def _report_and_figures(results: dict, folder: Path) -> tuple[list[Path], dict[str, str]]:
    """REPORT.md with its tables first, then every figure (a drawing that fails is named in one line on
    stderr and left out, with any file it wrote), then REPORT.md again with the figures; the figures drawn
    and those that failed."""
    # The figures' modules load matplotlib (0.4 s): imported only where figures are drawn,
    # so that ``--no-figures`` runs (and bench, dqn) start without it.
    from legiq_torch.report.figures import make_figures
    from legiq_torch.report.markdown import write_report  # its sections import the figures module too

    write_report(results, folder)  # the tables stand before any figure is drawn
    failed: dict[str, str] = {}
    figures = make_figures(results, folder / "figures", workers=min(4, os.cpu_count() or 1), failures=failed)
    for name, error in failed.items():
        sys.stderr.write(f"legiq reproduce: figure {name} failed ({error}); the results, REPORT.md and the "
                         f"other figures are written, and MANIFEST.json names it under figures_failed\n")
    drawn = {Path(path).name for path in figures}
    for path in (folder / "figures").glob("*") if failed else ():
        if path.name not in drawn:
            path.unlink()  # what a failed drawing left (a file written before it failed, or a torn one)
    write_report(results, folder, figures, failed)
    return figures, failed


def report(argv: list[str] | None = None) -> int:
    """``legiq report``: the figures and ``REPORT.md`` again from a folder's ``results.json``, with the
    report code as it is now and no learning run; the folder is swapped in whole as ``reproduce`` does,
    ``results.json`` kept byte for byte."""
    parser = Parser(prog="legiq report", description="Redraw the figures and rewrite REPORT.md from a folder's "
                    "results.json (written by legiq reproduce), without running the experiment again.")
    parser.add_argument("--out", type=Path, default=Path("reports"), help="the folder that holds results.json")
    args = parser.parse_args(argv)
    source = args.out / "results.json"
    try:
        text = source.read_text()
        results = json.loads(text)
        folder = OutputFolder(args.out)
    except (OSError, ValueError) as error:
        parser.error(f"--out: no readable results document {source} ({error})")
    began = time.perf_counter()
    with folder:
        (folder.path / "results.json").write_text(text)
        figures, failed = _report_and_figures(results, folder.path)
        folder.commit({"schema": 1, "seed": results.get("seed"), "spec": results.get("spec", {}),
                       "figures_failed": failed})
    print(f"wrote {args.out}: REPORT.md, {len(figures)} figures{f' ({len(failed)} failed)' if failed else ''}, "
          f"MANIFEST.json from its results.json in {time.perf_counter() - began:.1f} s")
    return 0


def _stopped(error: BaseException, folder, checkpoints) -> int:
    """One line for an interrupted run, a dead worker, a failed write or a target that changed under the run
    (nothing moved in); the exit status."""
    try:
        kept = len(list(checkpoints.folder.glob("loop-*.json")))
    except OSError:
        kept = 0
    what = "interrupted" if isinstance(error, KeyboardInterrupt) else str(error)
    if isinstance(error, OSError):
        what = f"cannot write {error.filename} ({error.strerror})" if error.filename else f"a write failed ({error})"
    state = "holds the new run" if folder.committed else "left as it was"
    sys.stderr.write(f"legiq reproduce: {what}; {folder.target} {state}; {kept} finished loops kept in "
                     f"{checkpoints.folder} (rerun with --resume to reuse them)\n")
    if isinstance(error, Interrupted):
        return EXIT_SIGNALLED["SIGTERM"]
    return EXIT_SIGNALLED["SIGINT"] if isinstance(error, KeyboardInterrupt) else 1


def bench(argv: list[str]) -> int:
    """``legiq bench``: :func:`legiq_torch.cli.bench_command.main`."""
    # Imported on use, as dqn and scaling below: bench loads matplotlib and dqn TorchRL's collectors,
    # which ``legiq reproduce`` does not need.
    from legiq_torch.cli.bench_command import main as bench_main

    return bench_main(argv)


def dqn(argv: list[str]) -> int:
    """``legiq dqn``: :func:`legiq_torch.cli.dqn_command.main`."""
    from legiq_torch.cli.dqn_command import main as dqn_main  # on use: it loads TorchRL's collectors

    return dqn_main(argv)


def advise(argv: list[str]) -> int:
    """``legiq advise``: :func:`legiq_torch.cli.advise_command.advise_main`."""
    from legiq_torch.cli.advise_command import advise_main  # on use, as the others

    return advise_main(argv)


def scaling(argv: list[str]) -> int:
    """``legiq scaling``: :func:`legiq_torch.cli.scaling_command.main` (its report draws with matplotlib)."""
    from legiq_torch.cli.scaling_command import main as scaling_main  # on use: it loads matplotlib

    return scaling_main(argv)


def observe(argv: list[str]) -> int:
    """``legiq observe``: :func:`legiq_torch.cli.observe_command.main`."""
    from legiq_torch.cli.observe_command import main as observe_main  # on use: the study's web and database stack

    return observe_main(argv)


def compile_kernels(argv: list[str]) -> int:
    """``legiq compile``: :func:`legiq_torch.agents.compile_cache.warm_up_compiled`, so that the first run of the
    compiled backend after an install does not pay numba's compile (the set-up script runs it)."""
    parser = Parser(prog="legiq compile", description="Compiles the compiled backend's numba kernels (the learning "
                    "loop and the metrics' walk) into numba's on-disk cache, once per install (about 20 s); "
                    "cache files numba cannot read are moved aside first and compiled anew.")
    parser.parse_args(argv)
    try:
        check_numba_threads()
    except ValueError as error:
        parser.error(str(error))
    from legiq_torch.backends.selection import compiled_available  # deferred: loads torch, after the check

    if not compiled_available():
        print("numba is not installed (the 'compiled' extra): nothing to compile; the torch backend needs none")
        return 0
    from legiq_torch.agents.compile_cache import warm_up_compiled  # deferred: the learners and metrics load numba
    from legiq_torch.backends.numba_environment import cache_folder  # deferred: asks numba, loaded by the warm-up

    began = time.perf_counter()
    warm_up_compiled()
    print(f"compiled the kernels into numba's cache ({cache_folder()}) in {time.perf_counter() - began:.1f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``legiq {reproduce,report,bench,dqn,scaling,advise,observe,compile} ...``."""
    argv = sys.argv[1:] if argv is None else argv
    commands = {"reproduce": reproduce, "report": report, "bench": bench, "dqn": dqn, "scaling": scaling,
                "advise": advise, "observe": observe, "compile": compile_kernels}
    usage = ("usage: legiq {reproduce,report,bench,dqn,scaling,advise,observe,compile} [options]; see legiq reproduce "
             "--help, legiq report --help, legiq bench --help, legiq dqn --help, legiq scaling --help, legiq advise "
             "--help, legiq observe --help, legiq compile --help\n")
    if argv[:1] in (["-h"], ["--help"]):
        sys.stdout.write(usage)
        return 0
    if not argv or argv[0] not in commands:
        sys.stderr.write(usage)
        return 2
    with _one_line_warnings():
        try:
            status = commands[argv[0]](argv[1:])
            sys.stdout.flush()  # a closed stdout shows here, not as the interpreter's exit traceback
            return status
        except BrokenPipeError:
            # The reader of stdout went away (``| head``); what the command wrote to files stays written.
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so that the exit's flush is silent
            sys.stderr.write(f"legiq {argv[0]}: stdout was closed (broken pipe); its lines were not all printed\n")
            return 1


@contextlib.contextmanager
def _one_line_warnings():
    """Warnings printed as one line each, ``legiq: UserWarning: ...``, while a command runs."""
    shown = warnings.formatwarning
    warnings.formatwarning = lambda message, category, *where, **line: f"legiq: {category.__name__}: {message}\n"
    try:
        yield
    finally:
        warnings.formatwarning = shown


if __name__ == "__main__":  # python -m legiq_torch.cli.commands reproduce ...
    sys.exit(main())
