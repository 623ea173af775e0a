"""The CSV export of a study's answers, read back from each backend's database."""

import csv
import io

from legiq_torch.observe.answers_csv import answers_csv
from legiq_torch.observe.design import StudyDesign
from support_observe import stored_study


def test_every_answer_exports_with_its_stimulus_truth(database):
    storage = stored_study(database)
    design = StudyDesign(**storage.design())
    ident, number = storage.join()
    plan = design.plan(storage.study(), number)
    for question in plan[:2]:
        storage.record(ident, plan, {"trial": question.trial, "step": question.step, "stimulus": question.stimulus,
                                     "goal": 1, "confidence": 0.25, "mode": "explore", "mode_confidence": None,
                                     "response_ms": 700})
    rows = list(csv.DictReader(io.StringIO(answers_csv(storage.study(), storage.answer_rows()))))
    stimuli = {s["id"]: s for s in storage.study()["stimuli"]}
    assert [(r["participant"], r["number"], r["trial"], r["step"], r["stimulus"]) for r in rows] == \
        [(ident, "0", str(q.trial), str(q.step), q.stimulus) for q in plan[:2]]
    assert {(r["goal"], r["confidence"], r["mode"], r["mode_confidence"], r["response_ms"]) for r in rows} == \
        {("1", "0.25", "explore", "", "700")}
    for row in rows:
        stimulus = stimuli[row["stimulus"]]
        assert (row["algorithm"], row["phase"], row["true_goal"], row["explored"]) == \
            (stimulus["algorithm"], stimulus["phase"], str(stimulus["goal"]), str(stimulus["explore"][int(row["step"]) - 1]))
