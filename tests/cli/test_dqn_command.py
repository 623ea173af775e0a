"""``legiq dqn``'s checks: every bad flag, ``--out``, ``--bench``, ``--tabular-reference`` and a run too large for
the memory answer in one line, status 2, before torch loads; good flags reach the run."""

from __future__ import annotations

import pytest

from legiq_torch.cli import dqn_command
from support_commands import answers_in_a_fresh_process

# Each bad flag (before: 20 to 34 lines of usage or a traceback, after 8 to 12 s of imports) and what the line says.
BAD_FLAGS = [
    (["--seeds", "1"], "seeds: expected an integer >= 2, got 1"),
    (["--agents", "bogus"], "agents: expected some of dqn, potential_dqn (legible DQN runs as the arms), got bogus"),
    (["--learning-rate", "nan"], "learning_rate: expected a finite number > 0, got nan"),
    (["--gamma", "-1"], "gamma: expected a finite number in [0, 1], got -1.0"),
    (["--hidden", "0"], "hidden: expected one or more layer widths >= 1, got (0,)"),
    (["--batch-size", "0"], "batch_size: expected an integer >= 1, got 0"),
    (["--workers", "-1"], "workers: expected an integer >= 0, got -1"),
    (["--eps-init", "2"], "eps_init: expected a finite number in [0, 1], got 2.0"),
    (["--sizes", "4"], "no layout for task 'classic' at size 4"),
    (["--tasks", "bogus"], "unknown task 'bogus'; expected one of classic, behind, between"),
    (["--tasks", "classic,classic"], "tasks: expected one or more, each once, got classic, classic"),
    (["--loss-function", "huber"], "loss_function: expected one of l2, l1, smooth_l1, got 'huber'"),
    (["--distances", "bogus"], "distances: expected one of tables, network, got 'bogus'"),
    (["--features", "bogus"], "features: expected one of one_hot_and_coordinates, coordinates, got 'bogus'"),
    (["--seeds", "x"], "argument --seeds: invalid int value: 'x'"),
    (["--seeds", "2000000"], "not enough memory: the largest loop (the legible_dqn training at N=15 (5 arms x 3 tasks "
                             "x 2000000 seeds)) needs about"),
]


def test_every_bad_flag_answers_in_one_line_before_torch_loads(tmp_path):
    (tmp_path / "file").write_text("x")
    (tmp_path / "not-json").write_text("{oops")
    cases = BAD_FLAGS + [(["--out", str(tmp_path / "file")], f"--out: {tmp_path / 'file'} is a file; expected a folder"),
                         (["--tabular-reference", str(tmp_path / "not-json")], "is not a results document (not JSON: ")]
    answers, loaded = answers_in_a_fresh_process([["dqn", *argv] for argv, _ in cases])
    assert loaded == []
    for (argv, message), (code, _, err, _) in zip(cases, answers, strict=True):
        assert code == 2 and err.count("\n") == 1 and err.startswith("legiq dqn: error: "), (argv, err)
        assert message in err, (argv, err)
    assert answers[0][3] < 1.0  # import and answer `--seeds 1`; about 0.2 s (torch alone takes seconds)


class Started(Exception):
    """Raised in place of the run: the arguments passed every check."""


@pytest.fixture
def started(monkeypatch):
    from legiq_torch.deep import run  # the command imports it on use, after its checks

    def refuse(args, dqn):
        raise Started(args, dqn)

    monkeypatch.setattr(run, "run", refuse)


def _refused(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as stop:
        dqn_command.main(argv)
    err = capsys.readouterr().err
    assert stop.value.code == 2 and err.count("\n") == 1, err
    return err


def test_good_flags_reach_the_run(tmp_path, started):
    with pytest.raises(Started) as reached:
        dqn_command.main(["--quick", "--out", str(tmp_path / "out"), "--hidden", "16,8", "--gamma", "0.9",
                          "--tabular-reference", str(tmp_path / "absent.json")])
    args, dqn = reached.value.args
    assert (args.quick, args.out, dqn.hidden, dqn.gamma) == (True, str(tmp_path / "out"), (16, 8), 0.9)


@pytest.mark.parametrize("text, expected", [("[1, 2]", "(a JSON list, expected an object)"),
                                            (b"\xff\xfe", "(not JSON: "), (None, "(Is a directory)")],
                         ids=["a list", "not UTF-8", "a folder"])
def test_a_tabular_reference_that_is_no_results_document_is_refused(tmp_path, capsys, started, text, expected):
    reference = tmp_path / "results.json"
    if text is None:
        reference.mkdir()
    elif isinstance(text, bytes):
        reference.write_bytes(text)
    else:
        reference.write_text(text)
    err = _refused(["--quick", "--out", str(tmp_path / "out"), "--tabular-reference", str(reference)], capsys)
    assert f"legiq dqn: error: --tabular-reference: {reference} is not a" in err and expected in err


def test_no_tabular_runs_reads_no_reference(tmp_path, started):
    (tmp_path / "results.json").write_text("{oops")
    with pytest.raises(Started):
        dqn_command.main(["--quick", "--tabular-runs", "0", "--out", str(tmp_path / "out"),
                          "--tabular-reference", str(tmp_path / "results.json")])


def test_an_out_whose_results_is_a_folder_and_a_bench_that_is_a_folder_are_refused(tmp_path, capsys, started):
    (tmp_path / "out" / "results.json").mkdir(parents=True)
    err = _refused(["--out", str(tmp_path / "out")], capsys)
    assert f"--out: {tmp_path / 'out' / 'results.json'} is a folder; the run writes a file there" in err
    err = _refused(["--out", str(tmp_path / "new"), "--bench", str(tmp_path)], capsys)
    assert f"--bench: {tmp_path} is a folder; expected the markdown file" in err


def test_a_run_that_cannot_fit_in_memory_is_refused_naming_its_largest_training(tmp_path, capsys, monkeypatch, started):
    monkeypatch.setattr(dqn_command, "available_bytes", lambda: 2**20)  # 1 MiB free
    err = _refused(["--quick", "--out", str(tmp_path / "out")], capsys)
    assert "not enough memory: the largest loop (the legible_dqn training at N=3 (5 arms x 1 tasks x 3 seeds)) needs " \
           "about 0.5 GiB, 0.0 GiB available; use fewer --seeds" in err
    assert not (tmp_path / "out").exists()
