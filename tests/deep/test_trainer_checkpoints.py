"""TorchRL's ``DQNTrainer`` from ``make_trainer`` resumes bitwise from its own trainer file, which
``load_from_file`` reads with ``weights_only=True``; in one process or after a SIGKILL in another."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

from legiq_torch import paper_task
from legiq_torch.core.config import paper_config
from legiq_torch.deep.checkpoints import TrainerRandomStream
from legiq_torch.deep.torchrl_trainer import make_trainer
from legiq_torch.deep.settings import AGENTS, DQNConfig
from legiq_torch.deep.training import make_agent

ROOT = Path(__file__).resolve().parents[2]
DQN = DQNConfig(hidden=(16,), batch_size=16, anneal_frames=100)
FRAMES = 160  # 10 batches of 4 steps of 4 grids
STOP = 64  # frames before the interruption

pytestmark = pytest.mark.filterwarnings("ignore:DQNTrainer is an experimental:UserWarning",
                                        "ignore:The default Trainer checkpoint format:FutureWarning",
                                        "ignore:The legacy CKPT_BACKEND:DeprecationWarning")


def _trainer(agent: str, **options):
    built = make_agent(paper_task("classic", 3), paper_config("modified", 3, episodes=10), DQN, agent=agent,
                       seeds=(2,), envs=4)
    return make_trainer(built, DQN, total_frames=FRAMES, **options)


def _stop_at(trainer, frames: int) -> None:
    """Ends ``train()`` at ``frames`` (TorchRL's ``request_stop``: the trainer file is written, the collector shut down)."""
    trainer.register_op("post_steps", lambda: trainer.collected_frames >= frames and trainer.request_stop())


def _outcome(trainer) -> dict:
    """What a run ends with: records, tables, networks, optimiser, buffer, epsilon, counters."""
    state, buffer = trainer.state_dict(), trainer.replay_buffer
    return {"records": trainer.table_learning.records.to_dict(), "tabular": trainer.table_learning.agent.tabular.state_dict(),
            "loss": state["loss_module"], "optimizer": state["optimizer"]["state"],
            "buffer": buffer.storage[:len(buffer)].to_dict(), "writer": state["replay_buffer"]["_writer"],
            "policy": state["collector"]["policy_state_dict"], "frames": state["state"]["collected_frames"],
            "optim_steps": state["state"]["_optim_count"]}


def _assert_same(got, want, where="run"):
    if isinstance(want, dict):
        assert set(got) == set(want), where
        for key in want:
            _assert_same(got[key], want[key], f"{where}/{key}")
    elif isinstance(want, torch.Tensor):  # legibility of goals not yet known is nan
        torch.testing.assert_close(got, want, rtol=0, atol=0, equal_nan=True, msg=where)
    else:
        assert got == want, where


@pytest.mark.parametrize("agent", ["dqn", "legible_dqn"])
def test_a_trainer_resumed_from_its_file_ends_bitwise_as_the_uninterrupted_one(agent, tmp_path):
    whole = _trainer(agent)
    whole.train()
    path = tmp_path / "trainer.pt"
    first = _trainer(agent, save_trainer_file=path)
    _stop_at(first, STOP)
    first.train()
    torch.manual_seed(99)  # what ran before in the process does not matter: the trainer owns its stream
    resumed = _trainer(agent)
    resumed.load_from_file(path)  # TorchRL's default: torch.load(weights_only=True)
    assert resumed.collected_frames == STOP
    resumed.train()
    _assert_same(_outcome(resumed), _outcome(whole))


@pytest.mark.parametrize("agent", AGENTS)
def test_the_trainer_file_loads_with_weights_only(agent, tmp_path):
    # Loading never runs code: every agent's trainer file holds tensors, dicts, lists and numbers only.
    trainer = _trainer(agent, save_trainer_file=tmp_path / "trainer.pt")
    _stop_at(trainer, STOP)
    trainer.train()
    saved = torch.load(tmp_path / "trainer.pt", weights_only=True)
    assert {"collector", "loss_module", "optimizer", "table_learning", "replay_buffer", "random_stream"} <= set(saved)
    assert saved["collector"]["frames"] == STOP and "carry" in saved["collector"]


def test_the_trainer_state_dict_after_train_is_its_final_state():
    trainer = _trainer("dqn")
    trainer.train()  # shuts its collector down
    state = trainer.state_dict()
    assert state["collector"]["frames"] == state["state"]["collected_frames"] == FRAMES
    assert state["greedy_annealing"]["greedy_last_frames"] == FRAMES


def test_the_trainer_stream_is_swapped_in_only_while_it_trains():
    torch.manual_seed(5)
    outside = torch.get_rng_state()
    stream = TrainerRandomStream(7)
    with stream.owned():
        inside = torch.rand(3)
        live = stream.state_dict()["torch"]
    assert torch.equal(torch.get_rng_state(), outside)
    assert torch.equal(inside, torch.rand(3, generator=torch.Generator().manual_seed(7)))
    assert torch.equal(stream.state_dict()["torch"], live)


_SCRIPT = """
import os, signal, sys, warnings
import torch
sys.path[:0] = [{root!r}, {tests!r}]
warnings.simplefilter("ignore")
from test_trainer_checkpoints import STOP, _outcome, _trainer
agent, path, out = sys.argv[1], sys.argv[2], sys.argv[3]
if out == "kill":  # write the trainer file every 3 batches, and die without warning after the first
    trainer = _trainer(agent, save_trainer_file=path, save_trainer_interval=STOP - 1)
    trainer.register_op("batch_process", lambda batch: os.path.exists(path) and os.kill(os.getpid(), signal.SIGKILL))
    trainer.train()
else:
    trainer = _trainer(agent)
    trainer.load_from_file(path)
    trainer.train()
    torch.save(_outcome(trainer), out)
"""


@pytest.mark.slow
@pytest.mark.parametrize("agent", ["dqn", "legible_dqn"])
def test_a_trainer_killed_mid_run_resumes_in_a_new_process_bitwise(agent, tmp_path):
    script, path, out = tmp_path / "train.py", tmp_path / "trainer.pt", tmp_path / "outcome.pt"
    script.write_text(textwrap.dedent(_SCRIPT).format(root=str(ROOT), tests=str(Path(__file__).parent)))
    run = [sys.executable, str(script), agent, str(path)]
    killed = subprocess.run([*run, "kill"], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert killed.returncode == -9, killed.stderr[-2000:]  # SIGKILL: no shutdown hook, no clean exit
    assert torch.load(path, weights_only=True)["state"]["collected_frames"] == STOP
    resumed = subprocess.run([*run, str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    whole = _trainer(agent)
    whole.train()
    _assert_same(torch.load(out, weights_only=True), _outcome(whole))
