"""The benchmark's measurements (``legiq bench``): throughput, scaling and memory of the learners, with
every ratio measured in one run against the plain-Python reference and the TorchRL rollout path
(:func:`run_bench`; :mod:`legiq_torch.bench.report` writes them into ``BENCH.md`` and a plot).

Agent-steps per second = (steps actually taken, summed over runs) / wall time.
The fast loop runs without per-step records (``record=False``) unless stated;
the reproduction is timed end to end, metrics included. Each learning loop
(``backend``: the eager torch loop, the compiled one at 1 and 2 threads) is
measured side by side; the compiled backend's JIT cost is measured cold (an
empty numba cache, in a fresh process) and from the on-disk cache. The GPU
backend (``cuda``, one thread per run) gets its rows when a CUDA device is
present, with its first call (JIT) timed; without one the report says so.

Examples:
    >>> find_row([{"backend": "torch", "batch": 150}, {"backend": "torch", "batch": 1024}], batch=1024)
    {'backend': 'torch', 'batch': 1024}
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, fields, replace

import torch

from legiq_torch.agents.compile_cache import warm_up_compiled
from legiq_torch.agents.learners import make_learner
from legiq_torch.backends import selection
from legiq_torch.core.config import paper_config
from legiq_torch.core.grid import grid_step
from legiq_torch.core.step_rule import EpisodeContext, choose_action
from legiq_torch.core.layout_files import PAPER_SIZES, PAPER_TASKS
from legiq_torch.core.tasks import paper_task
from legiq_torch.experiment.run import run_experiment
from legiq_torch.experiment.spec import ExperimentSpec
from legiq_torch.testing.oracle import run_reference_batch


@dataclass(frozen=True)
class BenchSpec:
    """What the benchmark measures; ``quick`` shrinks everything for the tests."""

    batches: tuple[int, ...] = (1, 150, 1024, 16384, 65536)  # B on classic 9
    sizes: tuple[int, ...] = (3, 9, 25, 51)  # N at B = scaling_batch
    scaling_batch: int = 1024  # B of the size sweep
    steps: int = 400  # batched steps per throughput measurement
    rollout_batches: tuple[int, ...] = (150, 1024)  # B of the TorchRL rollout path
    rollout_steps: int = 200  # batched steps through env.rollout
    reference_runs: int = 10  # runs of the plain-Python reference on classic 9
    reproduction_runs: int = 150  # runs per cell of the timed reproduction (150: the default)
    reference_reproduction: bool = True  # also time the reference on the same 18 cells
    torch_reproduction: bool = True  # time the reproduction on the torch loop too, where another backend is measured
    reproduction_workers: int = 2  # the compiled reproduction also in this many worker processes (under 2: not)
    device: str = "cpu"  # torch device of the learners
    backends: tuple[str, ...] = ("torch", "compiled")  # learning loops measured side by side
    gpu_batches: tuple[int, ...] = (1024, 16384, 65536, 262144)  # B of the cuda backend on classic 9, if a GPU
    torch_compile: bool = True  # also measure the rejected candidate: torch.compile of the batched step
    process_timing: bool = True  # also time the in-process reproductions as `legiq reproduce` processes
    jit_timing: bool = True  # also time the compiled backend's first compile in a fresh process (empty cache)
    target_batches: tuple[int, ...] = (1024, 16384, 65536)  # B of the targets' rows, compiled and the anchor
    target_memory_runs: int = 2000  # runs per task of the N = 9 experiment whose peak RSS is a target
    target_large_size: int = 51  # N of the one-run row (loop and metrics)
    target_repeats: int = 3  # each figure of the targets: the fastest of this many measurements
    target_seconds: float = 2.0  # and the loops beside the anchor: more rounds in turn while they took less
    targets_only: bool = False  # only the targets' figures (bench.targets), not the sections above them


QUICK = BenchSpec(
    batches=(1, 150),
    sizes=(3, 9),
    scaling_batch=64,
    steps=30,
    rollout_batches=(150,),
    rollout_steps=20,
    reference_runs=2,
    reproduction_runs=2,
    torch_reproduction=False,
    reproduction_workers=1,
    torch_compile=False,
    gpu_batches=(64,),
    process_timing=False,
    jit_timing=False,
    target_batches=(64, 256),
    target_memory_runs=10,
    target_large_size=9,
    target_repeats=1,
    target_seconds=0.0,
)


def _peak_rss_bytes() -> int:
    """The process's peak resident set size (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def state_bytes_per_run(learner) -> int:
    """Bytes of the learner's agent state per run, from the tensors' sizes."""
    state = learner.state
    total = sum(getattr(state, f.name).element_size() * getattr(state, f.name).numel() for f in fields(state))
    return total // state.batch_size


