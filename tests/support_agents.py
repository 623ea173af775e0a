"""Builders shared by the TorchRL-side tests (agents, modules, transforms, updates)."""

from __future__ import annotations

import torch

from legiq_torch import GridWorldEnv, TabularAgent, paper_task
from legiq_torch.core.config import paper_config
from legiq_torch.agents.learners import make_learner

ALGORITHMS = ["original", "modified"]
# What an agent learns (a finished run's `target` is tested in test_learners.py).
TABLES = ("q", "feedback", "distances", "known", "episode", "clock")


def config(algorithm, size=3, episodes=12, **overrides):
    return paper_config(algorithm, size, episodes=episodes, dtype="float64", **overrides)


def small_learner(algorithm, runs=4, seed=5, episodes=12, task=None, **overrides):
    return make_learner(task or paper_task("classic", 3), config(algorithm, 3, episodes, **overrides), runs, seed=seed)


def agent_env(algorithm, runs=4, size=3, seed=5, episodes=12, task=None, **overrides):
    """A grid env with the agent's transforms, and the agent built from it (``overrides`` its config's)."""
    task = task or paper_task("classic", size)
    env = GridWorldEnv(task, runs, max_steps=config(algorithm, size).max_steps)
    agent = TabularAgent.from_env(env, config(algorithm, size, episodes, **overrides), seed=seed)
    return env.append_transform(agent.env_transforms()), agent


def make_base_env():
    """A picklable env factory for SerialEnv / ParallelEnv workers."""
    return GridWorldEnv(paper_task("classic", 3), batch_size=3, max_steps=25)


def assert_same_tables(a, b):
    for name in TABLES:
        assert torch.equal(getattr(a, name), getattr(b, name)), name
