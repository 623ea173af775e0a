"""The study's numbers from its answers: the paper's two objectives measured with observers.

Each answer is joined with what the study knows of its question and the participant never saw:
the algorithm, the phase, how far into the episode it paused (``step / moves`` in quarters), the
true goal, whether the last move explored, the goals the agent knew, and the project's model
observer's posterior at the cell shown. From them:

* goal-inference accuracy per algorithm and phase, overall and against the quarter of the episode;
* explore/exploit: accuracy, and the AUC of the stated ``P(exploit)`` (``0.5 +- mode_confidence / 2``)
  against the truth (exploit = the last move did not explore), per algorithm;
* known goals: goal accuracy per algorithm and number of goals the agent knew (where recorded);
* effects: modified minus original, and all goals known minus some;
* calibration of the model observer: answers binned by the model's posterior of the true goal,
  the human accuracy in each bin against the model's mean (and the people's stated confidence).

Every interval is a percentile bootstrap over participants (:class:`ParticipantBootstrap`): a
draw resamples whole participants with replacement, so an interval reflects how people differ.
"""

from __future__ import annotations

import numpy as np

from legiq_torch.observe.design import StudyDesign

LEVEL = 0.95
QUARTERS = ((0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0))
CALIBRATION_BINS = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0)


def answer_records(study: dict, rows: list[dict]) -> dict[str, np.ndarray]:
    """``[N]`` columns of the answers ``rows`` (storage rows: ``number``, ``stimulus``, ``step``,
    ``goal``, ``confidence``, ``mode``, ``mode_confidence``) joined with their stimuli."""
    stimuli = {s["id"]: s for s in study["stimuli"]}
    numbers = sorted({row["number"] for row in rows})
    index = {number: i for i, number in enumerate(numbers)}
    columns: dict[str, list] = {name: [] for name in (
        "participant", "algorithm", "phase", "quarter", "goal_correct", "truly_exploit", "said_exploit",
        "exploit_score", "known_goals", "all_known", "model_true", "confidence", "chance")}
    for row in rows:
        stimulus = stimuli[row["stimulus"]]
        layout = study["layouts"][stimulus["layout"]]
        step, goals = row["step"], len(layout["goals"])
        said = row["mode"] == "exploit"
        sure = row["mode_confidence"] if row["mode_confidence"] is not None else 0.0
        known = stimulus["known_goals"]
        for name, value in (
                ("participant", index[row["number"]]), ("algorithm", stimulus["algorithm"]),
                ("phase", stimulus["phase"]), ("quarter", min(int(4 * step / stimulus["moves"]), 3)),
                ("goal_correct", row["goal"] == stimulus["goal"]),
                ("truly_exploit", not stimulus["explore"][step - 1]), ("said_exploit", said),
                ("exploit_score", 0.5 + (sure if said else -sure) / 2), ("known_goals", -1 if known is None else known),
                ("all_known", known == goals), ("model_true", layout["posterior"][stimulus["cells"][step]][stimulus["goal"]]),
                ("confidence", row["confidence"]), ("chance", 1.0 / goals)):
            columns[name].append(value)
    return {name: np.array(values) for name, values in columns.items()}


