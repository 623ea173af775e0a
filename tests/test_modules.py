"""The TorchRL side: the agents' policy modules, env transforms and update,
driven the ways TorchRL users drive them (rollouts with resets, evaluation
modes, batched envs, collectors, checkpoints, devices), bitwise equal to the
fast loop, and a neural Q-network in place of the table."""

from __future__ import annotations

import io
import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs import ParallelEnv, SerialEnv, TransformedEnv
from torchrl.envs.utils import ExplorationType, check_env_specs, set_exploration_type

from legiq_torch import GridWorldEnv, LegibleAgent, OriginalAgent, TabularAgent, TabularUpdate, paper_task
from legiq_torch.agent_state import AgentState, BatchIndex
from legiq_torch.config import paper_config
from legiq_torch.learners import make_learner
from legiq_torch.modules import (
    EpisodeContextModule,
    ExploreOrExploit,
    GreedyExploit,
    LeastLegibleExplorer,
    LegibilityFeatures,
    LegibilityShaper,
    QTable,
    UniformExplorer,
)
from legiq_torch.policy import LegibilityInputs, ShapingOptions, exploit_scores, explore_scores
from legiq_torch.step_rule import learn
from legiq_torch.transforms import CellFeatures, EpisodePath

F64 = torch.float64
ALGORITHMS = ["original", "modified"]
# What an agent learns (a finished run's `target` is tested in test_learners.py).
TABLES = ("q", "feedback", "distances", "known", "episode", "clock")


def _config(algorithm, size=3, episodes=12, **overrides):
    return paper_config(algorithm, size, episodes=episodes, dtype="float64", **overrides)


def _learner(algorithm, runs=4, seed=5, episodes=12, task=None, **overrides):
    return make_learner(task or paper_task("classic", 3), _config(algorithm, 3, episodes, **overrides), runs, seed=seed)


def _agent_env(algorithm, runs=4, size=3, seed=5, episodes=12, task=None):
    """A grid env with the agent's transforms, and the agent built from it."""
    task = task or paper_task("classic", size)
    env = GridWorldEnv(task, runs, max_steps=_config(algorithm, size).max_steps)
    agent = TabularAgent.from_env(env, _config(algorithm, size, episodes), seed=seed)
    return env.append_transform(agent.env_transforms()), agent


def _assert_same_tables(a, b):
    for name in TABLES:
        assert torch.equal(getattr(a, name), getattr(b, name)), name


# --------------------------------------------------------------------------- policy structure


def test_modified_policy_is_the_documented_sequence_of_modules():
    policy = _learner("modified").policy()
    assert isinstance(policy, TensorDictSequential)
    assert [type(m) for m in policy.module] == [
        EpisodeContextModule, QTable, LegibilityFeatures, LegibilityShaper, LeastLegibleExplorer, ExploreOrExploit
    ]
    assert policy.module[3].options == ShapingOptions()


def test_original_policy_is_greedy_with_uniform_exploration():
    policy = _learner("original").policy()
    assert [type(m) for m in policy.module] == [EpisodeContextModule, QTable, GreedyExploit, UniformExplorer,
                                                ExploreOrExploit]


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_every_module_runs_on_exactly_its_declared_in_keys_and_writes_its_out_keys(algorithm):
    # Feed each module only its in_keys (strict select: missing keys raise), as if alone.
    env, agent = _agent_env(algorithm)
    policy = agent.policy()
    td = env.reset()
    for module in policy.module:
        assert isinstance(module.in_keys, list) and module.in_keys, type(module).__name__
        assert isinstance(module.out_keys, list) and module.out_keys, type(module).__name__
        alone = td.select(*module.in_keys, strict=True).clone()
        out = module(alone)
        assert set(out.keys()) == set(module.in_keys) | set(module.out_keys), type(module).__name__
        td.update(out.select(*module.out_keys))
    agent.decision_step.zero_()  # the whole policy draws step 0's decisions again
    full = policy(env.reset())
    for key in ("action", "explore", "action_keys", "exploit_score", "explore_score", "target_goal"):
        assert torch.equal(full.get(key), td.get(key)), key
    assert td["action"].shape == (4,) and ((td["action"] >= 0) & (td["action"] < 4)).all()


