"""The compiled backends' inputs from a learner: its tables, grids, streams, schedules and options as tensors.

The backends (:mod:`legiq_torch.backends.cpu`, :mod:`legiq_torch.backends.cuda`) take arrays,
never a learner: :func:`kernel_arguments` gathers, in the order
:func:`~legiq_torch.backends.cpu_kernel.run_one` unpacks them, the tensors of a
:class:`~legiq_torch.agents.learners.TabularLearner` that the compiled step rule reads
and writes. The tables are the learner's own buffers (the kernel writes them in place);
everything else is made on the learner's device. This module imports no numba.

Examples:
    >>> from legiq_torch import paper_task
    >>> from legiq_torch.core.config import paper_config
    >>> from legiq_torch.agents.learners import make_learner
    >>> from legiq_torch.backends.cpu import run_compiled
    >>> learner = make_learner(paper_task("classic", 3), paper_config("original", 3, episodes=2), 2)
    >>> run_compiled(kernel_arguments(learner, None, None), limit=500, sync_every=64, threads=2)[0] > 0
    True
"""

from __future__ import annotations

import math

import torch

from legiq_torch.core.grid import GOAL_REWARD
from legiq_torch.core.legibility import TIE_TOLERANCE
from legiq_torch.core.options import option
from legiq_torch.core.stream_words import MASK32
from legiq_torch.core.scores import UNKNOWN_DISTANCE, UNKNOWN_FEEDBACK, log_prior_table

_SOFTPLUS_THRESHOLD = 20.0  # torch's softplus returns x itself above it
# The dimensions and dtypes of a tally's eight arrays (StepTally's fields, in order).
_TALLY_DIMS = ((3, torch.float64), (3, torch.float64), (2, torch.int64), (2, torch.float64), (3, torch.float64),
               (3, torch.float64), (2, torch.float64), (2, torch.float64))


def kernel_arguments(learner, ints: torch.Tensor | None, gains: torch.Tensor | None,
                     slots: torch.Tensor | None = None, tally: tuple | None = None) -> tuple:
    """``(tables, statics, flags, outputs)``: the compiled step rule's inputs for the runs of ``learner``.

    ``tables`` are the learner's state (its buffers: the kernel writes them in place),
    ``statics`` its grids, streams, schedules, options and constants (and the metrics' observer
    posterior and prior), ``flags`` ``(modified, relaxed, episodes, max_steps)``, ``outputs``
    ``(record, slots, ints, gains, streaming, tally, run_major)``; every tensor on the learner's device.

    Args:
        learner: a fresh :class:`~legiq_torch.agents.learners.TabularLearner`.
        ints: ``[limit, R, len(RECORD_FIELDS)]`` int16/int32 buffer of ``R`` recorded runs, or ``None``.
        gains: ``[limit, R, G]`` float32 buffer, or ``None``.
        slots: ``[B]`` each run's column of ``ints`` (-1: none); by default ``0 .. B - 1`` with ``ints``.
        tally: the eight arrays of a :class:`~legiq_torch.results.metrics.StepTally` (float64 tensors,
            ``goals`` int64) the kernel streams each taken step into, or ``None`` (no tally).
    """
    state, params, cfg, agent = learner.state, learner.params, learner.config, learner.agent
    tables = tuple(getattr(state, name) for name in (
        "q", "feedback", "distances", "known", "target", "cell", "step", "episode", "clock", "episode_start",
        "visit_clock"))
    dtype, device, batch = state.q.dtype, state.q.device, state.batch_size
    options = agent.options

    def per_run(name, dtype_) -> torch.Tensor:  # [B] the option's registry encoding, one value a run
        value = getattr(options, name)
        value = value if isinstance(value, torch.Tensor) else option(name).encode(value)
        return torch.as_tensor(value).to(device=device, dtype=dtype_).expand(batch).contiguous()

    # The per-run options in run_one's order: Algorithm 1's, and the exploit score's and explore rule's, with
    # beta and tau in the tables' dtype (the torch loop's arithmetic).
    paper_options = (per_run("normalize", torch.bool), per_run("q_squash", torch.bool),
                     per_run("unknown_score", torch.bool), per_run("min_goals", torch.int64))
    policy_options = (per_run("exploit_score", torch.bool), per_run("explore_rule", torch.bool),
                      per_run("legibility_weight", dtype), per_run("q_temperature", dtype))
    # Every float constant in the tables' dtype, so float32 tables get float32 arithmetic.
    constants = torch.tensor([GOAL_REWARD, 0.0, cfg.alpha, cfg.gamma, TIE_TOLERANCE, UNKNOWN_DISTANCE,
                              UNKNOWN_FEEDBACK, _SOFTPLUS_THRESHOLD, 1.0, math.inf], dtype=dtype, device=device)
    counts = torch.arange(cfg.max_steps + 2, dtype=dtype, device=device)  # whole numbers 0 .. max_steps + 1
    statics = (
        params.transitions,
        params.goal_index,
        params.start,
        params.row_offset,
        agent.decision_stream().keys.to(torch.int64) & MASK32,
        agent.epsilon.flatten(),
        agent.epsilon_rows,
        agent.log_prior,
        *paper_options,
        # constants and counts stay the 13th and 14th: placed after the last four options instead, they made the
        # compiled loop 40 % slower at the defaults (measured on classic 9 with numba 0.68; LLVM's code for the
        # step loop depends on where in the tuple they sit).
        constants,
        counts,
        *policy_options,
        learner.params.observer_posterior.to(torch.float64),  # [T * S, G] the metrics' observer reading
        log_prior_table(learner.params.num_goals, torch.float64, device),  # [G + 1] and the agent reading's prior
    )
    flags = (learner.modified, cfg.distances == "relaxed", cfg.episodes, cfg.max_steps)
    return tables, statics, flags, _outputs(batch, device, ints, gains, slots, tally)


def _outputs(batch: int, device: torch.device, ints: torch.Tensor | None, gains: torch.Tensor | None,
             slots: torch.Tensor | None, tally: tuple | None) -> tuple:
    """:func:`kernel_arguments`' ``(record, slots, ints, gains, streaming, tally, run_major)``; a missing buffer
    is a one-element stand-in, never written (not none: a GPU array view needs memory behind it).

    The record buffers reach the kernel as their contiguous storage: ``[R, limit, ...]`` where the runs'
    steps lie together (``run_major``, the CPU's), else ``[limit, R, ...]``. So real buffers and stand-ins
    have one array type, and numba compiles one kernel for a learner's runs with records and without
    (the ``[limit, R]`` views of run-major storage, typed as non-contiguous, made it compile twice)."""
    record, run_major = ints is not None, False
    if slots is None:
        slots = torch.arange(batch, device=device) if record else torch.full((batch,), -1, device=device)
    if record:
        run_major = ints.stride(1) > ints.stride(0)
        if run_major:
            ints, gains = ints.transpose(0, 1), gains.transpose(0, 1)
        if not (ints.is_contiguous() and gains.is_contiguous()):
            raise ValueError("kernel_arguments: expected record buffers laid out [limit, R, ...] or [R, limit, ...], "
                             f"got strides {tuple(ints.stride())} and {tuple(gains.stride())}")
    else:
        ints = torch.zeros((1, 1, 1), dtype=torch.int16, device=device)
        gains = torch.zeros((1, 1, 1), dtype=torch.float32, device=device)
    streaming = tally is not None
    if not streaming:
        tally = tuple(torch.zeros((1,) * dims, dtype=kind, device=device) for dims, kind in _TALLY_DIMS)
    return record, slots.to(device=device, dtype=torch.int64), ints, gains, streaming, tuple(tally), run_major
