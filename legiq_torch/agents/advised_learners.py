"""``AdvisedLearner``: either algorithm's fast loop with policy shaping from human feedback (Advise).

The learner keeps, beside the agent's tables, the advice table ``advice`` ``[B, T, S, A]`` (``delta``)
(:mod:`legiq_torch.core.advice`: ``T = 1`` for the original algorithm, ``T = G``, one row per
target goal, for the modified), ``labels`` ``[B]`` (the labels each run got) and the consistency
``C`` each run assumes. Its action choice is
:func:`~legiq_torch.core.advised_choice.choose_advised_action`; labels come from a simulated
teacher (each step labelled with probability ``likelihood``, correctly with probability
``consistency``, judged against :func:`~legiq_torch.core.advice.optimal_actions` of the run's task)
and from :meth:`AdvisedLearner.give_label` (a person, between steps). With ``likelihood = 0`` and no
label given, it learns bit for bit as :class:`~legiq_torch.agents.learners.OriginalQLearner` and
:class:`~legiq_torch.agents.learners.LegibleQLearner` do (tested). The torch loop only: the compiled
kernels and the TorchRL policy modules do not read the advice (:meth:`AdvisedLearner.policy` and
``run_rollout`` are refused).

Examples:
    >>> from legiq_torch import paper_config, paper_task
    >>> learner = AdvisedLearner(paper_task("classic", 3), paper_config("original", 3), runs=4, seed=0,
    ...                          consistency=1.0, likelihood=1.0)
    >>> result = learner.run()
    >>> learner.advice.shape, bool((learner.advice != 0).any())
    (torch.Size([4, 1, 9, 4]), True)
"""

from __future__ import annotations

from typing import Sequence

import torch

from legiq_torch.agents.learners import LearningResult, TabularLearner
from legiq_torch.core.advice import advice_at, advice_rows, optimal_actions, record_advice, teacher_labels
from legiq_torch.core.advised_choice import (
    ADVICE_SLOTS,
    LABEL_CORRECT,
    LABEL_GIVEN,
    advice_row,
    choose_advised_action,
)
from legiq_torch.core.config import LearnerConfig
from legiq_torch.core.random_streams import WordStream
from legiq_torch.core.step_rule import Decision, EpisodeContext
from legiq_torch.core.tasks import NUM_ACTIONS, Task

# The salt of the advice streams' keys: each run's advice draws are independent of its decisions.
ADVICE_SALT = 0xAD715E


def per_run_rates(name: str, value: float | Sequence[float], runs: int, low_open: bool) -> torch.Tensor:
    """``[B]`` float64 the per-run probability ``value`` (one float for every run, or ``runs`` of them),
    each in ``(0, 1]`` (``low_open``) or ``[0, 1]``; a one-line ``ValueError`` naming ``name`` otherwise."""
    rates = torch.as_tensor(value, dtype=torch.float64).flatten()
    rates = rates.expand(runs) if rates.numel() == 1 else rates
    interval = "(0, 1]" if low_open else "[0, 1]"
    if rates.shape != (runs,):
        raise ValueError(f"{name}: expected one value or {runs} per-run values, got {rates.numel()}")
    bad = ~torch.isfinite(rates) | (rates > 1) | ((rates <= 0) if low_open else (rates < 0))
    if bool(bad.any()):
        raise ValueError(f"{name}: expected values in {interval}, got {rates[bad].unique().tolist()}")
    return rates.clone()


