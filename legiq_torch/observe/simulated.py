"""Simulated participants that take a study through its HTTP API, as a browser does.

Each joins (``POST /api/participants``), asks for its next question, answers it with the
:class:`~legiq_torch.observe.observer_model.ObserverModel` and posts the answer, until the study
says it is done. They join one after another (so simulated participant ``k`` is the study's
participant ``k`` and a seed gives the same answers) and then answer ``concurrently`` at a time,
as people at once do. The observer knows the grid it is shown: its distances come from the study's
frozen layout of the same size, start, goals and walls.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import httpx
import numpy as np

from legiq_torch.observe.observer_model import ObserverModel, participant_rng, question_features


def _layout_name(layouts: dict, shown: dict) -> str:
    for name, layout in layouts.items():
        if all(layout[key] == shown[key] for key in ("size", "start", "goals", "walls")):
            return name
    raise ValueError(f"layout: the server showed a {shown['size']}x{shown['size']} grid that is not in the study")


def simulate_participant(client: httpx.Client, study: dict, model: ObserverModel, ident: str,
                         rng: np.random.Generator) -> int:
    """Participant ``ident`` answered by a simulated observer (its draws from ``rng``) through ``client``'s
    server, to the end of its plan: its answers' count."""
    beta = model.draw_rationality(rng)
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


def simulate_study(base_url: str, study: dict, model: ObserverModel, participants: int, seed: int,
                   concurrently: int = 4) -> int:
    """``participants`` simulated participants through the server at ``base_url``: the answers they gave."""
    with httpx.Client(base_url=base_url, timeout=30.0) as client:
        idents = [client.post("/api/participants").raise_for_status().json()["participant"]
                  for _ in range(participants)]
        with ThreadPoolExecutor(concurrently) as pool:
            counts = pool.map(lambda k: simulate_participant(client, study, model, idents[k], participant_rng(seed, k)),
                              range(participants))
            return sum(counts)
