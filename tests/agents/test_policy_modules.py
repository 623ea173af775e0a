"""The agents' policy modules: their sequence and keys, hand values of each module, fresh
decisions per step, collectors, and a neural Q-network in place of the table."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torchrl.collectors import Collector

from support_agents import ALGORITHMS, agent_env, config, small_learner
from legiq_torch import GridWorldEnv, LegibleAgent, OnlineUpdate, paper_task
from legiq_torch.agents.score_modules import _SHAPER_OPTIONS
from legiq_torch.agents.policy_modules import (
    EpisodeContextModule,
    ExploreOrExploit,
    GreedyExploit,
    LeastLegibleExplorer,
    LegibilityFeatures,
    LegibilityShaper,
    QTable,
    UniformExplorer,
)
from legiq_torch.core.options import option_names
from legiq_torch.core.scores import LegibilityInputs, ShapingOptions, exploit_scores, explore_scores

F64 = torch.float64


def test_modified_policy_is_the_documented_sequence_of_modules():
    policy = small_learner("modified").policy()
    assert isinstance(policy, TensorDictSequential)
    assert [type(m) for m in policy.module] == [
        EpisodeContextModule, QTable, LegibilityFeatures, LegibilityShaper, LeastLegibleExplorer, ExploreOrExploit
    ]
    assert policy.module[3].options == ShapingOptions()


def test_the_shaper_holds_the_registrys_exploit_options_of_the_agent():
    assert _SHAPER_OPTIONS == option_names("exploit")
    assert {"legibility_weight", "q_temperature"} <= set(_SHAPER_OPTIONS)
    shaper = small_learner("modified", legibility_weight=0.5, q_temperature=2.0).policy().module[3]
    assert shaper.options == ShapingOptions(legibility_weight=0.5, q_temperature=2.0)
    per_run = LegibilityShaper(ShapingOptions.per_run([ShapingOptions(), ShapingOptions(q_squash="paper")]))
    assert per_run.q_squash.tolist() == [False, True]  # a buffer, so it moves with the module


def test_original_policy_is_greedy_with_uniform_exploration():
    policy = small_learner("original").policy()
    assert [type(m) for m in policy.module] == [EpisodeContextModule, QTable, GreedyExploit, UniformExplorer,
                                                ExploreOrExploit]


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_every_module_runs_on_exactly_its_declared_in_keys_and_writes_its_out_keys(algorithm):
    # Feed each module only its in_keys (strict select: missing keys raise), as if alone.
    env, agent = agent_env(algorithm)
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
    env, agent = agent_env("modified")
    extra = TensorDictModule(lambda a: (a == 1), in_keys=["action"], out_keys=["moved_down"])
    composed = TensorDictSequential(agent.policy(), extra)
    assert "observation" in composed.in_keys and "moved_down" in composed.out_keys
    rollout = env.rollout(5, composed, break_when_any_done=False)
    assert torch.equal(rollout["moved_down"], rollout["action"] == 1)


def test_policy_on_an_env_without_the_agents_transforms_says_what_is_missing():
    env = GridWorldEnv(paper_task("classic", 3), 2, max_steps=25)
    agent = LegibleAgent.from_env(env, config("modified"))
    with pytest.raises(KeyError, match="target_goal.*agent.env_transforms"):
        env.rollout(3, agent.policy())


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


def test_the_policy_on_a_plain_grid_env_draws_fresh_decisions_every_step():
    env, agent = agent_env("original", runs=2)
    keys = env.rollout(10, agent.policy(), break_when_any_done=False)["action_keys"]  # [B, T, A]
    assert len({tuple(k) for k in keys[0].tolist()}) == 10


def test_a_collector_finds_every_transform_the_policy_needs_in_the_agents_env():
    # TorchRL collectors look for the transforms a policy with a primer needs (InitTracker,
    # the primer) and warn where the env lacks them; the agent's transforms bring them all.
    import warnings

    env, agent = agent_env("modified")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        collector = Collector(env, agent.policy(), frames_per_batch=8, total_frames=16)
        batches = list(collector)
        collector.shutdown()
    assert len(batches) == 2 and batches[0]["next", "target_goal"].shape == (4, 2)
    assert not [w for w in caught if "missing transforms" in str(w.message)]
    assert int(agent.decision_step) == 4  # no dry run of the policy at the collector's start


def test_a_neural_q_network_replaces_the_table_and_the_shaper_runs_on_its_values():
    torch.manual_seed(0)
    env, agent = agent_env("modified", runs=8, seed=1)
    net = torch.nn.Sequential(torch.nn.Embedding(9, 6), torch.nn.Tanh(), torch.nn.Linear(6, 4)).double()
    q_module = TensorDictModule(net, in_keys=["observation"], out_keys=["action_value"])
    policy = agent.policy(q_module=q_module)
    # The network sits where the table was; every other module, the shaper included, is unchanged.
    assert policy.module[1] is q_module
    assert [type(m) for m in policy.module[2:]] == [LegibilityFeatures, LegibilityShaper, LeastLegibleExplorer,
                                                    ExploreOrExploit]
    env = env.append_transform(OnlineUpdate(agent))  # the tables (F, D) learn online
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
    env, agent = agent_env("original")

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


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_collector_does_not_dry_run_a_policy_whose_q_module_reads_a_key_of_the_env_alone(algorithm):
    # A network reading cell_features (a transform appended after the agent's): the policy's spec
    # comes from the env the agent's transforms are in, so it covers every output.
    from legiq_torch.envs.transforms import CellFeatures

    env, agent = agent_env(algorithm)
    env.append_transform(CellFeatures(3, 1))
    net = torch.nn.Linear(12, 4).double()
    policy = agent.policy(q_module=TensorDictModule(lambda x: net(x.double()), in_keys=["cell_features"],
                                                    out_keys=["action_value"]))
    spec = policy.spec
    assert spec is not None and set(policy.out_keys) <= set(spec.keys())
    assert spec["action_value"].shape == (4, 4) and spec["action_value"].dtype == torch.float64
    before = int(agent.decision_step)
    collector = Collector(env, policy, frames_per_batch=8, total_frames=16)
    assert int(agent.decision_step) == before  # no dry run of the policy at the collector's start
    batches = list(collector)
    collector.shutdown()
    assert int(agent.decision_step) == before + 4 and batches[0]["action_value"].shape == (4, 2, 4)
