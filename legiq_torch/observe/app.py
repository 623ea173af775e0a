"""The web app: one Starlette application over a study's storage, its pages each a list of routes.

Each page is a function of the storage that returns its routes (the study page,
:func:`~legiq_torch.observe.study_routes.study_routes`); another page (a teach mode) is one more
such function in ``pages``, mounted under its own prefix.

Examples:
    >>> from legiq_torch.observe.storage import Storage
    >>> storage = Storage("sqlite://")
    >>> storage.create({"seed": 0, "stimuli": [], "layouts": {}}, {"per_group": 1, "pauses": 1})
    >>> [route.path for route in make_app(storage).routes][:3]
    ['/', '/static', '/api/participants']
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from starlette.applications import Starlette
from starlette.routing import BaseRoute, Mount

from legiq_torch.observe.storage import Storage
from legiq_torch.observe.study_routes import study_routes

Page = Callable[[Storage], list[BaseRoute]]


def make_app(storage: Storage, pages: Sequence[tuple[str, Page]] = (("", study_routes),)) -> Starlette:
    """The app of ``pages``, each ``(prefix, routes of the storage)``; ``""`` mounts at the root."""
    routes: list[BaseRoute] = []
    for prefix, page in pages:
        made = page(storage)
        routes += made if not prefix else [Mount(prefix, routes=made)]
    return Starlette(routes=routes)
