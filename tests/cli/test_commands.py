"""The console command: bad arguments are refused with one line and status 2 before any work.

Every case fails before the experiment, so the commands run in this process
(``main`` raises ``SystemExit`` for argparse's errors).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from legiq_torch.cli.commands import main
from legiq_torch.experiment.checkpoints import Checkpoints
from legiq_torch.experiment.output_folders import verify_output, work_dir
from legiq_torch.experiment.run import run_experiment, what_ran
from legiq_torch.experiment.spec import ExperimentSpec, checkpoint_spec
from support_commands import answers_in_a_fresh_process
from support_folders import FOREIGN, snapshot
from support_results import edit_one_value

ROOT = Path(__file__).resolve().parents[2]
SMALL = ["--runs", "2", "--sizes", "3", "--no-ablation", "--quiet"]


@dataclass
class Done:
    returncode: int
    stdout: str
    stderr: str


@pytest.fixture
def legiq(capsys):
    def run(*args: str) -> Done:
        try:
            code = main(list(args))
        except SystemExit as stop:
            code = stop.code
        out, err = capsys.readouterr()
        return Done(code, out, err)

    return run


def test_help_exits_0_and_a_missing_command_exits_2(legiq):
    done = legiq("--help")
    assert done.returncode == 0 and "legiq {reproduce,report,bench,dqn,scaling,advise,observe,compile}" in done.stdout \
        and not done.stderr
    assert legiq().returncode == 2 and legiq("nope").returncode == 2


@pytest.mark.parametrize(
    "args, message",
    [
        (["--seed", "-1"], "--seed: expected an integer in [0, 2**32), got -1"),
        (["--seed", str(2**32)], "--seed: expected an integer in [0, 2**32), got 4294967296"),
        (["--sizes", "3", "3"], "--sizes: 3 given more than once"),
        (["--tasks", "classic", "between", "classic"], "--tasks: classic given more than once"),
        (["--workers", "-1"], "--workers: expected an integer >= 0, got -1"),
        (["--device", "meta"], "--device: cannot use 'meta'"),
        (["--device", "nonsense"], "device: expected a torch device such as 'cpu' or 'cuda', got 'nonsense'"),
        # 10**6 runs x 3 tasks at N = 51 need about 450 GiB of tables and tallies (records are kept for the
        # trajectory runs alone, so N = 3 now fits in 6 GiB): refused, not a raw allocation.
        (["--sizes", "51", "--runs", str(10**6)], "not enough memory: the largest loop"),
    ],
)
def test_reproduce_refuses_bad_arguments_in_one_line_with_status_2(legiq, tmp_path, args, message):
    done = legiq("reproduce", *SMALL, "--out", str(tmp_path / "out"), *args)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def _file(tmp_path: Path) -> Path:
    (tmp_path / "file").write_text("x")
    return tmp_path / "file"


def _figures_file(tmp_path: Path) -> Path:
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "figures").write_text("x")
    return tmp_path / "out"


def _foreign(tmp_path: Path) -> Path:
    (tmp_path / "out" / ".git" / "refs" / "tags").mkdir(parents=True)  # a repository's folder, say
    (tmp_path / "out" / "notes.txt").write_text("mine")
    return tmp_path / "out"


def _broken_manifest(tmp_path: Path) -> Path:
    _foreign(tmp_path)
    (tmp_path / "out" / "MANIFEST.json").write_text("{")
    (tmp_path / "out" / "REPORT.md").write_text("an earlier run's report, say")
    return tmp_path / "out"


@pytest.mark.parametrize(
    "target, message",
    [
        (_file, "is a file; expected a folder"),
        (lambda p: _file(p) / "out", "file is a file; expected a folder above"),
        (_figures_file, "figures is a file; the run writes a folder there"),
        (lambda p: Path("/proc/legiq-out"), "--out: cannot write beside /proc/legiq-out"),
        (_foreign, "out is not an earlier legiq run (" ),
        (_broken_manifest, "MANIFEST.json: not JSON); pass --overwrite to write the run into it anyway"),
    ],
)
def test_reproduce_checks_the_output_folder_before_any_work(legiq, tmp_path, target, message):
    out = target(tmp_path)
    before = sorted(tmp_path.rglob("*"))
    began = time.perf_counter()
    done = legiq("reproduce", *SMALL, "--out", str(out))
    assert done.returncode == 2 and message in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1
    assert sorted(tmp_path.rglob("*")) == before
    assert time.perf_counter() - began < 5  # refused at start, not after the experiment (about 30 s here)


def test_the_current_folder_is_refused_as_output(legiq, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    done = legiq("reproduce", *SMALL, "--out", ".")
    assert done.returncode == 2 and "holds the current folder" in done.stderr


def test_a_layouts_folder_lacking_the_figures_sizes_is_refused(legiq, tmp_path, monkeypatch):
    envs = tmp_path / "envs"
    envs.mkdir()
    for name in ("classic", "behind", "between"):
        (envs / f"{name}_3.txt").write_text((ROOT / "legiq_torch" / "core" / "layouts" / f"{name}_3.txt").read_text())
    monkeypatch.setenv("LEGIQ_LAYOUTS", str(envs))
    done = legiq("reproduce", *SMALL, "--out", str(tmp_path / "out"))
    assert done.returncode == 2 and "classic' at size 5 (the figures need it; --no-figures skips them)" in done.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "args, message",
    [
        (["--device", "meta"], "--device: cannot use 'meta'"),
        (["--device", "cuda:7"], "--device: cannot use 'cuda:7'"),
        (["--out", "{file}"], "is a file; expected a folder"),
    ],
)
def test_bench_checks_device_and_out_before_benchmarking(legiq, tmp_path, args, message):
    (tmp_path / "file").write_text("x")
    args = [a.format(file=tmp_path / "file") for a in args]
    done = legiq("bench", "--quick", *args)
    assert done.returncode == 2 and message in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_no_controls_and_backend_flags_reach_the_spec():
    from legiq_torch.cli.commands import reproduce_parser

    args = reproduce_parser().parse_args(["--no-controls", "--backend", "torch"])
    assert args.controls is False and args.backend == "torch"
    assert reproduce_parser().parse_args([]).controls is True


@pytest.mark.slow
def test_reproduce_without_figures_never_imports_torchrl_tensordict_nor_matplotlib(tmp_path):
    probe = ("import sys; from legiq_torch.cli.commands import main; "
             f"status = main(['reproduce', '--runs', '2', '--sizes', '3', '--no-figures', '--quiet', '--out', {str(tmp_path / 'out')!r}]); "
             "print(status, sorted({m.split('.')[0] for m in sys.modules} & {'torchrl', 'tensordict', 'matplotlib'}))")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[-2] == "0 []"  # the command's status, then the modules it loaded


@pytest.mark.slow
def test_a_figure_that_fails_is_named_in_one_line_and_the_run_keeps_its_results(legiq, tmp_path, monkeypatch):
    from legiq_torch.report import figures

    def plot_violins(results, out_dir):  # named as the drawing it replaces
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        (Path(out_dir) / "violins_legibility.png").write_bytes(b"\x89PNG torn")  # a file it began
        raise ValueError("no room for violins\nsecond line")

    monkeypatch.setattr(figures, "plot_violins", plot_violins)
    out = tmp_path / "out"
    done = legiq("reproduce", "--runs", "1", "--sizes", "3", "--tasks", "classic", "--no-ablation", "--no-controls",
                 "--quiet", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert done.stderr.strip().splitlines() == [
        "legiq reproduce: figure plot_violins failed (ValueError: no room for violins); the results, REPORT.md and "
        "the other figures are written, and MANIFEST.json names it under figures_failed"]
    manifest = verify_output(out)
    assert manifest["figures_failed"] == {"plot_violins": "ValueError: no room for violins"}
    assert "results.json" in manifest["files"] and "figures/fig06_exploit_legibility_both_minus_one.png" in manifest["files"]
    assert "figures/violins_legibility.png" not in manifest["files"]
    assert not (out / "figures" / "violins_legibility.png").exists()
    assert "Not drawn: `plot_violins` failed (ValueError: no room for violins)." in (out / "REPORT.md").read_text()


@pytest.mark.slow
def test_resume_after_one_edited_value_publishes_the_fresh_numbers_and_names_the_loop(legiq, tmp_path):
    out = tmp_path / "out"
    spec = ExperimentSpec(runs=2, tasks=("classic",), sizes=(3,), ablation=False, controls=False, workers=1)
    checkpoints = Checkpoints(work_dir(out.resolve()), checkpoint_spec(spec))  # as a stopped run left them
    fresh = run_experiment(spec, progress=False, checkpoints=checkpoints)
    edit_one_value(checkpoints.path(0))  # +0.123 on one metric of the modified loop
    done = legiq("reproduce", "--runs", "2", "--sizes", "3", "--tasks", "classic", "--no-ablation", "--no-controls",
                 "--no-figures", "--quiet", "--resume", "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert done.stderr.splitlines() == [
        "resuming: recomputing the modified loop at N=3 (x1 configurations): its checkpoint loop-000.json does not "
        "match its sha256 (edited or corrupted)",
        f"resuming: 1 of 2 loops finished earlier, read from {checkpoints.folder}"]
    published = json.loads((out / "results.json").read_text())
    assert json.dumps(what_ran(published), sort_keys=True) == json.dumps(what_ran(fresh), sort_keys=True)
    assert verify_output(out)["seed"] == 0 and not checkpoints.folder.exists()


@pytest.mark.slow
def test_overwrite_writes_the_run_into_a_foreign_folder_and_touches_nothing_else(legiq, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    for make in FOREIGN.values():
        make(out)
    (out / "figures").mkdir(mode=0o700)
    (out / "figures" / "mine.png").write_text("mine")
    before = snapshot(out)
    done = legiq("reproduce", *SMALL, "--tasks", "classic", "--no-controls", "--out", str(out), "--overwrite")
    assert done.returncode == 0, done.stderr
    written = set(verify_output(out)["files"])
    assert "results.json" in written and "figures/learning_curves.png" in written and "figures/mine.png" not in written
    assert snapshot(out, written | {"MANIFEST.json"}) == before


def test_report_without_a_results_document_is_refused_in_one_line(legiq, tmp_path):
    done = legiq("report", "--out", str(tmp_path / "none"))
    assert done.returncode == 2 and f"--out: no readable results document {tmp_path / 'none' / 'results.json'}" \
        in done.stderr


@pytest.mark.slow
def test_report_rewrites_the_report_from_the_results_document_alone(legiq, tmp_path):
    from legiq_torch.experiment.output_folders import verify_output

    out = tmp_path / "run"
    assert legiq("reproduce", *SMALL, "--no-controls", "--no-figures", "--out", str(out)).returncode == 0
    before = (out / "results.json").read_bytes()
    (out / "NOTES.md").write_text("mine")  # not the run's: carried over
    done = legiq("report", "--out", str(out))
    assert done.returncode == 0 and "REPORT.md" in done.stdout
    assert (out / "results.json").read_bytes() == before and (out / "NOTES.md").read_text() == "mine"
    text = (out / "REPORT.md").read_text()
    assert "| verdict (declared) | per-table | paper-error |" in text and "](figures/" in text
    assert "REPORT.md" in verify_output(out)["files"]


def _layouts_with_copies(tmp_path: Path, count: int) -> Path:
    """A layouts folder: the package's, and ``count`` copies of classic 3 named t1 ... t{count}."""
    folder = tmp_path / "layouts"
    folder.mkdir()
    for path in (ROOT / "legiq_torch" / "core" / "layouts").glob("*.txt"):
        (folder / path.name).write_text(path.read_text())
    for i in range(1, count + 1):
        (folder / f"t{i}_3.txt").write_text((folder / "classic_3.txt").read_text())
    return folder