def test_policy_composes_with_further_tensordict_modules():
    env, agent = _agent_env("modified")
    extra = TensorDictModule(lambda a: (a == 1), in_keys=["action"], out_keys=["moved_down"])
    composed = TensorDictSequential(agent.policy(), extra)
    assert "observation" in composed.in_keys and "moved_down" in composed.out_keys
    rollout = env.rollout(5, composed, break_when_any_done=False)
    assert torch.equal(rollout["moved_down"], rollout["action"] == 1)


def test_policy_on_an_env_without_the_agents_transforms_says_what_is_missing():
    env = GridWorldEnv(paper_task("classic", 3), 2, max_steps=25)
    agent = LegibleAgent.from_env(env, _config("modified"))
    with pytest.raises(KeyError, match="target_goal.*agent.env_transforms"):
        env.rollout(3, agent.policy())


def test_from_env_rejects_an_env_that_is_not_a_grid_and_a_config_of_the_other_algorithm():
    from torchrl.envs import PendulumEnv

    with pytest.raises(ValueError, match="env: expected a GridWorldEnv"):
        LegibleAgent.from_env(PendulumEnv(), _config("modified"))
    env = GridWorldEnv(paper_task("classic", 3), 2)
    with pytest.raises(ValueError, match="algorithm: LegibleAgent runs 'modified'"):
        LegibleAgent.from_env(env, _config("original"))
    assert type(TabularAgent.from_env(env, _config("original"))) is OriginalAgent


# --------------------------------------------------------------------------- single modules, hand values


def _shaper_td(known_goals, keys=(0, 1, 2, 3), dtype=F64):
    # Q = [1, -2, 0, 3]; log L known for actions 0 (L = 0.5) and 1 (L = e^-2 / 2) only.
    return TensorDict(
        action_value=torch.tensor([[1.0, -2.0, 0.0, 3.0]], dtype=dtype),
        log_legibility=torch.tensor([[math.log(0.5), -2 + math.log(0.5), 0.0, 0.0]], dtype=F64),
        legibility_known=torch.tensor([[True, True, False, False]]),
        known_goals=torch.tensor([known_goals]),
        action_keys=torch.tensor([keys]),
        explore=torch.tensor([False]),
        explore_score=torch.zeros(1, 4),
        batch_size=[1],
    )


def _shaped_action(options, td):
    """The shaper's exploit score, then the exploit choice (ties to the largest key)."""
    return ExploreOrExploit()(LegibilityShaper(options)(td))


def test_shaper_module_scores_both_goals_known_and_takes_the_prior_tie_by_keys():
    # Scores: a0 log(0.5 sigmoid(1)) = log 0.365529; a1 log(0.0677 * 0.1192); a2 = a3 = log 0.5 (prior).
    # Best: the tie a2/a3 -> larger key.
    td = _shaped_action(ShapingOptions(), _shaper_td([True, True], keys=(0, 1, 2, 3)))
    want = torch.tensor([[math.log(0.5 / (1 + math.exp(-1))), -2 + math.log(0.5 / (1 + math.exp(2))),
                          math.log(0.5), math.log(0.5)]], dtype=F64)
    assert torch.allclose(td["exploit_score"], want, atol=1e-12)
    assert td["action"].tolist() == [3]
    td2 = _shaped_action(ShapingOptions(), _shaper_td([True, True], keys=(0, 1, 3, 2)))
    assert td2["action"].tolist() == [2]


def test_shaper_module_prior_times_q_prefers_the_high_q_unknown_action():
    # a2 = log(0.5 * 0.5) = log 0.25, a3 = log(0.5 * sigmoid(3)) = log 0.476213 > a0 = log 0.365529: action 3.
    td = _shaped_action(ShapingOptions(unknown_score="prior_times_q"), _shaper_td([True, True], keys=(3, 2, 1, 0)))
    assert td["exploit_score"][0, 3].exp().item() == pytest.approx(0.5 / (1 + math.exp(-3)), abs=1e-12)
    assert td["action"].tolist() == [3]


def test_shaper_module_with_one_known_goal_is_greedy_on_q():
    td = _shaped_action(ShapingOptions(), _shaper_td([True, False], keys=(3, 2, 1, 0)))
    assert td["exploit_score"].tolist() == [[1.0, -2.0, 0.0, 3.0]]
    assert td["action"].tolist() == [3]


def test_shaper_module_with_no_known_goal_is_uniform():
    for keys, want in [((3, 2, 1, 0), 0), ((0, 9, 1, 2), 1)]:
        td = _shaped_action(ShapingOptions(), _shaper_td([False, False], keys=keys))
        assert td["exploit_score"].tolist() == [[0.0] * 4]
        assert td["action"].tolist() == [want]


