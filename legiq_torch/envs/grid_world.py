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
    >>> GridWorldEnv(paper_task("classic", 3), batch_size=()).rollout(3).batch_size  # one grid, no batch
    torch.Size([3])
"""

from __future__ import annotations

from typing import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from legiq_torch.core.grid import GOAL_REWARD, GridParams, episode_end, goal_reward, goal_rewards, grid_step
from legiq_torch.core.tasks import NUM_ACTIONS, Task, task_signature


class GridWorldEnv(EnvBase):
    """Independent grids, batch-locked with any ``batch_size``: ``()`` one grid,
    ``B`` or ``(B,)``, or ``(B1, B2, ...)``; below, ``[*]`` is that batch shape and
    ``B`` its number of grids.

    Actions are categorical: ``0`` up, ``1`` down, ``2`` left, ``3`` right; a
    move off the grid or into a wall leaves the agent in place. Entering a goal
    gives reward ``+10`` and terminates the element's episode; ``"goal_id"``
    says which goal (``-1`` for none) and ``"goal_reward"`` ``[*, G]`` is each
    goal's own reward (``+10`` in the column of the goal entered), for agents
    that learn a value per goal. ``"step_count"`` ``[*, 1]`` counts the
    episode's steps; with ``max_steps`` an episode that has taken that many
    steps without entering a goal is truncated. ``"task_id"`` is each element's
    task and ``"task_signature"`` its :func:`~legiq_torch.core.tasks.task_signature` (the spec holds the
    values, so an agent built from the env checks that it acts on its own task). The dynamics are deterministic; :meth:`set_seed` seeds the env's own
    generator, from which :meth:`rand_action` draws.

    Args:
        tasks: one :class:`Task`, or several of the same size and goal count.
        batch_size: the batch shape: ``()``, an int ``B`` or a sequence of ints.
        max_steps: the step limit of an episode (``None``: no limit).
        task_id: ``[*]`` (or flat ``[B]``) task index of each grid (default
            ``b % len(tasks)`` for grid ``b`` in row-major order).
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
        batch_size: int | Sequence[int] | torch.Size,
        max_steps: int | None = None,
        task_id: torch.Tensor | Sequence[int] | None = None,
        device: torch.device | str = "cpu",
        validate_actions: bool = True,
    ) -> None:
        if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1):
            raise ValueError(f"max_steps: expected an integer >= 1 or None, got {max_steps!r}")
        super().__init__(device=device, batch_size=_batch_shape(batch_size))
        self.params = GridParams.build(tasks, self.batch_size.numel(), task_id, device=self.device)
        signatures = torch.tensor([task_signature(task) for task in self.params.tasks], dtype=torch.int64)
        self._signature = signatures.to(self.device).index_select(0, self.params.task_id)  # [numel]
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
            task_signature=Bounded(self._signature.reshape(shape), self._signature.reshape(shape), shape=shape,
                                   dtype=torch.int64, device=device),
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
        (``[*]`` or ``[*, 1]``) the other elements keep the ``observation`` and
        ``step_count`` of ``tensordict`` when it has them. (TorchRL's own
        partial resets pass the reset keys alone and keep the other elements'
        entries themselves, so those are not required.)"""
        shape = self.batch_size
        cell = self.params.start.reshape(shape)
        steps = torch.zeros(shape, dtype=torch.int64, device=self.device)
        reset = tensordict.get("_reset", None) if tensordict is not None else None
        if reset is not None:
            if reset.numel() != shape.numel():
                raise ValueError(
                    f"_reset: expected a mask of shape {tuple(shape)} or {(*shape, 1)}, got {tuple(reset.shape)}"
                )
            reset = reset.reshape(shape)
            if "observation" in tensordict.keys() and "step_count" in tensordict.keys():
                cell = torch.where(reset, cell, tensordict.get("observation"))
                steps = torch.where(reset, steps, tensordict.get("step_count").reshape(shape))
        false = torch.zeros((*shape, 1), dtype=torch.bool, device=self.device)
        return TensorDict(
            observation=cell.clone(),
            goal_id=torch.full(shape, -1, dtype=torch.int64, device=self.device),
            goal_reward=torch.zeros((*shape, self.params.num_goals), device=self.device),
            step_count=steps[..., None],
            task_id=self.params.task_id.reshape(shape).clone(),
            task_signature=self._signature.reshape(shape).clone(),
            done=false,
            terminated=false.clone(),
            truncated=false.clone(),
            batch_size=shape,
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
        shape, grids = self.batch_size, self.batch_size.numel()
        # The grid's kernels work on flat [B] tensors; the outputs take the batch shape back.
        cell = tensordict.get("observation").reshape(grids)
        next_cell, goal_id = grid_step(self.params, cell, action.reshape(grids).long())
        steps = tensordict.get("step_count").reshape(grids) + 1
        terminated, truncated = episode_end(goal_id, steps, self.max_steps)
        return TensorDict(
            observation=next_cell.reshape(shape),
            goal_id=goal_id.reshape(shape),
            goal_reward=goal_rewards(goal_id, self.params.num_goals).reshape(*shape, -1),
            step_count=steps.reshape(*shape, 1),
            task_id=self.params.task_id.reshape(shape).clone(),
            task_signature=self._signature.reshape(shape).clone(),
            reward=goal_reward(goal_id).reshape(*shape, 1),
            done=(terminated | truncated).reshape(*shape, 1),
            terminated=terminated.reshape(*shape, 1),
            truncated=truncated.reshape(*shape, 1),
            batch_size=shape,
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


def _batch_shape(batch_size: int | Sequence[int] | torch.Size) -> torch.Size:
    """``batch_size`` as a ``torch.Size``: an int ``B`` is ``(B,)``; ``()`` is one grid."""
    dims = [batch_size] if isinstance(batch_size, int) else batch_size
    if isinstance(dims, (str, bytes)) or not isinstance(dims, Sequence) or not all(
        isinstance(d, int) and not isinstance(d, bool) for d in dims
    ):
        raise TypeError(f"batch_size: expected (), an int or a sequence of ints, got {batch_size!r}")
    if any(d < 1 for d in dims):
        raise ValueError(f"batch_size: expected dimensions >= 1, got {tuple(dims)}")
    return torch.Size(dims)
