"""One checkpoint of a tabular TorchRL run (agent, episodes in progress, collector position) resumes it bitwise
and loads with ``torch.load(weights_only=True)``."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import SerialEnv, TransformedEnv

from legiq_torch import GridWorldEnv, LegibleAgent, paper_config, paper_task
from legiq_torch.agents.checkpoints import (ResumableCollector, collector_state, load_collector_state, resume_run,
                                         save_run)

TASK = paper_task("classic", 3)
STEPS = 7  # steps of every grid per batch: episodes run across batches
BATCHES = 6


def _build(collector_class=Collector, workers=0):
    """A fresh agent and collector, built the same way each time (``workers``: a ``SerialEnv`` of 2 x 3 grids)."""
    if workers:
        base = SerialEnv(workers, lambda: GridWorldEnv(TASK, batch_size=3, max_steps=25))
    else:
        base = GridWorldEnv(TASK, batch_size=4, max_steps=25)
    agent = LegibleAgent.from_env(base, paper_config("modified", 3), seed=3)
    env = TransformedEnv(base, agent.env_transforms())
    frames = agent.runs * STEPS
    return agent, collector_class(env, agent.policy(), frames_per_batch=frames, total_frames=frames * BATCHES)


def _learn(agent, batches) -> list[TensorDict]:
    out = []
    for batch in batches:
        agent.update(batch)
        out.append(batch.clone())
    return out


def _assert_same_run(batches, agent, expected_batches, expected_agent):
    assert len(batches) == len(expected_batches)
    for got, want in zip(batches, expected_batches):
        assert set(got.keys(True, True)) == set(want.keys(True, True))
        for key in want.keys(True, True):  # legibility of goals not yet known is nan
            torch.testing.assert_close(got[key], want[key], rtol=0, atol=0, equal_nan=True)
    for key, value in expected_agent.state_dict().items():
        assert torch.equal(agent.state_dict()[key], value), key


def _uninterrupted(**build):
    agent, collector = _build(**build)
    batches = _learn(agent, collector)
    return agent, batches


def _assert_plain(value):
    """Only what ``weights_only`` loading allows and a checkpoint needs: tensors, dicts, lists, numbers, strings."""
    if isinstance(value, dict):
        for key, item in value.items():
            assert isinstance(key, str), key
            _assert_plain(item)
    elif isinstance(value, list):
        for item in value:
            _assert_plain(item)
    else:
        assert value is None or isinstance(value, (torch.Tensor, int, float, str, bool)), type(value)


@pytest.mark.parametrize("workers", [0, 2])
def test_a_collector_run_resumed_from_save_run_is_bitwise_the_uninterrupted_one(workers, tmp_path):
    expected_agent, expected = _uninterrupted(workers=workers)
    agent, collector = _build(workers=workers)
    first = _learn(agent, (b for _, b in zip(range(2), collector)))  # two batches, then stopped mid-episode
    assert bool((collector._carrier["step_count"] > 0).any())
    save_run(tmp_path / "run.pt", agent, collector)
    collector.shutdown()

    agent, collector = _build(workers=workers)  # a fresh agent and collector, as in a new process
    carry = resume_run(tmp_path / "run.pt", agent, collector)
    assert carry is collector._carrier
    _assert_same_run(first + _learn(agent, collector), agent, expected, expected_agent)


def test_the_run_checkpoint_loads_with_weights_only_and_holds_plain_values(tmp_path):
    agent, collector = _build()
    _learn(agent, (b for _, b in zip(range(1), collector)))
    save_run(tmp_path / "run.pt", agent, collector)
    saved = torch.load(tmp_path / "run.pt", weights_only=True)
    _assert_plain(saved)
    assert saved["collector"]["frames"] == agent.runs * STEPS
    assert torch.equal(saved["collector"]["carry"]["step_count"], collector._carrier["step_count"])


def test_a_resumable_collectors_own_state_dict_keeps_the_episodes_in_progress(tmp_path):
    # TorchRL's Collector.state_dict() has no carrier: a collector resumed from it starts new episodes.
    expected_agent, expected = _uninterrupted()
    agent, collector = _build(ResumableCollector)
    first = _learn(agent, (b for _, b in zip(range(3), collector)))
    torch.save({"agent": agent.state_dict(), "collector": collector.state_dict()}, tmp_path / "run.pt")

    agent, collector = _build(ResumableCollector)
    saved = torch.load(tmp_path / "run.pt", weights_only=True)
    agent.load_state_dict(saved["agent"])
    collector.load_state_dict(saved["collector"])
    _assert_same_run(first + _learn(agent, collector), agent, expected, expected_agent)


def test_a_resumable_collectors_state_dict_is_readable_after_shutdown():
    agent, collector = _build(ResumableCollector)
    _learn(agent, collector)
    before = collector.state_dict()
    collector.shutdown()  # as TorchRL's trainers do at the end of train()
    after = collector.state_dict()
    assert after["frames"] == before["frames"] == agent.runs * STEPS * BATCHES
    assert torch.equal(after["carry"]["observation"], before["carry"]["observation"])


def test_a_rollout_resumed_from_its_carry_is_bitwise_the_uninterrupted_one(tmp_path):
    def build():
        env = GridWorldEnv(TASK, batch_size=4, max_steps=25)
        agent = LegibleAgent.from_env(env, paper_config("modified", 3), seed=1)
        return agent, env.append_transform(agent.env_transforms(online_update=True))

    agent, env = build()
    whole = env.rollout(40, agent.policy(), break_when_any_done=False)
    expected = agent.state_dict()
    agent, env = build()
    first = env.rollout(15, agent.policy(), break_when_any_done=False)
    save_run(tmp_path / "run.pt", agent, carry=env.step_mdp(first[:, -1]))
    agent, env = build()
    carry = resume_run(tmp_path / "run.pt", agent)
    rest = env.rollout(25, agent.policy(), tensordict=carry, auto_reset=False, break_when_any_done=False)
    assert torch.equal(torch.cat([first["action"], rest["action"]], dim=1), whole["action"])
    for key, value in expected.items():
        assert torch.equal(agent.state_dict()[key], value), key


def test_save_run_wants_a_collector_or_a_carry(tmp_path):
    agent, collector = _build()
    with pytest.raises(ValueError, match="save_run: expected a collector or a carry .*neither"):
        save_run(tmp_path / "run.pt", agent)
    with pytest.raises(ValueError, match="save_run: expected a collector or a carry .*both"):
        save_run(tmp_path / "run.pt", agent, collector, carry=collector._carrier)


def test_resume_run_rejects_a_checkpoint_that_does_not_fit(tmp_path):
    agent, collector = _build()
    save_run(tmp_path / "run.pt", agent, collector)
    with pytest.raises(ValueError, match="collector: the checkpoint .* has collector, got none"):
        resume_run(tmp_path / "run.pt", agent)
    torch.save({"weights": torch.zeros(2)}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="expected a checkpoint written by save_run, got \\['weights'\\]"):
        resume_run(tmp_path / "other.pt", agent, collector)
    agent, collector = _build(workers=2)  # [2, 3] grids, the checkpoint's are [4]
    with pytest.raises(ValueError, match=r"agent: expected its q of the shape in .*run.pt, \[4, .*got \[6, "):
        resume_run(tmp_path / "run.pt", agent, collector)


def test_a_carry_of_another_batch_is_rejected_in_one_line():
    agent, collector = _build()
    state = collector_state(collector)
    other, other_collector = _build(workers=2)
    with pytest.raises(ValueError, match=r"carry: expected the batch size \[2, 3\], got \[4\]"):
        load_collector_state(other_collector, {**collector_state(other_collector), "carry": state["carry"]})


def test_a_shut_down_collector_has_no_episodes_in_progress_to_save(tmp_path):
    agent, collector = _build()
    collector.shutdown()
    with pytest.raises(ValueError, match="collector: expected a running collector.*use ResumableCollector"):
        save_run(tmp_path / "run.pt", agent, collector)
    with pytest.raises(TypeError, match="collector: expected a torchrl.collectors.Collector, got list"):
        collector_state([])
