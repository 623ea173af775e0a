"""Argument handling shared by the console commands (:mod:`legiq_torch.cli`, :mod:`legiq_torch.bench`).

Examples:
    >>> Parser(prog="legiq x").parse_args([])
    Namespace()
    >>> parser = Parser(prog="legiq x"); add_engine_arguments(parser)
    >>> parser.parse_args(["--engine", "ray", "--ray-address", "auto"])
    Namespace(engine='ray', ray_address='auto')
"""

from __future__ import annotations

import argparse

import torch

from .execution import ENGINES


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


def add_engine_arguments(parser: argparse.ArgumentParser) -> None:
    """``--engine`` and ``--ray-address``: where a sweep's batched loops run
    (``ExperimentSpec(engine=args.engine, ray_address=args.ray_address)``)."""
    parser.add_argument("--engine", choices=ENGINES, default="local",
                        help="where the batched loops run: local worker processes, or Ray tasks "
                             "(pip install 'legiq-torch[ray]')")
    parser.add_argument("--ray-address", default=None, metavar="ADDR",
                        help="with --engine ray: the cluster, 'auto' (this node's, after ray start), HEAD:6379 "
                             "or ray://HEAD:10001; default: RAY_ADDRESS, else this node's cluster, else a new "
                             "Ray instance on this machine")
