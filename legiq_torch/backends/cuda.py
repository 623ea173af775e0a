"""The GPU backend: the compiled step rule, one CUDA thread per run (numba's CUDA target).

The kernel calls :func:`legiq_torch.backends.cpu.run_one`, the very function the
compiled CPU loop runs: numba compiles a CPU-jitted function called from a
CUDA kernel as a device function, so both backends share one step rule (the
GPU's one difference: :func:`~legiq_torch.backends.cpu.rounded_product` maps to the
round-to-nearest product intrinsics, since the GPU compiler would otherwise
fuse a multiply and an add and change a Q update's last bit). A run's tables
are read and written in place in the learner's CUDA tensors, through
``numba.cuda.as_cuda_array`` (no copies); the per-step records go to the same
buffers as the torch loop's.

Equivalence: the arithmetic is the CPU kernel's, operation for operation,
except ``exp``/``log``/``log1p`` (the GPU's libdevice, not the C library); in
float64 these enter only action scores compared with ``TIE_TOLERANCE``, so the
tables and records are bitwise equal to the compiled CPU loop's (tested on a
GPU when one is present; under numba's CUDA simulator otherwise).

It needs numba's CUDA target: built into numba up to its 0.6x releases
(deprecated there), maintained as the ``numba-cuda`` package; the optional
extra ``gpu`` installs it with the CUDA toolkit's compiler libraries. With
``NUMBA_ENABLE_CUDASIM=1`` (numba's CUDA simulator, for tests without a GPU)
the kernel runs on CPU tensors, each simulated thread calling the CPU build of
:func:`~legiq_torch.backends.cpu.run_one`.

Select it with ``TabularLearner.run(backend="cuda")``; ``"auto"`` picks it for
learners on a CUDA device.
"""

from __future__ import annotations

import numba
import torch
from numba import cuda, types
from numba.core.extending import overload

from legiq_torch.backends.cpu import rounded_product, run_kernel, run_one

THREADS_PER_BLOCK = 64  # runs per block: one thread each


def available() -> bool:
    """Whether a CUDA GPU is usable by numba (always, under the simulator)."""
    return cuda.is_available()


def simulated() -> bool:
    """Whether numba's CUDA simulator stands in for the GPU (``NUMBA_ENABLE_CUDASIM=1``)."""
    return bool(numba.config.ENABLE_CUDASIM)


if not simulated():  # the simulator runs the CPU build, whose product is already rounded

    @overload(rounded_product, target="cuda")
    def _rounded_product_cuda(a, b):
        if a == types.float32:
            return lambda a, b: cuda.libdevice.fmul_rn(a, b)
        return lambda a, b: cuda.libdevice.dmul_rn(a, b)


@cuda.jit
def _kernel(tables, statics, flags, outputs, launch):
    """:func:`~legiq_torch.backends.cpu.run_one` for run ``b``, this thread's. ``launch`` is
    ``(limit, learning, scratch [B, 3, 4])``: a tuple, which reaches the kernel as it is
    under the simulator too (a bare array would arrive there as a simulated device array)."""
    limit, learning, scratch = launch
    b = cuda.grid(1)
    if b < scratch.shape[0]:
        run_one(b, tables, statics, flags, outputs, limit, learning, scratch[b, 0], scratch[b, 1:])


def run_cuda(learner, ints: torch.Tensor | None, gains: torch.Tensor | None, limit: int,
             sync_every: int) -> tuple[int, float]:
    """:func:`~legiq_torch.backends.cpu.run_kernel` on the GPU: one kernel launch per pass
    (learning, then the records of finished runs), one thread per run.

    Args:
        learner: a fresh :class:`~legiq_torch.agents.learners.TabularLearner` on a CUDA device
            (on the CPU under the simulator).
        ints, gains, limit, sync_every: as :func:`~legiq_torch.backends.cpu.run_compiled`'s.

    Returns:
        ``(K, wall_seconds)``.
    """
    state = learner.state
    on_gpu = state.q.device.type == "cuda"
    if not (on_gpu or simulated()):
        raise ValueError(f"backend='cuda': expected a learner on a CUDA device, got {str(state.q.device)!r}")
    as_array = cuda.as_cuda_array if on_gpu else torch.Tensor.numpy  # the simulator's device memory is the host's
    batch = state.batch_size
    scratch = as_array(torch.empty(batch, 3, 4, dtype=state.q.dtype, device=state.q.device))  # [B, 3, 4]
    blocks = -(-batch // THREADS_PER_BLOCK)

    def launch(arguments, limit_: int, learning: bool) -> None:
        _kernel[blocks, THREADS_PER_BLOCK](*arguments, (limit_, learning, scratch))
        cuda.synchronize()

    return run_kernel(learner, ints, gains, limit, sync_every, as_array, launch)
