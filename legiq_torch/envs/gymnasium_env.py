"""``GridGymEnv``: one grid task as a Gymnasium environment, and its ``legiq/`` ids.

The observation is the agent's cell, ``Discrete(S)``; the action ``Discrete(4)``
(``0`` up, ``1`` down, ``2`` left, ``3`` right). Entering a goal gives ``+10`` and
terminates; an episode that has taken the step limit without entering one is
truncated. The moves, rewards and episode ends are those of
:mod:`legiq_torch.core.grid` (the env calls its functions on a batch of one),
so this env, :class:`~legiq_torch.envs.grid_world.GridWorldEnv` and the
learners' fast loop share one rule. ``info["goal_id"]`` is the goal entered
(``-1`` for none).

Importing this module registers, for every layout file ``{name}_{size}.txt``
(:func:`~legiq_torch.core.layout_files.layout_names`), the id ``legiq/{name}-{size}-v0``
with the paper's step limit for that size, and ``legiq/grid-v0``, which takes the
task (a :class:`~legiq_torch.core.tasks.Task` or a layout name with ``size``) as a
keyword. ``gymnasium.make("legiq_torch.envs.gymnasium_env:legiq/classic-9-v0")``
imports it on the way. Gymnasium is optional: ``pip install 'legiq-torch[gymnasium]'``.

Examples:
    >>> import gymnasium
    >>> env = gymnasium.make("legiq/classic-3-v0")
    >>> env.reset(seed=0)
    (np.int64(1), {'goal_id': -1})
    >>> env.step(1)  # down
    (np.int64(4), 0.0, False, False, {'goal_id': -1})
    >>> _ = env.step(2)  # left
    >>> env.step(1)  # down, into goal 0
    (np.int64(6), 10.0, True, False, {'goal_id': 0})
"""

from __future__ import annotations

try:
    import gymnasium
except ModuleNotFoundError:
    raise ModuleNotFoundError(
        "gymnasium: not installed, and legiq_torch.envs.gymnasium_env needs it; "
        "pip install 'legiq-torch[gymnasium]'"
    ) from None
import numpy as np
import torch
from gymnasium import spaces

from legiq_torch.core.config import paper_config
from legiq_torch.core.grid import GridParams, episode_end, goal_reward, grid_step
from legiq_torch.core.layout_files import available_sizes, layout_names
from legiq_torch.core.tasks import NUM_ACTIONS, Task, layout_task

_ENTRY_POINT = f"{__name__}:GridGymEnv"


class GridGymEnv(gymnasium.Env):
    """One grid task as a ``gymnasium.Env`` (the module's note).

    Args:
        task: a :class:`~legiq_torch.core.tasks.Task`, or the name of a layout
            (``"classic"``, ``"ring4goals"``, ...) with ``size``.
        size: the grid side, with a layout name.
        max_steps: the step limit of an episode: ``"paper"`` (the default) the
            paper's for the grid's size (:func:`~legiq_torch.core.config.paper_config`),
            an integer ``>= 1``, or ``None`` for none.

    Examples:
        >>> from gymnasium.utils.env_checker import check_env
        >>> env = GridGymEnv("between", 5)
        >>> env.observation_space, env.action_space, env.max_steps
        (Discrete(25), Discrete(4), 50)
        >>> check_env(gymnasium.make("legiq/between-5-v0").unwrapped)  # made: with its spec
    """

    metadata = {"render_modes": []}

    def __init__(self, task: Task | str, size: int | None = None, max_steps: int | str | None = "paper"):
        if isinstance(task, str):
            if size is None:
                raise TypeError(f"size: a layout name ({task!r}) needs the grid's size, got none")
            task = layout_task(task, size)
        elif not isinstance(task, Task):
            raise TypeError(f"task: expected a Task or a layout name, got {type(task).__name__}")
        elif size is not None and size != task.size:
            raise ValueError(f"size: expected the task's size {task.size} or None, got {size!r}")
        if max_steps == "paper":
            max_steps = paper_config("original", task.size).max_steps  # one limit for both algorithms
        elif max_steps is not None and (
            isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1
        ):
            raise ValueError(f"max_steps: expected 'paper', an integer >= 1 or None, got {max_steps!r}")
        self.task, self.max_steps = task, max_steps
        self.params = GridParams.build(task, 1)
        self.observation_space = spaces.Discrete(task.num_states)
        self.action_space = spaces.Discrete(NUM_ACTIONS)
        self._cell: int | None = None
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.int64, dict]:
        """The start cell; ``seed`` seeds ``np_random`` (the dynamics draw nothing)."""
        super().reset(seed=seed)
        self._cell, self._steps = self.task.start, 0
        return np.int64(self._cell), {"goal_id": -1}

    def step(self, action) -> tuple[np.int64, float, bool, bool, dict]:
        """One move: ``(observation, reward, terminated, truncated, info)``."""
        if self._cell is None:
            raise RuntimeError("step: the episode has not begun; call reset() first")
        if not self.action_space.contains(action):
            raise ValueError(
                f"action: expected an integer in 0..{NUM_ACTIONS - 1} (up, down, left, right), got {action!r}"
            )
        self._steps += 1
        cell = torch.tensor([self._cell])
        next_cell, goal_id = grid_step(self.params, cell, torch.tensor([int(action)]))
        terminated, truncated = episode_end(goal_id, torch.tensor([self._steps]), self.max_steps)
        self._cell = int(next_cell)
        reward = float(goal_reward(goal_id))
        return np.int64(self._cell), reward, bool(terminated), bool(truncated), {"goal_id": int(goal_id)}


def env_id(name: str, size: int) -> str:
    """The registered id of layout ``name`` at ``size``: ``legiq/{name}-{size}-v0``."""
    return f"legiq/{name}-{size}-v0"


def register_envs() -> list[str]:
    """Registers ``legiq/{name}-{size}-v0`` for every layout file and ``legiq/grid-v0``
    (once each; importing the module calls it) and returns the ids."""
    ids = {env_id(name, size): dict(task=name, size=size) for name in layout_names() for size in available_sizes(name)}
    ids["legiq/grid-v0"] = {}
    for name, kwargs in ids.items():
        if name not in gymnasium.registry:
            gymnasium.register(name, entry_point=_ENTRY_POINT, kwargs=kwargs)
    return sorted(ids)


register_envs()
