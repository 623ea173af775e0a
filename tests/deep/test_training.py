"""The DQN agents trained through TorchRL's collector: finite losses, learning on a fixed batch,
the tabular agent's own shaper and explorer, the baseline's annealed epsilon."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import pytest
import torch

from legiq_torch import LegibleAgent, paper_task
from legiq_torch.core.config import paper_config
from legiq_torch.deep.settings import DQNConfig, DQNRunArgs
from legiq_torch.deep.training import SeedBatchedTrainer, make_agent, train
from legiq_torch.cli.dqn_command import main
from legiq_torch.deep.arms import PAPER_ARM, factorial_arms
from legiq_torch.deep.run import run
from legiq_torch.results.metrics import LEGIBILITY_METRICS
from legiq_torch.agents.policy_modules import LeastLegibleExplorer, LegibilityShaper

TASK = paper_task("classic", 3)
SMALL = DQNConfig(hidden=(32,), batch_size=32, learning_starts=32, anneal_frames=200)


def _config(episodes=20):
    return paper_config("modified", 3, episodes=episodes)


@pytest.mark.parametrize("agent", ["dqn", "legible_dqn"])
def test_training_through_the_collector_gives_finite_losses(agent):
    training = train(TASK, _config(), SMALL, agent=agent, seeds=(0,), envs=4, max_frames=400)
    assert 400 <= training.frames < 400 + 4 * SMALL.steps_per_batch
    assert training.losses.shape[0] > 20 and training.losses.shape[1] == 1
    assert bool(training.losses.isfinite().all())
    assert training.records.batch_size == (training.frames // 4, 4)


@pytest.mark.parametrize("agent", ["dqn", "legible_dqn"])
def test_loss_decreases_on_a_fixed_batch(agent):
    built = make_agent(TASK, _config(), SMALL, agent=agent, seeds=(0,), envs=4)
    batch = built.env.rollout(50, built.policy, break_when_any_done=False).reshape(-1)  # [200] transitions
    optimizer = torch.optim.Adam(built.loss.parameters(), lr=1e-2)
    values = []
    for _ in range(60):  # the target network stays fixed: a regression on fixed targets
        value = built.seed_loss(batch).sum()  # one seed: its mean loss
        optimizer.zero_grad()
        value.backward()
        optimizer.step()
        values.append(float(value.detach()))
    assert values[-1] < 0.5 * values[0]


def test_legible_dqn_uses_the_tabular_agents_shaper_and_explorer():
    built = make_agent(TASK, _config(), SMALL, agent="legible_dqn", seeds=(0,), envs=2)
    tabular_policy = LegibleAgent.from_env(built.env, _config(), seed=0).policy()
    types = [type(m) for m in built.policy.module]
    assert LegibilityShaper in types and LeastLegibleExplorer in types
    assert [t for t in types if t in (LegibilityShaper, LeastLegibleExplorer)] == [
        type(m) for m in tabular_policy.module if isinstance(m, (LegibilityShaper, LeastLegibleExplorer))
    ]
    assert "goal_action_value" in built.policy.out_keys


def test_baseline_epsilon_anneals_by_frames_to_its_end_value():
    training = train(TASK, _config(), SMALL, agent="dqn", seeds=(0,), envs=4, max_frames=240)
    # 240 frames > anneal_frames = 200: epsilon went linearly from 1.0 to its floor 0.05.
    assert float(training.agent.egreedy.eps) == pytest.approx(SMALL.eps_end)


def test_training_stops_once_every_grid_has_completed_its_episodes():
    training = train(TASK, _config(episodes=3), SMALL, agent="legible_dqn", seeds=(0, 1), envs=2)
    assert training.agent.tabular.episode.tolist() == [3, 3, 3, 3]  # 2 seeds x 2 grids


def test_unknown_agent_is_rejected():
    with pytest.raises(ValueError, match="agent: expected one of dqn, legible_dqn"):
        make_agent(TASK, _config(), SMALL, agent="ppo", seeds=(0,), envs=1)


@pytest.mark.parametrize("field, value", [("hidden", ()), ("learning_rate", 0.0), ("loss_function", "huber")])
def test_bad_hyperparameters_are_rejected(field, value):
    with pytest.raises(ValueError, match=field):
        DQNConfig(**{field: value})


@pytest.mark.slow
def test_quick_run_writes_every_arms_cells_comparisons_and_sections(tmp_path):
    assert main(["--quick", "--out", str(tmp_path), "--no-progress", "--hidden", "32", "--tabular-runs", "4",
                 "--pareto-runs", "4"]) == 0
    document = json.loads((tmp_path / "results.json").read_text())
    arms = [f"legible_dqn exploit_score={s} legibility_weight={b} explore_rule={e}" for s, b, e in [
        ("policy", 0.0, "uniform"), ("policy", 0.0, "least_legible"), ("policy", 1.0, "uniform"),
        ("policy", 1.0, "least_legible"), ("policy", 3.0, "least_legible"), ("paper", 1.0, "least_legible")]]
    pareto = [f"modified exploit_score=policy legibility_weight={b} explore_rule=least_legible" for b in (0.0, 1.0, 3.0)]
    ids = [f"classic 3 {a}" for a in arms + ["modified", "original", "original decay=0.05"] + pareto]
    assert [c["id"] for c in document["cells"]] == ids
    for k, cell in enumerate(document["cells"][:6]):  # two trainings: 5 arms and 1 (arms_per_training=5)
        assert cell["runs"] == 3 and cell["episodes"] == 20 and cell["dqn"]["hidden"] == [32]
        assert cell["networks"] == (15 if k < 5 else 3) and cell["decay"] == 0.05  # arms x seeds; the modified's decay
        assert {f"observer/{m}" for m in LEGIBILITY_METRICS} | {"episode_all_goals_found", "reward_slice_5"} <= set(
            cell["metrics"])
        assert len(cell["values"]["observer/mean_step_legibility"]) == 3  # one value per seed
        assert len(cell["curves"]["reward"]["mean"]) == 20 and cell["frames_per_second"] > 0
    assert [c["runs"] for c in document["cells"][6:]] == [4, 4, 4, 4, 4, 4]  # run here (the reference has 50 episodes)
    kinds = [c["kind"] for c in document["comparisons"]]
    assert kinds == ["factor"] * 4 + ["dqn - tabular", "main", "matched decay"]
    assert document["factor_family"] == 4 * 5  # 4 gains x 5 metrics at one task and size
    summary = (tmp_path / "DQN.md").read_text()
    for heading in ("## Exploitation x exploration: the 2x2", "## Reward against legibility: the beta sweep",
                    "## Does the network matter?", "## Where tables cannot go", "## Each arm and algorithm",
                    "## What changed", "## Learning curves"):
        assert heading in summary
    assert "| classic | 3 | shaped, least-legible | 3 | 20 |" in summary and "| classic | 3 | legible DQN | paper |" in summary
    assert [row["normalize"] for row in document["ablation"]["rows"]] == [False, True]
    assert [(row["size"], row["agent"]) for row in document["large_grids"]["rows"]] == [
        (5, "dqn"), (5, "legible_dqn"), (5, "modified")]
    assert "| false | " in summary and "| true | " in summary and "| 5 | legible_dqn | 2 |" in summary
    assert summary.count("**withdrawn**") + summary.count("**kept") + summary.count("**replaced**") == 8  # every old claim
    for figure in ("learning_curves_dqn.png", "pareto_front.png"):
        assert (tmp_path / figure).stat().st_size > 0


def test_command_line_rejects_a_bad_hyperparameter(capsys):
    with pytest.raises(SystemExit):
        main(["--quick", "--learning-rate", "-1"])
    assert "learning_rate: expected a finite number > 0" in capsys.readouterr().err


def test_script_is_the_command_line(monkeypatch, capsys):
    monkeypatch.setattr("sys.argv", ["dqn.py", "--help"])
    with pytest.raises(SystemExit) as exit_info:
        runpy.run_path(str(Path(__file__).parents[2] / "scripts" / "dqn.py"), run_name="__main__")
    assert exit_info.value.code == 0
    assert "--double-dqn" in capsys.readouterr().out


@pytest.mark.parametrize("flags, message", [
    (["--agents", "dqn,ppo"], "agents: expected some of dqn, potential_dqn (legible DQN runs as the arms), got dqn, ppo"),
    (["--legibility-weight", "-1"], "legibility_weight: the shaped arm's beta must differ from the greedy arm's 0"),
    (["--seeds", "1"], "seeds: expected an integer >= 2"),
    (["--q-temperature", "0"], "q_temperature: expected a finite number > 0"),
    (["--pareto-weights", "2,2"], "pareto_weights: expected each beta once"),
    (["--episodes", "10,20,30"], "episodes: expected one value or one per size"),
])
def test_command_line_rejects_bad_run_arguments(flags, message, capsys):
    with pytest.raises(SystemExit):
        main(["--quick", *flags])
    assert message in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("agent", ["dqn", "legible_dqn"])
def test_resumed_training_continues_as_the_uninterrupted_one(agent, tmp_path):
    def trainer():
        return SeedBatchedTrainer(TASK, _config(episodes=500), SMALL, agent=agent, seeds=(3, 4), envs=2)

    whole = trainer()
    whole.run(batches=30)
    torch.save(whole.state_dict(), tmp_path / "half.pt")
    expected = whole.run(batches=30)
    resumed = trainer()
    resumed.load_state_dict(torch.load(tmp_path / "half.pt", weights_only=True))  # plain tensors, dicts, lists
    got = resumed.run(batches=30)
    assert got.frames == expected.frames == 60 * 2 * SMALL.steps_per_batch  # 60 batches of 2 grids per seed
    assert torch.equal(got.losses, expected.losses)
    for key, value in expected.records.items():  # gains of goals not yet known are nan
        torch.testing.assert_close(got.records[key], value, rtol=0, atol=0, equal_nan=True)
    for mine, theirs in [(resumed.built.policy, whole.built.policy), (resumed.built.tabular, whole.built.tabular),
                         (resumed.built.loss, whole.built.loss)]:  # networks, epsilon, tables, target network
        for a, b in zip(mine.state_dict().values(), theirs.state_dict().values()):
            torch.testing.assert_close(a, b, rtol=0, atol=0, equal_nan=True)


def test_the_policy_acts_with_the_weights_the_loss_trains():
    trainer = SeedBatchedTrainer(TASK, _config(), SMALL, agent="legible_dqn", seeds=(0,), envs=2, max_frames=400)
    before = {k: v.clone() for k, v in trainer.built.policy.state_dict().items() if "body" in k}
    trainer.run()
    after = trainer.built.policy.state_dict()
    assert before and all(not torch.equal(v, after[k]) for k, v in before.items())


@pytest.mark.slow
def test_a_legible_dqn_seed_in_a_batch_trains_exactly_as_it_would_alone():
    # Seed 1 is grids 2-3 of the batch of seeds (0, 1, 2); alone it is grids 0-1. Its network init, replay
    # slots and draws, decision streams (run ids 2, 3) and gradients (a sum of per-seed means) are its own.
    batch = train(TASK, _config(episodes=500), SMALL, agent="legible_dqn", seeds=(0, 1, 2), envs=2, max_frames=600)
    alone = train(TASK, _config(episodes=500), SMALL, agent="legible_dqn", seeds=(1,), envs=2, max_frames=600)
    assert batch.frames == alone.frames == 600 and alone.losses.shape[0] > 50  # 75 batches, one update each
    for key, value in alone.records.items():
        if key != "run":  # the column index in the batch
            torch.testing.assert_close(batch.records[key][:, 2:4], value, rtol=0, atol=0, equal_nan=True)
    torch.testing.assert_close(batch.losses[:, 1], alone.losses[:, 0], rtol=1e-5, atol=1e-7)


@pytest.mark.slow
def test_every_arm_in_a_batch_of_arms_trains_exactly_as_it_would_alone():
    # The 2x2 and the paper's algorithm in one training: arm a's members are columns 4a .. 4a + 3 (2 seeds x
    # 2 grids); its options are per run, its network inits, replay draws and decision streams its seeds'.
    config = _config(episodes=500)
    arms = [arm.config(config) for arm in factorial_arms(1.0) + [PAPER_ARM]]
    batch = train(TASK, arms[0], SMALL, agent="legible_dqn", seeds=(0, 1), envs=2, max_frames=600, arms=arms)
    explored = []
    for a, arm in enumerate(arms):
        alone = train(TASK, arm, SMALL, agent="legible_dqn", seeds=(0, 1), envs=2, max_frames=600)
        for key, value in alone.records.items():
            if key != "run":  # the column index in the batch
                torch.testing.assert_close(batch.records[key][:, 4 * a : 4 * a + 4], value, rtol=0, atol=0,
                                           equal_nan=True)
        torch.testing.assert_close(batch.losses[:, 2 * a : 2 * a + 2], alone.losses, rtol=1e-5, atol=1e-7)
        explored.append(alone.records["next_cell"])
    assert not torch.equal(explored[0], explored[1])  # the arms act differently: the test compares something


def test_the_arms_of_a_batch_may_differ_only_in_the_options_of_the_action_choice():
    with pytest.raises(ValueError, match="arms: expected configs that differ from config only in"):
        make_agent(TASK, _config(), SMALL, agent="legible_dqn", seeds=(0,), envs=1,
                   arms=[_config(), _config(episodes=30)])


def test_baseline_seeds_start_from_their_own_networks():
    # The baseline's exploration draws are torch's global ones over the whole batch (EGreedyModule), so only
    # its parts are per seed: seed 1's initial network in a batch is the network of seed 1 alone.
    batch = make_agent(TASK, _config(), SMALL, agent="dqn", seeds=(0, 1), envs=1)
    alone = make_agent(TASK, _config(), SMALL, agent="dqn", seeds=(1,), envs=1)
    for a, b in zip(batch.loss.value_network_params.values(True, True), alone.loss.value_network_params.values(True, True)):
        torch.testing.assert_close(a[1:], b, rtol=0, atol=0)


def test_a_training_does_not_depend_on_what_drew_from_torch_before_it():
    # The baseline's EGreedyModule draws from torch's global generator; the trainer swaps in its own
    # stream, so global draws in between change nothing, and torch's own stream is left where it was.
    first = train(TASK, _config(episodes=4), SMALL, agent="dqn", seeds=(0, 1), envs=1)
    torch.manual_seed(123)
    torch.rand(1000)
    before = torch.get_rng_state()
    second = train(TASK, _config(episodes=4), SMALL, agent="dqn", seeds=(0, 1), envs=1)
    assert torch.equal(torch.get_rng_state(), before)
    assert torch.equal(first.records["next_cell"], second.records["next_cell"])
    assert torch.equal(first.losses, second.losses)


@pytest.mark.slow
def test_the_run_gives_the_same_cells_in_worker_processes_as_in_this_one(tmp_path):
    # Smaller than --quick (2 seeds, 10 episodes, the 2x2's arms only), still three trainings for the workers.
    def cells(workers):
        args = DQNRunArgs(tasks=("classic",), sizes=(3,), seeds=2, episodes=(10,), pareto_weights=(), paper_arm=False,
                          agents=("dqn",), arms_per_training=3, tabular_runs=0, bench="", workers=workers,
                          progress=False, out=str(tmp_path / str(workers)), ablation=False, large_grids=False)
        document = run(args, SMALL)
        assert document["workers"] == workers
        assert [c["networks"] for c in document["cells"]] == [6] * 3 + [2] + [2]  # arms 3 + 1, then dqn
        timing = {"wall_seconds", "frames_per_second"}
        return json.dumps([{k: v for k, v in c.items() if k not in timing} for c in document["cells"]])  # nan == nan

    assert cells(2) == cells(1)
