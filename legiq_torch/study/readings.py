"""The reading search: every reading of the paper, chosen on one set of seeds and reported on another.

**A reading** (:func:`reading_space`) is one value of each specification option that the paper leaves
open (``distances``, ``normalize``, ``q_squash``, ``unknown_score``) and of the min-goals threshold
(``min_goals`` 1 or 2): 2**5 = 32 readings, each read with each legibility score of
:data:`SCORES` (96 in all). The decays are the paper's table in every reading: they are stated
hyperparameters, not a reading of the text. Other decays are a separate, labelled sensitivity axis
(:func:`decay_settings`), run for the defaults' options only.

**Seeds.** A reading is chosen on the *selection* runs ``0 .. R - 1`` and reported on the *held-out*
runs ``R .. 2R - 1`` (:data:`SEED_SETS`; a run's stream is fixed by its index, so the two sets share
no stream), so the chosen reading's held-out distance carries no winner's curse.

**The distance** to the paper (:func:`paper_distance`): over the paper's numeric section VI figures
(the tallied ``magnitude`` claims of ``claims.json``), the root mean square of (ours - paper) / the
paper's margin. **The noise floor** (:func:`bootstrap_distances`): the distance of one fixed reading
on runs resampled with replacement within each cell, which is how far the distance moves by the
runs drawn alone.

Examples:
    >>> len(reading_space()), reading_space()[0]
    (32, {'distances': 'paper', 'normalize': False, 'q_squash': 'logistic', 'unknown_score': 'prior', 'min_goals': 1})
    >>> paper_distance({"B1": (0.15, 0.12, 0.03), "B2": (0.13, 0.13, 0.03)})  # sqrt((1**2 + 0**2) / 2)
    0.7071067811865476
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.stats import spearmanr

from legiq_torch.core.config import ALGORITHMS, LearnerConfig, paper_config
from legiq_torch.core.options import option
from legiq_torch.core.progress import progress_bar
from legiq_torch.experiment.spec import Configuration, ExperimentSpec, Job
from legiq_torch.report.claims import evaluate_claims, load_claims
from legiq_torch.report.verdicts import AGREES, NO_DATA, NOT_RUN
from legiq_torch.results.metrics import LEGIBILITY_METRICS, SLICES
from legiq_torch.results.result_cells import FOUND, compare_cells
from legiq_torch.results.schema import SCHEMA, cell_id
from legiq_torch.results.statistics import welch
from legiq_torch.study.scaling import pack_jobs, restricted

# The options a reading sets (their values: ``options.OPTIONS``; min_goals 1 or 2).
READING_OPTIONS = ("distances", "normalize", "q_squash", "unknown_score", "min_goals")
# The options that shape only the modified's action choice: the original's cells ignore them.
MODIFIED_ONLY = ("q_squash", "unknown_score", "min_goals")
# The legibility scores a reading can read its legibility claims with (docs/metrics.md).
SCORES = ("observer", "target", "agent")
# The per-run metrics the claims read (every score's legibility objectives).
CLAIM_METRICS = tuple(f"{score}/{m}" for score in SCORES for m in LEGIBILITY_METRICS) + \
    tuple(f"reward_slice_{i}" for i in range(1, SLICES + 1)) + (FOUND, "reward_mean")
# The decay sensitivity axis: each algorithm's decay, "paper" being the paper's table.
DECAYS = ("paper", 0.0, 0.01, 0.025, 0.05)
PAPER_DECAYS = {"decay_original": "paper", "decay_modified": "paper"}
# The two sets of runs: (name, index of the set): set k holds runs k R .. (k + 1) R - 1.
SEED_SETS = (("selection", 0), ("held_out", 1))


def reading_space() -> list[dict]:
    """Every reading: one value of each of :data:`READING_OPTIONS`, as one dict per reading."""
    choices = {name: option(name).choices or (1, 2) for name in READING_OPTIONS}
    return [dict(zip(choices, values)) for values in itertools.product(*choices.values())]


def default_reading() -> dict:
    """The reading the reproduction runs: the options' defaults (``LearnerConfig``)."""
    return {name: getattr(LearnerConfig, name) for name in READING_OPTIONS}


def search_readings(count: int | None = None) -> list[dict]:
    """The readings a search scores: the defaults' first, then the rest of :func:`reading_space` in
    its order; the first ``count`` of them (all when ``count`` is ``None`` or at least the space).

    Examples:
        >>> [r["min_goals"] for r in search_readings(3)]
        [2, 1, 1]
    """
    default = default_reading()
    readings = [default] + [r for r in reading_space() if r != default]
    return readings if count is None else readings[:count]


