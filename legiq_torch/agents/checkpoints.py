"""One checkpoint of a tabular TorchRL run that resumes bitwise: the agent, the episodes in progress and the
collector's position, loadable with ``torch.load(weights_only=True)``.

TorchRL's ``Collector.state_dict()`` holds the policy's and the env transforms' state dicts, the frames
collected so far and the trajectory ids, but not its *carrier*: the tensordict of the episodes in
progress (every grid's cell and step count, each episode's target goal, known goals and path). A
collector resumed from it alone starts its grids on new episodes, and the run leaves the
uninterrupted one. :func:`collector_state` adds the carrier; :func:`save_run` and :func:`resume_run`
write and read a whole run (the agent's ``state_dict`` too), from a collector or from the carry of an
``env.rollout`` loop. :class:`ResumableCollector` is a ``Collector`` whose own ``state_dict`` is
:func:`collector_state`, and stays readable after ``shutdown()`` (which TorchRL's trainers call at the
end of ``train()``).

Every TensorDict is stored as a plain dict (``.to_dict()``), so the file holds tensors, dicts, lists,
numbers and strings only, and ``torch.load`` reads it with ``weights_only=True``.

Examples:
    >>> import tempfile
    >>> from torchrl.collectors import Collector
    >>> from legiq_torch import GridWorldEnv, LegibleAgent, paper_config, paper_task
    >>> def build():
    ...     env = GridWorldEnv(paper_task("classic", 3), batch_size=2, max_steps=25)
    ...     agent = LegibleAgent.from_env(env, paper_config("modified", 3), seed=0)
    ...     env = env.append_transform(agent.env_transforms())
    ...     return agent, Collector(env, agent.policy(), frames_per_batch=2 * 7, total_frames=2 * 7 * 4)
    >>> agent, collector = build()
    >>> batch = next(iter(collector)); agent.update(batch)
    >>> path = tempfile.mktemp(suffix=".pt")
    >>> save_run(path, agent, collector)
    >>> agent, collector = build()  # a fresh process would build the same way
    >>> resume_run(path, agent, collector)["step_count"].shape
    torch.Size([2, 1])
    >>> sum(batch.numel() for batch in collector)  # the three batches left
    42
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.collectors import Collector

from legiq_torch.agents.tabular_agent import TabularAgent


def plain_state(value):
    """``value`` with every TensorDict turned into a dict (``.to_dict()``) and every mapping into a dict,
    recursively; lists and tuples keep their items' order. What ``torch.load(weights_only=True)`` reads back."""
    if isinstance(value, TensorDictBase):
        return plain_state(value.to_dict())
    if isinstance(value, Mapping):
        return {key: plain_state(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain_state(item) for item in value]
    return value


def carry_tensordict(carry: Mapping, like: TensorDictBase) -> TensorDict:
    """The saved ``carry`` (a plain dict) as a TensorDict with the batch size and device of ``like`` (the
    carrier it replaces, ``[*batch]``); it must hold every key of ``like`` (a carrier after a batch also
    holds the policy's last outputs)."""
    restored = TensorDict(dict(carry)).auto_batch_size_(batch_dims=like.batch_dims)
    if restored.batch_size != like.batch_size:
        raise ValueError(f"carry: expected the batch size {list(like.batch_size)}, got {list(restored.batch_size)}")
    restored = restored.clone() if like.device is None else restored.clone().to(like.device)
    missing = set(like.keys(True, True)) - set(restored.keys(True, True))
    if missing:
        raise ValueError(f"carry: expected the keys of the collector's carrier, got none for {sorted(map(str, missing))}")
    return restored


def _check_collector(collector) -> None:
    if not isinstance(collector, Collector):
        raise TypeError(f"collector: expected a torchrl.collectors.Collector, got {type(collector).__name__}")
    if collector.closed:
        raise ValueError("collector: expected a running collector, got one shut down (its episodes in progress "
                         "are gone): save before shutdown(), or use ResumableCollector")


def collector_state(collector: Collector) -> dict:
    """TorchRL's ``collector.state_dict()`` (policy and env transforms, ``frames``, ``iter``, trajectory
    ids) plus ``"carry"``, its carrier ``[*batch]``: the episodes in progress, as plain dicts."""
    _check_collector(collector)
    state = plain_state(Collector.state_dict(collector))
    state["carry"] = plain_state(collector._carrier)  # TorchRL keeps it private and saves it nowhere
    return state


def load_collector_state(collector: Collector, state: Mapping) -> None:
    """Loads a :func:`collector_state` into ``collector`` (built as the saved one was): it then yields the
    batches the saved collector would have yielded next."""
    _check_collector(collector)
    if "carry" not in state:
        raise ValueError(f"state: expected a collector_state with a 'carry', got the keys {sorted(state)}")
    Collector.load_state_dict(collector, {key: value for key, value in state.items() if key != "carry"})
    collector._carrier = carry_tensordict(state["carry"], like=collector._carrier)
    if "traj_pool" in state:  # TorchRL's load drew new trajectory ids for a new carrier: the saved ones continue
        collector._traj_pool.load_state_dict(state["traj_pool"])


class ResumableCollector(Collector):
    """A TorchRL ``Collector`` whose ``state_dict()`` is :func:`collector_state` (the episodes in progress
    included, plain dicts only) and ``load_state_dict()`` :func:`load_collector_state`. After
    ``shutdown()`` its ``state_dict()`` is the state it had when shut down, so a trainer's
    ``state_dict()`` after ``train()`` works."""

    _final_state: dict | None = None

    def state_dict(self) -> dict:
        return self._final_state if self.closed and self._final_state is not None else collector_state(self)

    def load_state_dict(self, state_dict: Mapping, **kwargs) -> None:
        load_collector_state(self, state_dict)

    def shutdown(self, *args, **kwargs) -> None:
        if not self.closed:
            self._final_state = collector_state(self)
        super().shutdown(*args, **kwargs)


def save_run(path: str | os.PathLike, agent: TabularAgent, collector: Collector | None = None,
             carry: TensorDictBase | None = None) -> None:
    """Writes one checkpoint of a tabular TorchRL run to ``path``: ``agent.state_dict()`` (its tables and
    the position of its decision streams) and either ``collector``'s :func:`collector_state` or the
    ``carry`` ``[*batch]`` of an ``env.rollout`` loop (``env.step_mdp(rollout[..., -1])``)."""
    if (collector is None) == (carry is None):
        raise ValueError("save_run: expected a collector or a carry (one of them), got "
                         f"{'both' if collector is not None else 'neither'}")
    state = {"agent": plain_state(agent.state_dict())}
    if collector is not None:
        state["collector"] = collector_state(collector)
    else:
        state["carry"], state["carry_batch_size"] = plain_state(carry), list(carry.batch_size)
    torch.save(state, path)


def resume_run(path: str | os.PathLike, agent: TabularAgent, collector: Collector | None = None) -> TensorDict:
    """Loads :func:`save_run`'s checkpoint at ``path`` into ``agent`` (and ``collector``, built as the
    saved one was, when the checkpoint has one) and returns the carry ``[*batch]``: the collector's
    carrier, or the tensordict to continue an ``env.rollout(..., tensordict=carry, auto_reset=False)`` from."""
    state = torch.load(path, weights_only=True)
    if not isinstance(state, dict) or "agent" not in state:
        raise ValueError(f"{path}: expected a checkpoint written by save_run, got "
                         f"{sorted(state) if isinstance(state, dict) else type(state).__name__}")
    if ("collector" in state) != (collector is not None):
        raise ValueError(f"collector: the checkpoint {path} {'has' if 'collector' in state else 'has no'} "
                         f"collector, got {'none' if collector is None else 'one'}")
    for key, value in agent.state_dict().items():
        saved = state["agent"].get(key)
        if not isinstance(saved, torch.Tensor) or saved.shape != value.shape:
            wanted = list(saved.shape) if isinstance(saved, torch.Tensor) else "none"
            raise ValueError(f"agent: expected its {key} of the shape in {path}, {wanted}, got {list(value.shape)}")
    agent.load_state_dict(state["agent"])
    if collector is not None:
        load_collector_state(collector, state["collector"])
        return collector._carrier  # the episodes in progress, as the collector continues them
    return TensorDict(state["carry"], batch_size=state["carry_batch_size"], device=agent.q.device).clone()
