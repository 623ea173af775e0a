"""``legiq advise``: --help and every bad flag answer before torch loads (one line, status 2); good flags
reach the run, and the quick run prints its lines."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from legiq_torch.cli import advise_command

ROOT = Path(__file__).resolve().parents[2]
BAD_FLAGS = [
    (["--runs", "1"], "runs: expected an integer >= 2, got 1"),
    (["--consistencies", "0"], "consistencies: expected a finite number in (0, 1], got 0.0"),
    (["--likelihoods", "0.1,2"], "likelihoods: expected a finite number in (0, 1], got 2.0"),
    (["--algorithms", "greedy"], "algorithms: expected some of original, modified, got greedy"),
    (["--sizes", "4"], "no layout for task 'classic' at size 4"),
    (["--tasks", "bogus"], "unknown task 'bogus'; expected one of classic, behind, between"),
    (["--runs", "x"], "argument --runs: invalid int value: 'x'"),
    (["--bogus"], "unrecognized arguments: --bogus"),
]


def test_help_and_bad_flags_answer_before_torch_loads(tmp_path):
    (tmp_path / "file").write_text("x")
    cases = BAD_FLAGS + [(["--out", str(tmp_path / "file")], f"--out: {tmp_path / 'file'} is a file; expected a folder")]
    probe = ("import contextlib, io, json, sys\n"
             "from legiq_torch.cli.commands import main\n"
             "answers = []\n"
             f"for argv in {[['--help']] + [argv for argv, _ in cases]!r}:\n"
             "    out, err = io.StringIO(), io.StringIO()\n"
             "    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):\n"
             "        try: code = main(['advise', *argv])\n"
             "        except SystemExit as stop: code = stop.code\n"
             "    answers.append((code, out.getvalue(), err.getvalue()))\n"
             "print(json.dumps({'answers': answers, 'loaded': sorted({m.split('.')[0] for m in sys.modules} & "
             "{'torch', 'numpy', 'numba', 'torchrl', 'tensordict', 'matplotlib'})}))")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    found = json.loads(done.stdout)
    assert found["loaded"] == []
    (help_code, help_text, _), *answers = found["answers"]
    assert help_code == 0 and "--consistencies" in help_text and "--likelihoods" in help_text
    for (argv, message), (code, _, err) in zip(cases, answers, strict=True):
        assert code == 2 and err.count("\n") == 1 and err.startswith("legiq advise: error: "), (argv, err)
        assert message in err, (argv, err)


@pytest.mark.slow
def test_the_quick_run_writes_into_out_and_prints_its_lines(tmp_path, capsys):
    assert advise_command.advise_main(["--quick", "--out", str(tmp_path / "advise")]) == 0
    printed = capsys.readouterr().out.splitlines()
    # each batch on the seed, then on the held-out seed
    assert [line.split(":")[0] for line in printed[:4]] == ["original 3 seed 0", "modified 3 seed 0",
                                                             "original 3 seed 1", "modified 3 seed 1"]
    assert all(line.split(": ")[1].startswith("12 runs, ") for line in printed[:4])
    assert printed[4].endswith(f"wrote {tmp_path / 'advise' / 'results.json'}")
    assert json.loads((tmp_path / "advise" / "results.json").read_text())["args"]["quick"] is True


@pytest.mark.parametrize("argv", [["--quick", "--seed", "-1"], ["--quick", "--seed", str(1 << 32)]])
def test_a_bad_seed_is_refused(argv, tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        advise_command.advise_main([*argv, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count("\n") == 1 and "seed: expected an integer" in err
    assert not (tmp_path / "out").exists()