def _symlink_loop(tmp_path: Path) -> Path:
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    return tmp_path / "a"


@pytest.mark.parametrize("args, message", [
    # Each was a traceback, or failed late (after the experiment) or blamed the wrong thing.
    (["--tasks", "sub/classic"], "task 'sub/classic': expected a layout's name"),
    (["--runs", "300", "--replicates", "3500"],  # before: failed on loop 1,402 (run id past 2**20)
     "--runs x (1 + --replicates): 1050300 runs per task and size do not fit the run ids' 20-bit run index"),
    (["--replicates", "-1"], "--replicates: expected an integer >= 0, got -1"),
    (["--engine", "ray", "--ray-address", "nonsense"],
     "ray_address: expected 'auto', 'local', HOST:PORT or ray://HOST:PORT, got 'nonsense'"),
])
def test_reproduce_refuses_before_loading_torch_what_needs_no_torch(legiq, tmp_path, args, message):
    done = legiq("reproduce", *SMALL, "--out", str(tmp_path / "out"), *args)
    assert done.returncode == 2 and message in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1 and list(tmp_path.iterdir()) == []


def test_fourteen_tasks_overflow_the_run_ids_task_index_and_are_refused(legiq, tmp_path, monkeypatch):
    # The paper's tasks take indices 0-2, another 3 plus its place: t14 (place 13) would take 16 of 0-15.
    monkeypatch.setenv("LEGIQ_LAYOUTS", str(_layouts_with_copies(tmp_path, 14)))
    tasks = [f"t{i}" for i in range(1, 15)]
    done = legiq("reproduce", *SMALL, "--no-figures", "--tasks", *tasks, "--out", str(tmp_path / "out"))
    assert done.returncode == 2 and "tasks: task 't14' would take task index 16" in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_a_layouts_folder_that_does_not_exist_is_named_not_blamed_on_out(legiq, tmp_path, monkeypatch):
    monkeypatch.setenv("LEGIQ_LAYOUTS", str(tmp_path / "nonexistent"))
    done = legiq("reproduce", *SMALL, "--out", str(tmp_path / "out"))
    assert done.returncode == 2, done.stderr
    assert done.stderr == f"legiq reproduce: error: LEGIQ_LAYOUTS: {tmp_path / 'nonexistent'} is not a folder; " \
                          "expected the folder of layout files\n"  # before: "--out: cannot write beside ..."


