"""The agents as TorchRL users drive them: built from envs (batched ones too), acting without
learning, exploration types, state dicts, checkpoints and devices."""

from __future__ import annotations

import io

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import ExplorationType, check_env_specs, set_exploration_type

from support_agents import ALGORITHMS, TABLES, agent_env, assert_same_tables, config, make_base_env, small_learner
from legiq_torch import (GridWorldEnv, LegibleAgent, OnlineUpdate, OriginalAgent, TabularAgent, make_learner,
                         paper_config, paper_task)
from legiq_torch.agents.tabular_agent import _OPTION_FIELDS
from legiq_torch.core.options import SHAPING_OPTIONS
from legiq_torch.core.scores import ShapingOptions

def test_from_env_rejects_an_env_that_is_not_a_grid_and_a_config_of_the_other_algorithm():
    from torchrl.envs import PendulumEnv

    with pytest.raises(ValueError, match="env: expected a GridWorldEnv"):
        LegibleAgent.from_env(PendulumEnv(), config("modified"))
    env = GridWorldEnv(paper_task("classic", 3), 2)
    with pytest.raises(ValueError, match="algorithm: LegibleAgent runs 'modified'"):
        LegibleAgent.from_env(env, config("original"))
    assert type(TabularAgent.from_env(env, config("original"))) is OriginalAgent


def test_the_agent_holds_the_registrys_shaping_options_from_its_config_or_per_run():
    assert _OPTION_FIELDS == SHAPING_OPTIONS
    env = GridWorldEnv(paper_task("classic", 3), 2)
    agent = LegibleAgent.from_env(env, config("modified", legibility_weight=0.5, q_temperature=2.0))
    assert agent.options == ShapingOptions(legibility_weight=0.5, q_temperature=2.0)
    shaping = ShapingOptions.per_run([ShapingOptions(), ShapingOptions(min_goals=1)])
    mixed = LegibleAgent.from_env(env, config("modified"), shaping=shaping)
    assert mixed.option_min_goals.tolist() == [2, 1] and mixed.options.legibility_score == "paper"
    assert not any(name.startswith("option_") for name in mixed.state_dict())  # configuration, not learned


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_rollout_of_the_policy_alone_changes_no_table(algorithm):
    env, agent = agent_env(algorithm)
    before = {k: v.clone() for k, v in agent.state_dict().items() if k != "decision_step"}
    env.rollout(60, agent.policy(), break_when_any_done=False)
    for key, value in before.items():
        assert torch.equal(agent.state_dict()[key], value), key
    assert int(agent.decision_step) == 60  # the decision streams moved on, one step per call


def test_check_env_specs_passes_with_the_agents_transforms_and_changes_no_table():
    env, agent = agent_env("modified")
    check_env_specs(env, seed=0)
    assert not agent.known.any() and (agent.feedback < 0).all() and int(agent.decision_step) == 0


@pytest.mark.parametrize("mode", [ExplorationType.DETERMINISTIC, ExplorationType.MODE])
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_an_evaluation_rollout_explores_on_no_step_and_leaves_every_table_unchanged(algorithm, mode):
    learner = small_learner(algorithm, runs=6, episodes=30)
    learner.run(record=False, tally=True, progress=False)  # trained tables, both goals known (the tally tracks them)
    agent = learner.agent
    before = {k: v.clone() for k, v in agent.state_dict().items()}
    env = learner.make_env(online_update=False)
    policy = agent.policy()
    policy.eval()
    with set_exploration_type(mode), torch.no_grad():
        rollout = env.rollout(80, policy, break_when_any_done=False)
    assert not rollout["explore"].any()
    for key, value in before.items():
        assert torch.equal(agent.state_dict()[key], value), key  # decision_step included: nothing was drawn
    # Deterministic: ties to the lowest action, the same rollout again.
    with set_exploration_type(mode), torch.no_grad():
        again = env.rollout(80, policy, break_when_any_done=False)
    assert torch.equal(again["action"], rollout["action"])
    if algorithm == "original":  # its trained greedy policy reaches goals (the shaped one may circle:
        assert rollout["next", "terminated"].any()  # an untried move scores the prior, above any known one)


