"""Argument handling shared by the console commands (:mod:`legiq_torch.cli`, :mod:`legiq_torch.bench`).

Examples:
    >>> Parser(prog="legiq x").parse_args([])
    Namespace()
"""

from __future__ import annotations

import argparse

import torch


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr, status 2."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse's hook
        self.exit(2, f"{self.prog}: error: {message}\n")


def check_device(device: str) -> None:
    """Raises ``ValueError`` unless a tensor can be made, computed on and read back on ``device``."""

    try:
        value = torch.ones(1, device=device).add(1).cpu().item()
    except Exception as error:  # noqa: BLE001 - any failure means the device is unusable
        raise ValueError(f"--device: cannot use {device!r} ({str(error).splitlines()[0]})") from None
    if value != 2:
        raise ValueError(f"--device: {device!r} computes 1 + 1 = {value}")
