"""The power analysis: how many participants a study needs to detect the effects the report measures.

For each number of participants ``n`` it simulates ``replicates`` whole studies of ``n``
simulated participants (:class:`~legiq_torch.observe.observer_model.ObserverModel`, the study's own
design and stimuli, in process: the same draws the HTTP path makes), analyses each with the report's
own estimator (:func:`~legiq_torch.observe.analysis.effect_estimates`, its participant bootstrap) and
counts how often each effect's interval excludes zero. The effect a study detects is the one the
stimuli hold for that observer (the mean of the largest simulated study is shown beside it); the
smallest ``n`` whose power reaches ``TARGET_POWER`` is the answer, ``None`` where none did.
"""

from __future__ import annotations

import numpy as np

from legiq_torch.observe.analysis import ParticipantBootstrap, answer_records, effect_estimates
from legiq_torch.observe.design import StudyDesign
from legiq_torch.observe.observer_model import ObserverModel, question_features

TARGET_POWER = 0.8


class SimulatedStudies:
    """Answers of simulated participants to a study, in process: every possible question's features
    are computed once, and each participant's plan picks its rows."""

    def __init__(self, study: dict, design: StudyDesign, model: ObserverModel) -> None:
        self.study, self.design, self.model = study, design, model
        stimuli = sorted(study["stimuli"], key=lambda s: s["id"])
        self.row = {}
        questions = []
        for stimulus in stimuli:
            for step in range(1, stimulus["moves"]):
                self.row[stimulus["id"], step] = len(questions)
                questions.append((stimulus["layout"], stimulus["cells"], step))
        self.features = question_features(study["layouts"], questions)
        self.goals = {s["id"]: len(study["layouts"][s["layout"]]["goals"]) for s in stimuli}
        self.plans: list = []  # participant number -> (plan, its feature rows, its goal counts)

    def _plan(self, number: int) -> tuple:
        while len(self.plans) <= number:
            plan = self.design.plan(self.study, len(self.plans))
            self.plans.append((plan, np.array([self.row[q.stimulus, q.step] for q in plan]),
                               np.array([self.goals[q.stimulus] for q in plan])))
        return self.plans[number]

    def rows_of(self, number: int, rng: np.random.Generator) -> list[dict]:
        """Storage-like answer rows of simulated participant ``number``, its draws from ``rng``."""
        plan, picked, goals = self._plan(number)
        features = {name: value[picked] for name, value in self.features.items()}
        answers = self.model.answers(features, goals, self.model.draw_rationality(rng), rng)
        return [{"number": number, "trial": q.trial, "step": q.step, "stimulus": q.stimulus, **answer}
                for q, answer in zip(plan, answers)]

    def rows(self, participants: int, rng: np.random.Generator) -> list[dict]:
        """The rows of ``participants`` simulated participants (numbers 0 ..), one stream for all."""
        return [row for number in range(participants) for row in self.rows_of(number, rng)]


def power_analysis(study: dict, design: StudyDesign, model: ObserverModel, sizes: tuple[int, ...] = (5, 10, 20, 40, 80),
                   replicates: int = 100, draws: int = 200, seed: int = 0) -> dict:
    """The power of each effect at each number of participants in ``sizes``, over ``replicates``
    simulated studies (bootstraps of ``draws``), from ``seed``."""
    simulated = SimulatedStudies(study, design, model)
    detected: dict[str, np.ndarray] = {}
    largest: dict[str, list[float]] = {}
    for i, n in enumerate(sizes):
        for r in range(replicates):
            rng = np.random.default_rng([seed, n, r])
            records = answer_records(study, simulated.rows(n, rng))
            for effect in effect_estimates(records, ParticipantBootstrap(n, draws, seed + r)):
                hits = detected.setdefault(effect["effect"], np.zeros(len(sizes)))
                hits[i] += effect["ci95"][0] > 0 or effect["ci95"][1] < 0
                if i == len(sizes) - 1:
                    largest.setdefault(effect["effect"], []).append(effect["mean"])
    rows = []
    for name, hits in detected.items():
        power = (hits / replicates).tolist()
        needed = next((n for n, p in zip(sizes, power) if p >= TARGET_POWER), None)
        rows.append({"effect": name, "power": power, "needed": needed,
                     "effect_at_largest": float(np.mean(largest[name]))})
    return {"kind": "legiq-observe-power", "schema": 1, "sizes": list(sizes), "replicates": replicates,
            "draws": draws, "seed": seed, "target_power": TARGET_POWER, "observer": model.to_dict(),
            "design": design.to_dict(), "effects": rows}
