"""The batched tensor learners against the plain-Python reference (the oracle).

Both read their random decisions from the same per-run streams, so on every
paper task, for both algorithms and every specification option (both exploit scores at
several betas and taus, both explore rules, a batch mixing them per run), they must take
the same actions and end with the same tables (float64, bit for bit), with each
learning loop: the torch fast loop and the compiled backend.
"""

from __future__ import annotations

import pytest
import torch

from legiq_torch import PAPER_SIZES, PAPER_TASKS, paper_task
from legiq_torch.core.config import paper_config
from legiq_torch.agents.learners import make_learner
from legiq_torch.core.scores import ShapingOptions
from legiq_torch.testing.oracle import reference_decisions, run_reference, run_reference_batch
from support import ANY_GOALS, goals_task

SEED = 11
RUNS = 3
# Shorter schedules at size 9 keep the test quick; learning still reaches both goals.
EPISODES = {3: 50, 5: 60, 9: 30}

OPTION_VARIANTS = [
    {},
    {"distances": "relaxed"},
    {"normalize": True},
    {"q_squash": "paper"},
    {"unknown_score": "prior_times_q"},
    {"min_goals": 1},
]


@pytest.fixture(params=["torch", "compiled"])
def backend(request) -> str:
    """The learning loop under test (``TabularLearner.run(backend=...)``)."""
    return request.param


def _compare(task, cfg, backend, run_configs=None):
    """Compares the runs step by step and table by table; returns the learner. With ``run_configs``
    one batch holds a run of each, its per-run shaping options, against the oracle run of each."""
    if run_configs is None:
        learner = make_learner(task, cfg, RUNS, seed=SEED)
        references = run_reference_batch(task, cfg, SEED, range(RUNS))
    else:
        shaping = ShapingOptions.per_run([ShapingOptions(**c.shaping()) for c in run_configs])
        learner = make_learner(task, cfg, len(run_configs), seed=SEED, shaping=shaping)
        references = [run_reference(task, c, reference_decisions(SEED, b, len(task.goals)))
                      for b, c in enumerate(run_configs)]
    result = learner.run(progress=False, backend=backend)
    records = result.records
    for b, ref in enumerate(references):
        taken = records["active"][:, b]
        assert records["action"][taken, b].tolist() == ref.actions, f"run {b}: actions differ"
        assert records["explore"][taken, b].tolist() == ref.explore
        assert records["target_goal"][taken, b].tolist() == ref.targets
        assert records["cell"][taken, b].tolist() == ref.cells
        assert records["goal_entered"][taken, b].tolist() == ref.goals_entered
        state = learner.state
        assert torch.equal(state.q[b], torch.tensor(ref.q, dtype=torch.float64)), f"run {b}: Q differs"
        assert state.feedback[b].tolist() == ref.feedback
        assert torch.equal(state.distances[b], torch.tensor(ref.distances, dtype=torch.float64))
        assert state.known[b].tolist() == ref.known
    return learner


@pytest.mark.slow
@pytest.mark.parametrize("size", PAPER_SIZES)
@pytest.mark.parametrize("name", PAPER_TASKS)
@pytest.mark.parametrize("algorithm", ["original", "modified"])
def test_learner_takes_the_reference_actions_and_tables_on_every_paper_task(algorithm, name, size, backend):
    cfg = paper_config(algorithm, size, episodes=EPISODES[size], dtype="float64")
    _compare(paper_task(name, size), cfg, backend)


@pytest.mark.slow
@pytest.mark.parametrize("variant", OPTION_VARIANTS[1:], ids=lambda v: "-".join(f"{k}={v}" for k, v in v.items()))
@pytest.mark.parametrize("name", PAPER_TASKS)
@pytest.mark.parametrize("size", [3, 5])
def test_modified_learner_matches_reference_for_each_option(variant, name, size, backend):
    cfg = paper_config("modified", size, episodes=EPISODES[size], dtype="float64", **variant)
    _compare(paper_task(name, size), cfg, backend)


