"""Argument handling shared by the console commands (:mod:`legiq_torch.cli.commands`,
:mod:`legiq_torch.cli.bench_command`, :mod:`legiq_torch.cli.dqn_command`, :mod:`legiq_torch.cli.scaling_command`).

Examples:
    >>> Parser(prog="legiq x").parse_args([])
    Namespace()
    >>> parser = Parser(prog="legiq x"); add_engine_arguments(parser)
    >>> parser.parse_args(["--engine", "ray", "--ray-address", "auto"])
    Namespace(engine='ray', ray_address='auto')
"""

from __future__ import annotations

import argparse
import inspect
import re
from dataclasses import MISSING, fields

from legiq_torch.experiment.local_engine import ENGINES


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr, status 2."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse's hook
        self.exit(2, f"{self.prog}: error: {message}\n")


def check_device(device: str) -> None:
    """Raises ``ValueError`` unless a tensor can be made, computed on and read back on ``device``."""
    import torch  # deferred: the commands check every flag that needs no torch before it loads (seconds)

    try:
        value = torch.ones(1, device=device).add(1).cpu().item()
    except Exception as error:  # noqa: BLE001 - any failure means the device is unusable
        raise ValueError(f"--device: cannot use {device!r} ({str(error).splitlines()[0]})") from None
    if value != 2:
        raise ValueError(f"--device: {device!r} computes 1 + 1 = {value}")


def field_docs(cls) -> dict[str, str]:
    """The line of doc of each field of the dataclass ``cls``: the comment after it in the class's source.

    Examples:
        >>> from legiq_torch.deep.settings import DQNRunArgs
        >>> field_docs(DQNRunArgs)["seeds"]
        'independent runs per arm and task (seeds 0 .. seeds-1, the same in every arm)'
    """
    try:
        source = inspect.getsource(cls)
    except (OSError, TypeError):  # no source (an interactive class): no docs
        return {}
    found = re.findall(r"^\s+(\w+)\s*:[^#\n]*#\s*(.+?)\s*$", source, flags=re.MULTILINE)
    names = {f.name for f in fields(cls)}
    return {name: doc for name, doc in found if name in names}


def add_dataclass_flags(parser: argparse.ArgumentParser, cls) -> None:
    """One ``--flag`` per field of the dataclass ``cls`` (tuples as comma lists, booleans as ``--x``/``--no-x``),
    its help the field's comment (:func:`field_docs`) and default; an absent flag leaves its field ``None``
    in the namespace.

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
    docs = field_docs(cls)
    for f in fields(cls):
        default = f.default if f.default is not MISSING else f.default_factory()
        flag = "--" + f.name.replace("_", "-")
        shown = ",".join(map(str, default)) if isinstance(default, tuple) else default
        text = (f"{docs[f.name]} (default: {shown})" if f.name in docs else f"(default: {shown})").replace("%", "%%")
        if isinstance(default, bool):
            parser.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction, default=None, help=text)
            continue
        if isinstance(default, tuple):
            # the item type of an empty default from the annotation (a string under postponed evaluation)
            item = type(default[0]) if default else (int if str(f.type).startswith("tuple[int") else str)
            kind = lambda text, item=item: tuple(item(v) for v in text.split(",")) if text else ()  # noqa: E731
        else:
            kind = type(default)
        parser.add_argument(flag, dest=f.name, type=kind, default=None, help=text)


def add_overwrite_argument(parser: argparse.ArgumentParser, writes: str) -> None:
    """``--overwrite``: write into an existing ``--out`` folder that legiq did not write (no valid
    ``MANIFEST.json``), or whose run's files changed since; the files of the names the command ``writes``
    replace those there, and nothing else in the folder is touched. Without it such a folder is refused."""
    parser.add_argument("--overwrite", action="store_true",
                        help=f"write into an existing --out folder that is not legiq's (no valid MANIFEST.json) or "
                             f"whose files changed since: {writes} replace the files of the same names, nothing "
                             f"else is touched (without it such a folder is refused)")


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
