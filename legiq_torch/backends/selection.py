"""Which learning loop runs: ``"torch"``, ``"compiled"`` (numba, CPU) or ``"cuda"`` (numba's CUDA target).

:func:`select_backend` names the loop a learner runs on a device, with the shaping options it
runs (:func:`compiled_unsupported`: the compiled step rule scores the paper's legibility only). Whether
numba is installed is looked up (``importlib.util.find_spec``), not imported: this module loads
neither numba nor the launchers (:mod:`legiq_torch.backends.cpu`, :mod:`legiq_torch.backends.cuda`),
so ``import legiq_torch`` and the torch loop never load numba. Only the questions that need numba
itself import it, where they are asked: its thread count (:func:`threads`), its CUDA target
(:func:`cuda_available`, :func:`cuda_simulated`).

``backend="auto"`` falls back to the torch loop where the compiled loops cannot run the options;
it warns once per process and reason (a ``UserWarning`` naming the option and its value), so
that an experiment's many batches of one configuration warn once.
"""

from __future__ import annotations

import importlib.util
import os
import warnings

import torch

from legiq_torch.core.config import BACKENDS
from legiq_torch.core.options import kernel_refusal
from legiq_torch.core.scores import ShapingOptions

_threads: int | None = None  # set_threads; None: numba's thread count
_warned: set[str] = set()  # the reasons backend="auto" ran the torch loop for, already warned about here


def compiled_available() -> bool:
    """Whether numba is installed (the ``compiled`` extra); looked up, not imported."""
    return importlib.util.find_spec("numba") is not None


def cuda_available() -> bool:
    """Whether the ``cuda`` backend can run: numba's CUDA target imports and finds a GPU
    (or its simulator is on). Imports ``numba.cuda`` (about 0.1 s), so only asked for
    when a backend on a GPU is wanted."""
    if not compiled_available():
        return False
    try:
        from numba import cuda  # deferred: numba and its CUDA target load only when a GPU backend is asked for
    except ImportError:  # a numba without its CUDA target
        return False
    return cuda.is_available()


def cuda_simulated() -> bool:
    """Whether numba's CUDA simulator stands in for the GPU (``NUMBA_ENABLE_CUDASIM=1``); needs numba."""
    import numba  # deferred: asked only where numba's CUDA target is wanted

    return bool(numba.config.ENABLE_CUDASIM)


def threads() -> int:
    """The threads the compiled CPU loop uses by default: :func:`set_threads`'s count, else
    every core numba sees (``numba.config.NUMBA_NUM_THREADS``: the CPU count unless the
    ``NUMBA_NUM_THREADS`` environment variable says otherwise)."""
    if _threads is not None:
        return _threads
    if not compiled_available():
        return os.cpu_count() or 1
    import numba  # deferred: asked only by the compiled loops, which load numba anyway

    return numba.config.NUMBA_NUM_THREADS


def thread_count(count: int | None) -> int:
    """``count`` checked (an integer >= 1), or :func:`threads` for ``None``.

    Raises:
        ValueError: ``count`` is not an integer >= 1.

    Examples:
        >>> thread_count(2)
        2
    """
    if count is None:
        return threads()
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ValueError(f"threads: expected an integer >= 1, got {count!r}")
    return count


def set_threads(count: int) -> None:
    """Sets :func:`threads` (``count >= 1``).

    Examples:
        >>> previous = threads(); set_threads(1); threads()
        1
        >>> set_threads(previous)
    """
    global _threads
    _threads = thread_count(count)


def compiled_unsupported(options: ShapingOptions) -> str | None:
    """Why the compiled loops cannot run ``options`` (``None``: they can), for their
    error message; ``backend="auto"`` runs the torch loop instead.

    The registry's rule (:func:`legiq_torch.core.options.kernel_refusal`) on the
    options' values, each run's where the batch mixes them: the compiled kernel scores
    the paper's legibility score only (every exploit score, explore rule, ``beta`` and ``tau``).

    Examples:
        >>> compiled_unsupported(ShapingOptions()) is None
        True
        >>> compiled_unsupported(ShapingOptions(legibility_score="progress"))
        "the compiled loop scores the paper's legibility, got legibility_score='progress'"
    """
    return kernel_refusal(options.run_values())


def select_backend(backend: str, device: torch.device | str, options: ShapingOptions | None = None) -> str:
    """The backend that runs: ``"torch"``, ``"compiled"`` or ``"cuda"``.

    ``"auto"`` picks ``"compiled"`` on the CPU when numba is installed, ``"cuda"`` on a CUDA
    device when numba's CUDA target finds the GPU, else ``"torch"``; and ``"torch"`` where the
    compiled loop cannot run ``options`` (:func:`compiled_unsupported`), with a ``UserWarning``
    naming the reason, once per process and reason. ``"cuda"`` also runs CPU learners under
    numba's CUDA simulator (``NUMBA_ENABLE_CUDASIM=1``, tests). An explicit ``"compiled"`` or
    ``"cuda"`` is returned whatever ``options`` are: the learner refuses the ones it cannot run.

    Raises:
        ValueError: an unknown name, or a backend that cannot run on ``device`` here.

    Examples:
        >>> select_backend("torch", torch.device("cpu"))
        'torch'
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {', '.join(map(repr, BACKENDS))}, got {backend!r}")
    try:
        device = torch.device(device)
    except RuntimeError:
        raise ValueError(f"device: expected a torch device such as 'cpu' or 'cuda', got {device!r}") from None
    if backend == "auto":
        picked = _auto_backend(device)
        reason = compiled_unsupported(options) if picked != "torch" and options is not None else None
        if reason is None:
            return picked
        _warn_torch_loop(reason)
        return "torch"
    if backend == "compiled":
        if not compiled_available():
            raise ValueError("backend='compiled' needs numba: "
                             "pip install 'legiq-torch[compiled]' (or pip install numba)")
        if device.type != "cpu":
            raise ValueError(f"backend='compiled' runs on the CPU, got device {str(device)!r}; use backend='cuda'")
    if backend == "cuda":
        if not cuda_available():
            raise ValueError("backend='cuda' needs numba's CUDA target and a GPU: pip install 'legiq-torch[gpu]'")
        if device.type != "cuda" and not cuda_simulated():
            raise ValueError(f"backend='cuda' runs on a CUDA device, got device {str(device)!r}; "
                             "use backend='compiled' on the CPU")
    return backend


def _auto_backend(device: torch.device) -> str:
    """What ``backend="auto"`` runs on ``device`` whatever the options."""
    if device.type == "cpu":
        return "compiled" if compiled_available() else "torch"
    return "cuda" if device.type == "cuda" and cuda_available() else "torch"


def _warn_torch_loop(reason: str) -> None:
    """Warns that ``backend="auto"`` runs the torch loop for ``reason``, the first time in this process."""
    if reason in _warned:
        return
    _warned.add(reason)
    # stacklevel 4: past this function, select_backend and TabularLearner.run, to the run's caller.
    warnings.warn(f"backend='auto' runs the torch loop: {reason}", UserWarning, stacklevel=4)