def decay_settings() -> list[dict]:
    """The decay axis: each pair of :data:`DECAYS` for the two algorithms, the paper's first.

    Examples:
        >>> len(decay_settings()), decay_settings()[1]
        (25, {'decay_original': 'paper', 'decay_modified': 0.0})
    """
    return [{"decay_original": a, "decay_modified": m} for a, m in itertools.product(DECAYS, DECAYS)]


def reading_variant(reading: dict, algorithm: str, size: int, decays: dict = PAPER_DECAYS) -> dict:
    """The options ``reading`` gives ``algorithm`` at ``size`` under ``decays`` (a cell variant: option -> value)."""
    decay = decays[f"decay_{algorithm}"]
    variant = {k: v for k, v in reading.items() if algorithm == "modified" or k not in MODIFIED_ONLY}
    variant["decay"] = paper_config(algorithm, size).decay if decay == "paper" else decay
    return variant


def reading_jobs(spec: ExperimentSpec, settings: list[tuple[dict, dict]], runs: int, first_run: int = 0) -> list[Job]:
    """The loops of the search at the spec's sizes for ``settings`` (``(reading, decays)`` pairs): one
    configuration per distinct ``(algorithm, variant)``, runs ``first_run .. first_run + runs - 1`` of
    each task, batched per algorithm, size and distances."""
    jobs = []
    for size in spec.sizes:
        for algorithm in ALGORITHMS:
            variants = {tuple(reading_variant(r, algorithm, size, d).items()): None for r, d in settings}
            configurations = [Configuration(paper_config(algorithm, size, **dict(v)), v, runs, "variant", first_run)
                              for v in variants]
            jobs += pack_jobs(spec, size, configurations)
    return jobs


def search_settings(readings: list[dict]) -> list[tuple[dict, dict]]:
    """What the search runs: every reading at the paper's decays, and the defaults' options at every
    setting of :func:`decay_settings` (the sensitivity axis)."""
    return [(r, PAPER_DECAYS) for r in readings] + [(default_reading(), d) for d in decay_settings()[1:]]


def paper_distance(deviations: dict[str, tuple[float, float, float]]) -> float:
    """Root mean square of ``(ours - paper) / margin`` over ``{claim: (ours, paper, margin)}``
    (``nan`` values are left out; ``nan`` when none is left)."""
    z = [(ours - paper) / margin for ours, paper, margin in deviations.values() if math.isfinite(ours)]
    return math.sqrt(sum(x * x for x in z) / len(z)) if z else math.nan


def numeric_claims() -> list[dict]:
    """The paper's numeric section VI figures: the tallied ``magnitude`` claims of ``claims.json``."""
    return [c for c in load_claims()["claims"] if c["rule"] == "magnitude" and c["tally"]]


def reading_document(cells_by_id: dict[str, dict], reading: dict, tasks: tuple[str, ...],
                     sizes: tuple[int, ...], decays: dict = PAPER_DECAYS) -> dict:
    """A results document of one reading: its cells renamed as the paper's (variant ``{}``,
    role main) and their mod - orig comparisons, for :func:`~legiq_torch.report.claims.evaluate_claims`."""
    cells, comparisons = [], []
    for task in tasks:
        for size in sizes:
            pair = []
            for algorithm in ALGORITHMS:
                source = cells_by_id[cell_id(task, size, algorithm, reading_variant(reading, algorithm, size, decays))]
                pair.append({**source, "id": cell_id(task, size, algorithm), "variant": {}, "role": "main"})
            cells += pair
            comparisons.append(compare_cells(*(restricted(c, CLAIM_METRICS) for c in pair[::-1]), "main", False))
    return {"schema": SCHEMA, "spec": {"tasks": list(tasks), "sizes": list(sizes)}, "cells": cells,
            "comparisons": comparisons}


def _claim_cells(claim: dict) -> tuple[str, str]:
    """The ids of the modified's and the original's cell of a magnitude claim (as a reading's document names them)."""
    task, size = claim["cells"][0].split()
    return cell_id(task, int(size), "modified"), cell_id(task, int(size), "original")


def _deviation(document: dict, claim: dict, score: str) -> tuple[float, float, float]:
    """``(ours, paper, margin)`` of a magnitude claim on ``document`` (``nan`` where not run)."""
    metric = claim["metric"].replace("{reading}", score)
    wanted = _claim_cells(claim)
    item = next((c["metrics"].get(metric) for c in document["comparisons"] if (c["a"], c["b"]) == wanted), None)
    ours = math.nan if item is None else item["relative" if claim.get("relative") else "difference"]
    return ours, claim["value"], claim["margin"]