@pytest.mark.parametrize("target, message", [
    (_symlink_loop, "is a symlink loop; expected a folder"),  # before: RuntimeError: Symlink loop from ...
    (lambda p: p / ("n" * 256), "is 256 bytes long; a file name holds at most 255"),
])
def test_odd_out_paths_are_one_line(legiq, tmp_path, target, message):
    done = legiq("reproduce", *SMALL, "--out", str(target(tmp_path)))
    assert done.returncode == 2 and message in done.stderr, done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_a_work_folder_that_is_a_file_is_refused_before_any_work(legiq, tmp_path):
    (tmp_path / ".out.legiq-work").write_text("x")  # before: NotADirectoryError at the first finished loop
    done = legiq("reproduce", *SMALL, "--out", str(tmp_path / "out"))
    assert done.returncode == 2 and f"{tmp_path / '.out.legiq-work'} (where unfinished runs keep" in done.stderr
    assert len(done.stderr.strip().splitlines()) == 1


def test_scaling_and_bench_refuse_an_out_that_is_a_file_in_one_line(legiq, tmp_path):
    out = _file(tmp_path)
    for command in ("scaling", "bench"):
        done = legiq(command, "--out", str(out))  # scaling before: FileExistsError after the whole study
        assert done.returncode == 2, done.stderr
        assert done.stderr == f"legiq {command}: error: --out: {out} is a file; expected a folder (new, or from an " \
                              "earlier run)\n"