def test_random_exploration_type_follows_the_epsilon_schedule():
    env, agent = agent_env("modified", runs=64, episodes=50)
    with set_exploration_type(ExplorationType.RANDOM):
        rollout = env.rollout(40, agent.policy(), break_when_any_done=False)
    # Episode 0 explores with epsilon 0.7: about 70% of 2560 steps (binomial sd ~ 0.9%).
    assert 0.65 < rollout["explore"].float().mean().item() < 0.75


@pytest.mark.slow
def test_serial_env_of_grid_envs_gives_an_agent_of_workers_times_batch_runs():
    env = SerialEnv(2, make_base_env)
    agent = TabularAgent.from_env(env, config("modified", episodes=40), seed=1)
    assert agent.batch_shape == (2, 3) and agent.q.shape[:2] == (6, 2)
    env = TransformedEnv(env, agent.env_transforms(online_update=True))
    rollout = env.rollout(300, agent.policy(), break_when_any_done=False)
    assert rollout.batch_size == (2, 3, 300)
    assert agent.known.all()  # every run reached both goals
    env.close()


@pytest.mark.slow
def test_parallel_env_with_a_collector_learns_and_reaches_both_goals():
    env = ParallelEnv(2, make_base_env)
    agent = TabularAgent.from_env(env, config("modified", episodes=40), seed=3)
    env = TransformedEnv(env, agent.env_transforms())
    collector = Collector(env, agent.policy(), frames_per_batch=6 * 50, total_frames=6 * 600,
                          auto_register_policy_transforms=False)
    try:
        for batch in collector:
            assert batch.batch_size == (2, 3, 50)
            agent.update(batch)
    finally:
        collector.shutdown()
    assert agent.known.all() and (agent.episode == 40).all()  # every run completed its 40 episodes
    assert agent.q.amax().item() > 0  # Q learned from the goals' rewards


@pytest.mark.slow
def test_parallel_env_workers_step_from_the_cell_the_policy_saw_as_a_serial_env_does():
    # The grid env is stateless: its cell and step count are declared as state, so a
    # ParallelEnv sends them to its workers with each step. (Without that, a worker
    # stepped its elements from the start cell after another element's partial reset.)
    rollouts = []
    for kind in (SerialEnv, ParallelEnv):
        env = kind(2, make_base_env)
        agent = TabularAgent.from_env(env, config("modified", episodes=40), seed=3)
        env = TransformedEnv(env, agent.env_transforms(online_update=True))
        rollouts.append(env.rollout(100, agent.policy(), break_when_any_done=False))
        env.close()
    serial, parallel = rollouts
    assert serial["next", "done"].sum() > 10  # partial resets happened
    for key in ("observation", "action", "step_count", "target_goal", "episode_visits"):
        assert torch.equal(serial[key], parallel[key]), key


def test_policy_state_dict_holds_the_agents_tables_once():
    env, agent = agent_env("modified")
    keys = set(agent.policy().state_dict())
    assert keys == {f"agent.{k}" for k in ("q", "feedback", "distances", "known", "episode", "clock",
                                            "decision_step", "model_tracked", "run_ids", "task_signature")}


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_torchrl_checkpoint_resumes_bitwise(algorithm):
    # Learn online through 60 rollout steps, save the agent and the last tensordict (the
    # episode context lives there), restore into fresh objects, continue 90 steps: the same
    # tables and actions as 150 uninterrupted steps.
    def fresh():
        return agent_env(algorithm, runs=3, seed=6, episodes=40)

    env, agent = fresh()
    env = env.append_transform(OnlineUpdate(agent))
    whole = env.rollout(150, agent.policy(), break_when_any_done=False)
    env, agent = fresh()
    env = env.append_transform(OnlineUpdate(agent))
    part = env.rollout(60, agent.policy(), break_when_any_done=False, return_contiguous=True)
    saved = io.BytesIO()
    torch.save({"agent": agent.state_dict(), "carry": env.step_mdp(part[:, -1]).to_dict()}, saved)
    saved.seek(0)
    checkpoint = torch.load(saved, weights_only=True)
    env, agent = fresh()
    env = env.append_transform(OnlineUpdate(agent))
    agent.load_state_dict(checkpoint["agent"])
    carry = TensorDict(checkpoint["carry"], batch_size=[3])
    rest = env.rollout(90, agent.policy(), break_when_any_done=False, tensordict=carry, auto_reset=False)
    assert torch.equal(torch.cat([part["action"], rest["action"]], 1), whole["action"])
    fresh_env, reference = fresh()
    reference.update(whole)
    assert_same_tables(agent, reference)