def score_reading(document: dict, score: str, observer_verdicts: dict[str, str]) -> dict:
    """The distance of one reading (``score``: the legibility score its legibility claims read)
    and its verdicts on the tallied claims (``observer_verdicts``: those of the observer score,
    which the other scores' legibility verdicts replace)."""
    deviations = {c["id"]: _deviation(document, c, score) for c in numeric_claims()}
    verdicts = dict(observer_verdicts)
    if score != "observer":
        verdicts.update({row.id: row.verdict for row in evaluate_claims(document, reading=score) if row.tally})
    return {"distance": paper_distance(deviations),
            "deviations": {k: {"ours": o, "paper": p, "margin": m} for k, (o, p, m) in deviations.items()},
            "agrees": sum(v == AGREES for v in verdicts.values()), "verdicts": verdicts}


def score_readings(cells: list[dict], readings: list[dict], tasks: tuple[str, ...], sizes: tuple[int, ...],
                   decays: dict = PAPER_DECAYS, progress: bool | None = None, label: str = "readings") -> list[dict]:
    """Every reading with every legibility score (:data:`SCORES`), scored on ``cells``, in the order given."""
    by_id = {c["id"]: c for c in cells}
    bar = progress_bar(len(readings), progress, label, unit="reading", leave=True)
    scored = []
    for reading in readings:
        document = reading_document(by_id, reading, tasks, sizes, decays)
        observer = {row.id: row.verdict for row in evaluate_claims(document) if row.tally}
        scored += [{"reading": reading, "score": score, **score_reading(document, score, observer)}
                   for score in SCORES]
        bar.update(1)
    bar.close()
    return scored


def rank_key(row: dict) -> tuple[float, int]:
    """A scored reading's place: by :func:`paper_distance` (a ``nan`` last), then by the claims agreed (more first)."""
    return row["distance"] if math.isfinite(row["distance"]) else math.inf, -row["agrees"]


def bootstrap_distances(cells: list[dict], reading: dict, score: str, resamples: int, seed: int) -> np.ndarray:
    """The noise floor: :func:`paper_distance` of ``reading`` (read with ``score``) on ``resamples``
    resamplings of ``cells``' runs (with replacement, within each cell; numpy, ``seed``). ``[resamples]``.

    Each claim's two cells are resampled on their own (the claims' tests treat them as independent
    groups); a cell that two claims share is resampled once per resampling, the same way for both.
    """
    by_id = {c["id"]: c for c in cells}
    sources, claims = {}, []
    for claim in numeric_claims():
        task, size = claim["cells"][0].split()
        ids = {name: cell_id(task, int(size), algorithm, reading_variant(reading, algorithm, int(size)))
               for algorithm, name in zip(ALGORITHMS[::-1], _claim_cells(claim))}
        if all(i in by_id for i in ids.values()):  # a claim whose cells did not run is left out, as in its distance
            sources.update({name: by_id[i] for name, i in ids.items()})
            claims.append(claim)
    rng = np.random.default_rng(seed)
    out = np.empty(resamples)
    for k in range(resamples):
        picks = {name: rng.integers(0, cell["runs"], cell["runs"]) for name, cell in sources.items()}
        deviations = {}
        for claim in claims:
            metric = claim["metric"].replace("{reading}", score)
            mod, orig = (np.asarray(sources[n]["values"][metric], dtype=np.float64)[picks[n]] for n in _claim_cells(claim))
            test = welch(mod, orig)
            deviations[claim["id"]] = (test["relative" if claim.get("relative") else "difference"], claim["value"],
                                       claim["margin"])
        out[k] = paper_distance(deviations)
    return out


def claim_agreement(scored: list[dict]) -> list[dict]:
    """Per tallied claim: the fraction of ``scored`` readings whose verdict agrees, the count of each
    verdict, whether any reading changes it (``affected``: more than one verdict among them), and
    whether the search's cells decide it at all (``evaluated``: some verdict other than *not run* or
    *no data*; a claim on sizes or controls the search does not run is not)."""
    out = []
    for claim in (c for c in load_claims()["claims"] if c["tally"]):
        verdicts = [r["verdicts"][claim["id"]] for r in scored if claim["id"] in r["verdicts"]]
        counts = {v: verdicts.count(v) for v in sorted(set(verdicts))}
        out.append({"id": claim["id"], "agree_fraction": counts.get(AGREES, 0) / len(verdicts) if verdicts else math.nan,
                    "verdicts": counts, "affected": len(counts) > 1,
                    "evaluated": bool(set(counts) - {NOT_RUN, NO_DATA})})
    return out


