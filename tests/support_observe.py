"""Shared helpers of the observer study's tests: a tiny study on classic 3 and its database."""

from __future__ import annotations

from legiq_torch.observe.design import StudyDesign
from legiq_torch.observe.stimuli import study_document
from legiq_torch.observe.storage import Storage

# classic 3: start 1, goal 0 at cell 6 (bottom left), goal 1 at cell 8 (bottom right).
#   0 1 2
#   3 4 5
#   6 7 8
EPISODES = {  # (algorithm, episode of 50) -> (cells, explore flags, goal)
    ("original", 1): ([1, 4, 3, 6], [1, 1, 0], 0),
    ("original", 2): ([1, 2, 5, 8], [1, 0, 0], 1),
    ("original", 40): ([1, 0, 3, 6], [0, 0, 0], 0),
    ("original", 41): ([1, 4, 5, 8], [0, 0, 0], 1),
    ("modified", 1): ([1, 2, 5, 8], [1, 0, 0], 1),
    ("modified", 3): ([1, 4, 7, 6], [1, 0, 1], 0),
    ("modified", 40): ([1, 0, 3, 6], [0, 0, 0], 0),
    ("modified", 42): ([1, 2, 5, 8], [0, 0, 0], 1),
}


def tiny_cells() -> list[dict]:
    """Results-document cells of classic 3 holding :data:`EPISODES` as their trajectories."""
    return [{"task": "classic", "size": 3, "algorithm": algorithm, "episodes": 50,
             "trajectory": [{"episode": e, "cells": cells, "explore": flags, "goal": goal}
                            for (a, e), (cells, flags, goal) in EPISODES.items() if a == algorithm]}
            for algorithm in ("original", "modified")]


def tiny_study(seed: int = 0) -> dict:
    return study_document(tiny_cells(), seed=seed, source={"from": "tests"})


def stored_study(where, per_group: int = 1, pauses: int = 1) -> Storage:
    """A database at ``where`` holding :func:`tiny_study` with a design of ``per_group`` and ``pauses``."""
    storage = Storage(where)
    design = StudyDesign(per_group=per_group, pauses=pauses)
    study = tiny_study()
    design.check(study)
    storage.create(study, design.to_dict())
    return storage
