"""One teaching session of the teach mode: an :class:`~legiq_torch.agents.advised_learners.AdvisedLearner`
of one run that a person teaches live, the moves it has shown and the labels it has taken.

The person is the teacher: no simulated teacher labels a step (``likelihood = 0``), every label
comes from :meth:`TeachingSession.take`; the agent assumes the person's consistency ``C``. The
agent moves a few steps at a time (:meth:`TeachingSession.advance`, the learner's own
``run(max_batched_steps=...)``); each move it makes gets a number, and a label is for a move shown:
``delta[row, cell, action] += 1`` for "right", ``-= 1`` for "wrong", ``row`` the goal the move's
episode was heading for (the modified algorithm; a move made before any goal was known has none
and takes no label) or the one row of the original.

Examples:
    >>> session = TeachingSession({"task": "classic", "size": 3, "algorithm": "original", "seed": 0,
    ...                            "consistency": 0.8})
    >>> first = session.advance(2)[0]
    >>> (first["move"], first["cell"]) == (0, session.layout()["start"])
    True
    >>> session.take(session.label(0, right=False))
    >>> session.view()["advice"][0][first["cell"]][first["action"]]
    -1
"""

from __future__ import annotations

import threading

import torch

from legiq_torch.agents.advised_learners import AdvisedLearner
from legiq_torch.core.config import paper_config
from legiq_torch.core.legibility import TIE_TOLERANCE
from legiq_torch.core.tasks import paper_task
from legiq_torch.observe.teach_checks import TeachRefused

# The fields of a move as the page shows it (the learner's record fields under shorter names).
MOVE_FIELDS = {"episode": "episode", "step": "step", "cell": "cell", "action": "action", "next_cell": "next_cell",
               "explore": "explore", "target": "target_goal", "goal_entered": "goal_entered"}


class TeachingSession:
    """The learner of ``settings`` (``task``, ``size``, ``algorithm``, ``seed``, ``consistency``, checked by
    :func:`~legiq_torch.observe.teach_checks.parse_session`), its moves and its labels; ``lock`` serialises
    the requests of one session."""

    def __init__(self, settings: dict) -> None:
        self.settings = settings
        self.task = paper_task(settings["task"], settings["size"])
        config = paper_config(settings["algorithm"], settings["size"])
        self.learner = AdvisedLearner(self.task, config, runs=1, seed=settings["seed"],
                                      consistency=settings["consistency"], likelihood=0.0)
        self.moves: list[dict] = []  # every move shown, numbered from 0
        self.labelled: set[int] = set()  # the moves labelled
        self.lock = threading.Lock()

    @property
    def done(self) -> bool:
        """Whether the run has learned all its episodes."""
        return int(self.learner.agent.episode[0]) >= self.learner.config.episodes

    def layout(self) -> dict:
        """The grid as the page draws it: ``size``, ``start``, ``goals``, ``walls``."""
        task = self.task
        return {"size": task.size, "start": task.start, "goals": list(task.goals), "walls": sorted(task.walls)}

    def advance(self, steps: int) -> list[dict]:
        """The agent's next ``steps`` moves (fewer where its last episode ends), learned and shown."""
        if self.done:
            raise TeachRefused(f"steps: the agent has learned all its {self.learner.config.episodes} episodes; "
                               "start a new session")
        records = self.learner.run(progress=False, max_batched_steps=steps).records
        active = records["active"][:, 0]  # [K]
        columns = {name: records[field][:, 0][active].tolist() for name, field in MOVE_FIELDS.items()}
        made = [{"move": len(self.moves) + k, **{name: column[k] for name, column in columns.items()}}
                for k in range(int(active.sum()))]
        self.moves += made
        return made

    def label(self, move: int, right: bool) -> dict:
        """The label of shown move ``move`` as the log keeps it (``move``, ``episode``, ``step``, ``cell``,
        ``action``, ``goal``, ``right``), or a :class:`TeachRefused`; it changes nothing."""
        if move >= len(self.moves):
            shown = f"moves 0 to {len(self.moves) - 1}" if self.moves else "no move yet"
            raise TeachRefused(f"move {move}: not shown (the session has shown {shown})")
        if move in self.labelled:
            raise TeachRefused(f"move {move}: already labelled (a move is labelled once)")
        shown = self.moves[move]
        goal = shown["target"] if self.learner.modified else None
        if goal is not None and goal < 0:
            raise TeachRefused(f"move {move}: made before the agent knew any goal, so no goal judges it "
                               "(the modified algorithm keeps a label under the episode's target goal)")
        return {"move": move, "episode": shown["episode"], "step": shown["step"], "cell": shown["cell"],
                "action": shown["action"], "goal": goal, "right": right}

    def take(self, label: dict) -> None:
        """Gives the learner ``label`` (of :meth:`label`, once the log holds it)."""
        self.learner.give_label(0, label["cell"], label["action"], label["right"], label["goal"])
        self.labelled.add(label["move"])

    def view(self) -> dict:
        """What the page shows of the agent now: where it is, its progress, and per advice row ``T``
        (one for the original, one per goal for the modified) and cell ``S`` its greedy action
        (``-1`` where the Q-values tie), its best Q-value and its advice ``delta`` ``[T][S][A]``."""
        learner = self.learner
        q = learner.agent.q[0]  # [T, S, A]
        best = q.amax(dim=-1)  # [T, S]
        greedy = q >= best[..., None] - TIE_TOLERANCE  # [T, S, A]
        action = torch.where(greedy.sum(dim=-1) == 1, greedy.to(torch.int8).argmax(dim=-1), -1)  # [T, S]
        return {"episode": min(int(learner.agent.episode[0]), learner.config.episodes - 1),
                "episodes": learner.config.episodes, "step": int(learner.step[0]), "cell": int(learner.cell[0]),
                "target": int(learner.target[0]), "moves": len(self.moves), "labels": len(self.labelled),
                "done": self.done, "greedy": action.tolist(), "value": best.double().round(decimals=4).tolist(),
                "advice": learner.advice[0].tolist()}
