"""Mismatches stop with a one-line error naming the values: an agent on an env of another task,
size or goal count, cells off the grid, NaN or infinite rewards, Q values or features, and
transitions without "next"; and the fused check costs one host sync per module call."""

from __future__ import annotations

import pytest
import torch
from tensordict.nn import TensorDictModuleBase

from support_agents import ALGORITHMS, agent_env
from legiq_torch import GridWorldEnv, LegibleAgent, TabularAgent, paper_task
from legiq_torch.core.config import paper_config
from legiq_torch.agents.checks import cells_in_grid, finite, require


def _classic5_agent(algorithm="modified"):
    env = GridWorldEnv(paper_task("classic", 5), 4, max_steps=50)
    return TabularAgent.from_env(env, paper_config(algorithm, 5), seed=0)


@pytest.mark.parametrize("other", [("classic", 3), ("between", 5)])
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_an_agent_on_an_env_of_another_task_or_size_stops_at_its_first_step(algorithm, other):
    agent = _classic5_agent(algorithm)
    env = GridWorldEnv(paper_task(*other), 4, max_steps=50).append_transform(agent.env_transforms())
    with pytest.raises(ValueError, match=r"^task_signature: expected the task the agent was built from \(25 cells, "
                                         r"2 goals; signature \d+\), got \d+ in runs \[0, 1, 2, 3\]"):
        env.rollout(3, agent.policy())
    own = GridWorldEnv(paper_task("classic", 5), 4, max_steps=50).append_transform(agent.env_transforms())
    transitions = own.rollout(3, agent.policy())
    transitions["task_signature"] = env.reset()["task_signature"][:, None].expand(4, 3).clone()
    before = agent.q.clone()
    with pytest.raises(ValueError, match="^task_signature: expected the task the agent was built from"):
        agent.update(transitions)
    assert torch.equal(agent.q, before) and int(agent.clock.sum()) == 0


def test_an_agent_on_its_own_task_in_a_mixed_batch_passes_and_a_shuffled_batch_does_not():
    tasks = [paper_task("classic", 5), paper_task("between", 5)]
    env = GridWorldEnv(tasks, 4, max_steps=50)
    agent = TabularAgent.from_env(env, paper_config("modified", 5), seed=0)
    env.append_transform(agent.env_transforms()).rollout(5, agent.policy())  # each run its own task
    swapped = GridWorldEnv(tasks, 4, max_steps=50, task_id=[1, 0, 1, 0]).append_transform(agent.env_transforms())
    with pytest.raises(ValueError, match=r"^task_signature: .* in runs \[0, 1, 2, 3\]"):
        swapped.rollout(3, agent.policy())


def test_a_cell_off_the_grid_is_named_before_any_table_is_indexed():
    env, agent = agent_env("modified")
    td = env.reset()
    td["observation"] = torch.tensor([0, 9, 4, -1])
    with pytest.raises(ValueError, match=r"^observation: expected cells in 0\.\.8 of the agent's 9-cell grid, "
                                         r"got \[-1, 9\] \(runs \[1, 3\]\)\n"):
        agent.policy()(td)
    nine = GridWorldEnv(paper_task("classic", 9), 2, max_steps=100)
    agent9 = LegibleAgent.from_env(nine, paper_config("modified", 9))
    td = nine.append_transform(agent9.env_transforms()).reset()
    td["observation"] = torch.tensor([99, 3])  # was an IndexError about index 397
    with pytest.raises(ValueError, match=r"^observation: expected cells in 0\.\.80 .* got \[99\] \(runs \[0\]\)\n"):
        agent9.policy()(td)


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_non_finite_reward_stops_the_update_and_leaves_q_unchanged(algorithm, bad):
    env, agent = agent_env(algorithm)
    transitions = env.rollout(4, agent.policy(), break_when_any_done=False)
    key = ("next", "goal_reward") if algorithm == "modified" else ("next", "reward")
    transitions[key][1, 2] = bad
    with pytest.raises(ValueError, match=rf"^\('next', '{key[1]}'\): expected finite values, got \[{bad}\] "
                                         r"\(runs \[1\]\)$"):
        agent.update(transitions)
    assert not agent.q.isnan().any()


def test_transitions_without_next_name_what_they_lack():
    env, agent = agent_env("original")
    transitions = env.rollout(4, agent.policy(), break_when_any_done=False).exclude("next")
    with pytest.raises(ValueError, match=r"^transitions: expected a 'next' entry .* got keys \["):
        agent.update(transitions)


class _Values(TensorDictModuleBase):
    """Writes ``out_key`` ``[*, A]`` filled with ``value`` (a broken network)."""

    def __init__(self, value, in_keys, out_key):
        super().__init__()
        self.value, self.in_keys, self.out_keys = value, in_keys, [out_key]

    def forward(self, td):
        td.set(self.out_keys[0], torch.full((*td.batch_size, 4), self.value, dtype=torch.float64))
        return td


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_nan_q_value_stops_the_policy_instead_of_choosing_action_0(algorithm):
    env, agent = agent_env(algorithm)
    policy = agent.policy(q_module=_Values(float("nan"), ["observation"], "action_value"))
    with pytest.raises(ValueError, match=r"^action_value: expected finite values, got \[nan\] \(runs \[0, 1, 2, 3\]\)\n"):
        env.rollout(2, policy)


class _NanFeatures(TensorDictModuleBase):
    """The agent's legibility features with NaN written where ``legibility_known`` (or where not)."""

    def __init__(self, features, where_known):
        super().__init__()
        self.features, self.where_known = features, where_known
        self.in_keys, self.out_keys = features.in_keys, features.out_keys

    def forward(self, td):
        td = self.features(td)
        known = td["legibility_known"] if self.where_known else ~td["legibility_known"]
        td["log_legibility"] = torch.where(known, float("nan"), td["log_legibility"])
        return td


def test_nan_legibility_features_stop_the_policy_where_they_are_known_only():
    env, agent = agent_env("modified")
    agent.distances.fill_(1.0)  # every move and distance known: legibility is computable everywhere
    agent.feedback.fill_(0)
    agent.known.fill_(True)
    features = agent.policy().module[2]
    td = agent.policy(features=_NanFeatures(features, where_known=False))(env.reset())  # unused entries: no error
    assert td["legibility_known"].all()
    with pytest.raises(ValueError, match=r"^log_legibility: expected finite values, got \[nan\] \(runs \[0, 1, 2, 3\]\)"):
        agent.policy(features=_NanFeatures(features, where_known=True))(env.reset())


def test_require_reads_one_bool_back_and_reports_the_first_failure():
    ok = [cells_in_grid("cell", torch.tensor([0, 3]), 4), finite("q", torch.zeros(2, 4))]
    require(ok)
    with pytest.raises(ValueError, match=r"^q: expected finite values, got \[inf\] \(runs \[1\]\)$"):
        require([ok[0], finite("q", torch.tensor([[0.0], [float("inf")]]))])
