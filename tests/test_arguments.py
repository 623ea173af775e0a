"""Argument helpers of the console commands: one-line errors, usable devices."""

from __future__ import annotations

import pytest

from legiq_torch.arguments import Parser, check_device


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