def test_shaper_module_works_in_the_dtype_of_a_float32_network():
    td = LegibilityShaper(ShapingOptions())(_shaper_td([True, True], dtype=torch.float32))
    assert td["exploit_score"].dtype == torch.float32
    assert td["exploit_score"][0, 0].exp().item() == pytest.approx(0.365529, abs=1e-6)


def test_least_legible_explorer_module_priorities():
    base = dict(
        log_legibility=torch.tensor([[-1.0, -3.0, -2.0, -0.5]] * 4, dtype=F64),
        action_keys=torch.tensor([[9, 0, 0, 0]] * 4),
        batch_size=[4],
    )
    td = TensorDict(
        feedback_known=torch.tensor([[True, True, False, True], [True] * 4, [True] * 4, [True] * 4]),
        legibility_known=torch.tensor([[True] * 4, [True, True, True, False], [True] * 4, [True] * 4]),
        target_goal=torch.tensor([0, 1, 0, -1]),
        **base,
    )
    out = LeastLegibleExplorer()(td)
    out.update(explore=torch.ones(4, dtype=torch.bool), exploit_score=torch.zeros(4, 4))
    # row 0: untried action 2; row 1: unknown distance 3; row 2: least legible 1 (log L = -3);
    # row 3: no target: uniform, the largest key 9 -> action 0.
    assert ExploreOrExploit()(out)["action"].tolist() == [2, 3, 1, 0]


def test_greedy_uniform_and_explore_or_exploit_modules():
    td = TensorDict(
        action_value=torch.tensor([[0.0, 2.0, 2.0, 1.0], [5.0, 0.0, 0.0, 0.0]]),
        action_keys=torch.tensor([[0, 1, 7, 9], [1, 2, 3, 4]]),
        explore=torch.tensor([False, True]),
        batch_size=[2],
    )
    td = UniformExplorer()(GreedyExploit()(td))
    assert torch.equal(td["exploit_score"], td["action_value"]) and not td["explore_score"].any()
    # row 0 exploits: tie of actions 1 and 2 -> key 7 -> 2; row 1 explores: all equal -> largest key -> 3.
    assert ExploreOrExploit()(td)["action"].tolist() == [2, 3]


# --------------------------------------------------------------------------- acting never learns


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_rollout_of_the_policy_alone_changes_no_table(algorithm):
    env, agent = _agent_env(algorithm)
    before = {k: v.clone() for k, v in agent.state_dict().items() if k != "decision_step"}
    env.rollout(60, agent.policy(), break_when_any_done=False)
    for key, value in before.items():
        assert torch.equal(agent.state_dict()[key], value), key
    assert int(agent.decision_step) == 60  # the decision streams moved on, one step per call


def test_check_env_specs_passes_with_the_agents_transforms_and_changes_no_table():
    env, agent = _agent_env("modified")
    check_env_specs(env, seed=0)
    assert not agent.known.any() and (agent.feedback < 0).all() and int(agent.decision_step) == 0


@pytest.mark.parametrize("mode", [ExplorationType.DETERMINISTIC, ExplorationType.MODE])
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_an_evaluation_rollout_explores_on_no_step_and_leaves_every_table_unchanged(algorithm, mode):
    learner = _learner(algorithm, runs=6, episodes=30)
    learner.run(record=False, progress=False)  # trained tables, both goals known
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
    env, agent = _agent_env("modified", runs=64, episodes=50)
    with set_exploration_type(ExplorationType.RANDOM):
        rollout = env.rollout(40, agent.policy(), break_when_any_done=False)
    # Episode 0 explores with epsilon 0.7: about 70% of 2560 steps (binomial sd ~ 0.9%).
    assert 0.65 < rollout["explore"].float().mean().item() < 0.75


def test_the_policy_on_a_plain_grid_env_draws_fresh_decisions_every_step():
    env, agent = _agent_env("original", runs=2)
    keys = env.rollout(10, agent.policy(), break_when_any_done=False)["action_keys"]  # [B, T, A]
    assert len({tuple(k) for k in keys[0].tolist()}) == 10


# --------------------------------------------------------------------------- learning from transitions