def fast_loop_throughput(algorithm: str, task, batch: int, steps: int, device: str, backend: str = "torch",
                         threads: int = 1, record: bool = False, tally: bool = False) -> dict:
    """Agent-steps/s of the fast loop over ``steps`` batched steps (paper config of the task's size), without
    the per-step records unless ``record`` and the metrics' tally unless ``tally``."""
    learner = make_learner(task, paper_config(algorithm, task.size), batch, seed=0, device=device)
    result = learner.run(record=record, tally=tally, progress=False, max_batched_steps=steps, backend=backend,
                         threads=threads)
    if learner.device.type == "cuda":
        torch.cuda.synchronize()
    return {
        "backend": f"{backend} x{threads}" if backend == "compiled" else backend,
        "algorithm": algorithm,
        "record": record,
        "tally": tally,
        "size": task.size,
        "batch": batch,
        "batched_steps": result.steps,
        "agent_steps": result.agent_steps,
        "seconds": result.wall_seconds,
        "steps_per_second": result.agent_steps / result.wall_seconds,
        "us_per_batched_step": 1e6 * result.wall_seconds / max(1, result.steps),
        "state_bytes_per_run": state_bytes_per_run(learner),
        "peak_rss_bytes": _peak_rss_bytes(),
    }


def rollout_throughput(algorithm: str, task, batch: int, steps: int, device: str) -> dict:
    """Agent-steps/s of the same learning through ``env.rollout(policy=...)``."""
    learner = make_learner(task, paper_config(algorithm, task.size), batch, seed=0, device=device)
    env, policy = learner.make_env(), learner.policy()
    began = time.perf_counter()
    env.rollout(steps, policy=policy, break_when_any_done=False)
    seconds = time.perf_counter() - began
    agent_steps = int(learner.state.clock.sum())
    return {"algorithm": algorithm, "batch": batch, "agent_steps": agent_steps, "seconds": seconds,
            "steps_per_second": agent_steps / seconds}


def reference_throughput(algorithm: str, task, runs: int) -> dict:
    """Agent-steps/s of the plain-Python reference, whole learning runs."""
    cfg = paper_config(algorithm, task.size)
    began = time.perf_counter()
    results = run_reference_batch(task, cfg, 0, range(runs))
    seconds = time.perf_counter() - began
    agent_steps = sum(len(r.actions) for r in results)
    return {"algorithm": algorithm, "runs": runs, "agent_steps": agent_steps, "seconds": seconds,
            "steps_per_second": agent_steps / seconds}


def reference_reproduction_seconds(runs: int) -> tuple[float, int]:
    """Wall time of the plain-Python reference over the 18 cells (``runs`` per cell)."""
    began = time.perf_counter()
    agent_steps = 0
    for size in PAPER_SIZES:
        for name in PAPER_TASKS:
            task = paper_task(name, size)
            for algorithm in ("original", "modified"):
                for run in run_reference_batch(task, paper_config(algorithm, size), 0, range(runs)):
                    agent_steps += len(run.actions)
    return time.perf_counter() - began, agent_steps


def _python(code: str, env: dict | None = None) -> str:
    """The stdout of ``python -c code`` in a fresh process (this interpreter, this package)."""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                          env={**os.environ, **(env or {})})
    return done.stdout.strip()


def import_seconds(module: str = "legiq_torch", repeats: int = 3) -> float:
    """The fastest of ``repeats`` fresh-process imports of ``module``."""
    code = f"import time; t = time.perf_counter(); import {module}; print(time.perf_counter() - t)"
    return min(float(_python(code)) for _ in range(repeats))


def jit_seconds(dtype: str = "float32") -> dict:
    """The compiled backend's first call in a fresh process (after the import), the learning loop and the
    metrics' walk (:func:`~legiq_torch.agents.compile_cache.warm_up_compiled`): with an empty numba cache (compiling)
    and again from the cache it wrote."""
    code = ("import time; from legiq_torch.backends import cpu; t = time.perf_counter(); "
            f"from legiq_torch.agents.compile_cache import warm_up_compiled; warm_up_compiled({dtype!r}); "
            "print(time.perf_counter() - t)")
    with tempfile.TemporaryDirectory() as cache:
        env = {"NUMBA_CACHE_DIR": cache}
        return {"cold": float(_python(code, env)), "cached": float(_python(code, env))}


