"""The compiled learning loops (numba): :func:`run_one`, one learning run's whole loop, each algorithm's own.

The fast loop of :meth:`~legiq_torch.agents.learners.TabularLearner.run` steps all
runs together, about 150 small torch ops per batched step; at the paper's
batch sizes that is dispatcher overhead, not arithmetic. Here the same step
rule runs per run in machine code: a run's tables (a few KB) stay in L1 and a
step is a few dozen scalar operations.

:func:`run_one` is the step rule of both compiled backends: the CPU loop of
:mod:`legiq_torch.backends.cpu` and the GPU kernel of :mod:`legiq_torch.backends.cuda`,
for which numba compiles the same function. :func:`run_kernel` runs either
launcher's two passes (learning, then the records of finished runs). Both take
arrays: the tuple ``(tables, statics, flags, outputs)`` that
:func:`legiq_torch.agents.kernel_inputs.kernel_arguments` gathers from a learner
(its torch tensors, read and written in place), never the learner.

Each algorithm has its own loop, paying only for what its decisions read:

* the original (:func:`_learn_original`) decides from ``Q`` alone, so its loop keeps ``Q`` and the
  episode's path; the agent's model of the grid (feedback, visit clock, distances, known goals,
  which its state and the metrics' agent reading hold) follows once per episode, step by step;
* the modified (:func:`_learn_modified`) tracks that model at every step, since its scores read it.

Once per episode (:func:`_end_episode`) each run writes its steps' records, where it keeps them
(all runs, a few, or none), and adds them to its streamed metrics tally
(:func:`~legiq_torch.backends.step_tally.tally_step`, the compiled metrics walk's own arithmetic),
where on: the metrics without records. The decisions are those of the torch loop:

* the counter-based streams of :mod:`legiq_torch.core.random_streams` (the draws
  of a run's step ``k`` are hashed from its key and ``k``, the run's clock, with
  the core's own :func:`~legiq_torch.core.stream_words.mix32_int`, compiled);
* per-run epsilon schedules and per-run shaping options (:mod:`~legiq_torch.backends.step_scores`);
* ``distances="paper"`` and ``"relaxed"``, both algorithms, any number of goals.

Equivalence: in float64 the tables and records are bitwise equal to the torch
loop's and to the plain-Python reference's (tested). Score arithmetic is done
in the tables' dtype; transcendental functions (``softplus``, ``logsumexp``)
come from the C library instead of torch's vectorised ones, which can differ
in the last bit, far below ``TIE_TOLERANCE`` in float64. In float32 the
tolerance is below the type's resolution, so a last-bit difference can flip a
near-tie: float32 results are statistically equivalent to the torch loop's,
not bitwise (tested: most runs identical, the rest within sampling noise).
The streamed tally equals the compiled walk's over the same steps' records, bit for bit (tested).

The kernels compile without numba's reference counting (``_nrt=False``): they allocate nothing
(the launchers pass every array, scratch included), and the counted references of the arrays they
view and pass cost most of a step (classic 9 on one core: the original 6 -> 39 M agent-steps per
CPU second, the modified 3 -> 15 M, with the per-algorithm loops; measured).

Importing this module imports numba (the ``compiled`` extra): the learners import
it only when a compiled backend runs.
"""

from __future__ import annotations

import time

from numba import njit

from legiq_torch.backends.step_scores import larger, pick, rounded_product, score_actions, smaller, word
from legiq_torch.backends.step_tally import tally_step
from legiq_torch.core.tasks import NUM_ACTIONS


def as_arrays(arguments: tuple, as_array) -> tuple:
    """``arguments`` (``(tables, statics, flags, outputs)`` of torch tensors and flags) with each
    tensor mapped by ``as_array`` to a launcher's array type: ``Tensor.numpy`` on the CPU,
    ``numba.cuda.as_cuda_array`` on a GPU (views either way: the kernel writes the tables in place)."""
    tables, statics, flags, (record, slots, ints, gains, streaming, tally, run_major) = arguments
    return (tuple(map(as_array, tables)), tuple(map(as_array, statics)), flags,
            (record, as_array(slots), as_array(ints), as_array(gains), streaming, tuple(map(as_array, tally)),
             run_major))


