"""Argument handling shared by the console commands (:mod:`legiq_torch.cli`, :mod:`legiq_torch.bench`,
:mod:`legiq_torch.dqn_run`, :mod:`legiq_torch.scaling_run`).

Examples:
    >>> Parser(prog="legiq x").parse_args([])
    Namespace()
"""

from __future__ import annotations

import argparse
from dataclasses import MISSING, fields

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


def add_dataclass_flags(parser: argparse.ArgumentParser, cls) -> None:
    """One ``--flag`` per field of the dataclass ``cls`` (tuples as comma lists, booleans as ``--x``/``--no-x``);
    an absent flag leaves its field ``None`` in the namespace.

    Examples:
        >>> from dataclasses import dataclass
        >>> @dataclass
        ... class Args:
        ...     sizes: tuple[int, ...] = (3, 5)
        ...     quick: bool = False
        >>> parser = argparse.ArgumentParser()
        >>> add_dataclass_flags(parser, Args)
        >>> vars(parser.parse_args(["--sizes", "9,15", "--quick"]))
        {'sizes': (9, 15), 'quick': True}
    """
    for f in fields(cls):
        default = f.default if f.default is not MISSING else f.default_factory()
        flag = "--" + f.name.replace("_", "-")
        if isinstance(default, bool):
            parser.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction, default=None,
                                help=f"(default: {default})")
            continue
        if isinstance(default, tuple):
            # the item type of an empty default from the annotation (a string under postponed evaluation)
            item = type(default[0]) if default else (int if str(f.type).startswith("tuple[int") else str)
            kind = lambda text, item=item: tuple(item(v) for v in text.split(","))  # noqa: E731
        else:
            kind = type(default)
        parser.add_argument(flag, dest=f.name, type=kind, default=None, help=f"(default: {default})")