def reproduce_process_seconds(runs: int, backend: str) -> float:
    """Wall time of ``legiq reproduce --no-ablation --no-controls --no-figures`` (the paper's 18 cells) as a
    process, import and workers included."""
    with tempfile.TemporaryDirectory() as out:
        began = time.perf_counter()
        subprocess.run([sys.executable, "-m", "legiq_torch.cli", "reproduce", "--runs", str(runs), "--no-ablation",
                        "--no-controls", "--no-figures", "--quiet", "--out", out, "--backend", backend], check=True,
                       capture_output=True)
        return time.perf_counter() - began


def torch_compile_step(batch: int, steps: int) -> dict:
    """The rejected candidate: ``torch.compile(dynamic=True)`` of one batched step of the modified
    algorithm on classic 9 (masked updates, no data-dependent shapes), cold and warm, beside
    the same eager step."""
    def make():
        learner = make_learner(paper_task("classic", 9), paper_config("modified", 9), batch, seed=0)
        params = learner.agent.step_params()
        return learner, replace(params, index=replace(params.index, compact=False))

    def step(learner, params, draws):
        # The fast loop's batched step (step_rule.choose_action, the grid, the learning update),
        # on the masked path that has no data-dependent shapes.
        tables, grid = learner.agent.tables(), learner.params
        where = (learner.cell, learner.step, learner.episode_start)
        context, decision = choose_action(params, tables, EpisodeContext(learner.target, tables.known, grid.start),
                                          learner.cell, learner.step, draws)
        next_cell, goal_id = grid_step(grid, learner.cell, decision.action)
        after = learner.learn_and_advance(params, tables, where, decision.action, next_cell, goal_id, decision.active)
        for buffer, value in zip((learner.target, *where), (context.target, *after)):
            buffer.copy_(value)

    timings = {}
    for name, fn in (("eager", step), ("compiled", torch.compile(step, dynamic=True))):
        learner, params = make()
        began = time.perf_counter()
        fn(learner, params, learner.agent.draws(0))
        timings[f"{name}_first_seconds"] = time.perf_counter() - began
        began = time.perf_counter()
        for k in range(1, steps):
            fn(learner, params, learner.agent.draws(k))
        timings[f"{name}_us_per_step"] = 1e6 * (time.perf_counter() - began) / (steps - 1)
    return {"batch": batch, **timings}


def _loops(spec: BenchSpec) -> list[tuple[str, int]]:
    """``(backend, threads)`` of every learning loop measured."""
    loops = []
    for backend in spec.backends:
        loops += [(backend, 1), (backend, 2)] if backend == "compiled" else [(backend, 1)]
    return loops


def gpu_rows(spec: BenchSpec, log=print) -> dict:
    """The cuda backend on classic 9 at ``spec.gpu_batches``: its first call (JIT, this process)
    and each row; ``{"missing": reason}`` without a CUDA device."""
    if not torch.cuda.is_available():
        return {"missing": "no CUDA device"}
    if not selection.cuda_available():
        return {"missing": "numba's CUDA target does not find the GPU (pip install 'legiq-torch[gpu]')"}
    began = time.perf_counter()
    fast_loop_throughput("modified", paper_task("classic", 3), 1, 1, "cuda", "cuda")
    out = {"jit_seconds": time.perf_counter() - began, "rows": [], "device": torch.cuda.get_device_name()}
    log(f"cuda backend first call (JIT, {out['device']}): {out['jit_seconds']:.2f} s")
    for algorithm in ("original", "modified"):
        for batch in spec.gpu_batches:
            row = fast_loop_throughput(algorithm, paper_task("classic", 9), batch, spec.steps, "cuda", "cuda")
            out["rows"].append(row)
            log(f"cuda       {algorithm:8s} N=9  B={batch:6d}: {row['steps_per_second'] / 1e6:8.3f} M steps/s")
    return out


