"""The answers as CSV: one row per answer, with what the study knows of its question beside it
(algorithm, phase, the episode's moves, the true goal, whether the last move shown explored, the
goals the agent knew), for analysis elsewhere.

Examples:
    >>> study = {"stimuli": [{"id": "s000", "algorithm": "modified", "phase": "late", "moves": 2, "goal": 0,
    ...                       "explore": [0, 1], "known_goals": None}]}
    >>> row = {"participant": "ab", "number": 0, "trial": 0, "step": 1, "stimulus": "s000", "goal": 0,
    ...        "confidence": 0.5, "mode": "exploit", "mode_confidence": 0.25, "answered": 1.5, "response_ms": 900}
    >>> print(answers_csv(study, [row]), end="")
    participant,number,trial,step,stimulus,goal,confidence,mode,mode_confidence,answered,response_ms,algorithm,phase,moves,true_goal,explored,known_goals
    ab,0,0,1,s000,0,0.5,exploit,0.25,1.5,900,modified,late,2,0,0,
"""

from __future__ import annotations

import csv
import io

from legiq_torch.observe.storage import ANSWER_COLUMNS

TRUTH_COLUMNS = ("algorithm", "phase", "moves", "true_goal", "explored", "known_goals")


def answers_csv(study: dict, rows: list[dict]) -> str:
    """The CSV text of the answer ``rows`` (:meth:`~legiq_torch.observe.storage.Storage.answer_rows`)."""
    stimuli = {s["id"]: s for s in study["stimuli"]}
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow([*ANSWER_COLUMNS, *TRUTH_COLUMNS])
    for row in rows:
        stimulus = stimuli[row["stimulus"]]
        truth = (stimulus["algorithm"], stimulus["phase"], stimulus["moves"], stimulus["goal"],
                 stimulus["explore"][row["step"] - 1], stimulus["known_goals"])
        writer.writerow(["" if row[name] is None else row[name] for name in ANSWER_COLUMNS]
                        + ["" if value is None else value for value in truth])
    return out.getvalue()
