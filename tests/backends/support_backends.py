"""Helpers of the backend tests: the same batch on several backends, compared field by field."""

from __future__ import annotations

from dataclasses import fields

import torch

from legiq_torch.agents.learners import make_learner


def on_backends(tasks, cfg, runs, backends=("torch", "compiled"), threads=(None, None), **kwargs):
    """``(learner, result)`` of the same batch on each of ``backends`` (the compiled one on ``threads``)."""
    limit = kwargs.pop("max_batched_steps", None)
    out = []
    for backend, count in zip(backends, threads):
        learner = make_learner(tasks, cfg, runs, **kwargs)
        out.append((learner, learner.run(progress=False, backend=backend, max_batched_steps=limit, threads=count)))
    return out


def assert_identical(pair) -> None:
    """Two ``(learner, result)`` with the same counts, tables and records (nan where both are)."""
    (left, left_result), (right, right_result) = pair
    assert left_result.steps == right_result.steps
    assert left_result.agent_steps == right_result.agent_steps
    assert int(right.agent.decision_step) == int(left.agent.decision_step)
    for field in fields(left.state):
        a, b = getattr(left.state, field.name).cpu(), getattr(right.state, field.name).cpu()
        assert torch.equal(a, b), field.name
    for key in left_result.records.keys():
        a, b = left_result.records[key].cpu(), right_result.records[key].cpu()
        if a.is_floating_point():  # nan where a goal is unknown on both sides
            assert torch.equal(a.isnan(), b.isnan()) and torch.equal(a.nan_to_num(), b.nan_to_num()), key
        else:
            assert torch.equal(a, b), key