def _replay_into_state(task, cfg, rollouts, runs, seed):
    """The fast loop's state fed the rollouts' transitions through the step rule, with a
    fresh episode after each ``env.reset()`` (the fast loop's bookkeeping of the path)."""
    learner = make_learner(task, cfg, runs, seed=seed)
    agent = learner.agent
    params, tables = agent.step_params(), agent.tables()
    for rollout in rollouts:
        visits = torch.full((runs, task.num_states), -1)
        for t in range(rollout.batch_size[1]):
            td = rollout[:, t]
            cell, nxt = td["observation"], td["next"]
            visits.masked_fill_((td["step_count"].squeeze(-1) == 0)[:, None], -1)
            visits.scatter_(1, cell[:, None], td["step_count"])
            learn(params, tables, cell, td["action"], nxt["observation"], nxt["goal_id"], nxt["goal_reward"],
                  nxt["terminated"].squeeze(-1), nxt["done"].squeeze(-1),
                  (visits, nxt["step_count"].squeeze(-1), torch.zeros(runs, dtype=torch.int64)))
    return agent


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_two_rollouts_with_a_reset_between_learn_only_legal_moves_and_the_fast_loops_tables(algorithm):
    # The old TorchRL path kept the learner's own cell across env.reset(): F then recorded
    # impossible moves. Now the cell is the env's observation, so every F entry is a real move.
    task = paper_task("classic", 5)
    cfg = _config(algorithm, 5, episodes=50)
    env = GridWorldEnv(task, 3, max_steps=cfg.max_steps)
    agent = TabularAgent.from_env(env, cfg, seed=8)
    env = env.append_transform(agent.env_transforms())
    policy = agent.policy()
    first = env.rollout(7, policy, break_when_any_done=False)  # stops mid-episode
    agent.update(first)
    env.reset()
    second = env.rollout(120, policy, break_when_any_done=False)
    agent.update(second)
    assert (second["observation"][:, 0] == task.start).all()
    transitions = task.transitions()  # [S, A] the real next cells
    seen = agent.feedback >= 0
    assert seen.sum() > 20
    assert torch.equal(agent.feedback[seen], transitions.expand_as(agent.feedback)[seen])
    replayed = _replay_into_state(task, cfg, [first, second], 3, seed=8)
    _assert_same_tables(agent, replayed)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_online_rollout_learns_the_same_tables_and_actions_as_the_fast_loop(algorithm):
    fast = _learner(algorithm)
    result = fast.run(progress=False)
    rolled = _learner(algorithm)
    rollout = rolled.run_rollout()
    _assert_same_tables(fast.agent, rolled.agent)
    assert not (rolled.agent.episode < 12).any()
    records = result.records
    active = records["active"].T  # [B, K]
    k = result.steps
    assert rollout.batch_size[1] >= k
    assert torch.equal(rollout["action"][:, :k][active], records["action"].T[active].long())
    assert torch.equal(rollout["explore"][:, :k][active], records["explore"].T[active])
    assert torch.equal(rollout["observation"][:, :k][active], records["state"].T[active].long())
    assert torch.equal(rollout["target_goal"][:, :k][active], records["target_goal"].T[active].long())


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_collector_batches_then_update_learn_the_fast_loops_tables(algorithm):
    # One env step per collector batch, the update after each batch: the same online
    # learning as the fast loop, with acting and learning apart.
    fast = _learner(algorithm)
    fast.run(record=False, progress=False)
    learner = _learner(algorithm)
    agent = learner.agent
    collector = Collector(learner.make_env(online_update=False), agent.policy(), frames_per_batch=4,
                          total_frames=-1, auto_register_policy_transforms=False)
    batches = 0
    try:
        for batch in collector:
            batches += 1
            agent.update(batch)
            if not (agent.episode < 12).any():
                break
            assert batches < 5000, "the collector never finished the runs' episodes"
    finally:
        collector.shutdown()
    _assert_same_tables(fast.agent, agent)


def test_online_rollout_on_a_mixed_task_batch_matches_the_fast_loop():
    tasks = [paper_task(n, 3) for n in ("classic", "behind", "between")]
    cfg = _config("modified", episodes=8)
    fast = make_learner(tasks, cfg, 6, seed=2, task_id=[2, 0, 1, 1, 0, 2])
    fast.run(record=False, progress=False)
    rolled = make_learner(tasks, cfg, 6, seed=2, task_id=[2, 0, 1, 1, 0, 2])
    rolled.run_rollout()
    _assert_same_tables(fast.agent, rolled.agent)


