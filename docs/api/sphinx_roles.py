"""A griffe extension for the API reference (``mkdocs.yml``): the docstrings' Sphinx roles as links.

The docstrings cite names with Sphinx roles (``:func:`learn```, ``:class:`~legiq_torch.core.tasks.Task```),
which read well as plain text. When griffe has loaded the package, this rewrites each role into
mkdocstrings' Markdown cross-reference (``[`Task`][legiq_torch.core.tasks.Task]``) when its target is an
object that the reference renders, and into inline code otherwise (``:class:`torch.Tensor``` becomes
``torch.Tensor`` in code), so that ``mkdocs build --strict`` meets no unresolved reference.

A target is looked up as Sphinx does: a full dotted path, else relative to the object whose docstring
cites it and then to each object that encloses it (so ``:meth:`TabularLearner.run``` in a module of
``agents`` finds ``legiq_torch.agents.learners.TabularLearner.run``); an imported name resolves to the
object it imports. ``~`` shows the last part of the path only, as in Sphinx.
"""

from __future__ import annotations

import re
from typing import Any

import griffe

# :role:`target` or :role:`~target` for the roles the docstrings use.
ROLE = re.compile(r":(?:func|class|mod|data|meth|attr|exc|obj):`(~?)([\w.]+)(?:\(\))?`")


def rendered(obj: griffe.Object) -> bool:
    """Whether the reference renders ``obj``: no private part in its path, and documented (or a container)."""
    if any(part.startswith("_") and not part.startswith("__") for part in obj.path.split(".")):
        return False
    return obj.docstring is not None or obj.kind in (griffe.Kind.MODULE, griffe.Kind.CLASS)


def resolve(pkg: griffe.Module, scope: griffe.Object, target: str) -> str | None:
    """The full path of the rendered object that ``target``, cited in ``scope``'s docstring, names; or None."""
    scopes, node = [], scope
    while node is not None:
        scopes.append(f"{node.path}.{target}")
        node = node.parent
    for path in (target, *scopes):
        if path != pkg.path and not path.startswith(f"{pkg.path}."):
            continue
        try:
            obj = pkg[path.removeprefix(pkg.path).lstrip(".")] if path != pkg.path else pkg
            obj = obj.final_target if obj.is_alias else obj
        except (KeyError, griffe.AliasResolutionError, griffe.CyclicAliasError):
            continue
        return obj.path if rendered(obj) else None
    return None


def rewrite(pkg: griffe.Module, scope: griffe.Object, text: str) -> str:
    """``text`` with each Sphinx role a cross-reference where it resolves, inline code where not."""

    def one(match: re.Match) -> str:
        short, target = match.groups()
        shown = target.rsplit(".", 1)[-1] if short else target
        path = resolve(pkg, scope, target)
        return f"[`{shown}`][{path}]" if path else f"`{shown}`"

    return ROLE.sub(one, text)


class SphinxRoles(griffe.Extension):
    """Rewrites the Sphinx roles of every docstring of a loaded package (see the module docstring)."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        """Rewrites the docstrings of ``pkg`` and of every object below it (aliases are their targets')."""
        pending = [pkg]
        while pending:
            obj = pending.pop()
            if obj.docstring is not None:
                obj.docstring.value = rewrite(pkg, obj, obj.docstring.value)
            pending.extend(member for member in obj.members.values() if not member.is_alias)
