"""``GridWorldEnv``: a batch of independent grids as a TorchRL environment.

A thin wrapper over the pure kernels :func:`legiq_torch.core.grid.grid_step` and
:func:`legiq_torch.core.grid.episode_end`: the agent's cell and the episode's
step count travel in the tensordict (``"observation"``, ``"step_count"``), so
``_step`` is a function of its input, and the learners' fast loop ends
episodes by the same rule.

Examples:
    >>> from legiq_torch import GridWorldEnv, paper_task
    >>> env = GridWorldEnv(paper_task("classic", 3), batch_size=4, max_steps=25)
    >>> rollout = env.rollout(10, break_when_any_done=False)
    >>> rollout.batch_size
    torch.Size([4, 10])
"""

from __future__ import annotations

import hashlib
from typing import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from legiq_torch.core.grid import GOAL_REWARD, GridParams, episode_end, goal_reward, goal_rewards, grid_step
from legiq_torch.core.tasks import NUM_ACTIONS, Task


class GridWorldEnv(EnvBase):
    """``B`` independent grids, batch-locked with ``batch_size=(B,)``.

    Actions are categorical: ``0`` up, ``1`` down, ``2`` left, ``3`` right; a
    move off the grid or into a wall leaves the agent in place. Entering a goal
    gives reward ``+10`` and terminates the element's episode; ``"goal_id"``
    says which goal (``-1`` for none) and ``"goal_reward"`` ``[B, G]`` is each
    goal's own reward (``+10`` in the column of the goal entered), for agents
    that learn a value per goal. ``"step_count"`` ``[B, 1]`` counts the
    episode's steps; with ``max_steps`` an episode that has taken that many
    steps without entering a goal is truncated. ``"task_id"`` is each element's
    task and ``"task_signature"`` its :func:`task_signature` (the spec holds the
    values, so an agent built from the env checks that it acts on its own task). The dynamics are deterministic; :meth:`set_seed` seeds the env's own
    generator, from which :meth:`rand_action` draws.

    Args:
        tasks: one :class:`Task`, or several of the same size and goal count.
        batch_size: ``B``, the number of grids.
        max_steps: the step limit of an episode (``None``: no limit).
        task_id: ``[B]`` task index of each grid (default ``b % len(tasks)``).
        device: ``"cpu"``, ``"cuda"``, ...
        validate_actions: check each action's dtype, shape and range
            (costs one host-device synchronisation per step).

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> from legiq_torch import paper_task
        >>> env = GridWorldEnv(paper_task("between", 5), batch_size=7, max_steps=50)
        >>> check_env_specs(env)
    """

    def __init__(
        self,
        tasks: Task | Sequence[Task],
        batch_size: int,
        max_steps: int | None = None,
        task_id: torch.Tensor | Sequence[int] | None = None,
        device: torch.device | str = "cpu",
        validate_actions: bool = True,
    ) -> None:
        if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1):
            raise ValueError(f"max_steps: expected an integer >= 1 or None, got {max_steps!r}")
        super().__init__(device=device, batch_size=torch.Size([batch_size]))
        self.params = GridParams.build(tasks, batch_size, task_id, device=self.device)
        signatures = torch.tensor([task_signature(task) for task in self.params.tasks], dtype=torch.int64)
        self._signature = signatures.to(self.device).index_select(0, self.params.task_id)
        self.max_steps = max_steps
        self.validate_actions = validate_actions
        self._generator = torch.Generator()
        self._make_specs()

    def _make_specs(self) -> None:
        shape, device = self.batch_size, self.device
        num_goals = self.params.num_goals
        self.observation_spec = Composite(
            observation=Categorical(self.params.num_states, shape=shape, dtype=torch.int64, device=device),
            goal_id=Bounded(-1, num_goals - 1, shape=shape, dtype=torch.int64, device=device),
            goal_reward=Bounded(0.0, GOAL_REWARD, shape=(*shape, num_goals), dtype=torch.float32, device=device),
            step_count=Unbounded(shape=(*shape, 1), dtype=torch.int64, device=device),
            task_id=Categorical(len(self.params.tasks), shape=shape, dtype=torch.int64, device=device),
            task_signature=Bounded(self._signature, self._signature, shape=shape, dtype=torch.int64, device=device),
            shape=shape,
            device=device,
        )
        # The cell and the step count are also the env's state: a step reads them
        # from its input, so batched envs (ParallelEnv) send them to their workers.
        self.state_spec = Composite(
            observation=self.observation_spec["observation"].clone(),
            step_count=self.observation_spec["step_count"].clone(),
            shape=shape,
            device=device,
        )
        self.action_spec = Categorical(NUM_ACTIONS, shape=shape, dtype=torch.int64, device=device)
        self.reward_spec = Unbounded(shape=(*shape, 1), dtype=torch.float32, device=device)
        flag = Categorical(2, shape=(*shape, 1), dtype=torch.bool, device=device)
        self.done_spec = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=shape, device=device)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        """Start cells and zero step counts; with a partial ``_reset`` mask
        (``[B]`` or ``[B, 1]``) the other elements keep the ``observation`` and
        ``step_count`` of ``tensordict`` when it has them. (TorchRL's own
        partial resets pass the reset keys alone and keep the other elements'
        entries themselves, so those are not required.)"""
        cell = self.params.start
        steps = torch.zeros(self.batch_size, dtype=torch.int64, device=self.device)
        reset = tensordict.get("_reset", None) if tensordict is not None else None
        if reset is not None:
            if reset.numel() != self.batch_size.numel():
                raise ValueError(
                    f"_reset: expected a mask of shape {tuple(self.batch_size)} or {(*self.batch_size, 1)}, "
                    f"got {tuple(reset.shape)}"
                )
            reset = reset.reshape(self.batch_size)
            if "observation" in tensordict.keys() and "step_count" in tensordict.keys():
                cell = torch.where(reset, cell, tensordict.get("observation"))
                steps = torch.where(reset, steps, tensordict.get("step_count").reshape(self.batch_size))
        false = torch.zeros((*self.batch_size, 1), dtype=torch.bool, device=self.device)
        return TensorDict(
            observation=cell.clone(),
            goal_id=torch.full(self.batch_size, -1, dtype=torch.int64, device=self.device),
            goal_reward=torch.zeros((*self.batch_size, self.params.num_goals), device=self.device),
            step_count=steps[:, None],
            task_id=self.params.task_id.clone(),
            task_signature=self._signature.clone(),
            done=false,
            terminated=false.clone(),
            truncated=false.clone(),
            batch_size=self.batch_size,
            device=self.device,
        )

    def _check_action(self, action: torch.Tensor) -> None:
        if action.dtype not in (torch.int64, torch.int32, torch.int16, torch.int8, torch.uint8):
            raise ValueError(f"action: expected an integer tensor of actions in 0..3, got dtype {action.dtype}")
        if action.shape != self.batch_size:
            raise ValueError(f"action: expected shape {tuple(self.batch_size)}, got {tuple(action.shape)}")
        if bool(((action < 0) | (action >= NUM_ACTIONS)).any()):
            bad = action[(action < 0) | (action >= NUM_ACTIONS)].unique().tolist()
            raise ValueError(f"action: expected values in 0..{NUM_ACTIONS - 1} (up, down, left, right), got {bad}")

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action")
        if self.validate_actions:
            self._check_action(action)
        next_cell, goal_id = grid_step(self.params, tensordict.get("observation"), action.long())
        steps = tensordict.get("step_count").reshape(self.batch_size) + 1
        terminated, truncated = episode_end(goal_id, steps, self.max_steps)
        return TensorDict(
            observation=next_cell,
            goal_id=goal_id,
            goal_reward=goal_rewards(goal_id, self.params.num_goals),
            step_count=steps[:, None],
            task_id=self.params.task_id.clone(),
            task_signature=self._signature.clone(),
            reward=goal_reward(goal_id),
            done=(terminated | truncated)[:, None],
            terminated=terminated[:, None],
            truncated=truncated[:, None],
            batch_size=self.batch_size,
            device=self.device,
        )

    def rand_action(self, tensordict: TensorDictBase | None = None) -> TensorDictBase:
        """Uniformly random actions from the env's own generator (see :meth:`set_seed`)."""
        action = torch.randint(NUM_ACTIONS, self.batch_size, generator=self._generator).to(self.device)
        if tensordict is None:
            return TensorDict(action=action, batch_size=self.batch_size, device=self.device)
        tensordict.set("action", action)
        return tensordict

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self._generator.manual_seed(seed)

    def to(self, device: torch.device | str) -> "GridWorldEnv":
        moved = super().to(device)
        self.params = self.params.to(self.device)
        self._signature = self._signature.to(self.device)
        return moved


def task_signature(task: Task) -> int:
    """A 63-bit fingerprint of ``task``'s layout (size, start, goals, walls): equal for equal
    layouts, different (up to hash collisions) for any other, so a mismatch of task, size or
    goal count between an agent and an env shows."""
    layout = repr((task.size, task.start, tuple(task.goals), tuple(sorted(task.walls))))
    return int.from_bytes(hashlib.blake2b(layout.encode(), digest_size=8).digest(), "little") >> 1

