"""``TabularUpdate``: the agents' learning step over TorchRL transitions.

TorchRL separates acting (the policy) from learning (a loss and an
optimiser); for the tabular agents the learning step is
:func:`legiq_torch.core.step_rule.learn`, and :class:`TabularUpdate` applies it to
transitions as TorchRL produces them: one step ``[*batch]`` (with its
``"next"``), or a trajectory batch ``[*batch, T]`` from ``env.rollout`` or a
collector, applied in time order.

**Which rules need whole trajectories.** A transition's Q update and its
feedback record ``F[s, a] = s'`` need that transition alone, so
:meth:`TabularUpdate.learn_transitions` applies them to transitions of any
batch shape: replay-buffer samples, shuffled or repeated. The optimal-steps
table ``D`` with the ``known`` goals (forward propagation reads the goals known
before the step, backward propagation the episode's path so far) and the episode counters
(``episode``, from which the exploration rate follows) need each episode's
steps in order, once each: only :meth:`TabularUpdate.__call__`, on one step
or on trajectories, updates them.

Examples:
    >>> from legiq_torch import OriginalAgent, GridWorldEnv, paper_config, paper_task
    >>> env = GridWorldEnv(paper_task("classic", 3), batch_size=2, max_steps=25)
    >>> agent = OriginalAgent.from_env(env, paper_config("original", 3))
    >>> env = env.append_transform(agent.env_transforms())
    >>> TabularUpdate(agent)(env.rollout(30, agent.policy(), break_when_any_done=False))
    >>> agent.clock.tolist()  # transitions learned from, per run
    [30, 30]
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from legiq_torch.agents.checks import cells_in_grid, finite, require, same_task
from legiq_torch.core.step_rule import active_runs, learn
from legiq_torch.core.tables import record_feedback, update_q_tables
from legiq_torch.core.tasks import NUM_ACTIONS

if TYPE_CHECKING:
    from tensordict import TensorDictBase

# What one transition must carry (written by GridWorldEnv and EpisodePath).
_ROOT_KEYS = ("observation", "action", "step_count")
_NEXT_KEYS = ("observation", "goal_id", "terminated", "done", "episode_visits")
# Where the keys come from, for the error naming a missing one.
_WITH_TRANSFORMS = (
    "collect with a GridWorldEnv and the agent's env transforms (env.append_transform(agent.env_transforms()))"
)
_ANY_ENV = "collect with a GridWorldEnv, or a GymEnv with categorical_action_encoding=True"
# What the transition-wise rules (Q and F) read.
_TRANSITION_KEYS = (("observation", ""), ("action", ""), ("observation", "next"), ("terminated", "next"))


class TabularUpdate:
    """Applies transitions to ``agent``'s tables (in place).

    Args:
        agent: an :class:`~legiq_torch.agents.tabular_agent.OriginalAgent` or
            :class:`~legiq_torch.agents.tabular_agent.LegibleAgent`.
    """

    def __init__(self, agent) -> None:
        self.agent = agent

    def __call__(self, transitions: TensorDictBase) -> None:
        """Learns from ``transitions`` ``[*batch]`` or ``[*batch, T]`` (time last),
        every table and counter (transitions of other shapes:
        :meth:`learn_transitions`, Q and F only)."""
        batch = self.agent.batch_shape
        shape = transitions.batch_size
        if "next" not in transitions.keys():
            raise ValueError(
                f"transitions: expected a 'next' entry (what each step led to, as env.rollout and collectors give), "
                f"got keys {sorted(map(str, transitions.keys()))}"
            )
        if shape == batch:
            self.learn_step(transitions, transitions.get("next"))
        elif shape[:-1] == batch:
            for t in range(shape[-1]):
                step = transitions[..., t]
                self.learn_step(step, step.get("next"))
        else:
            raise ValueError(
                f"transitions: expected batch shape {tuple(batch)} or {tuple(batch)} + (T,) of the agent's env, "
                f"got {tuple(shape)}; D and the episode counters need whole episodes in order, "
                "learn_transitions(transitions, run) updates Q and F from transitions of any shape"
            )

    def learn_step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> None:
        """Learns from one step: ``tensordict`` before it, ``next_tensordict`` after (refused where a run still
        learning would go on from a model of the grid an earlier run left untracked)."""
        agent = self.agent
        agent.require_tracked_model("the update", learning=True)
        runs = agent.runs
        root = {key: _get(tensordict, key, "") for key in _ROOT_KEYS}
        after = {key: _get(next_tensordict, key, "next") for key in _NEXT_KEYS}
        # Each Q-table's reward: the per-goal tables learn each goal's own, the single table the task's.
        reward = _get(next_tensordict, "goal_reward" if agent.modified else "reward", "next")
        visits = after["episode_visits"].reshape(runs, -1)
        cell, next_cell = root["observation"].reshape(runs), after["observation"].reshape(runs)
        reward = reward.reshape(runs, -1)
        checks = [cells_in_grid("observation", cell, agent.num_states),
                  cells_in_grid("('next', 'observation')", next_cell, agent.num_states),
                  finite("('next', 'goal_reward')" if agent.modified else "('next', 'reward')", reward)]
        if agent.task_signature is not None:
            signature = _get(tensordict, "task_signature", "").reshape(runs)
            checks.append(same_task(signature, agent.task_signature, agent.num_states, agent.num_goals))
        require(checks)
        learn(
            agent.step_params(),
            agent.tables(),
            cell,
            root["action"].reshape(runs).long(),
            next_cell,
            after["goal_id"].reshape(runs),
            reward,
            after["terminated"].reshape(runs),
            after["done"].reshape(runs),
            (visits, root["step_count"].reshape(runs), torch.zeros_like(visits[:, 0])),
        )

    def learn_transitions(self, transitions: TensorDictBase, run: torch.Tensor | None = None) -> None:
        """Q and F (and ``clock``) from ``transitions`` of any batch shape, exactly as
        applying them one by one in row-major order: replay-buffer samples included.

        ``D``, ``known`` and the episode counters are left as they are (the module's note).
        Runs that have completed their episodes stay frozen. Reads ``"observation"``,
        ``"action"`` and ``("next", ...)`` ``"observation"``, ``"terminated"`` and
        ``"goal_reward"`` (modified) or ``"reward"`` (original).

        Args:
            transitions: ``[*shape]`` transitions.
            run: ``[*shape]`` the agent's run of each transition. Default: run 0
                for a one-run agent; else, when ``shape`` starts with the agent's
                batch shape (a rollout ``[*batch, T]``), each transition's position
                there. A flattened sample of a several-run agent has lost it: store
                it with the transitions and pass it.
        """
        agent, shape = self.agent, transitions.batch_size
        agent.require_tracked_model("learn_transitions", learning=True)  # F learns on from the model too
        runs, params, device = agent.runs, agent.step_params(), agent.q.device
        run = _transition_runs(run, shape, agent.batch_shape).to(device)
        flat = transitions.reshape(-1)
        parts = {"": flat, "next": flat.get("next", flat.empty())}
        cell, action, next_cell, terminated = (
            _get(parts[where], key, where, _ANY_ENV).reshape(-1) for key, where in _TRANSITION_KEYS
        )
        reward = _get(parts["next"], "goal_reward" if agent.modified else "reward", "next", _ANY_ENV)
        reward = reward.reshape(flat.numel(), -1)
        for name, values, high in (("observation", cell, agent.num_states), ("action", action, NUM_ACTIONS),
                                   ("('next', 'observation')", next_cell, agent.num_states)):
            if values.dtype.is_floating_point or bool(((values < 0) | (values >= high)).any()):
                seen = values.unique().tolist()[:8]
                raise ValueError(f"{name}: expected integers in 0..{high - 1}, got {values.dtype} values {seen}")
        # Round k applies each run's k-th transition: runs' tables are independent, a run's order is kept.
        order = torch.argsort(run, stable=True)
        counts = torch.bincount(run, minlength=runs)
        rank = torch.empty_like(run)
        rank[order] = torch.arange(run.numel(), device=device) - (counts.cumsum(0) - counts)[run[order]]
        for k in range(int(counts.max()) if run.numel() else 0):
            picked = (rank == k).nonzero().squeeze(1)
            to_runs = run[picked]
            s, a, s2, ended, r = (_at_runs(x, picked, to_runs, runs)
                                  for x in (cell, action.long(), next_cell, terminated, reward))
            active = _at_runs(torch.ones_like(terminated), picked, to_runs, runs) & active_runs(params, agent.tables())
            update_q_tables(agent.q, s, a, s2, r, ended, active, params.alpha, params.gamma, params.index)
            record_feedback(agent.feedback, s, a, s2, active, params.index)
            agent.clock.add_(active)


def _at_runs(values: torch.Tensor, picked: torch.Tensor, to_runs: torch.Tensor, runs: int) -> torch.Tensor:
    """``[R, *feature]``: ``values[picked]`` ``[n, *feature]`` at rows ``to_runs`` (distinct), zeros elsewhere."""
    return values.new_zeros((runs, *values.shape[1:])).index_copy_(0, to_runs, values[picked])


def _transition_runs(run: torch.Tensor | None, shape: torch.Size, batch: torch.Size) -> torch.Tensor:
    """``[N]`` int64 the run of each of the ``shape`` transitions, flattened row-major."""
    runs = batch.numel()
    if run is None:
        if shape[: len(batch)] != batch:
            raise ValueError(
                f"run: transitions of shape {tuple(shape)} for an agent of {runs} runs {tuple(batch)} need "
                "each one's run, expected run= a tensor of that shape"
            )
        return torch.arange(runs).reshape(batch + (1,) * (len(shape) - len(batch))).expand(shape).reshape(-1)
    run = torch.as_tensor(run)
    if run.dtype.is_floating_point or run.dtype == torch.bool or run.shape != shape:
        raise ValueError(
            f"run: expected integer run indices of shape {tuple(shape)}, got {run.dtype} of shape {tuple(run.shape)}"
        )
    if run.numel() and (run.min() < 0 or run.max() >= runs):
        raise ValueError(f"run: expected run indices in [0, {runs - 1}], got {run.unique().tolist()}")
    return run.reshape(-1).long()


def _get(tensordict: TensorDictBase, key: str, where: str, hint: str = _WITH_TRANSFORMS) -> torch.Tensor:
    value = tensordict.get(key, None)
    if value is None:
        name = f"('next', {key!r})" if where else repr(key)
        raise KeyError(f"{name}: a transition needs it; {hint}")
    return value