@pytest.mark.slow
@pytest.mark.parametrize("variant", OPTION_VARIANTS[1:], ids=lambda v: "-".join(f"{k}={v}" for k, v in v.items()))
def test_modified_learner_matches_reference_for_each_option_on_classic_9(variant, backend):
    cfg = paper_config("modified", 9, episodes=EPISODES[9], dtype="float64", **variant)
    _compare(paper_task("classic", 9), cfg, backend)


# The direction-aware scores run in the torch loop only (the compiled loop refuses them).
DIRECTION_VARIANTS = [
    {"legibility_score": "progress"},
    {"legibility_score": "posterior_ratio"},
    {"legibility_score": "progress", "distances": "relaxed"},
    {"legibility_score": "posterior_ratio", "unknown_score": "prior_times_q", "min_goals": 1},
]


@pytest.mark.slow
@pytest.mark.parametrize("variant", DIRECTION_VARIANTS, ids=lambda v: "-".join(f"{k}={v}" for k, v in v.items()))
@pytest.mark.parametrize("name", PAPER_TASKS)
def test_modified_learner_matches_reference_for_each_direction_aware_score(variant, name):
    cfg = paper_config("modified", 5, episodes=EPISODES[5], dtype="float64", **variant)
    _compare(paper_task(name, 5), cfg, "torch")


@pytest.mark.slow
def test_direction_aware_comparison_is_not_vacuous():
    """The scores change the runs: the same seeds take other actions than with the paper's score."""
    task = paper_task("classic", 5)
    actions = {}
    for score in ("paper", "progress", "posterior_ratio"):
        cfg = paper_config("modified", 5, episodes=EPISODES[5], dtype="float64", legibility_score=score)
        records = make_learner(task, cfg, RUNS, seed=SEED).run(progress=False).records
        actions[score] = records["action"][records["active"][:, 0], 0].tolist()
    assert actions["progress"] != actions["paper"] and actions["posterior_ratio"] != actions["paper"]
    assert actions["progress"] != actions["posterior_ratio"]


# The shaped policy log_softmax(Q / tau) + beta * log L at several betas and taus, the uniform explore rule,
# beta and tau in the paper's score, and mixes with the other options; both learning loops.
POLICY_VARIANTS = [
    *({"exploit_score": "policy", "legibility_weight": beta, "q_temperature": tau}
      for beta in (0.0, 0.3, 1.0, 3.0) for tau in (0.5, 1.0)),
    {"explore_rule": "uniform"},
    {"legibility_weight": 0.3, "q_temperature": 0.5},
    {"exploit_score": "policy", "explore_rule": "uniform", "normalize": True, "legibility_weight": 3.0},
    {"exploit_score": "policy", "q_squash": "paper", "unknown_score": "prior_times_q", "min_goals": 1,
     "distances": "relaxed", "legibility_weight": 0.3},
]


def _variant_id(variant):
    return "-".join(f"{k}={v}" for k, v in variant.items())


def test_modified_learner_matches_reference_for_the_shaped_policy_and_the_uniform_explore_rule(backend):
    variant = {"exploit_score": "policy", "legibility_weight": 0.3, "q_temperature": 0.5, "explore_rule": "uniform"}
    _compare(paper_task("classic", 3), paper_config("modified", 3, episodes=EPISODES[3], dtype="float64", **variant),
             backend)


@pytest.mark.slow
@pytest.mark.parametrize("variant", POLICY_VARIANTS, ids=_variant_id)
def test_modified_learner_matches_reference_for_each_exploit_score_beta_tau_and_explore_rule(variant, backend):
    cfg = paper_config("modified", 5, episodes=EPISODES[5], dtype="float64", **variant)
    _compare(paper_task("classic", 5), cfg, backend)