def exclusive_pairs(scored: list[dict]) -> list[list[str]]:
    """The pairs of tallied claims that some reading agrees with, each of them, but none with both."""
    ids = list(dict.fromkeys(i for r in scored for i in r["verdicts"]))
    agreeing = {i: {k for k, r in enumerate(scored) if r["verdicts"].get(i) == AGREES} for i in ids}
    return [[a, b] for a, b in itertools.combinations(ids, 2)
            if agreeing[a] and agreeing[b] and not agreeing[a] & agreeing[b]]


def _summary(row: dict) -> dict:
    """A scored reading without its per-claim deviations and verdicts (what the document keeps of most)."""
    return {"distance": row["distance"], "agrees": row["agrees"]}


def search_section(selection: list[dict], held_out: list[dict], readings: list[dict], tasks: tuple[str, ...],
                   sizes: tuple[int, ...], resamples: int, seed: int, progress: bool | None = None) -> dict:
    """The reading search's section of ``scaling.json`` from the cells of the two seed sets
    (:data:`SEED_SETS`): every reading scored on both, ranked on the selection set; the chosen
    (closest in-sample) reading, the defaults' and the top ten with their held-out figures; the
    noise floor (:func:`bootstrap_distances` of the defaults' reading, observer score, held out);
    per claim the held-out agreement (:func:`claim_agreement`); the claims no reading agrees with,
    split into those some reading moves and those none does (and those the search's cells cannot decide);
    and the decay axis (the defaults' options at every :func:`decay_settings`, held out)."""
    chosen = score_readings(selection, readings, tasks, sizes, progress=progress, label="readings (selection)")
    reported = score_readings(held_out, readings, tasks, sizes, progress=progress, label="readings (held out)")
    pairs = sorted(zip(chosen, reported), key=lambda pair: rank_key(pair[0]))
    both = [{"reading": a["reading"], "score": a["score"], "selection": _summary(a), "held_out": _summary(b)}
            for a, b in pairs]
    default = next(k for k, (a, _) in enumerate(pairs) if a["reading"] == readings[0] and a["score"] == "observer")
    floor = bootstrap_distances(held_out, readings[0], "observer", resamples, seed)
    agreement = claim_agreement(reported)
    # the paper's decays are the first setting, already scored with every reading
    decays = [{**PAPER_DECAYS, "score": r["score"], **_summary(r)} for r in reported if r["reading"] == readings[0]]
    for setting in decay_settings()[1:]:
        rows = score_readings(held_out, [readings[0]], tasks, sizes, setting, progress=False)
        decays += [{**setting, "score": r["score"], **_summary(r)} for r in rows]
    return {
        "space": len(reading_space()), "scored": len(readings), "options": list(READING_OPTIONS),
        "scores": list(SCORES), "sizes": list(sizes), "runs": held_out[0]["runs"],
        "seed_sets": {name: [k * held_out[0]["runs"], (k + 1) * held_out[0]["runs"]] for name, k in SEED_SETS},
        "numeric_claims": [{k: c[k] for k in ("id", "cells", "metric", "value", "margin")} |
                           {"relative": c.get("relative", False)} for c in numeric_claims()],
        "all": both,
        "top": [{"reading": a["reading"], "score": a["score"], "selection": a, "held_out": b} for a, b in pairs[:10]],
        "default": {"rank": default + 1, "selection": pairs[default][0], "held_out": pairs[default][1]},
        "noise_floor": {"reading": readings[0], "score": "observer", "set": "held_out", "resamples": resamples,
                        "seed": seed, "mean": float(floor.mean()), "sd": float(floor.std(ddof=1)),
                        "ci95": [float(np.quantile(floor, 0.025)), float(np.quantile(floor, 0.975))]},
        "rank_correlation": _spearman([a["distance"] for a, _ in pairs], [b["distance"] for _, b in pairs]),
        "claims": agreement,
        "unreproduced": [c["id"] for c in agreement if c["affected"] and not c["verdicts"].get(AGREES)],
        "reading_independent": [c["id"] for c in agreement if c["evaluated"] and not c["affected"]],
        "not_evaluated": [c["id"] for c in agreement if not c["evaluated"]],
        "exclusive_pairs": exclusive_pairs(reported),
        "decays": {"values": list(DECAYS), "reading": readings[0], "set": "held_out", "settings": decays},
    }


def _spearman(a: list[float], b: list[float]) -> float:
    """Spearman's rank correlation of two lists (ties averaged; ``nan`` pairs left out)."""
    keep = [(x, y) for x, y in zip(a, b) if math.isfinite(x) and math.isfinite(y)]
    return float(spearmanr(*zip(*keep)).statistic) if len(keep) > 2 else math.nan
