"""The GPU backend: the compiled step rule, one CUDA thread per run (numba's CUDA target).

The kernel calls :func:`legiq_torch.backends.cpu_kernel.run_one`, the very function the
compiled CPU loop runs: numba compiles a CPU-jitted function called from a
CUDA kernel as a device function, so both backends share one step rule (the
GPU's one difference: :func:`~legiq_torch.backends.cpu_kernel.rounded_product` maps to the
round-to-nearest product intrinsics, since the GPU compiler would otherwise
fuse a multiply and an add and change a Q update's last bit). It takes the
kernel's arguments (:func:`legiq_torch.agents.kernel_inputs.kernel_arguments`),
never a learner: a run's tables are read and written in place in the learner's
CUDA tensors, through ``numba.cuda.as_cuda_array`` (no copies); the per-step
records go to the same buffers as the torch loop's.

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
:func:`~legiq_torch.backends.cpu_kernel.run_one`.

Select it with ``TabularLearner.run(backend="cuda")``; ``"auto"`` picks it for
learners on a CUDA device.
"""

from __future__ import annotations

import torch

from legiq_torch.backends.numba_environment import prepare_numba

prepare_numba()  # before numba loads and the kernels are decorated: a bad NUMBA_NUM_THREADS, a broken cache
from numba import cuda, types  # noqa: E402
from numba.core.extending import overload  # noqa: E402

from legiq_torch.backends.cpu_kernel import run_kernel, run_one  # noqa: E402
from legiq_torch.backends.selection import cuda_simulated  # noqa: E402
from legiq_torch.backends.step_scores import rounded_product  # noqa: E402

THREADS_PER_BLOCK = 64  # runs per block: one thread each

if not cuda_simulated():  # the simulator runs the CPU build, whose product is already rounded

    @overload(rounded_product, target="cuda")
    def _rounded_product_cuda(a, b):
        if a == types.float32:
            return lambda a, b: cuda.libdevice.fmul_rn(a, b)
        return lambda a, b: cuda.libdevice.dmul_rn(a, b)


@cuda.jit
def _kernel(tables, statics, flags, outputs, launch):
    """:func:`~legiq_torch.backends.cpu_kernel.run_one` for run ``b``, this thread's. ``launch`` is
    ``(limit, learning, scores [B, 3, 4], path [B, max_steps, 4], path_gains [B, max_steps, 1, G])``: a
    tuple, which reaches the kernel as it is under the simulator too (a bare array would arrive there
    as a simulated device array)."""
    limit, learning, scores, path, path_gains = launch
    b = cuda.grid(1)
    if b < scores.shape[0]:
        run_one(b, tables, statics, flags, outputs, limit, learning,
                (scores[b, 0], scores[b, 1:], path[b], path_gains[b]))


def run_cuda(arguments: tuple, limit: int, sync_every: int) -> tuple[int, float]:
    """:func:`~legiq_torch.backends.cpu_kernel.run_kernel` on the GPU: one kernel launch per pass
    (learning, then the records of finished runs), one thread per run.

    Args:
        arguments: ``(tables, statics, flags, outputs)`` of tensors on a CUDA device (on the
            CPU under the simulator), as :func:`~legiq_torch.agents.kernel_inputs.kernel_arguments`
            gathers them.
        limit: the most batched steps, as :func:`~legiq_torch.backends.cpu_kernel.run_kernel`'s.
        sync_every: the torch loop's check interval, as
            :func:`~legiq_torch.backends.cpu_kernel.run_kernel`'s.

    Returns:
        ``(K, wall_seconds)``.
    """
    q = arguments[0][0]  # [B, Gq, S, A]
    on_gpu = q.device.type == "cuda"
    if not (on_gpu or cuda_simulated()):
        raise ValueError(f"backend='cuda': expected a learner on a CUDA device, got {str(q.device)!r}")
    as_array = cuda.as_cuda_array if on_gpu else torch.Tensor.numpy  # the simulator's device memory is the host's
    batch = q.shape[0]
    max_steps, num_goals = arguments[2][3], arguments[0][3].shape[1]
    scratch = (as_array(torch.empty(batch, 3, 4, dtype=q.dtype, device=q.device)),  # [B, 3, 4] each run's scores
               as_array(torch.empty(batch, max_steps, 4, dtype=torch.int32, device=q.device)),  # its episode's steps
               as_array(torch.empty(batch, max_steps, 1, num_goals, dtype=torch.float32, device=q.device)))  # and gains
    blocks = -(-batch // THREADS_PER_BLOCK)

    def launch(arrays, limit_: int, learning: bool) -> None:
        _kernel[blocks, THREADS_PER_BLOCK](*arrays, (limit_, learning, *scratch))
        cuda.synchronize()

    return run_kernel(arguments, limit, sync_every, as_array, launch)