class ParticipantBootstrap:
    """``draws`` resamplings of ``participants`` participants with replacement (from ``seed``): the
    weights ``[B, P]``, how often each participant is drawn."""

    def __init__(self, participants: int, draws: int = 2000, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        self.participants, self.draws = participants, draws
        self.weights = rng.multinomial(participants, np.full(participants, 1.0 / participants), size=draws)

    def interval(self, estimates: np.ndarray) -> tuple[float, float]:
        """The percentile interval of the ``[B]`` bootstrap ``estimates`` (NaN draws left out)."""
        finite = estimates[np.isfinite(estimates)]
        if finite.size == 0:
            return float("nan"), float("nan")
        low, high = np.quantile(finite, [(1 - LEVEL) / 2, (1 + LEVEL) / 2])
        return float(low), float(high)

    def sums(self, participant: np.ndarray, values: np.ndarray) -> tuple[float, np.ndarray]:
        """``(the sum of values [N], the [B] bootstrap sums)``, answer ``i`` of participant ``participant[i]``."""
        per = np.bincount(participant, weights=values.astype(float), minlength=self.participants)  # [P]
        return float(per.sum()), self.weights @ per

    def mean(self, records: dict, values: np.ndarray, mask: np.ndarray) -> tuple[float, np.ndarray]:
        """The mean of ``values`` over the answers of ``mask`` and its ``[B]`` bootstrap draws."""
        total, total_draws = self.sums(records["participant"][mask], values[mask])
        count, count_draws = self.sums(records["participant"][mask], np.ones(int(mask.sum())))
        with np.errstate(invalid="ignore", divide="ignore"):
            return (total / count if count else float("nan")), total_draws / count_draws

    def auc(self, records: dict, mask: np.ndarray) -> tuple[float, np.ndarray]:
        """The AUC of ``exploit_score`` against ``truly_exploit`` over the answers of ``mask`` (ties
        count half), and its ``[B]`` bootstrap draws (each answer weighted by its participant's draws)."""
        score, positive = records["exploit_score"][mask], records["truly_exploit"][mask]
        levels, level = np.unique(score, return_inverse=True)  # [U], [n]
        key = records["participant"][mask] * levels.size + level.ravel()
        shape = (self.participants, levels.size)
        pos_per = np.bincount(key[positive], minlength=shape[0] * shape[1]).reshape(shape)  # [P, U]
        neg_per = np.bincount(key[~positive], minlength=shape[0] * shape[1]).reshape(shape)
        weights = np.vstack([np.ones(self.participants), self.weights])  # [1 + B, P]: the sample, then the draws
        pos, neg = weights @ pos_per, weights @ neg_per  # [1 + B, U]
        below = np.cumsum(neg, axis=1) - neg  # negatives scored strictly lower
        with np.errstate(invalid="ignore", divide="ignore"):
            auc = (pos * (below + 0.5 * neg)).sum(axis=1) / (pos.sum(axis=1) * neg.sum(axis=1))
        return float(auc[0]), auc[1:]


def estimate(boot: ParticipantBootstrap, value: float, draws: np.ndarray, n: int) -> dict:
    """``{"n", "mean", "ci95"}`` of ``value`` and its bootstrap ``draws`` (``ci95`` the percentile interval)."""
    return {"n": int(n), "mean": value, "ci95": list(boot.interval(draws))}


def _goal_tables(records: dict, boot: ParticipantBootstrap, algorithms: list[str]) -> dict:
    by_phase, by_quarter, by_known = [], [], []
    correct = records["goal_correct"]
    for algorithm in algorithms:
        mine = records["algorithm"] == algorithm
        for phase in ("early", "late"):
            mask = mine & (records["phase"] == phase)
            by_phase.append({"algorithm": algorithm, "phase": phase,
                             **estimate(boot, *boot.mean(records, correct, mask), mask.sum())})
            for q, bounds in enumerate(QUARTERS):
                cell = mask & (records["quarter"] == q)
                by_quarter.append({"algorithm": algorithm, "phase": phase, "quarter": list(bounds),
                                   **estimate(boot, *boot.mean(records, correct, cell), cell.sum())})
        for known in sorted(set(records["known_goals"][mine & (records["known_goals"] >= 0)].tolist())):
            mask = mine & (records["known_goals"] == known)
            by_known.append({"algorithm": algorithm, "known_goals": known,
                             **estimate(boot, *boot.mean(records, correct, mask), mask.sum())})
    return {"goal": by_phase, "goal_by_quarter": by_quarter, "known_goals": by_known}


def _mode_table(records: dict, boot: ParticipantBootstrap, algorithms: list[str]) -> list[dict]:
    right = records["said_exploit"] == records["truly_exploit"]
    out = []
    for algorithm in algorithms:
        mask = records["algorithm"] == algorithm
        out.append({"algorithm": algorithm, "explored": float(1 - records["truly_exploit"][mask].mean()),
                    "accuracy": estimate(boot, *boot.mean(records, right, mask), mask.sum()),
                    "auc": estimate(boot, *boot.auc(records, mask), mask.sum())})
    return out


def effect_estimates(records: dict, boot: ParticipantBootstrap) -> list[dict]:
    """The tabular effects, each a difference with its bootstrap interval: modified minus original
    (goal accuracy overall and per phase, mode accuracy, mode AUC) and, where the stimuli recorded
    the goals known, goal accuracy with all goals known minus with some (at least one, not all), per
    algorithm: the paper's second objective, that knowing one goal shows less than knowing both."""
    original, modified = records["algorithm"] == "original", records["algorithm"] == "modified"
    right = records["said_exploit"] == records["truly_exploit"]
    pairs = [("goal accuracy", records["goal_correct"], modified, original, boot.mean),
             ("goal accuracy, early", records["goal_correct"], modified & (records["phase"] == "early"),
              original & (records["phase"] == "early"), boot.mean),
             ("goal accuracy, late", records["goal_correct"], modified & (records["phase"] == "late"),
              original & (records["phase"] == "late"), boot.mean),
             ("explore/exploit accuracy", right, modified, original, boot.mean),
             ("explore/exploit AUC", None, modified, original, lambda r, _, m: boot.auc(r, m))]
    effects = []
    for name, values, a, b, statistic in pairs:
        (va, da), (vb, db) = statistic(records, values, a), statistic(records, values, b)
        effects.append({"effect": f"{name}, modified - original", **estimate(boot, va - vb, da - db, a.sum() + b.sum())})
    recorded = records["known_goals"] >= 0
    for algorithm in ("original", "modified"):
        mine = recorded & (records["algorithm"] == algorithm)
        full, fewer = mine & records["all_known"], mine & ~records["all_known"] & (records["known_goals"] >= 1)
        if full.any() and fewer.any():
            (va, da), (vb, db) = boot.mean(records, records["goal_correct"], full), \
                boot.mean(records, records["goal_correct"], fewer)
            effects.append({"effect": f"goal accuracy, all goals known - some, {algorithm}",
                            **estimate(boot, va - vb, da - db, full.sum() + fewer.sum())})
    return effects


def calibration(records: dict, boot: ParticipantBootstrap) -> dict:
    """The model observer against the people: per bin of its posterior of the true goal, its mean,
    the human goal accuracy (interval) and stated confidence; the expected calibration error
    ``sum_b n_b / N * |accuracy_b - model_b|``."""
    bins, error = [], 0.0
    model, total = records["model_true"], len(records["model_true"])
    for i, (low, high) in enumerate(zip(CALIBRATION_BINS[:-1], CALIBRATION_BINS[1:])):
        mask = (model >= low) & ((model < high) if i < len(CALIBRATION_BINS) - 2 else (model <= high))
        if not mask.any():
            continue
        human = estimate(boot, *boot.mean(records, records["goal_correct"], mask), mask.sum())
        mean_model = float(model[mask].mean())
        bins.append({"low": low, "high": high, "model": mean_model, "human": human,
                     "confidence": float(records["confidence"][mask].mean())})
        error += mask.sum() / total * abs(human["mean"] - mean_model)
    return {"bins": bins, "expected_calibration_error": float(error)}


def study_results(study: dict, design: dict, rows: list[dict], simulations: list[dict], draws: int = 2000,
                  seed: int = 0) -> dict:
    """The report's document: every number STUDY.md and the figures show, from the study, its answers and
    the simulated observers' runs that gave some of them (``simulations``)."""
    if not rows:
        raise ValueError("answers: the study has no answers yet; nothing to report")
    records = answer_records(study, rows)
    participants = int(records["participant"].max()) + 1
    boot = ParticipantBootstrap(participants, draws, seed)
    algorithms = [a for a in ("original", "modified") if a in set(records["algorithm"].tolist())]
    questions = {k: len(StudyDesign(**design).plan(study, k)) for k in sorted({r["number"] for r in rows})}
    complete = sum(1 for k, n in questions.items() if sum(r["number"] == k for r in rows) == n)
    return {"kind": "legiq-observe-report", "schema": 1,
            "study": {"seed": study["seed"], "source": study["source"], "stimuli": len(study["stimuli"]),
                      "layouts": sorted(study["layouts"]), "design": design},
            "simulations": simulations, "participants": participants, "complete_participants": complete, "answers": len(rows),
            "bootstrap": {"draws": draws, "seed": seed, "level": LEVEL},
            "chance_goal": float(records["chance"].mean()),
            **_goal_tables(records, boot, algorithms), "mode": _mode_table(records, boot, algorithms),
            "effects": effect_estimates(records, boot), "calibration": calibration(records, boot)}
