"""Action-choice rules as pure functions: Q lookup, legibility inputs, the
legibility-shaped exploit score, the prioritised explore score, epsilon.

These are the single implementation of docs/algorithms.md sections 2-3's action choice;
:mod:`legiq_torch.agents.policy_modules` wraps each as a TorchRL module and the learners'
fast loop calls them directly. Scores are compared with exact ties broken by
random keys (:func:`legiq_torch.core.legibility.tie_break_argmax`).

Shapes: ``B`` runs, ``A`` actions, ``G`` goals, ``S`` cells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import torch

from legiq_torch.core.tables import BatchIndex
from legiq_torch.core.legibility import (
    log_legibility,
    log_legibility_normalized,
    log_softmax,
    log_squash,
    log_squash_per_run,
    tie_break_argmax,
)
from legiq_torch.core.options import OPTIONS, SHAPING_ROLES, Option, option

# The legibility scores of option ``legibility_score``; a per-run ``[B]`` tensor
# holds each run's index in this tuple.
LEGIBILITY_SCORES = option("legibility_score").choices

# Explore priorities (docs/algorithms.md section 3): unknown feedback first, then an
# unknown distance, then the least legible action. Legibility log-scores are
# bounded by a few thousand, so these levels sit strictly above them.
UNKNOWN_FEEDBACK = 2.0e30
UNKNOWN_DISTANCE = 1.0e30
# The dtype of a per-run [B] option tensor, by the type of Option.encode's numbers.
_CODE_DTYPES = {bool: torch.bool, int: torch.int64, float: torch.float64}


@dataclass(frozen=True)
class ShapingOptions:
    """The legibility shaper's options (docs/algorithms.md section 3): the
    "legibility" and "exploit" options of the registry
    (:data:`~legiq_torch.core.options.SHAPING_OPTIONS`), with its defaults.

    Each field holds one value for the whole batch, or (from :meth:`per_run`)
    a ``[B]`` tensor with a value per run, so that one batch can hold several
    configurations (the experiment's ablation does); the registry's
    :attr:`~legiq_torch.core.options.Option.batch` says which.

    Attributes:
        normalize: divide the score by its sum over the known goals (Dragan et al.).
            Per run: ``[B]`` bool.
        q_squash: ``"logistic"`` ``1/(1+e^-q)`` or ``"paper"`` ``1/(1+e^q)``.
            Per run: ``[B]`` bool, True for ``"paper"``.
        unknown_score: ``"prior"`` (Algorithm 1) or ``"prior_times_q"``.
            Per run: ``[B]`` bool, True for ``"prior_times_q"``.
        min_goals: known goals from which legibility shapes the exploit choice.
            Per run: ``[B]`` int64.
        legibility_weight: ``beta >= 0``, the weight of the legibility term of the
            exploit score (``beta * log L``, ``beta * log P(E)`` where ``L`` is unknown);
            ``1`` is Algorithm 1. Per run: ``[B]`` float64 (:meth:`per_run` keeps one
            float where every run has the same, so that ``1`` adds no operation).
        q_temperature: ``tau > 0``, the temperature of Q in the exploit score; ``1``
            is Algorithm 1. Per run: as ``legibility_weight``.
        legibility_score: the score of a move ``s -> x`` (:data:`LEGIBILITY_SCORES`):
            ``"paper"`` the section 3 score of the cell ``x``; ``"progress"``
            and ``"posterior_ratio"`` the direction-aware scores of the move.
            Per run: ``[B]`` int64, the index in :data:`LEGIBILITY_SCORES`
            (:meth:`per_run` keeps one string where every run has the same).
        exploit_score: ``"paper"`` ``beta * log L + log squash(Q / tau)`` (Algorithm 1 at
            ``beta = tau = 1``) or ``"policy"`` ``log_softmax(Q / tau) + beta * log L``
            (:func:`exploit_scores`). Per run: ``[B]`` bool, True for ``"policy"`` (one
            string where every run has the same).
        explore_rule: ``"least_legible"`` (:func:`explore_scores`) or ``"uniform"``, the
            original algorithm's explore step. Per run: ``[B]`` bool, True for
            ``"uniform"`` (one string where every run has the same).
    """

    normalize: bool | torch.Tensor = option("normalize").default
    q_squash: str | torch.Tensor = option("q_squash").default
    unknown_score: str | torch.Tensor = option("unknown_score").default
    min_goals: int | torch.Tensor = option("min_goals").default
    legibility_weight: float | torch.Tensor = option("legibility_weight").default
    q_temperature: float | torch.Tensor = option("q_temperature").default
    legibility_score: str | torch.Tensor = option("legibility_score").default
    exploit_score: str | torch.Tensor = option("exploit_score").default
    explore_rule: str | torch.Tensor = option("explore_rule").default

    @classmethod
    def per_run(cls, options: list["ShapingOptions"], device: torch.device | str = "cpu",
                registry: tuple[Option, ...] = OPTIONS) -> "ShapingOptions":
        """The options of a batch whose run ``b`` uses ``options[b]``, each held as its
        registry entry's :attr:`~legiq_torch.core.options.Option.batch` says: a ``[B]``
        tensor of the runs' values (:meth:`~legiq_torch.core.options.Option.encode`) for
        ``"per_run"``, and for ``"per_run_if_mixed"`` where the runs differ; else the one
        value. A ``"shared"`` option that the runs mix is a ``ValueError`` naming it."""
        if not options:
            raise ValueError("options: expected the options of at least one run, got none")
        held = {}
        for entry in (o for o in registry if o.role in SHAPING_ROLES):
            values = [getattr(o, entry.name) for o in options]
            if entry.batch != "per_run" and len(set(values)) == 1:
                held[entry.name] = values[0]
            elif entry.batch == "shared":
                raise ValueError(f"{entry.name}: expected one value for the whole batch, got {sorted(set(values))}")
            else:
                codes = [entry.encode(v) for v in values]
                held[entry.name] = torch.tensor(codes, dtype=_CODE_DTYPES[type(codes[0])], device=device)
        return cls(**held)

    def run_values(self, registry: tuple[Option, ...] = OPTIONS) -> dict:
        """Each option by name: its value, or for a per-run ``[B]`` tensor the list of
        every run's value (:meth:`~legiq_torch.core.options.Option.decode`), as
        :func:`~legiq_torch.core.options.kernel_refusal` reads them."""
        values = {}
        for entry in (o for o in registry if o.role in SHAPING_ROLES):
            value = getattr(self, entry.name)
            values[entry.name] = [entry.decode(c) for c in value.tolist()] if isinstance(value, torch.Tensor) else value
        return values

    @property
    def paper_score(self) -> bool:
        """Every run scores legibility with the section 3 score (``legibility_score="paper"``)."""
        score = self.legibility_score
        return bool((score == 0).all()) if isinstance(score, torch.Tensor) else score == "paper"


class LegibilityInputs(NamedTuple):
    """What the shaper and explorer need besides Q, for each action."""

    next_cells: torch.Tensor  # [B, A] F[s, a], -1 unknown
    feedback_known: torch.Tensor  # [B, A] bool
    log_legibility: torch.Tensor  # [B, A] log L(F[s, a], E); meaningless where not legibility_known
    legibility_known: torch.Tensor  # [B, A] bool, F[s, a] and D[E, F[s, a]] known and a target set


def log_uniform_prior(num_known: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """``log P(E) = -log max(n, 1)`` for ``n`` known goals (uniform prior over them)."""
    return -num_known.clamp(min=1).to(dtype).log()


def log_prior_table(num_goals: int, dtype: torch.dtype, device: torch.device | str = "cpu") -> torch.Tensor:
    """``[G + 1]`` :func:`log_uniform_prior` of ``0 .. G`` known goals (looked up in the hot loop)."""
    return log_uniform_prior(torch.arange(num_goals + 1, device=device), dtype)


def q_values(q: torch.Tensor, cell: torch.Tensor, goal: torch.Tensor, index: BatchIndex) -> torch.Tensor:
    """``[B, A]`` ``Q[goal, cell, :]`` of each run (table 0 when ``Gq == 1`` or no goal)."""
    num_states = q.shape[2]
    table_row = index.q_rows[:, 0] + (goal.clamp(min=0) * num_states if q.shape[1] > 1 else 0)
    return q.view(-1, q.shape[3]).index_select(0, table_row + cell)


def legibility_inputs(
    feedback: torch.Tensor,
    distances: torch.Tensor,
    known: torch.Tensor,
    target: torch.Tensor,
    cell: torch.Tensor,
    steps_taken: torch.Tensor,
    start: torch.Tensor,
    log_prior: torch.Tensor,
    normalize: bool | torch.Tensor,
    index: BatchIndex,
    score: str | torch.Tensor = "paper",
) -> LegibilityInputs:
    """Legibility of each action's known next state, from the agent's own tables.

    Args:
        feedback: ``[B, S, A]`` F.
        distances: ``[B, G, S]`` D.
        known: ``[B, G]`` bool.
        target: ``[B]`` E (``-1`` none).
        cell: ``[B]`` the current cell s.
        steps_taken: ``[B]`` t, so the candidate is reached at step ``t + 1``.
        start: ``[B]`` the start cell S'.
        log_prior: ``[B]`` ``log P(E)``.
        normalize: the ``normalize`` option (of the ``"paper"`` score).
        index: the batch's :class:`~legiq_torch.core.tables.BatchIndex`.
        score: the ``legibility_score`` option (:attr:`ShapingOptions.legibility_score`);
            the direction-aware scores also need ``D[E, s]`` known.
    """
    next_cells = feedback.view(-1, feedback.shape[2]).index_select(0, index.cell_rows + cell)  # [B, A]
    feedback_known = next_cells >= 0
    cells = next_cells.clamp(min=0)
    target_base = index.goal_cells.gather(1, target.clamp(min=0)[:, None])  # [B, 1] flat offset of D[E, 0]
    dist_next = distances.take(target_base + cells)  # [B, A] D[E, x]
    computable = feedback_known & torch.isfinite(dist_next) & (target >= 0)[:, None]
    scores = LEGIBILITY_SCORES.index(score) if isinstance(score, str) else score  # int, or [B] int64
    per_run_score = isinstance(scores, torch.Tensor)
    if per_run_score or scores == 0:
        log_leg = _cell_log_legibility(distances, known, target_base, start, cells, dist_next, steps_taken, log_prior,
                                       normalize)
        if not per_run_score:
            return LegibilityInputs(next_cells, feedback_known, log_leg, computable)
    here_known = torch.isfinite(distances.take(target_base + cell[:, None]))  # [B, 1] D[E, s] known
    direction = move_log_legibility(distances, known, target_base, cell, start, cells, scores)
    if not per_run_score:
        return LegibilityInputs(next_cells, feedback_known, direction, computable & here_known)
    paper = (scores == 0)[:, None]
    computable = computable & (paper | here_known)
    return LegibilityInputs(next_cells, feedback_known, torch.where(paper, log_leg, direction), computable)


def _cell_log_legibility(distances, known, target_base, start, cells, dist_next, steps_taken, log_prior, normalize):
    """``[B, A]`` the section 3 ``log L(x, E)`` of the cells ``x`` (``legibility_score="paper"``),
    normalised where ``normalize``; the arguments are :func:`legibility_inputs`' (``cells`` ``[B, A]``
    the next cells, ``dist_next`` ``[B, A]`` their ``D[E, x]``)."""
    num_goals = distances.shape[1]
    gain_target = distances.take(target_base + start[:, None]) - dist_next
    per_run = isinstance(normalize, torch.Tensor)
    if per_run or not normalize:
        log_leg = log_legibility(gain_target, steps_taken + 1, log_prior)
    if per_run or normalize:
        all_next = distances.gather(2, cells[:, None, :].expand(-1, num_goals, -1))  # [B, G, A]
        gain = distances.gather(2, start[:, None, None].expand(-1, num_goals, 1)) - all_next
        usable = known[:, :, None] & torch.isfinite(all_next)
        normalized = log_legibility_normalized(gain, gain_target, usable)
        log_leg = torch.where(normalize[:, None], normalized, log_leg) if per_run else normalized
    return log_leg


def move_log_legibility(
    distances: torch.Tensor,
    known: torch.Tensor,
    target_base: torch.Tensor,
    cell: torch.Tensor,
    start: torch.Tensor,
    next_cells: torch.Tensor,
    score: int | torch.Tensor,
) -> torch.Tensor:
    """``[B, A]`` the direction-aware ``log L`` of the moves ``s -> x`` (docs/algorithms.md
    section 3, option ``legibility_score``), over the known goals ``g`` with
    ``D[g, s]`` and ``D[g, x]`` known.

    * ``progress`` (index 1): ``softmax_g(D[g, s] - D[g, x])[E]``, the
      posterior of ``E`` for an observer who sees only the move;
    * ``posterior_ratio`` (index 2): ``P(E | S' -> x) / P(E | S' -> s)``, how
      much the move changes the posterior of ``E`` given the whole path
      (``P(g | S' -> y) = softmax_g(D[g, S'] - D[g, y])``).

    Args:
        distances: ``[B, G, S]`` D.
        known: ``[B, G]`` bool.
        target_base: ``[B, 1]`` the flat offset of ``D[E, 0]``.
        cell: ``[B]`` s.
        start: ``[B]`` S'.
        next_cells: ``[B, A]`` x (clamped to a cell where unknown).
        score: 1 or 2, or ``[B]`` int64 per run (runs with 0 get ``progress``; the caller replaces them).
    """
    num_goals = distances.shape[1]
    all_next = distances.gather(2, next_cells[:, None, :].expand(-1, num_goals, -1))  # [B, G, A] D[g, x]
    all_here = distances.gather(2, cell[:, None, None].expand(-1, num_goals, 1))  # [B, G, 1] D[g, s]
    usable = known[:, :, None] & torch.isfinite(all_next) & torch.isfinite(all_here)  # [B, G, A]
    per_run = isinstance(score, torch.Tensor)
    if per_run or score == 1:
        progress = all_here - all_next  # [B, G, A]
        progress_target = distances.take(target_base + cell[:, None]) - distances.take(target_base + next_cells)
        log_progress = log_legibility_normalized(progress, progress_target, usable)
        if not per_run:
            return log_progress
    all_start = distances.gather(2, start[:, None, None].expand(-1, num_goals, 1))  # [B, G, 1] D[g, S']
    gain_next, gain_here = all_start - all_next, all_start - all_here
    start_target = distances.take(target_base + start[:, None])  # [B, 1]
    log_after = log_legibility_normalized(gain_next, start_target - distances.take(target_base + next_cells), usable)
    log_before = log_legibility_normalized(
        gain_here.expand_as(gain_next), (start_target - distances.take(target_base + cell[:, None])).expand_as(log_after),
        usable,
    )
    log_ratio = log_after - log_before
    return torch.where((score == 2)[:, None], log_ratio, log_progress) if per_run else log_ratio


def legibility_gains(
    distances: torch.Tensor, start_cells: torch.Tensor, next_cell: torch.Tensor, index: BatchIndex
) -> torch.Tensor:
    """``[B, G]`` ``D[g, S'] - D[g, x]`` for the cell ``x`` a run entered (before
    the step's updates), with ``start_cells`` ``[B, G]`` the flat offsets of
    ``D[b, g, S'_b]`` (``index.goal_cells + start[:, None]``): the record from
    which :func:`agent_legibility` is scored later (``nan`` or ``+inf`` for goals
    not yet known, ``-inf`` where ``D[g, x]`` is unknown)."""
    return distances.take(start_cells) - distances.take(index.goal_cells + next_cell[:, None])


def agent_legibility(
    gains: torch.Tensor,
    steps_next: torch.Tensor,
    normalize: bool | torch.Tensor,
    goal: torch.Tensor | None = None,
) -> torch.Tensor:
    """The agent's own legibility ``L(x, g)`` of recorded steps.

    Args:
        gains: ``[N, G]`` records of :func:`legibility_gains`.
        steps_next: ``[N]`` the step ``t + 1`` at which ``x`` was entered.
        normalize: the ``normalize`` option of the run (or ``[N]`` bool, of each step's run).
        goal: ``[N]`` one goal per step to score; by default every goal.

    Returns:
        ``[N, G]`` (or ``[N]`` for ``goal``), float64: the section 3 score, the
        Algorithm 1 default ``P(g) = 1 / |known|`` where ``D[g, x]`` was
        unknown, ``nan`` for goals the agent did not know.
    """
    if goal is None:
        columns = [torch.full_like(steps_next, g) for g in range(gains.shape[1])]
        return torch.stack([agent_legibility(gains, steps_next, normalize, g) for g in columns], dim=1)
    gains = gains.to(torch.float64)
    known = ~torch.isnan(gains) & (gains != math.inf)  # [N, G]: D[g, S'] finite
    own = gains.gather(1, goal[:, None]).squeeze(1)  # [N]
    prior = log_uniform_prior(known.sum(dim=1), gains.dtype)
    per_run = isinstance(normalize, torch.Tensor)
    if per_run or not normalize:
        log_leg = log_legibility(own[:, None], steps_next, prior).squeeze(1)
    if per_run or normalize:
        usable = (known & (gains != -math.inf)).unsqueeze(-1)  # [N, G, 1]
        normalized = log_legibility_normalized(gains.unsqueeze(-1), own[:, None], usable).squeeze(1)
        log_leg = torch.where(normalize, normalized, log_leg) if per_run else normalized
    score = torch.where(own == -math.inf, prior.exp(), log_leg.exp())
    return torch.where(known.gather(1, goal[:, None]).squeeze(1), score, math.nan)


def exploit_scores(
    action_value: torch.Tensor,
    inputs: LegibilityInputs,
    num_known: torch.Tensor,
    log_prior: torch.Tensor,
    options: ShapingOptions,
) -> torch.Tensor:
    """``[B, A]`` exploit scores of the modified algorithm (higher is better;
    docs/algorithms.md section 3).

    With ``num_known >= min_goals`` the shaped score of option ``exploit_score``,
    with ``l_a = log L(F[s, a], E)`` where the legibility is known and
    ``beta = legibility_weight``, ``tau = q_temperature``:

    * ``"paper"``: ``beta * l_a + log squash(Q_a / tau)``, and where ``L`` is unknown
      ``beta * log P(E)`` (or ``beta * log P(E) + log squash(Q_a / tau)``): Algorithm 1
      in log space at ``beta = tau = 1``, where no operation is added, so its scores
      are kept bit for bit;
    * ``"policy"``: ``log_softmax(Q / tau)_a + beta * l_a``, with ``l_a = log P(E)`` where
      ``L`` is unknown (``q_squash`` and ``unknown_score`` are not read): ``log pi_leg``,
      whose argmax at ``beta = 0`` is greedy on Q.

    With fewer known goals: ``Q`` itself (plain greedy), and all zeros while no goal
    is known (a uniform random action).

    Examples:
        >>> inputs = LegibilityInputs(None, None, torch.tensor([[-1.0, -3.0, 0.0, 0.0]]),
        ...                           torch.tensor([[True, True, False, False]]))
        >>> q, known = torch.tensor([[1.0, 1.0, 0.0, 0.0]]), torch.tensor([2])
        >>> exploit_scores(q, inputs, known, torch.tensor([-0.5]), ShapingOptions(exploit_score="policy"))
        tensor([[-2.0064, -4.0064, -2.5064, -2.5064]])
    """
    beta, tau = options.legibility_weight, options.q_temperature
    scaled_q = _per_run_op(torch.div, action_value, tau)  # [B, A] Q / tau
    score = options.exploit_score
    per_run = isinstance(score, torch.Tensor)
    if per_run or score == "paper":
        shaped = _paper_scores(scaled_q, inputs, log_prior[:, None], options)
    if per_run or score == "policy":
        legibility = torch.where(inputs.legibility_known, inputs.log_legibility, log_prior[:, None])  # [B, A] l_a
        policy = log_softmax(scaled_q) + _per_run_op(torch.mul, legibility, beta)
        shaped = torch.where(score[:, None], policy, shaped) if per_run else policy
    greedy = torch.where((num_known > 0)[:, None], action_value, 0.0)
    return torch.where((num_known >= options.min_goals)[:, None], shaped, greedy)


def _paper_scores(scaled_q: torch.Tensor, inputs: LegibilityInputs, log_prior: torch.Tensor,
                  options: ShapingOptions) -> torch.Tensor:
    """``[B, A]`` the ``"paper"`` exploit score of :func:`exploit_scores` from ``scaled_q``
    ``[B, A]`` ``Q / tau`` and ``log_prior`` ``[B, 1]``."""
    if isinstance(options.q_squash, torch.Tensor):
        log_squashed = log_squash_per_run(scaled_q, options.q_squash)
    else:
        log_squashed = log_squash(scaled_q, options.q_squash)
    beta = options.legibility_weight
    log_prior = _per_run_op(torch.mul, log_prior, beta)
    log_leg = _per_run_op(torch.mul, inputs.log_legibility, beta)
    if isinstance(options.unknown_score, torch.Tensor):
        default = log_prior + torch.where(options.unknown_score[:, None], log_squashed, 0.0)
    elif options.unknown_score == "prior_times_q":
        default = log_prior + log_squashed
    else:
        default = log_prior.expand_as(scaled_q)
    return torch.where(inputs.legibility_known, log_leg + log_squashed, default)


def _per_run_op(op, values: torch.Tensor, number: torch.Tensor | float) -> torch.Tensor:
    """``op(values, number)`` (``torch.mul`` or ``torch.div``) for ``values`` ``[B, K]`` and a
    float or a per-run ``[B]`` number (in ``values``' dtype); ``values`` itself for the float 1,
    so that Algorithm 1's ``beta = tau = 1`` adds no operation."""
    if isinstance(number, torch.Tensor):
        return op(values, number.to(values.dtype)[:, None])
    return values if number == 1.0 else op(values, number)


def explore_scores(inputs: LegibilityInputs, has_target: torch.Tensor,
                   rule: str | torch.Tensor = option("explore_rule").default) -> torch.Tensor:
    """``[B, A]`` explore scores of the modified algorithm (highest wins, ties at random).

    ``rule`` (option ``explore_rule``, or ``[B]`` bool per run, True for ``"uniform"``):
    ``"least_legible"`` ranks unknown feedback first; with no target, otherwise uniform;
    else an unknown distance; else the **least** legible action (``-log L``).
    ``"uniform"`` gives every action the same score, so the random keys pick
    uniformly (the original algorithm's explore step).
    """
    if isinstance(rule, str) and rule == "uniform":
        return torch.zeros_like(inputs.log_legibility)
    least_legible = torch.where(inputs.legibility_known, -inputs.log_legibility, UNKNOWN_DISTANCE)
    ranked = torch.where(has_target[:, None], least_legible, 0.0)
    scores = torch.where(inputs.feedback_known, ranked, UNKNOWN_FEEDBACK)
    return torch.where(rule[:, None], 0.0, scores) if isinstance(rule, torch.Tensor) else scores


def epsilon_table(episodes: int, epsilon_start: float, decay: float, device: torch.device | str = "cpu") -> torch.Tensor:
    """``[E + 1]`` float64 ``epsilon_start * exp(-decay * e)`` for episodes ``e = 0 .. E``
    (entry ``E`` serves the runs that have finished)."""
    return epsilon_start * torch.exp(-decay * torch.arange(episodes + 1, device=device, dtype=torch.float64))


def uniform_explore_scores(action_value: torch.Tensor) -> torch.Tensor:
    """``[B, A]`` the original algorithm's explore scores: all equal, so the random keys pick uniformly."""
    return torch.zeros_like(action_value)


def explore_or_exploit(
    explore: torch.Tensor, explore_score: torch.Tensor, exploit_score: torch.Tensor, action_keys: torch.Tensor
) -> torch.Tensor:
    """``[B]`` the action: the best explore score where ``explore`` ``[B]``, else the
    best exploit score, ties to the largest of ``action_keys`` ``[B, A]``."""
    return tie_break_argmax(torch.where(explore[:, None], explore_score, exploit_score), action_keys)