def _refused_in_a_fresh_process(argv: list[str]) -> tuple[str, float, str, str]:
    """``legiq *argv`` in a fresh interpreter: its exit status, its seconds, which of torch, numpy, numba,
    torchrl and matplotlib it loaded, and its stderr."""
    probe = ("import sys, time; began = time.perf_counter(); from legiq_torch.cli.commands import main\n"
             f"try: main({argv!r})\n"
             "except SystemExit as stop: print(stop.code, time.perf_counter() - began, "
             "sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'numpy', 'numba', 'torchrl', 'matplotlib'}))")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=60)
    code, seconds, loaded = done.stdout.split(" ", 2)
    return code, float(seconds), loaded.strip(), done.stderr


def test_scaling_out_a_file_answers_in_one_line_without_loading_torch(tmp_path):
    code, seconds, loaded, stderr = _refused_in_a_fresh_process(["scaling", "--out", str(_file(tmp_path))])
    assert (code, loaded) == ("2", "[]"), stderr
    assert stderr.count("\n") == 1 and "is a file" in stderr
    assert seconds < 1.0  # import and answer; about 0.15 s of CPU (torch alone takes seconds)


@pytest.mark.parametrize("command", ["reproduce", "scaling"])
def test_a_folder_of_no_earlier_run_is_refused_without_loading_torch(tmp_path, command):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.md").write_text("mine")  # before: reproduce loaded torch, then refused it
    code, seconds, loaded, stderr = _refused_in_a_fresh_process([command, "--out", str(out)])
    assert (code, loaded) == ("2", "[]"), stderr
    assert stderr.count("\n") == 1 and f"--out: {out} is not an earlier legiq run (" in stderr
    assert (out / "notes.md").read_text() == "mine" and sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.parametrize("module", ["legiq_torch.cli", "legiq_torch.cli.commands"])