@pytest.mark.slow
@pytest.mark.parametrize("name", PAPER_TASKS)
def test_a_batch_mixing_betas_taus_scores_and_explore_rules_matches_the_reference_run_by_run(name, backend):
    base = paper_config("modified", 5, episodes=EPISODES[5], dtype="float64")
    run_configs = [base.replace(exploit_score="policy", legibility_weight=beta, q_temperature=tau)
                   for beta, tau in ((0.0, 1.0), (0.3, 0.5), (1.0, 1.0), (3.0, 0.5))]
    run_configs += [base.replace(legibility_weight=0.3), base.replace(explore_rule="uniform"), base]
    learner = _compare(paper_task(name, 5), base, backend, run_configs)
    assert learner.agent.options.legibility_weight.tolist() == [0.0, 0.3, 1.0, 3.0, 0.3, 1.0, 1.0]


@pytest.mark.slow
def test_the_shaped_policy_comparison_is_not_vacuous():
    """Each beta takes other actions on the same seeds, and the shaped policy's choices were live."""
    task = paper_task("classic", 5)
    actions = {}
    for beta in (0.0, 0.3, 1.0, 3.0):
        cfg = paper_config("modified", 5, episodes=EPISODES[5], dtype="float64", exploit_score="policy",
                           legibility_weight=beta)
        records = make_learner(task, cfg, RUNS, seed=SEED).run(progress=False, backend="compiled").records
        shaped = records["active"] & ~records["explore"] & (records["known_goals"] >= 2)
        assert shaped.sum() > 100, beta
        actions[beta] = records["action"][records["active"]].tolist()
    assert len({tuple(a) for a in actions.values()}) == 4


# More goals than two (walls too, classic3goals_9): priors 1 / |known|, sums over the known goals.
GOAL_LAYOUTS = [*ANY_GOALS[1:], "classic3goals_9"]
GOAL_EPISODES = {5: 30, 9: 12}


@pytest.mark.parametrize("layout", GOAL_LAYOUTS)
@pytest.mark.parametrize("algorithm", ["original", "modified"])
def test_learner_matches_reference_for_any_goal_count(algorithm, layout, backend):
    task = goals_task(layout)
    cfg = paper_config(algorithm, task.size, episodes=GOAL_EPISODES[task.size], dtype="float64")
    learner = _compare(task, cfg, backend)
    if algorithm == "modified":  # a run that shaped with more than two goals known
        assert learner.state.known.sum(dim=1).max() > 2


@pytest.mark.slow
@pytest.mark.parametrize("variant", [{"normalize": True}, *DIRECTION_VARIANTS[:2]],
                         ids=lambda v: "-".join(f"{k}={v}" for k, v in v.items()))
@pytest.mark.parametrize("layout", GOAL_LAYOUTS)
def test_modified_learner_matches_reference_for_any_goal_count_with_the_scores_over_known_goals(variant, layout):
    task = goals_task(layout)
    cfg = paper_config("modified", task.size, episodes=GOAL_EPISODES[task.size], dtype="float64", **variant)
    _compare(task, cfg, "torch")


def test_original_learner_matches_reference_with_relaxed_bookkeeping(backend):
    cfg = paper_config("original", 5, episodes=40, dtype="float64", distances="relaxed")
    _compare(paper_task("between", 5), cfg, backend)


def test_reference_comparison_is_not_vacuous():
    """The compared runs explore, exploit, reach both goals and shape with legibility."""
    task = paper_task("classic", 5)
    cfg = paper_config("modified", 5, episodes=EPISODES[5], dtype="float64")
    result = make_learner(task, cfg, RUNS, seed=SEED).run(progress=False)
    records = result.records
    taken = records["active"]
    assert records["explore"][taken].any() and (~records["explore"][taken]).any()
    assert (records["goal_entered"][taken] == 0).any() and (records["goal_entered"][taken] == 1).any()
    shaped = taken & ~records["explore"] & (records["known_goals"] >= 2)
    assert shaped.sum() > 100
    gains = result.records["legibility_gain"][shaped]
    assert torch.isfinite(gains).all(dim=1).any()  # steps with both distances known
