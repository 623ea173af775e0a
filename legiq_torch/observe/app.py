"""The web app: one Starlette application over a study's storage, its pages each a list of routes.

Each page is a function of the storage that returns its routes, mounted under its own prefix: the
study page (:func:`~legiq_torch.observe.study_routes.study_routes`) at the root and the teach mode
(:func:`~legiq_torch.observe.teach_routes.teach_routes`) at ``/teach``.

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
from legiq_torch.observe.teach_routes import teach_routes

Page = Callable[[Storage], list[BaseRoute]]
# The pages of ``legiq observe serve``: (prefix, page).
PAGES: tuple[tuple[str, Page], ...] = (("", study_routes), ("/teach", teach_routes))


def make_app(storage: Storage, pages: Sequence[tuple[str, Page]] = PAGES) -> Starlette:
    """The app of ``pages``, each ``(prefix, routes of the storage)``; ``""`` mounts at the root."""
    routes: list[BaseRoute] = []
    for prefix, page in pages:
        made = page(storage)
        routes += made if not prefix else [Mount(prefix, routes=made)]
    return Starlette(routes=routes)
