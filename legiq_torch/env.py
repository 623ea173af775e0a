"""``GridWorldEnv``: a batch of independent grids as a TorchRL environment.

A thin, stateless wrapper over :func:`legiq_torch.kernels.grid_step`: the
agent's cell travels in the tensordict as ``"observation"``, so ``_step`` is a
pure function of its input. The step limit is TorchRL's own ``StepCounter``
(:func:`make_grid_env` adds it), which writes ``"step_count"`` and
``"truncated"``.

Examples:
    >>> from legiq_torch import make_grid_env, paper_task
    >>> env = make_grid_env(paper_task("classic", 3), batch_size=4, max_steps=25)
    >>> rollout = env.rollout(10, break_when_any_done=False)
    >>> rollout.batch_size
    torch.Size([4, 10])
"""

from __future__ import annotations

from typing import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, StepCounter, TransformedEnv

from .kernels import GOAL_REWARD, GridParams, grid_step
from .tasks import NUM_ACTIONS, Task


class GridWorldEnv(EnvBase):
    """``B`` independent grids, batch-locked with ``batch_size=(B,)``.

    Actions are categorical: ``0`` up, ``1`` down, ``2`` left, ``3`` right; a
    move off the grid or into a wall leaves the agent in place. Entering a goal
    gives reward ``+10`` and terminates the element's episode; ``"goal_id"``
    says which goal (``-1`` for none). Nothing here is random: the seed only
    seeds ``torch``'s global generator that ``rand_action`` draws from.

    Args:
        tasks: one :class:`Task`, or several of the same size and goal count.
        batch_size: ``B``, the number of grids.
        task_id: ``[B]`` task index of each grid (default ``b % len(tasks)``).
        device: ``"cpu"``, ``"cuda"``, ...
        validate_actions: check each action's dtype, shape and range
            (costs one host-device synchronisation per step).

    Examples:
        >>> from torchrl.envs.utils import check_env_specs
        >>> from legiq_torch import paper_task
        >>> env = GridWorldEnv(paper_task("between", 5), batch_size=7)
        >>> check_env_specs(env)
    """

    def __init__(
        self,
        tasks: Task | Sequence[Task],
        batch_size: int,
        task_id: torch.Tensor | Sequence[int] | None = None,
        device: torch.device | str = "cpu",
        validate_actions: bool = True,
    ) -> None:
        super().__init__(device=device, batch_size=torch.Size([batch_size]))
        self.params = GridParams.build(tasks, batch_size, task_id, device=self.device)
        self.validate_actions = validate_actions
        self._make_specs()

    def _make_specs(self) -> None:
        shape = self.batch_size
        self.observation_spec = Composite(
            observation=Categorical(self.params.num_states, shape=shape, dtype=torch.int64, device=self.device),
            goal_id=Bounded(-1, self.params.num_goals - 1, shape=shape, dtype=torch.int64, device=self.device),
            shape=shape,
            device=self.device,
        )
        self.action_spec = Categorical(NUM_ACTIONS, shape=shape, dtype=torch.int64, device=self.device)
        self.reward_spec = Unbounded(shape=(*shape, 1), dtype=torch.float32, device=self.device)
        self.done_spec = Composite(
            done=Categorical(2, shape=(*shape, 1), dtype=torch.bool, device=self.device),
            terminated=Categorical(2, shape=(*shape, 1), dtype=torch.bool, device=self.device),
            truncated=Categorical(2, shape=(*shape, 1), dtype=torch.bool, device=self.device),
            shape=shape,
            device=self.device,
        )

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        cell = self.params.start
        if tensordict is not None and "_reset" in tensordict.keys() and "observation" in tensordict.keys():
            reset = tensordict.get("_reset").reshape(self.batch_size)
            cell = torch.where(reset, cell, tensordict.get("observation"))
        false = torch.zeros((*self.batch_size, 1), dtype=torch.bool, device=self.device)
        return TensorDict(
            observation=cell.clone(),
            goal_id=torch.full(self.batch_size, -1, dtype=torch.int64, device=self.device),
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
        terminated = (goal_id >= 0).unsqueeze(-1)
        return TensorDict(
            observation=next_cell,
            goal_id=goal_id,
            reward=terminated.to(torch.float32) * GOAL_REWARD,
            done=terminated,
            terminated=terminated.clone(),
            truncated=torch.zeros_like(terminated),
            batch_size=self.batch_size,
            device=self.device,
        )

    def _set_seed(self, seed: int | None) -> None:
        # The dynamics are deterministic; seeding fixes rand_action's draws.
        if seed is not None:
            torch.manual_seed(seed)


def make_grid_env(
    tasks: Task | Sequence[Task],
    batch_size: int,
    max_steps: int | None = None,
    task_id: torch.Tensor | Sequence[int] | None = None,
    device: torch.device | str = "cpu",
    validate_actions: bool = True,
) -> EnvBase:
    """A :class:`GridWorldEnv`, with a ``StepCounter(max_steps)`` when a limit is given.

    The counter writes ``"step_count"`` (steps taken in the episode) and
    truncates each element's episode after ``max_steps`` steps.
    """
    env = GridWorldEnv(tasks, batch_size, task_id=task_id, device=device, validate_actions=validate_actions)
    if max_steps is None:
        return env
    if max_steps < 1:
        raise ValueError(f"max_steps: expected an integer >= 1 or None, got {max_steps}")
    return TransformedEnv(env, StepCounter(max_steps=max_steps))
