"""The experiment runner, its results.json, the metrics' statistics and the CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from legiq_torch import paper_task
from legiq_torch.experiment import ExperimentSpec, run_experiment, write_json_atomic
from legiq_torch.kernels import GridParams
from legiq_torch.metrics import mean_ci, run_metrics, welch

ROOT = Path(__file__).resolve().parents[1]
SMALL = dict(runs=8, tasks=("classic", "between"), sizes=(3,), ablation=True)
LEGIBILITY = ("exploit_legibility_both_minus_one", "exploit_minus_explore_legibility", "mean_step_legibility")


@pytest.fixture(scope="module")
def small_results():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield run_experiment(ExperimentSpec(workers=1, **SMALL), progress=False)
    finally:
        torch.set_num_threads(threads)


def _without_timings(results: dict) -> str:
    kept = {k: v for k, v in results.items() if k not in ("wall_seconds", "loops", "workers", "spec")}
    return json.dumps(kept, sort_keys=True)


def test_results_have_one_cell_per_task_size_algorithm_with_the_schema_keys(small_results):
    cells = small_results["cells"]
    assert [(c["task"], c["size"], c["algorithm"]) for c in cells] == [
        ("classic", 3, "original"), ("classic", 3, "modified"), ("between", 3, "original"), ("between", 3, "modified")
    ]
    for cell in cells:
        assert (cell["runs"], cell["episodes"], cell["max_steps"]) == (8, 50, 25)
        assert cell["decay"] == (0.025 if cell["algorithm"] == "original" else 0.05)
        assert set(cell["options"]) == {"distances", "normalize", "q_squash", "unknown_score", "min_goals"}
        metrics = cell["metrics"]
        assert set(metrics) == {*LEGIBILITY, "episode_all_goals_found", "reward_over_time"}
        assert set(cell["agent_metrics"]) == set(LEGIBILITY)
        assert len(metrics["reward_over_time"]) == 5
        assert 0.0 <= metrics["episode_all_goals_found"]["censored_fraction"] <= 1.0
        for m in [*(metrics[k] for k in LEGIBILITY), metrics["episode_all_goals_found"], *metrics["reward_over_time"]]:
            assert set(m) >= {"mean", "ci95", "n", "values"} and len(m["values"]) == 8
    assert small_results["schema"] == 1 and small_results["seed"] == 0
    assert set(small_results["versions"]) >= {"torch", "torchrl", "tensordict", "python", "legiq_torch"}


def test_every_number_that_must_be_finite_is_finite(small_results):
    for cell in small_results["cells"]:
        found = cell["metrics"]["episode_all_goals_found"]
        rewards = cell["metrics"]["reward_over_time"]
        for m in [found, *rewards, cell["metrics"]["mean_step_legibility"], cell["metrics"]["exploit_minus_explore_legibility"]]:
            assert math.isfinite(m["mean"]) and all(math.isfinite(v) for v in m["ci95"])
        assert all(1 <= v <= 50 for v in found["values"])  # episodes counted from 1, censored at E
        assert all(0.0 <= r["mean"] <= 10.0 for r in rewards)
        for name in ("mean_step_legibility",):
            assert all(0.0 <= v <= 1.0 for v in cell["metrics"][name]["values"])  # observer posterior


def test_comparisons_are_welch_differences_modified_minus_original(small_results):
    by_key = {(c["task"], c["algorithm"]): c for c in small_results["cells"]}
    for comp in small_results["comparisons"]:
        mod, orig = by_key[(comp["task"], "modified")], by_key[(comp["task"], "original")]
        for m in LEGIBILITY:
            expected = welch(mod["metrics"][m]["values"], orig["metrics"][m]["values"])
            assert comp["observer"][m]["difference"] == pytest.approx(expected["difference"], nan_ok=True)
        diff = comp["episode_all_goals_found"]
        a = np.mean(mod["metrics"]["episode_all_goals_found"]["values"])
        b = np.mean(orig["metrics"]["episode_all_goals_found"]["values"])
        assert diff["difference"] == pytest.approx(a - b)
        assert diff["excludes_zero"] == (diff["ci95"][0] > 0 or diff["ci95"][1] < 0)


def test_ablation_switches_each_option_once_per_task(small_results):
    rows = {(c["task"], c["ablation"]["option"]) for c in small_results["ablation"]}
    options = {"distances", "normalize", "q_squash", "unknown_score", "min_goals"}
    assert rows == {(t, o) for t in ("classic", "between") for o in options}
    for cell in small_results["ablation"]:
        assert cell["options"][cell["ablation"]["option"]] == cell["ablation"]["value"]
        assert "final_reward" in cell["versus_default"]


def test_same_seed_gives_identical_results_with_one_or_two_workers(small_results):
    again = run_experiment(ExperimentSpec(workers=2, **SMALL), progress=False)
    assert _without_timings(again) == _without_timings(small_results)


def test_a_different_seed_changes_the_results(small_results):
    spec = ExperimentSpec(workers=1, seed=1, **{**SMALL, "ablation": False})
    other = run_experiment(spec, progress=False)
    assert other["cells"][0]["metrics"]["mean_step_legibility"]["values"] != \
        small_results["cells"][0]["metrics"]["mean_step_legibility"]["values"]


def test_write_json_atomic_leaves_no_temporary_file_and_reads_back(tmp_path, small_results):
    path = tmp_path / "out" / "results.json"
    write_json_atomic(small_results, path)
    assert json.loads(path.read_text())["cells"][0]["task"] == "classic"
    assert [p.name for p in path.parent.iterdir()] == ["results.json"]


def test_write_json_atomic_keeps_the_old_file_when_writing_fails(tmp_path):
    path = tmp_path / "results.json"
    path.write_text('{"old": true}')
    with pytest.raises(TypeError):
        write_json_atomic({"bad": object()}, path)
    assert json.loads(path.read_text()) == {"old": True}
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]


def test_bad_specs_raise_errors_naming_the_problem():
    with pytest.raises(ValueError, match="runs"):
        ExperimentSpec(runs=0)
    with pytest.raises(ValueError, match="unknown task 'nope'"):
        ExperimentSpec(tasks=("nope",))
    with pytest.raises(ValueError, match="no layout for task 'classic' at size 7"):
        ExperimentSpec(sizes=(7,))
    with pytest.raises(ValueError, match="q_squash"):
        ExperimentSpec(options={"q_squash": "sideways"})
    with pytest.raises(ValueError, match=r"tasks, sizes: expected sequences such as \('classic',\)"):
        ExperimentSpec(tasks="classic")  # before: "unknown task 'c'"
    with pytest.raises(ValueError, match=r"seed: expected an integer in \[0, 2\*\*32\), got -1"):
        ExperimentSpec(seed=-1)


# -- metrics on hand-made records ---------------------------------------------------------------


def _records(rows: list[dict], runs: int, num_goals: int = 2) -> TensorDict:
    """Records [K, B] from per-step dicts (missing runs at a step are inactive)."""
    k = max(r["k"] for r in rows) + 1
    fields = ("active", "episode", "step", "state", "action", "explore", "target_goal", "known_goals",
              "next_state", "goal_entered", "run")
    data = {f: torch.zeros(k, runs, dtype=torch.int32) for f in fields}
    data["run"] = torch.arange(runs).expand(k, runs).clone()
    gains = torch.full((k, runs, num_goals), math.nan)
    for r in rows:
        for f in fields:
            if f in r:
                data[f][r["k"], r["b"]] = int(r[f])
        data["active"][r["k"], r["b"]] = 1
        gains[r["k"], r["b"]] = torch.tensor(r.get("gain", [math.nan] * num_goals))
    td = TensorDict({f: v.bool() if f in ("active", "explore") else v for f, v in data.items()}, batch_size=[k, runs])
    td["legibility_gain"] = gains
    return td


def test_run_metrics_on_hand_made_records_of_classic_3():
    task = paper_task("classic", 3)
    params = GridParams.build(task, 1)
    post = task.observer_posterior()  # [S, G]
    # Episode 0 (knows no goal, explores): 1 -> 0 -> 3 -> 6, ends in goal 0.
    # Episode 1 (knows 1 goal, exploits): 1 -> 2 -> 5 -> 8, ends in goal 1.
    # Episode 2 (knows 2 goals, exploits): 1 -> 4, truncated (no goal): left out of legibility.
    rows = []
    k = 0
    for episode, (cells, explore, known, goal) in enumerate(
        [([1, 0, 3, 6], True, 0, 0), ([1, 2, 5, 8], False, 1, 1), ([1, 4], False, 2, -1)]
    ):
        for t, (s, x) in enumerate(zip(cells, cells[1:])):
            last = t == len(cells) - 2
            rows.append(dict(k=k, b=0, episode=episode, step=t, state=s, next_state=x, explore=explore,
                             known_goals=known, goal_entered=goal if last else -1))
            k += 1
    metrics = run_metrics(_records(rows, 1), params, episodes=5)
    observer = metrics["observer"]
    explore_values = [post[0, 0], post[3, 0], post[6, 0]]  # episode 0, goal 0
    exploit_values = [post[2, 1], post[5, 1], post[8, 1]]  # episode 1, goal 1
    assert observer["mean_step_legibility"][0] == pytest.approx(float(sum(explore_values + exploit_values)) / 6)
    assert observer["exploit_minus_explore_legibility"][0] == pytest.approx(
        float(sum(exploit_values)) / 3 - float(sum(explore_values)) / 3)
    # No exploitation step of an episode that knew both goals ended in a goal: no value.
    assert math.isnan(observer["exploit_legibility_both_minus_one"][0])
    learning = metrics["learning"]
    assert learning["episode_all_goals_found"][0] == 2.0  # both visited by the end of episode 2 (from 1)
    assert not learning["censored"][0]
    # Returns per episode: 10, 10, 0, 0 (episodes 3, 4 never ran: 0); 5 slices of 1 episode.
    assert learning["reward_over_time"][0].tolist() == [10.0, 10.0, 0.0, 0.0, 0.0]
    assert learning["no_goal_episode_fraction"][0] == pytest.approx(3 / 5)


def test_run_metrics_counts_runs_that_never_find_every_goal_as_censored():
    task = paper_task("classic", 3)
    params = GridParams.build(task, 1)
    rows = [dict(k=0, b=0, episode=0, step=0, state=1, next_state=0, goal_entered=-1),
            dict(k=1, b=0, episode=0, step=1, state=0, next_state=3, goal_entered=-1),
            dict(k=2, b=0, episode=0, step=2, state=3, next_state=6, goal_entered=0)]
    learning = run_metrics(_records(rows, 1), params, episodes=4)["learning"]
    assert learning["censored"][0] and learning["episode_all_goals_found"][0] == 4.0


def test_mean_ci_uses_the_student_t_interval_and_ignores_nan():
    summary = mean_ci([1.0, 2.0, 3.0, math.nan])
    # mean 2, sd 1, n 3: t(0.975, 2) = 4.302653 -> half width 4.302653 / sqrt(3) = 2.484138
    assert summary["mean"] == 2.0 and summary["n"] == 3
    assert summary["ci95"] == pytest.approx([2.0 - 2.484138, 2.0 + 2.484138], abs=1e-6)
    assert math.isnan(summary["values"][3])
    assert math.isnan(mean_ci([math.nan])["mean"])


def test_welch_difference_and_degrees_of_freedom_match_a_hand_computation():
    a, b = [1.0, 2.0, 3.0, 4.0], [2.0, 4.0, 6.0]
    result = welch(a, b)
    # means 2.5 and 4; variances/n: (5/3)/4 = 5/12 and 4/3; se = sqrt(5/12 + 4/3) = sqrt(1.75) = 1.3228757
    # dof = 1.75^2 / ((5/12)^2/3 + (4/3)^2/2) = 3.0625 / (0.0578704 + 0.8888889) = 3.2347188
    assert result["difference"] == pytest.approx(-1.5)
    half = (result["ci95"][1] - result["ci95"][0]) / 2
    from scipy import stats

    assert half == pytest.approx(stats.t.ppf(0.975, 3.2347188) * 1.3228757, rel=1e-6)
    assert result["excludes_zero"] is False
    assert result["relative"] == pytest.approx(-1.5 / 4.0)


# -- the command line ---------------------------------------------------------------------------


def _reproduce(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "reproduce.py"), *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--runs", "0"], "--runs: expected an integer >= 1, got 0"),
        (["--tasks", "nope"], "unknown task 'nope'"),
        (["--sizes", "7"], "no layout for task 'classic' at size 7"),
        (["--q-squash", "sideways"], "--q-squash: invalid choice"),
    ],
)
def test_reproduce_rejects_bad_arguments_with_one_line_and_status_2_writing_nothing(tmp_path, args, message):
    out = tmp_path / "reports"
    done = _reproduce(*args, "--out", str(out))
    assert done.returncode == 2
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_reproduce_writes_results_figures_and_report_in_a_reduced_run(tmp_path):
    out = tmp_path / "reports"
    done = _reproduce("--runs", "4", "--sizes", "3", "--tasks", "classic", "--out", str(out), "--quiet",
                      "--no-ablation", "--workers", "1")
    assert done.returncode == 0, done.stderr
    assert "wrote" in done.stdout and " s" in done.stdout
    results = json.loads((out / "results.json").read_text())
    assert len(results["cells"]) == 2 and results["cells"][0]["runs"] == 4
    report = (out / "REPORT.md").read_text()
    assert "classic" in report
    figures = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert figures and all((out / "figures" / name).stat().st_size > 1000 for name in figures)


def test_a_batch_mixing_shaping_options_equals_one_batch_per_configuration():
    from legiq_torch.config import paper_config
    from legiq_torch.learners import make_learner
    from legiq_torch.policy import ShapingOptions

    task = paper_task("between", 5)
    configs = [paper_config("modified", 5, episodes=30), paper_config("modified", 5, episodes=30, normalize=True),
               paper_config("modified", 5, episodes=30, q_squash="paper"),
               paper_config("modified", 5, episodes=30, unknown_score="prior_times_q"),
               paper_config("modified", 5, episodes=30, min_goals=1)]
    runs = 4
    options = [ShapingOptions(c.normalize, c.q_squash, c.unknown_score, c.min_goals) for c in configs]
    mixed = make_learner(task, configs[0], runs * len(configs), seed=5, run_ids=list(range(runs)) * len(configs),
                         shaping=ShapingOptions.per_run([o for o in options for _ in range(runs)]))
    mixed_result = mixed.run(progress=False)
    for v, cfg in enumerate(configs):
        alone = make_learner(task, cfg, runs, seed=5, run_ids=list(range(runs)))
        result = alone.run(progress=False)
        block = slice(v * runs, (v + 1) * runs)
        assert torch.equal(mixed.state.q[block], alone.state.q), cfg.options()
        assert torch.equal(mixed.state.distances[block], alone.state.distances)
        assert torch.equal(mixed.state.feedback[block], alone.state.feedback)
        taken = result.records["active"]
        assert torch.equal(mixed_result.records["action"][: result.steps, block][taken], result.records["action"][taken])
    # the configurations really differ
    assert not torch.equal(mixed.state.q[:runs], mixed.state.q[2 * runs : 3 * runs])