def test_update_of_transitions_without_the_agents_transforms_says_what_is_missing():
    env = GridWorldEnv(paper_task("classic", 3), 2, max_steps=25)
    agent = OriginalAgent.from_env(env, _config("original"))
    with pytest.raises(KeyError, match="episode_visits"):
        agent.update(env.rollout(3))
    with pytest.raises(ValueError, match=r"transitions: expected batch shape \(2,\)"):
        TabularUpdate(agent)(env.rollout(3).reshape(-1))


# --------------------------------------------------------------------------- batched envs and collectors


def _make_base_env():
    return GridWorldEnv(paper_task("classic", 3), batch_size=3, max_steps=25)


def test_serial_env_of_grid_envs_gives_an_agent_of_workers_times_batch_runs():
    env = SerialEnv(2, _make_base_env)
    agent = TabularAgent.from_env(env, _config("modified", episodes=40), seed=1)
    assert agent.batch_shape == (2, 3) and agent.q.shape[:2] == (6, 2)
    env = TransformedEnv(env, agent.env_transforms(online_update=True))
    rollout = env.rollout(300, agent.policy(), break_when_any_done=False)
    assert rollout.batch_size == (2, 3, 300)
    assert agent.known.all()  # every run reached both goals
    env.close()


@pytest.mark.slow
def test_parallel_env_with_a_collector_learns_and_reaches_both_goals():
    env = ParallelEnv(2, _make_base_env)
    agent = TabularAgent.from_env(env, _config("modified", episodes=40), seed=3)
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
        env = kind(2, _make_base_env)
        agent = TabularAgent.from_env(env, _config("modified", episodes=40), seed=3)
        env = TransformedEnv(env, agent.env_transforms(online_update=True))
        rollouts.append(env.rollout(100, agent.policy(), break_when_any_done=False))
        env.close()
    serial, parallel = rollouts
    assert serial["next", "done"].sum() > 10  # partial resets happened
    for key in ("observation", "action", "step_count", "target_goal", "episode_visits"):
        assert torch.equal(serial[key], parallel[key]), key


# --------------------------------------------------------------------------- state dict, checkpoint, device


def test_policy_state_dict_holds_the_agents_tables_once():
    env, agent = _agent_env("modified")
    keys = set(agent.policy().state_dict())
    assert keys == {f"agent.{k}" for k in ("q", "feedback", "distances", "known", "episode", "clock",
                                            "decision_step", "run_ids")}


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_torchrl_checkpoint_resumes_bitwise(algorithm):
    # Learn online through 60 rollout steps, save the agent and the last tensordict (the
    # episode context lives there), restore into fresh objects, continue 90 steps: the same
    # tables and actions as 150 uninterrupted steps.
    def fresh():
        return _agent_env(algorithm, runs=3, seed=6, episodes=40)

    env, agent = fresh()
    env = env.append_transform(TabularUpdateTransform(agent))
    whole = env.rollout(150, agent.policy(), break_when_any_done=False)
    env, agent = fresh()
    env = env.append_transform(TabularUpdateTransform(agent))
    part = env.rollout(60, agent.policy(), break_when_any_done=False, return_contiguous=True)
    saved = io.BytesIO()
    torch.save({"agent": agent.state_dict(), "carry": env.step_mdp(part[:, -1]).to_dict()}, saved)
    saved.seek(0)
    checkpoint = torch.load(saved, weights_only=True)
    env, agent = fresh()
    env = env.append_transform(TabularUpdateTransform(agent))
    agent.load_state_dict(checkpoint["agent"])
    carry = TensorDict(checkpoint["carry"], batch_size=[3])
    rest = env.rollout(90, agent.policy(), break_when_any_done=False, tensordict=carry, auto_reset=False)
    assert torch.equal(torch.cat([part["action"], rest["action"]], 1), whole["action"])
    fresh_env, reference = fresh()
    reference.update(whole)
    _assert_same_tables(agent, reference)


def TabularUpdateTransform(agent):
    from legiq_torch import OnlineUpdate

    return OnlineUpdate(agent)


def test_policy_to_device_moves_the_agents_tables():
    env, agent = _agent_env("modified")
    policy = agent.policy().to(torch.float64)  # a dtype move exercises the same path as a device move
    assert agent.q.dtype == torch.float64
    policy.to("cpu")
    assert agent.step_params().index.cell_rows.device.type == "cpu"


@pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA is not available on this machine")
def test_agent_on_cuda_learns_the_cpu_tables():
    cpu_env, cpu_agent = _agent_env("modified", episodes=20)
    cpu_agent.update(cpu_env.rollout(100, cpu_agent.policy(), break_when_any_done=False))
    env, agent = _agent_env("modified", episodes=20)
    env, agent = env.to("cuda"), agent.to("cuda")
    agent.update(env.rollout(100, agent.policy(), break_when_any_done=False))
    for name in TABLES:
        assert torch.equal(getattr(agent, name).cpu(), getattr(cpu_agent, name)), name


# --------------------------------------------------------------------------- cell features


def test_cell_features_encode_cell_coordinates_and_task_and_pass_the_spec_check():
    tasks = [paper_task(n, 3) for n in ("classic", "behind", "between")]
    env = GridWorldEnv(tasks, 3, max_steps=25).append_transform(CellFeatures(3, num_tasks=3))
    check_env_specs(env, seed=0)
    features = env.reset()["cell_features"]  # starts 1 = (0, 1), 0 = (0, 0), 4 = (1, 1)
    assert features.shape == (3, 9 + 2 + 3)
    assert features[:, :9].argmax(-1).tolist() == [1, 0, 4]
    assert features[:, 9:11].tolist() == [[0.0, 0.5], [0.0, 0.0], [0.5, 0.5]]
    assert features[:, 11:].tolist() == [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]


# --------------------------------------------------------------------------- a neural Q-network


def test_a_neural_q_network_replaces_the_table_and_the_shaper_runs_on_its_values():
    torch.manual_seed(0)
    env, agent = _agent_env("modified", runs=8, seed=1)
    net = torch.nn.Sequential(torch.nn.Embedding(9, 6), torch.nn.Tanh(), torch.nn.Linear(6, 4)).double()
    q_module = TensorDictModule(net, in_keys=["observation"], out_keys=["action_value"])
    policy = agent.policy(q_module=q_module)
    # The network sits where the table was; every other module, the shaper included, is unchanged.
    assert policy.module[1] is q_module
    assert [type(m) for m in policy.module[2:]] == [LegibilityFeatures, LegibilityShaper, LeastLegibleExplorer,
                                                    ExploreOrExploit]
    env = env.append_transform(TabularUpdateTransform(agent))  # the tables (F, D) learn online
    with torch.no_grad():
        rollout = env.rollout(50, policy, break_when_any_done=False)
        net_values = net(rollout["observation"])
    assert rollout.batch_size == (8, 50)
    action = rollout["action"]
    assert action.dtype == torch.int64 and ((action >= 0) & (action < 4)).all()
    assert torch.equal(rollout["action_value"], net_values)  # the values came from the network
    # The shaper's scores are exploit_scores of the network's values (not the agent's Q-table).
    flat = rollout.reshape(-1)
    inputs = LegibilityInputs(None, None, flat["log_legibility"], flat["legibility_known"])
    num_known = flat["known_goals"].sum(-1)
    log_prior = -num_known.clamp(min=1).to(F64).log()  # log P(E) = -log |known|
    want = exploit_scores(flat["action_value"], inputs, num_known, log_prior, agent.options)
    assert torch.equal(flat["exploit_score"], want)
    want_explore = explore_scores(LegibilityInputs(None, flat["feedback_known"], flat["log_legibility"],
                                                   flat["legibility_known"]), flat["target_goal"] >= 0)
    assert torch.equal(flat["explore_score"], want_explore)
    # Shaping really happened: exploit steps with both goals known and some legibility computable.
    shaped = (flat["known_goals"].sum(-1) == 2) & ~flat["explore"] & flat["legibility_known"].any(-1)
    assert shaped.sum() >= 10
    assert int(agent.clock[0]) == 50 and (agent.feedback >= 0).any() and agent.q.abs().sum() > 0


def test_q_module_is_any_tensordict_module_base():
    env, agent = _agent_env("original")

    class Constant(TensorDictModuleBase):
        def __init__(self):
            super().__init__()
            self.in_keys = ["observation"]
            self.out_keys = ["action_value"]

        def forward(self, td):
            td.set("action_value", torch.tensor([0.0, 0.0, 0.0, 1.0]).expand(*td.batch_size, 4).clone())
            return td

    rollout = env.rollout(20, agent.policy(q_module=Constant()), break_when_any_done=False)
    # Greedy on the constant values is always "right" (3); exploring steps are uniform.
    assert (rollout["action"][~rollout["explore"]] == 3).all()
    assert (~rollout["explore"]).sum() > 0
