"""Argument helpers of the console commands: one-line errors, usable devices, flags from dataclass fields."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from legiq_torch.cli.arguments import Parser, add_dataclass_flags, check_device


def test_parser_errors_are_one_line_with_status_2(capsys):
    parser = Parser(prog="legiq x")
    parser.add_argument("--n", type=int)
    with pytest.raises(SystemExit) as exit_:
        parser.parse_args(["--n", "many"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("legiq x: error: argument --n")


@pytest.mark.parametrize("device", ["meta", "nonsense"])
def test_check_device_refuses_a_device_that_cannot_compute(device):
    with pytest.raises(ValueError, match=f"--device: .*{device}"):
        check_device(device)


def test_check_device_accepts_the_cpu():
    check_device("cpu")


@dataclass
class _Args:
    runs: int = 5  # independent runs, 100% of them scored
    sizes: tuple[int, ...] = (3, 9)  # grid sides
    quick: bool = False


def test_dataclass_flags_show_each_fields_comment_and_default_in_the_help(capsys):
    parser = Parser(prog="legiq x")
    add_dataclass_flags(parser, _Args)
    with pytest.raises(SystemExit):
        parser.parse_args(["--help"])
    shown = " ".join(capsys.readouterr().out.split())  # argparse wraps the lines
    assert "--runs RUNS independent runs, 100% of them scored (default: 5)" in shown
    assert "--sizes SIZES grid sides (default: 3,9)" in shown
    assert "--quick, --no-quick (default: False)" in shown  # no comment: the default alone


def test_an_empty_tuple_flag_is_the_empty_tuple():
    parser = Parser(prog="legiq x")
    add_dataclass_flags(parser, _Args)
    assert parser.parse_args(["--sizes", ""]).sizes == ()