def run_bench(spec: BenchSpec, log=print) -> dict:
    """Every measurement of ``spec``; ``log`` gets a line per measurement."""
    torch.manual_seed(0)
    out: dict = {"spec": spec.__dict__, "throughput": [], "scaling": [], "rollout": [], "reference": [],
                 "reproduction": [], "threads": {"torch": torch.get_num_threads()}, "load_average": [os.getloadavg()[0]]}
    if "compiled" in spec.backends:
        if spec.jit_timing:
            out["jit_seconds"] = jit_seconds()
            log(f"compiled backend JIT, fresh process: {out['jit_seconds']['cold']:.2f} s with an empty cache, "
                f"{out['jit_seconds']['cached']:.2f} s from the cache")
        warm_up_compiled()  # this process's throughput rows are warm
    out["import_seconds"] = import_seconds()
    log(f"import legiq_torch, fresh process: {out['import_seconds']:.2f} s")
    out["gpu"] = gpu_rows(spec, log)
    if "missing" in out["gpu"]:
        log(f"cuda backend: not measured: {out['gpu']['missing']}")
    if spec.targets_only:
        out["ratios"], out["peak_rss_bytes"] = ratios(out), _peak_rss_bytes()
        out["load_average"].append(os.getloadavg()[0])
        return out
    for algorithm in ("original", "modified"):
        _loop_rows(spec, algorithm, out, log)
    out["reproduction"] = reproduction_rows(spec, log)
    if spec.reference_reproduction:
        seconds, steps = reference_reproduction_seconds(spec.reproduction_runs)
        out["reference_reproduction_seconds"], out["reference_reproduction_agent_steps"] = seconds, steps
        log(f"reference reproduction (same 18 cells): {seconds:.2f} s")
    if spec.torch_compile:
        out["torch_compile"] = [torch_compile_step(batch, spec.rollout_steps) for batch in spec.rollout_batches]
        for row in out["torch_compile"]:
            log(f"torch.compile step B={row['batch']}: first call {row['compiled_first_seconds']:.1f} s, "
                f"{row['compiled_us_per_step']:.0f} us per step (eager {row['eager_us_per_step']:.0f} us)")
    out["ratios"] = ratios(out)
    out["peak_rss_bytes"] = _peak_rss_bytes()
    out["load_average"].append(os.getloadavg()[0])
    return out


def _loop_rows(spec: BenchSpec, algorithm: str, out: dict, log) -> None:
    """``algorithm``'s rows on classic (each learning loop's throughput on classic 9 and against the size,
    the rollout path's and the reference's), appended to ``out``'s lists."""
    classic9 = paper_task("classic", 9)
    for backend, threads in _loops(spec):
        name = "fast loop " if backend == "torch" else f"{backend} x{threads}"
        for batch in spec.batches:
            row = fast_loop_throughput(algorithm, classic9, batch, spec.steps, spec.device, backend, threads)
            out["throughput"].append(row)
            log(f"{name} {algorithm:8s} N=9  B={batch:6d}: {row['steps_per_second'] / 1e6:8.3f} M steps/s "
                f"({row['us_per_batched_step']:.0f} us per batched step, {row['state_bytes_per_run']} B/run)")
        for size in spec.sizes:
            row = fast_loop_throughput(algorithm, paper_task("classic", size), spec.scaling_batch, spec.steps,
                                       spec.device, backend, threads)
            out["scaling"].append(row)
            log(f"{name} {algorithm:8s} N={size:<3d} B={spec.scaling_batch}: "
                f"{row['steps_per_second'] / 1e6:8.3f} M steps/s")
    for batch in spec.rollout_batches:
        row = rollout_throughput(algorithm, classic9, batch, spec.rollout_steps, spec.device)
        out["rollout"].append(row)
        log(f"rollout    {algorithm:8s} N=9  B={batch:6d}: {row['steps_per_second'] / 1e6:8.3f} M steps/s")
    row = reference_throughput(algorithm, classic9, spec.reference_runs)
    out["reference"].append(row)
    log(f"reference  {algorithm:8s} N=9  {spec.reference_runs} runs: {row['steps_per_second'] / 1e6:8.3f} M steps/s")


