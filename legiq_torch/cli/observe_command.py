"""The observer study as a command: ``legiq observe create|serve|simulate|export|report``.

* ``create --db study.db (--from results.json | --runs N)``: freezes the stimuli and the design into
  a new database (a path: SQLite; or any SQLAlchemy URL);
* ``serve --db study.db``: the study page on ``127.0.0.1:8000`` (``--host``, ``--port``);
* ``simulate --db study.db --participants 40``: simulated observers through the HTTP API (of a
  server it starts on ``127.0.0.1``, or of ``--url``);
* ``export --db study.db --out answers.csv``: the answers as CSV;
* ``report --db study.db --out reports/study``: ``study.json`` (the frozen study and design),
  ``answers.csv``, ``results.json``, ``power.json``, ``STUDY.md`` and ``figures/`` (the files of an
  earlier report there are replaced).

Bad arguments are one line, status 2, before torch (or the web stack) loads; only ``create --runs``
loads torch, to run the learners.

Examples:
    $ legiq observe create --db study.db --runs 3 --sizes 3 5
    $ legiq observe serve --db study.db
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from legiq_torch.cli.arguments import Parser
from legiq_torch.core.layout_files import PAPER_TASKS, layout_path
from legiq_torch.experiment.json_files import write_json_atomic

FRESH_SIZES = (3, 5)  # the sizes of create --runs by default: episodes short enough to watch


def _in_range(kind, low: float, high: float):
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number in [{low:g}, {high:g}], got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected a number in [{low:g}, {high:g}], got {text}")
        return value

    return parse


def _parser() -> Parser:
    parser = Parser(prog="legiq observe", description="An observer study of legibility in the browser.")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    create = commands.add_parser("create", help="freeze the stimuli and the design into a new database")
    source = create.add_mutually_exclusive_group(required=True)
    source.add_argument("--from", dest="source", type=Path, help="a results document (legiq reproduce's results.json)")
    source.add_argument("--runs", type=_in_range(int, 1, 100), help="fresh learning runs per task, size and algorithm")
    create.add_argument("--tasks", nargs="+", default=None, help=f"tasks (default: {', '.join(PAPER_TASKS)})")
    create.add_argument("--sizes", nargs="+", type=_in_range(int, 2, 255), default=None,
                        help="grid sizes (default: every size of --from; 3 5 for --runs)")
    create.add_argument("--seed", type=_in_range(int, 0, 2**32 - 1), default=0, help="the study's seed")
    create.add_argument("--max-moves", type=_in_range(int, 2, 10_000), default=40, help="longest episode shown")
    create.add_argument("--per-group", type=_in_range(int, 1, 50), default=3,
                        help="episodes of each algorithm and phase a participant sees")
    create.add_argument("--pauses", type=_in_range(int, 1, 50), default=3, help="questions per episode")
    serve = commands.add_parser("serve", help="serve the study page")
    serve.add_argument("--host", default="127.0.0.1", help="interface to bind (default 127.0.0.1: this machine only)")
    serve.add_argument("--port", type=_in_range(int, 1, 65535), default=8000)
    simulate = commands.add_parser("simulate", help="simulated observers through the HTTP API")
    simulate.add_argument("--participants", type=_in_range(int, 1, 100_000), default=40)
    simulate.add_argument("--rationality", type=_in_range(float, 0, 100), default=1.0)
    simulate.add_argument("--spread", type=_in_range(float, 0, 5), default=0.5)
    simulate.add_argument("--noise", type=_in_range(float, 0, 1), default=0.1)
    simulate.add_argument("--seed", type=_in_range(int, 0, 2**32 - 1), default=0)
    simulate.add_argument("--url", default=None, help="a running server's base URL (default: start one here)")
    export = commands.add_parser("export", help="the answers as CSV")
    export.add_argument("--out", type=Path, required=True, help="the CSV file to write")
    report = commands.add_parser("report", help="the analysis: results.json, STUDY.md, figures, the power analysis")
    report.add_argument("--out", type=Path, default=Path("reports/study"))
    report.add_argument("--draws", type=_in_range(int, 100, 100_000), default=2000, help="bootstrap draws")
    report.add_argument("--power-replicates", type=_in_range(int, 0, 10_000), default=50,
                        help="simulated studies per size for the power analysis (0: none)")
    report.add_argument("--power-sizes", nargs="+", type=_in_range(int, 2, 100_000), default=[10, 20, 40, 80, 160])
    for sub in (create, serve, simulate, export, report):
        sub.add_argument("--db", required=True, help="the study's database: a file path (SQLite) or a SQLAlchemy URL")
    return parser


def _check(args: argparse.Namespace) -> None:
    """The checks that need neither torch nor the web stack; each raises a one-line ``ValueError``."""
    from legiq_torch.observe.storage import database_url  # deferred: SQLAlchemy, only once the flags parse

    database_url(args.db)
    if args.command == "create" and args.runs is not None:
        for name in args.tasks or PAPER_TASKS:
            for size in args.sizes or FRESH_SIZES:
                layout_path(name, size)
    if args.command == "create" and args.source is not None:
            try:
                args.results = json.loads(args.source.read_text())
            except (OSError, ValueError) as error:
                raise ValueError(f"--from: no readable results document {args.source} ({error})") from None
    if args.command == "export" and args.out.is_dir():
        raise ValueError(f"--out: {args.out} is a folder; expected a CSV file to write")
    if args.command == "report" and args.out.exists() and not args.out.is_dir():
        raise ValueError(f"--out: {args.out} is a file; expected a folder for the report")


def _create(args: argparse.Namespace, storage) -> str:
    # deferred: the stimuli load torch and the learners
    from legiq_torch.observe import StudyDesign, fresh_cells, results_cells, study_document
    from legiq_torch.observe.storage import shown_database  # deferred: as SQLAlchemy

    if args.runs is None:
        cells, source = results_cells(args.results, args.tasks, args.sizes), {"from": str(args.source)}
    else:
        tasks, sizes = args.tasks or list(PAPER_TASKS), args.sizes or list(FRESH_SIZES)
        cells, source = fresh_cells(args.runs, tasks, sizes, args.seed), {"runs": args.runs}
    study = study_document(cells, args.seed, source, args.max_moves)
    design = StudyDesign(per_group=args.per_group, pauses=args.pauses)
    design.check(study)
    storage.create(study, design.to_dict())
    return f"created the study in {shown_database(args.db)}: {len(study['stimuli'])} stimuli, {len(design.plan(study, 0))} questions each"


def _simulate(args: argparse.Namespace, storage) -> str:
    # deferred: the web stack, for serve and simulate only
    from legiq_torch.observe import ObserverModel, make_app, served, simulate_study

    model = ObserverModel(args.rationality, args.spread, args.noise)
    study = storage.study()
    if args.url:
        answered = simulate_study(args.url, study, model, args.participants, args.seed)
    else:
        with served(make_app(storage)) as url:
            answered = simulate_study(url, study, model, args.participants, args.seed)
    storage.add_simulation({"participants": args.participants, "seed": args.seed, **model.to_dict()})
    return f"{args.participants} simulated participants gave {answered} answers"


def _report(args: argparse.Namespace, storage) -> str:
    # deferred: numpy and matplotlib, for the report only
    from legiq_torch.observe import (ObserverModel, StudyDesign, make_study_figures, power_analysis, study_results,
                                     write_study_report)
    from legiq_torch.observe.answers_csv import answers_csv  # deferred: as the report's modules

    study, design, rows = storage.study(), storage.design(), storage.answer_rows()
    results = study_results(study, design, rows, storage.simulations(), draws=args.draws)
    power = None
    if args.power_replicates:
        runs = results["simulations"]
        model = ObserverModel(**{k: runs[-1][k] for k in ("rationality", "spread", "noise")}) if runs else ObserverModel()
        power = power_analysis(study, StudyDesign(**design), model, tuple(args.power_sizes), args.power_replicates)
    args.out.mkdir(parents=True, exist_ok=True)
    write_json_atomic({"study": study, "design": design}, args.out / "study.json")
    (args.out / "answers.csv").write_text(answers_csv(study, rows))
    write_json_atomic(results, args.out / "results.json")
    if power:
        write_json_atomic(power, args.out / "power.json")
    figures = make_study_figures(results, power, args.out / "figures")
    write_study_report(results, power, args.out)
    return (f"wrote {args.out}: study.json, answers.csv, results.json{', power.json' if power else ''}, STUDY.md, "
            f"{len(figures)} figures")


def main(argv: list[str] | None = None) -> int:
    """``legiq observe ...``."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        _check(args)
    except ValueError as error:
        parser.error(str(error))
    from sqlalchemy.exc import SQLAlchemyError  # deferred: SQLAlchemy, after the checks

    from legiq_torch.observe.storage import Storage, shown_database  # deferred: as SQLAlchemy

    try:
        storage = Storage(args.db)
        if args.command == "create":
            storage.check_empty()  # before any stimulus is built (fresh runs take seconds)
            print(_create(args, storage))
            return 0
        storage.study()  # a database without a study is refused here, in one line
        if args.command == "serve":
            # deferred: the web stack, for serve and simulate only
            from legiq_torch.observe import make_app, serve

            print(f"legiq observe: serving {shown_database(args.db)} on http://{args.host}:{args.port}/", file=sys.stderr)
            serve(make_app(storage), args.host, args.port)
            return 0
        if args.command == "export":
            from legiq_torch.observe.answers_csv import answers_csv  # deferred: as the report's modules

            rows = storage.answer_rows()
            args.out.write_text(answers_csv(storage.study(), rows))
            print(f"wrote {args.out}: {len(rows)} answers")
            return 0
        print(_simulate(args, storage) if args.command == "simulate" else _report(args, storage))
        return 0
    except ValueError as error:
        parser.error(str(error))
    except OSError as error:
        parser.error(f"--db/--out: {error}")
    except SQLAlchemyError as error:
        parser.error(f"--db: {str(error).splitlines()[0]}")
