"""The experiment's comparisons (docs/algorithms.md section 4): which of its cells are compared, and
how (Welch between the algorithms, paired where the runs share their seeds)."""

from __future__ import annotations

from legiq_torch.experiment.spec import ExperimentSpec
from legiq_torch.results.result_cells import compare_cells
from legiq_torch.results.schema import cell_id


def compare_all(cells: list[dict], spec: ExperimentSpec) -> list[dict]:
    """The comparisons of the report: modified - original of the paper's cells
    (and of each replicate), at matched decays (2x2 design), the decay effect
    within each algorithm, and every variant against its own algorithm's cell
    (paired: the runs share their seeds)."""
    by_id = {c["id"]: c for c in cells}
    out = []

    def add(a: str, b: str, kind: str, pairs: bool) -> None:
        if a in by_id and b in by_id:
            out.append(compare_cells(by_id[a], by_id[b], kind, pairs))

    for size in spec.sizes:
        for task in spec.tasks:
            mod, orig = cell_id(task, size, "modified"), cell_id(task, size, "original")
            add(mod, orig, "main", False)
            for k in range(1, spec.replicates + 1):
                rep = {"replicate": k}
                add(cell_id(task, size, "modified", rep), cell_id(task, size, "original", rep), "replicate", False)
            d_orig, d_mod = (spec.config(a, size).decay for a in ("original", "modified"))
            add(cell_id(task, size, "modified", {"decay": d_orig}), orig, "matched decay", False)
            add(mod, cell_id(task, size, "original", {"decay": d_mod}), "matched decay", False)
            add(cell_id(task, size, "original", {"decay": d_mod}), orig, "decay effect", True)
            add(mod, cell_id(task, size, "modified", {"decay": d_orig}), "decay effect", True)
            add(cell_id(task, size, "modified", {"normalize": True}), orig, "normalize", False)
            for c in cells:
                if c["task"] == task and c["size"] == size and c["role"] == "variant" and \
                        "decay" not in c["variant"]:
                    add(c["id"], cell_id(task, size, c["algorithm"]), "variant", True)
    return out
