"""A run that has completed its episode schedule stays trained: it targets goals and exploits
its tables (evaluations, collectors past the schedule, the README's example), learns no more,
and says that it has finished (``agent.finished``, ``schedule_done``)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType, set_exploration_type

from support_agents import ALGORITHMS, TABLES
from legiq_torch import paper_task
from legiq_torch.agents.learners import make_learner
from legiq_torch.core.config import paper_config

README = Path(__file__).resolve().parents[2] / "README.md"


def _trained(algorithm, runs=8, seed=0):
    """A learner of classic 5 whose runs have all completed the paper's schedule (the fast loop)."""
    learner = make_learner(paper_task("classic", 5), paper_config(algorithm, 5), runs, seed=seed)
    learner.run(record=False, progress=False)
    assert learner.agent.finished.all()
    return learner


def _first_goal_steps(rollout):
    """``[R]`` the step (1-based) at which each run first entered a goal, 0 for none, and that goal."""
    goal = rollout["next", "goal_id"]
    entered = goal >= 0
    first = entered.float().argmax(dim=-1)
    steps = torch.where(entered.any(dim=-1), first + 1, 0)
    return steps, goal.gather(-1, first[:, None]).squeeze(-1)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_deterministic_evaluation_after_training_reaches_a_goal_in_the_optimal_steps_in_every_run(algorithm):
    learner = _trained(algorithm)
    task, agent = paper_task("classic", 5), learner.agent
    optimal = int(task.distances[:, task.start].min())  # 6 steps to either goal
    env = learner.make_env(online_update=False)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        rollout = env.rollout(3 * optimal, agent.policy(), break_when_any_done=False)
    steps, _ = _first_goal_steps(rollout)
    assert steps.tolist() == [optimal] * agent.runs
    assert rollout["schedule_done"].all() and agent.finished.tolist() == [True] * agent.runs
    if algorithm == "modified":
        assert (rollout["target_goal"] == 0).all()  # the lowest-index known goal, as documented
        for goal in (0, 1):  # and the path to each goal, with the target fixed
            with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
                fixed = env.rollout(3 * optimal, agent.policy(target=goal), break_when_any_done=False)
            steps, reached = _first_goal_steps(fixed)
            assert steps.tolist() == [optimal] * agent.runs and reached.tolist() == [goal] * agent.runs


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_a_collector_past_the_schedule_keeps_reaching_goals_and_learns_no_more(algorithm):
    learner = _trained(algorithm, seed=2)
    agent = learner.agent
    before = {name: getattr(agent, name).clone() for name in TABLES}
    env = learner.make_env(online_update=False)
    collector = Collector(env, agent.policy(), frames_per_batch=agent.runs * 50, total_frames=agent.runs * 500)
    ends = goals = 0
    try:
        for batch in collector:  # RANDOM: the schedule's last epsilon, targets drawn among the known goals
            agent.update(batch)
            ends += int(batch["next", "done"].sum())
            goals += int(batch["next", "terminated"].sum())
            assert batch["schedule_done"].all()
    finally:
        collector.shutdown()
    assert ends > 500 and goals / ends > 0.95  # a random walk reaches a goal in about half its episodes
    for name, value in before.items():
        assert torch.equal(getattr(agent, name), value), name  # finished learning: the update changes nothing


def test_schedule_done_and_finished_flip_when_a_run_completes_its_last_episode():
    learner = make_learner(paper_task("classic", 3), paper_config("modified", 3, episodes=2), 4, seed=1)
    agent = learner.agent
    env = learner.make_env()  # learns online
    rollout = env.rollout(200, agent.policy(), break_when_any_done=False)
    assert agent.finished.all() and not rollout["schedule_done"][:, 0].any()
    # A run acts as finished from the step after the one that ended its second episode.
    done = rollout["next", "done"].squeeze(-1).long().cumsum(-1)
    assert torch.equal(rollout["schedule_done"][:, 1:], done[:, :-1] >= 2)
    assert (rollout["target_goal"][rollout["schedule_done"]] >= 0).all()  # finished runs still target goals


def _readme_torchrl_example() -> str:
    text = README.read_text(encoding="utf-8")
    section = text[text.index("### TorchRL"):]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readmes_torchrl_example_ends_with_every_run_able_to_reach_both_goals(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the example saves agent.pt
    namespace: dict = {}
    exec(compile(_readme_torchrl_example(), "README.md", "exec"), namespace)
    agent, env = namespace["agent"], namespace["env"]
    assert agent.finished.all()
    task = paper_task("classic", 5)
    for goal in range(task.num_goals):
        with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
            rollout = env.rollout(50, agent.policy(target=goal), break_when_any_done=False)
        steps, reached = _first_goal_steps(rollout)
        assert (steps > 0).all() and reached.tolist() == [goal] * agent.runs, goal
