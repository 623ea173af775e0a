"""The study's design: which stimuli each participant sees, in which order, and where each pauses.

Participant ``k`` (numbered from 0 in the order they joined) gets a plan that depends only on the
study's seed and ``k``, so a reload, a restarted server or the analysis rebuilds the same plan:

* **balanced**: the stimuli fall into groups by algorithm and phase; each group is shuffled once
  with the study's seed, and participant ``k`` takes the next ``per_group`` of each group in turn
  (wrapping round), so every participant sees as many of each group and, across participants,
  every stimulus of a group is seen about equally often;
* **randomised order**: the trials come in blocks of one stimulus per group, each block in its
  own random order (a participant's seed), so each algorithm and phase is spread over the session;
* **pause points**: each trial pauses after ``pauses`` distinct random numbers of moves in
  ``1 .. moves - 1`` (never before the first move, never on the goal), in increasing order.

A question is ``(trial, stimulus, step)``: after ``step`` moves of trial ``trial``'s stimulus.

Examples:
    >>> study = {"seed": 0, "stimuli": [
    ...     {"id": f"s{i}", "algorithm": a, "phase": p, "moves": 5}
    ...     for i, (a, p) in enumerate([("original", "early"), ("modified", "early"), ("original", "late"),
    ...                                 ("modified", "late")] * 2)]}
    >>> design = StudyDesign(per_group=1, pauses=2)
    >>> plan = design.plan(study, 0)
    >>> sorted(q.trial for q in plan) == [0, 0, 1, 1, 2, 2, 3, 3]
    True
    >>> design.plan(study, 1) == design.plan(study, 1) != plan  # the same for a participant, not for another
    True
"""

from __future__ import annotations

import random
from dataclasses import dataclass
from typing import NamedTuple


class Question(NamedTuple):
    """One pause: after ``step`` moves of trial ``trial`` (0-based), which shows stimulus ``stimulus``."""

    trial: int
    stimulus: str
    step: int


def group_key(stimulus: dict) -> tuple[str, str]:
    """The design's group of ``stimulus``: ``(algorithm, phase)``."""
    return stimulus["algorithm"], stimulus["phase"]


@dataclass(frozen=True)
class StudyDesign:
    """How many stimuli of each group a participant sees, and how many pauses each trial makes."""

    per_group: int = 3
    pauses: int = 3

    def __post_init__(self) -> None:
        for name in ("per_group", "pauses"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 50:
                raise ValueError(f"{name}: expected an integer in [1, 50], got {value!r}")

    def to_dict(self) -> dict:
        return {"per_group": self.per_group, "pauses": self.pauses}

    def check(self, study: dict) -> None:
        """A one-line ``ValueError`` unless every group of ``study`` holds ``per_group`` distinct stimuli."""
        counts: dict[tuple[str, str], int] = {}
        for stimulus in study["stimuli"]:
            counts[group_key(stimulus)] = counts.get(group_key(stimulus), 0) + 1
        short = {f"{a}/{p}": n for (a, p), n in sorted(counts.items()) if n < self.per_group}
        if short:
            raise ValueError(f"per_group: {self.per_group} stimuli of each algorithm and phase wanted, but the study "
                             f"holds fewer of {short}; lower it or add stimuli")

    def trials(self, study: dict, participant: int) -> list[dict]:
        """The stimuli participant ``participant`` sees, in order."""
        groups: dict[tuple[str, str], list[dict]] = {}
        for stimulus in sorted(study["stimuli"], key=lambda s: s["id"]):
            groups.setdefault(group_key(stimulus), []).append(stimulus)
        shared = random.Random(f"{study['seed']}:groups")
        for key in sorted(groups):
            shared.shuffle(groups[key])
        mine = random.Random(f"{study['seed']}:participant:{participant}")
        order = []
        for j in range(self.per_group):
            block = [groups[key][(participant * self.per_group + j) % len(groups[key])] for key in sorted(groups)]
            mine.shuffle(block)
            order += block
        return order

    def plan(self, study: dict, participant: int) -> list[Question]:
        """Participant ``participant``'s questions, in the order they are asked."""
        rng = random.Random(f"{study['seed']}:pauses:{participant}")
        questions = []
        for trial, stimulus in enumerate(self.trials(study, participant)):
            candidates = range(1, stimulus["moves"])
            steps = sorted(rng.sample(candidates, min(self.pauses, len(candidates))))
            questions += [Question(trial, stimulus["id"], step) for step in steps]
        return questions