class AdvisedLearner(TabularLearner):
    """``B`` runs of ``config.algorithm`` shaped by advice (the module docstring says how).

    Args:
        tasks: one :class:`~legiq_torch.core.tasks.Task` or several of one size.
        config: the :class:`~legiq_torch.core.config.LearnerConfig` (either algorithm).
        runs: ``B``, the number of learning runs.
        consistency: ``C`` in ``(0, 1]`` the agent assumes of its teacher, and the simulated
            teacher's own (the probability that its label is correct); one float or ``[B]``.
        likelihood: ``L`` in ``[0, 1]`` the simulated teacher labels a step with; ``0`` (the
            default) for no simulated teacher, the labels then come from :meth:`give_label` alone.
        kwargs: the rest of :class:`~legiq_torch.agents.learners.TabularLearner`'s arguments
            (``seed``, ``run_ids``, ``task_id``, ``device``, ``shaping``, ``decays``).
    """

    def __init__(self, tasks: Task | Sequence[Task], config: LearnerConfig, runs: int,
                 consistency: float | Sequence[float] = 1.0, likelihood: float | Sequence[float] = 0.0,
                 **kwargs) -> None:
        super().__init__(tasks, config, runs, **kwargs)
        grid, device = self.params, self.device
        rows = advice_rows(self.modified, grid.num_goals)
        self.register_buffer("advice", torch.zeros(runs, rows, grid.num_states, NUM_ACTIONS, dtype=torch.int64,
                                                   device=device))
        self.register_buffer("labels", torch.zeros(runs, dtype=torch.int64, device=device))  # [B] labels given
        self.register_buffer("consistency", per_run_rates("consistency", consistency, runs, True).to(device))
        self.register_buffer("likelihood", per_run_rates("likelihood", likelihood, runs, False).to(device))
        optimal = torch.stack([optimal_actions(task) for task in grid.tasks])  # [tasks, G + 1, S, A]
        self.register_buffer("optimal", optimal.to(device)[grid.task_id], persistent=False)  # [B, G + 1, S, A]
        self._advice_stream = WordStream(self.agent.seed, self.agent.run_ids.cpu(), len(ADVICE_SLOTS), device,
                                         salt=ADVICE_SALT)

    def run(self, record: bool = True, progress: bool | None = None, sync_every: int = 64, label: str | None = None,
            max_batched_steps: int | None = None, backend: str = "torch", threads: int | None = None
            ) -> LearningResult:
        """:meth:`~legiq_torch.agents.learners.TabularLearner.run` on the torch loop (the compiled kernels
        do not learn Advise: another ``backend`` is a one-line ``ValueError``)."""
        if backend != "torch":
            raise ValueError(f"backend: an AdvisedLearner learns on the torch loop only, got {backend!r}")
        return super().run(record, progress, sync_every, label, max_batched_steps, "torch", threads)

    def policy(self, q_module=None):
        """Refused: the TorchRL policy modules do not read the advice (one-line ``ValueError``)."""
        raise ValueError("policy: an AdvisedLearner's choice reads its advice, which the TorchRL policy modules do "
                         "not; learn with run()")

    def run_rollout(self):
        """Refused, as :meth:`policy`: the rollout would act without the advice."""
        raise ValueError("run_rollout: an AdvisedLearner's choice reads its advice, which the TorchRL policy modules "
                         "do not; learn with run()")

    def decide(self, params, tables, context: EpisodeContext, cell: torch.Tensor, step: torch.Tensor,
               k: int) -> tuple[EpisodeContext, Decision]:
        """The action choice shaped by the advice so far, then the simulated teacher's labels of it."""
        uniforms = self._advice_stream.uniforms(k)  # [B, len(ADVICE_SLOTS)]
        context, decision = choose_advised_action(params, tables, context, cell, step, self.agent.draws(k),
                                                  self.advice, self.consistency, uniforms)
        row = advice_row(params, context.target)
        given = decision.active & (row >= 0) & (uniforms[:, LABEL_GIVEN] < self.likelihood)
        # the goal the teacher judges by: the episode's target E, or for the original the nearest goal (row G)
        judged = row.clamp(min=0) if params.modified else torch.full_like(row, self.params.num_goals)
        optimal = advice_at(self.optimal, judged, cell).gather(1, decision.action[:, None]).squeeze(1)  # [B]
        right = teacher_labels(optimal, uniforms[:, LABEL_CORRECT], self.consistency)
        record_advice(self.advice, row, cell, decision.action, right, given)
        self.labels.add_(given)
        return context, decision

    def give_label(self, run: int, cell: int, action: int, right: bool, goal: int | None = None) -> None:
        """Adds one label (a person's, between steps): ``delta[run, row, cell, action] += 1`` if ``right``
        else ``-= 1``, ``row`` the ``goal`` the label judges by (the modified algorithm's; the original has
        one row and takes none). Each bad value is a one-line ``ValueError`` naming it."""
        runs, rows, num_states, _ = self.advice.shape
        for name, value, limit in (("run", run, runs), ("cell", cell, num_states), ("action", action, NUM_ACTIONS)):
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < limit:
                raise ValueError(f"{name}: expected an integer in [0, {limit}), got {value!r}")
        if not isinstance(right, bool):
            raise ValueError(f"right: expected True or False, got {right!r}")
        if self.modified:
            if isinstance(goal, bool) or not isinstance(goal, int) or not 0 <= goal < rows:
                raise ValueError(f"goal: expected the goal the label judges by, an integer in [0, {rows}), "
                                 f"got {goal!r}")
        elif goal is not None:
            raise ValueError(f"goal: the original algorithm's advice has one row (no goal), got {goal!r}")
        self.advice[run, goal or 0, cell, action] += 1 if right else -1
        self.labels[run] += 1
