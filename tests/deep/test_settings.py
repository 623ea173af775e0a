"""``DQNRunArgs`` and ``DQNConfig`` check every field without torch; the agents' names have one builder each."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from legiq_torch.deep.settings import AGENTS, DQNConfig, DQNRunArgs

ROOT = Path(__file__).resolve().parents[2]


def test_the_settings_load_without_torch():
    probe = ("import sys; import legiq_torch.deep.settings, legiq_torch.deep.run_memory; "
             "print(sorted({m.split('.')[0] for m in sys.modules} & {'torch', 'numpy', 'torchrl', 'tensordict'}))")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=60)
    assert done.stdout == "[]\n", done.stderr


def test_every_agent_has_one_builder_in_its_order():
    from legiq_torch.deep.training import AGENT_BUILDERS

    assert tuple(AGENT_BUILDERS) == AGENTS


@pytest.mark.parametrize("fields, message", [
    ({"tasks": ()}, "tasks: expected one or more, each once, got none"),
    ({"sizes": (9, 9), "episodes": (10,)}, "sizes: expected one or more, each once, got 9, 9"),
    ({"sizes": (3.0,), "episodes": (10,)}, "sizes: expected an integer >= 2, got 3.0"),
    ({"tasks": ("sub/classic",)}, "task 'sub/classic': expected a layout's name"),
    ({"sizes": (7,), "episodes": (10,)}, "no layout for task 'classic' at size 7"),
    ({"sizes": (9,)}, "episodes: expected one value or one per size (1), got (200, 100)"),
])
def test_the_tasks_and_sizes_are_checked_before_any_work(fields, message):
    # before: none of these was checked; paper_task failed inside the first training
    with pytest.raises(ValueError) as refused:
        DQNRunArgs(**fields)
    assert message in str(refused.value)


def test_the_trainings_batch_the_arms_per_size_largest_first_then_the_other_agents():
    args = DQNRunArgs(sizes=(3, 5), episodes=(10,), agents=("dqn",), arms_per_training=4)
    plan = [(size, agent, len(arms)) for size, agent, arms in args.trainings()]
    assert plan == [(5, "legible_dqn", 4), (5, "legible_dqn", 4), (5, "legible_dqn", 1), (5, "dqn", 0),
                    (3, "legible_dqn", 4), (3, "legible_dqn", 4), (3, "legible_dqn", 1), (3, "dqn", 0)]  # 9 arms


def test_a_bad_hyperparameter_is_one_line():
    with pytest.raises(ValueError, match=r"^target_update: expected a finite number in \(0, 1\], got 0.0$"):
        DQNConfig(target_update=0.0)
