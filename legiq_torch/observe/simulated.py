"""Simulated participants that take a study through its HTTP API, as a browser does.

Each joins (``POST /api/participants``), asks for its next question, answers it with the
:class:`~legiq_torch.observe.observer_model.ObserverModel` and posts the answer, until the study
says it is done. The observer knows the grid it is shown: its distances come from the study's
frozen layout of the same size, start, goals and walls.
"""

from __future__ import annotations

import httpx
import numpy as np

from legiq_torch.observe.observer_model import ObserverModel, participant_rng, question_features


def _layout_name(layouts: dict, shown: dict) -> str:
    for name, layout in layouts.items():
        if all(layout[key] == shown[key] for key in ("size", "start", "goals", "walls")):
            return name
    raise ValueError(f"layout: the server showed a {shown['size']}x{shown['size']} grid that is not in the study")


def simulate_participant(client: httpx.Client, study: dict, model: ObserverModel, rng: np.random.Generator) -> int:
    """One simulated participant (its draws from ``rng``) through ``client``'s server, to the end of its
    plan: its answers' count."""
    beta = model.draw_rationality(rng)
    ident = client.post("/api/participants").raise_for_status().json()["participant"]
    answered = 0
    while True:
        question = client.get(f"/api/participants/{ident}/next").raise_for_status().json()
        if question["done"]:
            return answered
        name = _layout_name(study["layouts"], question["layout"])
        features = question_features(study["layouts"], [(name, question["cells"], question["step"])])
        goals = np.array([len(question["layout"]["goals"])])
        answer = model.answers(features, goals, beta, rng)[0]
        body = {"trial": question["trial"], "step": question["step"], "stimulus": question["stimulus"], **answer}
        client.post(f"/api/participants/{ident}/answers", json=body).raise_for_status()
        answered += 1


def simulate_study(base_url: str, study: dict, model: ObserverModel, participants: int, seed: int) -> int:
    """``participants`` simulated participants through the server at ``base_url``, one after another:
    the answers they gave."""
    with httpx.Client(base_url=base_url, timeout=30.0) as client:
        return sum(simulate_participant(client, study, model, participant_rng(seed, k))
                   for k in range(participants))