def reproduction_rows(spec: BenchSpec, log=print) -> list[dict]:
    """The paper's 18 cells (``spec.reproduction_runs`` runs each, metrics included) timed with each backend
    (the torch loop unless ``spec.torch_reproduction`` is off and another is measured; the compiled one also
    in ``spec.reproduction_workers`` workers); the rows with the default workers are also timed as a
    ``legiq reproduce`` process."""
    rows, pool = [], spec.reproduction_workers
    for backend in spec.backends:
        if backend == "torch" and len(spec.backends) > 1 and not spec.torch_reproduction:
            continue
        for workers in (0, pool) if backend == "compiled" and pool > 1 else (0,):  # 0: in-process (compiled)
            began = time.perf_counter()
            experiment = ExperimentSpec(runs=spec.reproduction_runs, ablation=False, controls=False, device=spec.device,
                                        backend=backend, workers=workers)
            results = run_experiment(experiment, progress=False)
            row = {"backend": backend, "workers": results["workers"], "seconds": time.perf_counter() - began,
                   "loop_seconds": sum(loop["wall_seconds"] for loop in results["loops"]),
                   "agent_steps": sum(c["agent_steps"] for c in results["cells"]),
                   "process_seconds": reproduce_process_seconds(spec.reproduction_runs, backend)
                   if workers == 0 and spec.process_timing else None}
            rows.append(row)
            log(f"reproduction {backend} (18 cells x {spec.reproduction_runs} runs, metrics included, "
                f"{row['workers']} worker(s)): {row['seconds']:.2f} s"
                + (f"; as a process: {row['process_seconds']:.2f} s" if row["process_seconds"] else ""))
    return rows


def find_row(rows: list[dict], **match) -> dict | None:
    """The first of ``rows`` whose items include ``match``; ``None`` when none does."""
    for row in rows:
        if all(row.get(k) == v for k, v in match.items()):
            return row
    return None


def ratios(out: dict) -> list[tuple[str, float | None]]:
    """The headline ratios, each from figures of this one run."""
    rows = []
    ref = {r["algorithm"]: r["steps_per_second"] for r in out["reference"]}
    throughput = out["throughput"]
    for backend in ("torch", "compiled x1", "compiled x2"):
        label = "fast loop" if backend == "torch" else backend
        for batch in (150, 1024, 16384):
            for algorithm in ("modified", "original"):
                fast = find_row(throughput, backend=backend, algorithm=algorithm, batch=batch)
                if fast:
                    rows.append((f"{algorithm} {label} / plain Python, classic 9, B={batch}",
                                 fast["steps_per_second"] / ref[algorithm]))
    for backend in ("compiled x1", "compiled x2"):
        for batch in (150, 1024, 16384):
            fast = find_row(throughput, backend=backend, algorithm="modified", batch=batch)
            eager = find_row(throughput, backend="torch", algorithm="modified", batch=batch)
            if fast and eager:
                rows.append((f"modified {backend} / eager torch loop, classic 9, B={batch}",
                             fast["steps_per_second"] / eager["steps_per_second"]))
    for row in out.get("gpu", {}).get("rows", []):
        if row["algorithm"] == "modified" and "modified" in ref:
            rows.append((f"modified cuda (GPU) / plain Python (CPU), classic 9, B={row['batch']}",
                         row["steps_per_second"] / ref["modified"]))
        if row["algorithm"] == "modified":
            eager = find_row(throughput, backend="torch", algorithm="modified", batch=row["batch"])
            if eager:
                rows.append((f"modified cuda (GPU) / eager torch loop ({out['spec']['device']}), classic 9, "
                             f"B={row['batch']}", row["steps_per_second"] / eager["steps_per_second"]))
    mod = find_row(throughput, backend="torch", algorithm="modified", batch=1024)
    orig = find_row(throughput, backend="torch", algorithm="original", batch=1024)
    if mod and orig:
        rows.append(("modified / original cost per agent-step, B=1024", orig["steps_per_second"] / mod["steps_per_second"]))
    for row in out["rollout"]:
        fast = find_row(throughput, backend="torch", algorithm=row["algorithm"], batch=row["batch"])
        if fast:
            rows.append((f"{row['algorithm']} fast loop / env.rollout, B={row['batch']}",
                         fast["steps_per_second"] / row["steps_per_second"]))
    torch_row = find_row(out["reproduction"], backend="torch")
    if "reference_reproduction_seconds" in out:
        for row in out["reproduction"]:
            rows.append((f"reproduction: plain Python / batched {row['backend']}, {row['workers']} worker(s) (same 18 cells)",
                         out["reference_reproduction_seconds"] / row["seconds"]))
    for row in out["reproduction"]:
        if torch_row and row["backend"] != "torch":
            rows.append((f"reproduction: eager torch / {row['backend']}, {row['workers']} worker(s)",
                         torch_row["seconds"] / row["seconds"]))
    for backend in {r["backend"] for r in throughput}:
        best = max((r for r in throughput if r["algorithm"] == "modified" and r["backend"] == backend),
                   key=lambda r: r["steps_per_second"])
        rows.append((f"modified best agent-steps/s (M), {backend}, classic 9, B={best['batch']}",
                     best["steps_per_second"] / 1e6))
    return sorted(rows, key=lambda r: "best" in r[0])
