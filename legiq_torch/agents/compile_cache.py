"""numba's on-disk cache of the compiled backend, filled ahead of the first run (``legiq compile``).

:func:`warm_up_compiled` builds small learners and runs them with ``backend="compiled"``,
so it lives with the learners, above the backends it compiles.
"""

from __future__ import annotations

from legiq_torch.agents.learners import make_learner
from legiq_torch.core.config import paper_config
from legiq_torch.core.tasks import paper_task
from legiq_torch.results.metrics import run_metrics


def warm_up_compiled(dtype: str = "float32") -> None:
    """Compiles (or loads from numba's on-disk cache) what the compiled backend runs on ``dtype``
    tables: both algorithms' learning loop with records and a streamed tally, and without records, and
    the metrics' walk over records, with the array types of an experiment's batches (several runs and
    steps, so that the record columns are strided as there). ``legiq compile`` calls it; the first
    compile takes about 20 s.

    Examples:
        >>> warm_up_compiled()  # from the cache after the first time
    """
    for algorithm in ("original", "modified"):
        for record in (True, False):  # an experiment's loops (a few runs' records and the tally), the bench's
            learner = make_learner(paper_task("classic", 3), paper_config(algorithm, 3, episodes=1, dtype=dtype),
                                   runs=2)
            result = learner.run(record=record, tally=True, progress=False, backend="compiled", max_batched_steps=2)
            if record:
                run_metrics(result.records, learner.params, 1)