def test_policy_to_device_moves_the_agents_tables():
    env, agent = agent_env("modified")
    policy = agent.policy().to(torch.float64)  # a dtype move exercises the same path as a device move
    assert agent.q.dtype == torch.float64
    policy.to("cpu")
    assert agent.step_params().index.cell_rows.device.type == "cpu"


@pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA is not available on this machine")
def test_agent_on_cuda_learns_the_cpu_tables():
    cpu_env, cpu_agent = agent_env("modified", episodes=20)
    cpu_agent.update(cpu_env.rollout(100, cpu_agent.policy(), break_when_any_done=False))
    env, agent = agent_env("modified", episodes=20)
    env, agent = env.to("cuda"), agent.to("cuda")
    agent.update(env.rollout(100, agent.policy(), break_when_any_done=False))
    for name in TABLES:
        assert torch.equal(getattr(agent, name).cpu(), getattr(cpu_agent, name)), name


def _learner(task: str, runs: int = 2, **kwargs):
    return make_learner(paper_task(task, 3), paper_config("modified", 3), runs=runs, seed=0, **kwargs)


def test_a_state_of_other_tasks_is_refused_by_the_agent_and_the_learner():
    # behind 3 and classic 3 have the same shapes (9 cells, 2 goals); before, the load was accepted.
    behind, classic = _learner("behind"), _learner("classic")
    for load in (lambda: classic.agent.load_state_dict(behind.agent.state_dict()),
                 lambda: classic.load_state_dict(behind.state_dict())):
        with pytest.raises(ValueError, match=r"^state_dict: the runs \[0, 1\] learned other tasks \(another start, "
                                             r"goals or walls\) than this agent's; load an agent of the same tasks$"):
            load()
    before = classic.agent.q.clone()
    classic.load_state_dict(_learner("classic").state_dict())  # the same tasks: accepted
    assert torch.equal(classic.agent.q, before)


def test_a_state_of_other_shapes_is_one_line():
    # Before: torch's RuntimeError, one line per mismatched buffer.
    with pytest.raises(ValueError, match=r"^state_dict: agent.q has the shape \[3, 2, 9, 4\], this agent's "
                                         r"\[2, 2, 9, 4\] \(an agent of another size"):
        _learner("classic").load_state_dict(_learner("classic", runs=3).state_dict())


def test_a_state_without_task_signatures_loads_unchecked():
    agent = LegibleAgent(config("modified"), 2, 9, 2)  # built by hand: no task to sign
    learner = _learner("classic")
    learner.agent.load_state_dict(agent.state_dict())
    agent.load_state_dict(learner.agent.state_dict())


def test_one_run_twice_is_refused_but_one_id_under_other_decays_or_options_is_not():
    # Before: run_ids=[5, 5] gave two identical runs. An experiment's batch holds each id once per configuration.
    with pytest.raises(ValueError, match=r"^run_ids: runs 0 and 1 are the same run \(run id 5, the same task, decay "
                                         r"and options: one random stream\); expected distinct run ids$"):
        _learner("classic", run_ids=[5, 5])
    _learner("classic", run_ids=[5, 5], decays=[0.05, 0.01])
    _learner("classic", run_ids=[5, 5],
             shaping=ShapingOptions.per_run([ShapingOptions(), ShapingOptions(normalize=True)], "cpu"))
    make_learner([paper_task("classic", 3), paper_task("behind", 3)], paper_config("modified", 3), runs=2,
                 run_ids=[5, 5])  # one id on two tasks: two runs