def test_python_m_runs_the_command(module):
    # Before: "No module named legiq_torch.cli.__main__" (status 1), and legiq_torch.cli.commands did nothing (status 0).
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-m", module, "reproduce", "--runs", "0"], capture_output=True, text=True,
                          env=env, timeout=60)
    assert done.returncode == 2
    assert done.stderr == "legiq reproduce: error: argument --runs: expected an integer >= 1, got 0\n"



# Each --help and each bad flag: all answered before torch (or the version's reader) loads.
ANSWERED_AT_ONCE = [["--help"], ["nope"], ["reproduce", "--help"], ["report", "--help"], ["bench", "--help"],
                    ["dqn", "--help"], ["scaling", "--help"], ["compile", "--help"], ["reproduce", "--bogus"],
                    ["reproduce", "--runs", "0"], ["bench", "--bogus"], ["scaling", "--bogus"], ["dqn", "--bogus"]]


def test_every_help_and_bad_flag_answers_before_torch_or_importlib_metadata_loads():
    answers, loaded = answers_in_a_fresh_process(ANSWERED_AT_ONCE)
    assert loaded == []  # before: importlib.metadata, read at import for legiq_torch.__version__
    for argv, (code, out, err, _) in zip(ANSWERED_AT_ONCE, answers, strict=True):
        if "--help" in argv:
            assert (code, err) == (0, "") and out.startswith("usage: legiq"), (argv, out, err)
        else:  # the dispatcher's usage, or the command's one-line error
            assert code == 2 and out == "" and err.count("\n") == 1, (argv, err)
            assert err.startswith("usage: legiq" if argv == ["nope"] else f"legiq {argv[0]}: error: "), (argv, err)


@pytest.mark.slow
def test_reproduce_loads_torch_and_the_experiment_with_the_collector_paused_then_frozen(tmp_path):
    # Before: the collector ran among torch's and scipy's imports and the experiment's collections walked
    # every object they made (1.2 to 1.8 s of CPU of about 8 in the 18-cell reproduction here).
    # The command's own frozen objects are unfrozen when it ends (a caller of main finds the collector as it was).
    probe = ("import gc, sys\n"
             "from legiq_torch.cli import commands\n"
             "frozen = []\n"
             "def run(*args, **kwargs): frozen.append(gc.get_freeze_count()); return 0\n"
             "commands._reproduce_into = run\n"
             f"argv = ['--runs', '1', '--sizes', '3', '--tasks', 'classic', '--no-ablation', '--no-controls', "
             f"'--no-figures', '--quiet', '--out', {str(tmp_path / 'out')!r}]\n"
             "status = commands.main(['reproduce', *argv])\n"
             "print(status, gc.isenabled(), frozen[0] > 10000, gc.get_freeze_count())\n"
             "status = commands.reproduce(argv + ['--overwrite'])  # called directly, as the Ray tests do: thawed too\n"
             "print(status, gc.isenabled(), frozen[1] > 10000, gc.get_freeze_count())")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=300,
                          check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[-3:-1] == ["0 True True 0", "0 True True 0"]