def run_kernel(arguments: tuple, limit: int, sync_every: int, as_array, launch) -> tuple[int, float]:
    """Runs every run of ``arguments`` to the end of its episodes (or ``limit`` steps) with a
    backend's ``launch`` of :func:`run_one` over all runs.

    Writes the tables of ``arguments`` in place and fills its record buffers as the torch
    loop does, so the returned ``K`` (batched steps) equals its.

    Args:
        arguments: ``(tables, statics, flags, outputs)``, as
            :func:`~legiq_torch.agents.kernel_inputs.kernel_arguments` gathers them.
        limit: the most batched steps.
        sync_every: the torch loop's check interval; ``K`` is rounded up to it
            as that loop's is (rows past a run's end record its frozen state).
        as_array: ``torch.Tensor -> array``, as :func:`as_arrays`'.
        launch: ``(arrays, limit, learning) -> None``, returning when every run is done.

    Returns:
        ``(K, wall_seconds)``.
    """
    if NUM_ACTIONS != 4:
        raise NotImplementedError(f"the compiled kernel is written for 4 actions, got NUM_ACTIONS = {NUM_ACTIONS}")
    tables, _, _, (record, *_) = arguments
    clock = tables[8]  # [B] the runs' clocks
    arrays = as_arrays(arguments, as_array)
    began = time.perf_counter()
    launch(arrays, limit, True)
    steps = int(clock.max())  # the longest run's clock
    steps = min(limit, -(-steps // sync_every) * sync_every)
    if record:
        launch(arrays, steps, False)
    return steps, time.perf_counter() - began


@njit(cache=True, inline="always", _nrt=False)
def _learn_q(q, g, s, action, next_cell, hit, entered, constants):
    """The Q update of table ``g`` of ``q [Gq, S, 4]`` for the step ``(s, action) -> next_cell``: rewarded
    where ``hit`` (its goal entered: any goal for the original's one table, its own for each of the
    modified's), no bootstrap once a goal is ``entered``."""
    reward, zero, alpha, gamma = constants[0], constants[1], constants[2], constants[3]
    next_best = zero
    if not entered:
        next_best = larger(larger(larger(q[g, next_cell, 0], q[g, next_cell, 1]), q[g, next_cell, 2]),
                           q[g, next_cell, 3])
    current = q[g, s, action]
    learned = (reward if hit else zero) + rounded_product(gamma, next_best)
    q[g, s, action] = current + rounded_product(alpha, learned - current)

@njit(cache=True, inline="always", _nrt=False)
def _track(first, last, first_clock, path, goal_index, offset, relaxed, feedback, distances, known, visit_clock, one,
           inf, counts):
    """The agent's model of the grid after steps ``first .. last - 1`` of the episode's ``path``
    (``[steps, 4]``: cell, action, next cell, ...; step ``i`` at clock ``first_clock + i``), one step at
    a time: the feedback table ``F``, the visit clock, the known goals and the distances ``D`` (forward
    along each step, backward from an entered goal: :func:`_enter_goal`, or relaxed to the fixed point)."""
    for i in range(first, last):
        s, action, next_cell = path[i, 0], path[i, 1], path[i, 2]
        goal_id = goal_index[offset + next_cell]
        new_transition = feedback[s, action] < 0
        feedback[s, action] = next_cell
        visit_clock[s] = first_clock + i
        if not relaxed:
            for g in range(known.shape[0]):
                here = distances[g, s]
                if known[g] and here != inf and distances[g, next_cell] == inf:
                    distances[g, next_cell] = here + one
        if goal_id >= 0:
            _enter_goal(goal_id, next_cell, first_clock + i, path, i + 1, distances, known, visit_clock, counts)
        if relaxed and (new_transition or goal_id >= 0):
            _relax(feedback, distances, known, one)

@njit(cache=True, _nrt=False)
def _enter_goal(goal_id, next_cell, clock, path, steps, distances, known, visit_clock, counts):
    """Goal ``goal_id`` entered (in ``next_cell``) at ``clock`` by the last of the episode's ``steps`` steps
    in ``path``: known, and ``D[goal, x] = min(D[goal, x], the steps from x's last leaving to the goal)``
    for every cell ``x`` the episode left."""
    known[goal_id] = True
    if counts[0] < distances[goal_id, next_cell]:
        distances[goal_id, next_cell] = counts[0]
    first_clock = clock + 1 - steps
    for i in range(steps):
        x = path[i, 0]
        if visit_clock[x] == first_clock + i and x != next_cell:  # x's last leaving
            left = counts[steps - i]
            if left < distances[goal_id, x]:
                distances[goal_id, x] = left

@njit(cache=True, _nrt=False)
def _relax(feedback, distances, known, one):
    """``D[g, s] = min(D[g, s], 1 + min_a D[g, F[s, a]])`` to the fixed point (any sweep
    order reaches the same one: the least path length plus ``D`` at the path's end)."""
    num_goals, num_states, num_actions = distances.shape[0], distances.shape[1], feedback.shape[1]
    for g in range(num_goals):
        if not known[g]:
            continue  # an unknown goal's row is all inf
        changed = True
        while changed:
            changed = False
            for s in range(num_states):
                best = distances[g, s]
                for a in range(num_actions):
                    x = feedback[s, a]
                    if x >= 0:
                        best = smaller(best, distances[g, x] + one)
                if best < distances[g, s]:
                    distances[g, s] = best
                    changed = True

@njit(cache=True, _nrt=False)
def _end_episode(steps, first_clock, first_step, e, goal, num_known, replay, model, path, path_gains, grid,
                 outputs, metrics):
    """The end of one run's episode ``e`` (or of its steps so far): its ``steps`` taken steps, from
    ``first_clock`` and episode step ``first_step`` (``path [steps, 4]``: cell, action, next cell,
    explore; ``path_gains [steps, 1, G]``: each step's legibility gains), into the run's records
    (where it keeps them) and its streamed tally (where on).

    ``model`` is the run's ``(feedback, distances, known, visit_clock, relaxed, constants, counts)``,
    ``grid`` its ``(goal_index, offset, home)``, ``outputs`` its ``(slot, ints, gains, streaming, tally, run_major,
    b)`` and ``metrics`` ``(posterior, normalize, log_prior)``. With ``replay`` (the original, which
    learns from ``Q`` alone) the agent's model of the grid follows the episode here, step by step
    as the modified loop tracks it while it learns, filling ``path_gains`` on the way; else
    ``num_known`` is the episode's known goals (and the original's untracked model is left alone)."""
    feedback, distances, known, visit_clock, relaxed, constants, counts = model
    goal_index, offset, home = grid
    slot, ints, gains, streaming, tally, run_major, b = outputs
    posterior, normalize, agent_prior = metrics
    num_goals, one, inf = known.shape[0], constants[8], constants[9]
    if replay:
        num_known = 0
        for g in range(num_goals):
            if known[g]:
                num_known += 1
        if slot >= 0 or streaming:  # each step's gains before its own update: the steps one at a time
            for i in range(steps):
                for g in range(num_goals):
                    path_gains[i, 0, g] = distances[g, home] - distances[g, path[i, 2]]
                _track(i, i + 1, first_clock, path, goal_index, offset, relaxed, feedback, distances, known,
                       visit_clock, one, inf, counts)
        else:
            _track(0, steps, first_clock, path, goal_index, offset, relaxed, feedback, distances, known, visit_clock,
                   one, inf, counts)
    if slot >= 0:
        for i in range(steps):
            row, next_cell = _record_row(ints, first_clock + i, slot, run_major), path[i, 2]
            row[0], row[1], row[2], row[3], row[4] = 1, e, first_step + i, path[i, 0], path[i, 1]
            row[5], row[6], row[7], row[8] = path[i, 3], goal, num_known, next_cell
            row[9] = goal_index[offset + next_cell]
            row_gains = _record_row(gains, first_clock + i, slot, run_major)
            for g in range(num_goals):
                row_gains[g] = path_gains[i, 0, g]
    if streaming:
        gstar = goal_index[offset + path[steps - 1, 2]]  # the goal the episode ended in, -1 none
        sums, tallied, goals, episode_steps, grid_sums, grid_counts, episode_sums, episode_counts = tally
        goals[b, e] = larger(goals[b, e], gstar)
        episode_steps[b, e] += steps
        for i in range(steps):
            next_cell = path[i, 2]
            tally_step(sums, tallied, grid_sums, grid_counts, episode_sums, episode_counts, b, e, gstar, goal,
                       offset + next_cell, next_cell, first_step + i + 1, path[i, 3], num_known, path_gains, i, 0,
                       posterior, normalize, agent_prior)

@njit(cache=True, inline="always", _nrt=False)
def _record_row(buffer, k, slot, run_major):
    """The row of a record buffer (``ints`` or ``gains``, as :func:`~legiq_torch.agents.kernel_inputs.kernel_arguments`
    passes them) for batched step ``k`` of recorded run ``slot``: ``[R, limit, ...]`` where ``run_major``,
    else ``[limit, R, ...]``."""
    return buffer[slot, k] if run_major else buffer[k, slot]

@njit(cache=True, inline="always", _nrt=False)
def _scalars(constants):
    """The constants as a tuple of scalars: kept in registers, never reloaded after a table store."""
    return (constants[0], constants[1], constants[2], constants[3], constants[4], constants[5], constants[6],
            constants[7], constants[8], constants[9])

@njit(cache=True, _nrt=False)
def _learn_original(b, tables, statics, flags, outputs, limit, scratch):
    """Run ``b`` of the original algorithm to the end of its episodes (or batched step ``limit``): an
    episode at a time (:func:`_original_episode`), each followed by its end (:func:`_end_episode`):
    the model of the grid the metrics read (feedback, visit clock, distances, known goals), its
    records and its tally. The original learns from ``Q`` alone, so where the launch keeps neither
    records nor a tally nothing reads the model, and it is not tracked (as the torch loop skips it:
    :meth:`~legiq_torch.agents.learners.TabularLearner.run`)."""
    q, feedback, distances, known, target, cell, step, episode, clock, episode_start, visit_clock = tables
    transitions, goal_index, start, row_offset, keys, epsilon, epsilon_rows = statics[:7]
    _, relaxed, episodes, max_steps = flags
    _, _, path, path_gains = scratch
    slots = 5 + known.shape[1]
    constants = _scalars(statics[12])
    table, key, home, offset, eps_row = q[b], keys[b], start[b], row_offset[b], epsilon_rows[b]
    model = (feedback[b], distances[b], known[b], visit_clock[b], relaxed, constants, statics[13])
    kept = (outputs[1][b], outputs[2], outputs[3], outputs[4], outputs[5], outputs[6], b)
    grid, metrics = (goal_index, offset, home), (statics[18], statics[8][b], statics[19])
    tracked = outputs[0] or outputs[4]  # records or a tally read the model; else only Q is learned
    s, t, e, k, began, goal = cell[b], step[b], episode[b], clock[b], episode_start[b], target[b]
    while k < limit and e < episodes:
        first_step = t
        steps, s, t, k, ended = _original_episode(table, transitions, goal_index, offset, key, slots,
                                                  epsilon[eps_row + e], s, t, k, limit, max_steps, constants, path)
        _end_episode(steps, k - steps, first_step, e, goal, 0, tracked, model, path, path_gains, grid, kept, metrics)
        if ended:
            e, t, began, s = e + 1, 0, k, home
    cell[b], step[b], episode[b], clock[b], episode_start[b] = s, t, e, k, began

@njit(cache=True, _nrt=False)
def _original_episode(table, transitions, goal_index, offset, key, slots, epsilon, s, t, k, limit, max_steps,
                      constants, path):
    """The steps of the original algorithm from cell ``s`` at episode step ``t`` and clock ``k`` (its
    one table ``[1, S, 4]``, the episode's ``epsilon``) into ``path`` (``[steps, 4]``: cell, action, next
    cell, explore), to the episode's end or clock ``limit``: ``(steps, s, t, k, ended)``, the cell
    and step where it stopped if not ``ended``.

    Its own function of scalars and one-dimensional arrays, so that the compiler keeps the run's state
    in registers (classic 9: 31 -> 47 M agent-steps per CPU second without the episode's end, measured)."""
    zero, tolerance = constants[1], constants[4]
    steps = 0
    while k < limit:
        base = k * slots
        if word(key, base) / 4294967296.0 < epsilon:  # explore: every action ties
            explore, action = True, pick(zero, zero, zero, zero, tolerance, key, base)
        else:
            explore, action = False, pick(table[0, s, 0], table[0, s, 1], table[0, s, 2], table[0, s, 3], tolerance, key,
                                          base)
        next_cell = transitions[(offset + s) * 4 + action]
        goal_id = goal_index[offset + next_cell]
        path[steps, 0], path[steps, 1], path[steps, 2], path[steps, 3] = s, action, next_cell, explore
        steps += 1
        k += 1
        _learn_q(table, 0, s, action, next_cell, goal_id >= 0, goal_id >= 0, constants)
        if goal_id >= 0 or t + 1 >= max_steps:
            return steps, s, t, k, True
        t, s = t + 1, next_cell
    return steps, s, t, k, False

@njit(cache=True, _nrt=False)
def _learn_modified(b, tables, statics, flags, outputs, limit, scratch):
    """Run ``b`` of the modified algorithm to the end of its episodes (or batched step ``limit``):
    its scores read the agent's model of the grid, tracked at every step; the records and the
    streamed tally are written once per episode (:func:`_end_episode`). The run's scalars live in
    locals for the whole loop (written back at its end), so that the compiler need not reload
    them after every table store: that is why it stays one function over the project's 60 lines."""
    q, feedback, distances, known, target, cell, step, episode, clock, episode_start, visit_clock = tables
    (transitions, goal_index, start, row_offset, keys, epsilon, epsilon_rows, log_prior, normalize, paper_squash,
     times_q, min_goals, constants, counts, policy, uniform, weight, temperature) = statics[:18]
    _, relaxed, episodes, max_steps = flags
    scores, _, path, path_gains = scratch
    keep = outputs[1][b] >= 0 or outputs[4]  # this run's steps are recorded or tallied
    model = (feedback[b], distances[b], known[b], visit_clock[b], relaxed, _scalars(constants), counts)
    kept = (outputs[1][b], outputs[2], outputs[3], outputs[4], outputs[5], outputs[6], b)
    grid, metrics = (goal_index, row_offset[b], start[b]), (statics[18], normalize[b], statics[19])
    num_goals = known.shape[1]
    slots = 5 + num_goals
    constants = _scalars(constants)
    q_b, feedback_b, distances_b, known_b, visit_b = q[b], feedback[b], distances[b], known[b], visit_clock[b]
    key, home, offset, eps_row = keys[b], start[b], row_offset[b], epsilon_rows[b]
    options = (normalize[b], paper_squash[b], times_q[b], min_goals[b], policy[b], uniform[b], weight[b],
               temperature[b])
    s, t, e, k, began, goal = cell[b], step[b], episode[b], clock[b], episode_start[b], target[b]
    num_known = 0
    for g in range(num_goals):
        if known_b[g]:
            num_known += 1
    steps, first_step = 0, t
    while k < limit and e < episodes:
        if t == 0:  # a new episode's target: the known goal with the largest key
            goal, best = -1, -1
            for g in range(num_goals):
                if known_b[g]:
                    drawn = word(key, k * slots + 5 + g)
                    if drawn > best:
                        goal, best = g, drawn
        explore = word(key, k * slots) / 4294967296.0 < epsilon[eps_row + e]
        score_actions(s, t, goal, num_known, explore, True, q_b, feedback_b, distances_b, known_b, home, log_prior,
                       options, constants, counts, scores)
        action = pick(scores[0], scores[1], scores[2], scores[3], constants[4], key, k * slots)
        next_cell = transitions[(offset + s) * 4 + action]
        goal_id = goal_index[offset + next_cell]
        path[steps, 0], path[steps, 1], path[steps, 2], path[steps, 3] = s, action, next_cell, explore
        if keep:
            for g in range(num_goals):
                path_gains[steps, 0, g] = distances_b[g, home] - distances_b[g, next_cell]
        steps += 1
        k += 1
        new_goal = goal_id >= 0 and not known_b[goal_id]
        for g in range(num_goals):  # each goal's table, rewarded for its own goal
            _learn_q(q_b, g, s, action, next_cell, goal_id == g, goal_id >= 0, constants)
        _track(steps - 1, steps, k - steps, path, goal_index, offset, relaxed, feedback_b, distances_b, known_b,
               visit_b, constants[8], constants[9], counts)
        if goal_id >= 0 or t + 1 >= max_steps:
            if keep:
                _end_episode(steps, k - steps, first_step, e, goal, num_known, False, model, path, path_gains,
                             grid, kept, metrics)
            num_known += new_goal
            e, t, began, s, steps, first_step = e + 1, 0, k, home, 0, 0
        else:
            t, s = t + 1, next_cell
    if steps and keep:
        _end_episode(steps, k - steps, first_step, e, goal, num_known, False, model, path, path_gains, grid,
                     kept, metrics)
    cell[b], step[b], episode[b], clock[b], episode_start[b], target[b] = s, t, e, k, began, goal

@njit(cache=True, _nrt=False)
def _record_frozen(b, tables, statics, flags, outputs, limit, scratch):
    """The records of run ``b`` after its last episode, to batched step ``limit``: its frozen state's
    decisions (its exploit and explore scores are the same at every step), as the torch loop
    records a finished run's rows."""
    q, feedback, distances, known, target, cell, step, episode, clock, _, _ = tables
    transitions, goal_index, start, row_offset, keys, epsilon, epsilon_rows, log_prior = statics[:8]
    constants, counts = _scalars(statics[12]), statics[13]
    options = (statics[8][b], statics[9][b], statics[10][b], statics[11][b], statics[14][b], statics[15][b],
               statics[16][b], statics[17][b])
    modified = flags[0]
    _, slots, ints, gains, _, _, run_major = outputs
    _, frozen, _, _ = scratch
    slot, num_goals = slots[b], known.shape[1]
    s, t, e, k, goal, key, home, offset = cell[b], step[b], episode[b], clock[b], target[b], keys[b], start[b], \
        row_offset[b]
    if slot < 0 or k >= limit:
        return
    num_known = 0
    for g in range(num_goals):
        if known[b, g]:
            num_known += 1
    for which in range(2):
        score_actions(s, t, goal, num_known, which == 1, modified, q[b], feedback[b], distances[b], known[b], home,
                       log_prior, options, constants, counts, frozen[which])
    while k < limit:
        explore = word(key, k * (5 + num_goals)) / 4294967296.0 < epsilon[epsilon_rows[b] + e]
        chosen = frozen[int(explore)]
        action = pick(chosen[0], chosen[1], chosen[2], chosen[3], constants[4], key, k * (5 + num_goals))
        next_cell = transitions[(offset + s) * 4 + action]
        row, row_gains = _record_row(ints, k, slot, run_major), _record_row(gains, k, slot, run_major)
        row[0], row[1], row[2], row[3], row[4] = 0, e, t, s, action
        row[5], row[6], row[7], row[8], row[9] = explore, goal, num_known, next_cell, goal_index[offset + next_cell]
        for g in range(num_goals):
            row_gains[g] = distances[b, g, home] - distances[b, g, next_cell]
        k += 1

@njit(cache=True, _nrt=False)
def run_one(b, tables, statics, flags, outputs, limit, learning, scratch):
    """Run ``b`` up to batched step ``limit``: to the end of its episodes when ``learning``
    (:func:`_learn_modified` or :func:`_learn_original`, each algorithm's own loop), else its
    records past its end (:func:`_record_frozen`).

    The step rule of every backend that compiles it: the CPU loop of :mod:`legiq_torch.backends.cpu` and the
    GPU kernel of :mod:`legiq_torch.backends.cuda` (numba compiles this one function for
    either target). ``tables``, ``statics``, ``flags`` and ``outputs`` are
    :func:`~legiq_torch.agents.kernel_inputs.kernel_arguments`' as the launcher's arrays;
    ``scratch`` is the run's ``(scores [4], frozen [2, 4], path [max_steps, 4] int32,
    path_gains [max_steps, 1, G] float32)``: the step's scores, a finished run's exploit and explore
    scores, and the episode's steps."""
    if not learning:
        _record_frozen(b, tables, statics, flags, outputs, limit, scratch)
    elif flags[0]:
        _learn_modified(b, tables, statics, flags, outputs, limit, scratch)
    else:
        _learn_original(b, tables, statics, flags, outputs, limit, scratch)
