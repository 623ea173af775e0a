"""The TorchRL side: policy modules, the learning-update transform, rollout and
collector paths (bitwise equal to the fast loop), and a neural Q-network in
place of the table."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential

from legiq_torch import paper_task
from legiq_torch.config import paper_config
from legiq_torch.kernels import tie_break_argmax
from legiq_torch.learners import make_learner
from legiq_torch.modules import (
    EpisodeContext,
    EpsilonGreedyChoice,
    GreedyExploit,
    LeastLegibleExplorer,
    LegibilityFeatures,
    LegibilityShaper,
    QTable,
    UniformExplorer,
    learner_policy,
)
from legiq_torch.policy import LegibilityInputs, ShapingOptions, exploit_scores, explore_scores

F64 = torch.float64
# The learned tables and counters (a finished run's `target` is tested in test_learners.py).
STATE_FIELDS = ("q", "feedback", "distances", "known", "cell", "step", "episode", "clock")


def _learner(algorithm, runs=4, seed=5, episodes=12, task=None, **overrides):
    cfg = paper_config(algorithm, 3, episodes=episodes, dtype="float64", **overrides)
    return make_learner(task or paper_task("classic", 3), cfg, runs, seed=seed)


def _assert_same_tables(a, b):
    for name in STATE_FIELDS:
        assert torch.equal(getattr(a.state, name), getattr(b.state, name)), name


# --------------------------------------------------------------------------- policy structure


def test_modified_policy_is_the_documented_sequence_of_modules():
    learner = _learner("modified")
    policy = learner.policy()
    assert isinstance(policy, TensorDictSequential)
    assert [type(m) for m in policy.module] == [
        EpisodeContext, QTable, LegibilityFeatures, LegibilityShaper, LeastLegibleExplorer, EpsilonGreedyChoice
    ]
    assert policy.module[3].options == ShapingOptions()


def test_original_policy_is_greedy_with_uniform_exploration():
    policy = _learner("original").policy()
    assert [type(m) for m in policy.module] == [EpisodeContext, QTable, GreedyExploit, UniformExplorer,
                                                EpsilonGreedyChoice]


@pytest.mark.parametrize("algorithm", ["original", "modified"])
def test_every_module_runs_on_exactly_its_declared_in_keys_and_writes_its_out_keys(algorithm):
    # Feed each module only its in_keys (strict select: missing keys raise), as if alone.
    learner = _learner(algorithm)
    env = learner.make_env()
    policy = learner.policy()
    td = env.reset()
    for module in policy.module:
        assert isinstance(module.in_keys, list) and module.in_keys, type(module).__name__
        assert isinstance(module.out_keys, list) and module.out_keys, type(module).__name__
        alone = td.select(*module.in_keys, strict=True).clone()
        out = module(alone)
        assert set(out.keys()) == set(module.in_keys) | set(module.out_keys), type(module).__name__
        td.update(out.select(*module.out_keys))
    full = policy(env.reset())
    for key in ("action", "explore", "action_keys", "exploit_action", "explore_action", "target_goal"):
        assert torch.equal(full.get(key), td.get(key)), key
    assert td["action"].shape == (4,) and ((td["action"] >= 0) & (td["action"] < 4)).all()


def test_policy_composes_with_further_tensordict_modules():
    learner = _learner("modified")
    extra = TensorDictModule(lambda a: (a == 1), in_keys=["action"], out_keys=["moved_down"])
    composed = TensorDictSequential(learner.policy(), extra)
    assert "observation" in composed.in_keys and "moved_down" in composed.out_keys
    env = learner.make_env()
    rollout = env.rollout(5, composed, break_when_any_done=False)
    assert torch.equal(rollout["moved_down"], rollout["action"] == 1)


# --------------------------------------------------------------------------- single modules, hand values


def _shaper_td(known_goals, keys=(0, 1, 2, 3), dtype=F64):
    # Q = [1, -2, 0, 3]; log L known for actions 0 (L = 0.5) and 1 (L = e^-2 / 2) only.
    return TensorDict(
        action_value=torch.tensor([[1.0, -2.0, 0.0, 3.0]], dtype=dtype),
        log_legibility=torch.tensor([[math.log(0.5), -2 + math.log(0.5), 0.0, 0.0]], dtype=F64),
        legibility_known=torch.tensor([[True, True, False, False]]),
        known_goals=torch.tensor([known_goals]),
        action_keys=torch.tensor([keys]),
        batch_size=[1],
    )


def test_shaper_module_scores_both_goals_known_and_takes_the_prior_tie_by_keys():
    # Scores: a0 log(0.5 sigmoid(1)) = log 0.365529; a1 log(0.0677 * 0.1192); a2 = a3 = log 0.5 (prior).
    # Best: the tie a2/a3 -> larger key.
    td = LegibilityShaper(ShapingOptions())(_shaper_td([True, True], keys=(0, 1, 2, 3)))
    want = torch.tensor([[math.log(0.5 / (1 + math.exp(-1))), -2 + math.log(0.5 / (1 + math.exp(2))),
                          math.log(0.5), math.log(0.5)]], dtype=F64)
    assert torch.allclose(td["exploit_score"], want, atol=1e-12)
    assert td["exploit_action"].tolist() == [3]
    td2 = LegibilityShaper(ShapingOptions())(_shaper_td([True, True], keys=(0, 1, 3, 2)))
    assert td2["exploit_action"].tolist() == [2]


def test_shaper_module_prior_times_q_prefers_the_high_q_unknown_action():
    # a2 = log(0.5 * 0.5) = log 0.25, a3 = log(0.5 * sigmoid(3)) = log 0.476213 > a0 = log 0.365529: action 3.
    td = LegibilityShaper(ShapingOptions(unknown_score="prior_times_q"))(_shaper_td([True, True], keys=(3, 2, 1, 0)))
    assert td["exploit_score"][0, 3].exp().item() == pytest.approx(0.5 / (1 + math.exp(-3)), abs=1e-12)
    assert td["exploit_action"].tolist() == [3]


def test_shaper_module_with_one_known_goal_is_greedy_on_q():
    td = LegibilityShaper(ShapingOptions())(_shaper_td([True, False], keys=(3, 2, 1, 0)))
    assert td["exploit_score"].tolist() == [[1.0, -2.0, 0.0, 3.0]]
    assert td["exploit_action"].tolist() == [3]


def test_shaper_module_with_no_known_goal_is_uniform():
    for keys, want in [((3, 2, 1, 0), 0), ((0, 9, 1, 2), 1)]:
        td = LegibilityShaper(ShapingOptions())(_shaper_td([False, False], keys=keys))
        assert td["exploit_score"].tolist() == [[0.0] * 4]
        assert td["exploit_action"].tolist() == [want]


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
    # row 0: untried action 2; row 1: unknown distance 3; row 2: least legible 1 (log L = -3);
    # row 3: no target: uniform, the largest key 9 -> action 0.
    assert out["explore_action"].tolist() == [2, 3, 1, 0]


def test_greedy_uniform_and_epsilon_choice_modules():
    td = TensorDict(
        action_value=torch.tensor([[0.0, 2.0, 2.0, 1.0], [5.0, 0.0, 0.0, 0.0]]),
        action_keys=torch.tensor([[0, 1, 7, 9], [1, 2, 3, 4]]),
        explore=torch.tensor([False, True]),
        batch_size=[2],
    )
    td = GreedyExploit()(td)
    assert td["exploit_action"].tolist() == [2, 0]  # tie 1/2 -> key 7; row 1 clear max
    td = UniformExplorer()(td)
    assert td["explore_action"].tolist() == [3, 3]  # largest key among all four
    td = EpsilonGreedyChoice()(td)
    assert td["action"].tolist() == [2, 3]


# --------------------------------------------------------------------------- LearningUpdate


def test_env_step_applies_the_learning_update():
    learner = _learner("modified", runs=2)
    env = learner.make_env()
    td = env.reset()
    td["action"] = torch.tensor([1, 2])  # from 1: down -> 4, left -> 0
    env.step(td)
    assert learner.global_step == 1
    assert learner.state.feedback[0, 1].tolist() == [-1, 4, -1, -1]
    assert learner.state.feedback[1, 1].tolist() == [-1, -1, 0, -1]
    assert learner.state.cell.tolist() == [4, 0]
    assert learner.state.step.tolist() == [1, 1] and learner.state.clock.tolist() == [1, 1]


# --------------------------------------------------------------------------- rollout and collector = fast loop


@pytest.mark.parametrize("algorithm", ["original", "modified"])
def test_rollout_learns_the_same_tables_and_actions_as_the_fast_loop(algorithm):
    fast = _learner(algorithm)
    result = fast.run(progress=False)
    rolled = _learner(algorithm)
    rollout = rolled.run_rollout()
    _assert_same_tables(fast, rolled)
    assert not rolled.active().any()
    records = result.records
    active = records["active"].T  # [B, K]
    k = result.steps
    assert rollout.batch_size[1] >= k
    assert torch.equal(rollout["action"][:, :k][active], records["action"].T[active].long())
    assert torch.equal(rollout["explore"][:, :k][active], records["explore"].T[active])
    assert torch.equal(rollout["observation"][:, :k][active], records["state"].T[active].long())
    assert torch.equal(rollout["target_goal"][:, :k][active], records["target_goal"].T[active].long())


@pytest.mark.parametrize("algorithm", ["original", "modified"])
def test_collector_learns_the_same_tables_as_the_fast_loop(algorithm):
    from torchrl.collectors import Collector

    fast = _learner(algorithm)
    fast.run(record=False, progress=False)
    learner = _learner(algorithm)
    collector = Collector(learner.make_env(), learner.policy(), frames_per_batch=4 * 10, total_frames=-1,
                          auto_register_policy_transforms=False)
    batches = 0
    try:
        for batch in collector:
            batches += 1
            assert batch.numel() == 40
            if not learner.active().any():
                break
            assert batches < 100, "the collector never finished the runs' episodes"
    finally:
        collector.shutdown()
    _assert_same_tables(fast, learner)
    assert batches > 1  # it took several collector batches, so state carried across them


def test_rollout_on_a_mixed_task_batch_matches_the_fast_loop():
    tasks = [paper_task(n, 3) for n in ("classic", "behind", "between")]
    cfg = paper_config("modified", 3, episodes=8, dtype="float64")
    fast = make_learner(tasks, cfg, 6, seed=2, task_id=[2, 0, 1, 1, 0, 2])
    fast.run(record=False, progress=False)
    rolled = make_learner(tasks, cfg, 6, seed=2, task_id=[2, 0, 1, 1, 0, 2])
    rolled.run_rollout()
    _assert_same_tables(fast, rolled)


# --------------------------------------------------------------------------- a neural Q-network


def test_a_neural_q_network_replaces_the_table_and_the_shaper_runs_on_its_values():
    torch.manual_seed(0)
    learner = make_learner(paper_task("classic", 3), paper_config("modified", 3), 8, seed=1)
    net = torch.nn.Sequential(torch.nn.Embedding(9, 6), torch.nn.Tanh(), torch.nn.Linear(6, 4))
    q_module = TensorDictModule(net, in_keys=["observation"], out_keys=["action_value"])
    policy = learner_policy(learner, q_module=q_module)
    # The network sits where the table was; every other module, the shaper included, is unchanged.
    assert policy.module[1] is q_module
    assert [type(m) for m in policy.module[2:]] == [LegibilityFeatures, LegibilityShaper, LeastLegibleExplorer,
                                                    EpsilonGreedyChoice]
    env = learner.make_env()
    with torch.no_grad():
        rollout = env.rollout(50, policy, break_when_any_done=False)
        net_values = net(rollout["observation"])
    assert rollout.batch_size == (8, 50)
    action = rollout["action"]
    assert action.dtype == torch.int64 and ((action >= 0) & (action < 4)).all()
    assert torch.equal(rollout["action_value"], net_values)  # the values came from the network
    # The shaper's scores are exploit_scores of the network's values (not the learner's Q-table).
    flat = rollout.reshape(-1)
    inputs = LegibilityInputs(None, None, flat["log_legibility"], flat["legibility_known"])
    num_known = flat["known_goals"].sum(-1)
    log_prior = -num_known.clamp(min=1).to(torch.float32).log()  # log P(E) = -log |known|
    want = exploit_scores(flat["action_value"], inputs, num_known, log_prior, learner.options)
    assert torch.equal(flat["exploit_score"], want)
    assert torch.equal(flat["exploit_action"], tie_break_argmax(want, flat["action_keys"]))
    want_explore = explore_scores(LegibilityInputs(None, flat["feedback_known"], flat["log_legibility"],
                                                   flat["legibility_known"]), flat["target_goal"] >= 0)
    assert torch.equal(flat["explore_action"], tie_break_argmax(want_explore, flat["action_keys"]))
    assert torch.equal(flat["action"], torch.where(flat["explore"], flat["explore_action"], flat["exploit_action"]))
    # Shaping really happened: exploit steps with both goals known and some legibility computable.
    shaped = (flat["known_goals"].sum(-1) == 2) & ~flat["explore"] & flat["legibility_known"].any(-1)
    assert shaped.sum() >= 10
    # The learner still learned its own tables from the transitions (LearningUpdate ran).
    assert learner.global_step == 50
    assert (learner.state.feedback >= 0).any() and learner.state.q.abs().sum() > 0


def test_q_module_is_any_tensordict_module_base():
    learner = _learner("original")

    class Constant(TensorDictModuleBase):
        def __init__(self):
            super().__init__()
            self.in_keys = ["observation"]
            self.out_keys = ["action_value"]

        def forward(self, td):
            td.set("action_value", torch.tensor([0.0, 0.0, 0.0, 1.0]).expand(*td.batch_size, 4).clone())
            return td

    policy = learner_policy(learner, q_module=Constant())
    env = learner.make_env()
    rollout = env.rollout(20, policy, break_when_any_done=False)
    # Greedy on the constant values is always "right" (3); exploring steps are uniform.
    assert (rollout["action"][~rollout["explore"]] == 3).all()
    assert (~rollout["explore"]).sum() > 0
