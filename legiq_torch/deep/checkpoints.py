"""What TorchRL's ``DQNTrainer`` leaves out of its ``state_dict()``, as trainer hooks, so that one trainer
file resumes a run bitwise.

A ``torchrl.trainers.Trainer`` saves its counters, the loss module (online and target networks), the
optimiser, the collector's ``state_dict()`` and every module registered with ``register_module``.
Left out, and so lost by a resumed trainer:

* the episodes in progress (the collector's carrier): the collector of
  :func:`~legiq_torch.deep.torchrl_trainer.make_trainer` is a
  :class:`~legiq_torch.agents.checkpoints.ResumableCollector`, whose ``state_dict()`` holds them;
* the replay buffer: registered as ``replay_buffer`` (TorchRL's own ``state_dict``: storage, write
  cursor, sampler);
* the random stream that the replay sampler and ``EGreedyModule`` draw from (torch's global
  generator): :class:`TrainerRandomStream`, the trainer's own stream;
* the frames by which ``DQNTrainer`` has annealed its greedy module (its ``_greedy_last_frames``):
  :class:`GreedyAnnealingFrames`.

:func:`register_checkpoint_hooks` registers the last three. Every piece is plain tensors, dicts,
lists and numbers, so TorchRL's ``load_from_file`` reads the trainer file with its default
``weights_only=True``.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator

import torch
from torchrl.trainers import Trainer, TrainerHookBase


class TrainerRandomStream(TrainerHookBase):
    """The trainer's own torch random stream, seeded by ``seed``: torch's global generator holds it while
    ``train()`` runs (swapped in at the trainer's ``setup``, out at its ``shutdown``) and inside
    :meth:`owned`, and the caller's state again after. So a training's draws (replay samples,
    epsilon-greedy) do not depend on what ran before it in the process, and its ``state_dict()``
    (``{"torch": [5056] uint8}``) is the stream's position, read live inside ``train()``. A ``train()``
    that raises skips the trainer's shutdown ops, and leaves torch's generator on the trainer's stream."""

    def __init__(self, seed: int) -> None:
        self.state = torch.Generator().manual_seed(seed).get_state()
        self._outside: torch.Tensor | None = None  # the caller's state while the stream is swapped in

    def enter(self) -> None:
        self._outside = torch.get_rng_state()
        torch.set_rng_state(self.state)

    def exit(self) -> None:
        self.state = torch.get_rng_state()
        torch.set_rng_state(self._outside)
        self._outside = None

    @contextmanager
    def owned(self) -> Iterator[None]:
        """Torch's global generator holds the trainer's stream inside."""
        self.enter()
        try:
            yield
        finally:
            self.exit()

    def state_dict(self) -> dict:
        return {"torch": torch.get_rng_state() if self._outside is not None else self.state.clone()}

    def load_state_dict(self, state_dict: dict) -> None:
        if self._outside is not None:
            torch.set_rng_state(state_dict["torch"])
        else:
            self.state = state_dict["torch"].clone()

    def register(self, trainer: Trainer, name: str = "random_stream") -> None:
        trainer.register_op("setup", self.enter)
        trainer.register_op("shutdown", self.exit)
        trainer.register_module(name, self)


class GreedyAnnealingFrames(TrainerHookBase):
    """The frames by which TorchRL's ``DQNTrainer`` has stepped its ``greedy_module``'s epsilon (its
    ``_greedy_last_frames``, not in its ``state_dict()``); a resumed trainer without it would step
    epsilon again by every frame collected before the checkpoint."""

    def __init__(self, trainer: Trainer) -> None:
        self.trainer = trainer

    def state_dict(self) -> dict:
        return {"greedy_last_frames": int(self.trainer._greedy_last_frames)}

    def load_state_dict(self, state_dict: dict) -> None:
        self.trainer._greedy_last_frames = int(state_dict["greedy_last_frames"])

    def register(self, trainer: Trainer, name: str = "greedy_annealing") -> None:
        trainer.register_module(name, self)


def register_checkpoint_hooks(trainer: Trainer, stream: TrainerRandomStream) -> None:
    """Registers with ``trainer`` (a ``DQNTrainer``) the pieces its ``state_dict()`` lacks: its replay
    buffer, ``stream`` and, with a ``greedy_module``, :class:`GreedyAnnealingFrames`."""
    if trainer.replay_buffer is not None:
        trainer.register_module("replay_buffer", trainer.replay_buffer)
    stream.register(trainer)
    if trainer.greedy_module is not None:
        GreedyAnnealingFrames(trainer).register(trainer)
