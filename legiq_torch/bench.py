"""``legiq bench``: throughput, scaling and memory of the learners, with every
ratio measured in one run against the plain-Python reference and the TorchRL
rollout path. Writes ``BENCH.md`` and a plot.

Agent-steps per second = (steps actually taken, summed over runs) / wall time.
The fast loop runs without per-step records (``record=False``) unless stated;
the reproduction is timed end to end, metrics included.

Examples:
    $ legiq bench --quick --out my-bench
"""

from __future__ import annotations

import resource
import sys
import time
from dataclasses import dataclass, fields
from pathlib import Path

import torch

from .config import paper_config
from .experiment import ExperimentSpec, run_experiment
from .learners import make_learner
from .reference import run_reference_batch
from .tasks import PAPER_SIZES, PAPER_TASKS, paper_task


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
    device: str = "cpu"  # torch device of the learners


QUICK = BenchSpec(
    batches=(1, 150),
    sizes=(3, 9),
    scaling_batch=64,
    steps=30,
    rollout_batches=(150,),
    rollout_steps=20,
    reference_runs=2,
    reproduction_runs=2,
)


def _peak_rss_bytes() -> int:
    """The process's peak resident set size (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def state_bytes_per_run(learner) -> int:
    """Bytes of the learner's agent state per run, from the tensors' sizes."""
    state = learner.state
    total = sum(getattr(state, f.name).element_size() * getattr(state, f.name).numel() for f in fields(state))
    return total // state.batch_size


def fast_loop_throughput(algorithm: str, task, batch: int, steps: int, device: str) -> dict:
    """Agent-steps/s of the fast loop over ``steps`` batched steps (paper config of the task's size)."""
    learner = make_learner(task, paper_config(algorithm, task.size), batch, seed=0, device=device)
    result = learner.run(record=False, progress=False, max_batched_steps=steps)
    if learner.device.type == "cuda":
        torch.cuda.synchronize()
    return {
        "algorithm": algorithm,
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


def run_bench(spec: BenchSpec, log=print) -> dict:
    """Every measurement of ``spec``; ``log`` gets a line per measurement."""
    torch.manual_seed(0)
    out: dict = {"spec": spec.__dict__, "throughput": [], "scaling": [], "rollout": [], "reference": []}
    classic9 = paper_task("classic", 9)
    for algorithm in ("original", "modified"):
        for batch in spec.batches:
            row = fast_loop_throughput(algorithm, classic9, batch, spec.steps, spec.device)
            out["throughput"].append(row)
            log(f"fast loop  {algorithm:8s} N=9  B={batch:6d}: {row['steps_per_second'] / 1e6:8.3f} M steps/s "
                f"({row['us_per_batched_step']:.0f} us per batched step, {row['state_bytes_per_run']} B/run)")
        for size in spec.sizes:
            row = fast_loop_throughput(algorithm, paper_task("classic", size), spec.scaling_batch, spec.steps, spec.device)
            out["scaling"].append(row)
            log(f"fast loop  {algorithm:8s} N={size:<3d} B={spec.scaling_batch}: {row['steps_per_second'] / 1e6:8.3f} M steps/s")
        for batch in spec.rollout_batches:
            row = rollout_throughput(algorithm, classic9, batch, spec.rollout_steps, spec.device)
            out["rollout"].append(row)
            log(f"rollout    {algorithm:8s} N=9  B={batch:6d}: {row['steps_per_second'] / 1e6:8.3f} M steps/s")
        row = reference_throughput(algorithm, classic9, spec.reference_runs)
        out["reference"].append(row)
        log(f"reference  {algorithm:8s} N=9  {spec.reference_runs} runs: {row['steps_per_second'] / 1e6:8.3f} M steps/s")
    began = time.perf_counter()
    results = run_experiment(ExperimentSpec(runs=spec.reproduction_runs, ablation=False, controls=False,
                                           device=spec.device), progress=False)
    out["reproduction_seconds"] = time.perf_counter() - began
    out["reproduction_agent_steps"] = sum(c["agent_steps"] for c in results["cells"])
    log(f"reproduction (18 cells x {spec.reproduction_runs} runs, metrics included): {out['reproduction_seconds']:.2f} s")
    if spec.reference_reproduction:
        seconds, steps = reference_reproduction_seconds(spec.reproduction_runs)
        out["reference_reproduction_seconds"], out["reference_reproduction_agent_steps"] = seconds, steps
        log(f"reference reproduction (same 18 cells): {seconds:.2f} s")
    out["ratios"] = ratios(out)
    out["peak_rss_bytes"] = _peak_rss_bytes()
    return out


def _find(rows: list[dict], **match) -> dict | None:
    for row in rows:
        if all(row.get(k) == v for k, v in match.items()):
            return row
    return None


def ratios(out: dict) -> list[tuple[str, float | None]]:
    """The headline ratios, each from figures of this one run."""
    rows = []
    ref = {r["algorithm"]: r["steps_per_second"] for r in out["reference"]}
    for batch in (150, 16384):
        for algorithm in ("modified", "original"):
            fast = _find(out["throughput"], algorithm=algorithm, batch=batch)
            if fast:
                rows.append((f"{algorithm} fast loop / plain Python, classic 9, B={batch}",
                             fast["steps_per_second"] / ref[algorithm]))
    for batch in out["spec"]["batches"]:
        mod = _find(out["throughput"], algorithm="modified", batch=batch)
        orig = _find(out["throughput"], algorithm="original", batch=batch)
        if mod and orig and batch == 1024:
            rows.append(("modified / original cost per agent-step, B=1024",
                         orig["steps_per_second"] / mod["steps_per_second"]))
    for row in out["rollout"]:
        fast = _find(out["throughput"], algorithm=row["algorithm"], batch=row["batch"])
        if fast:
            rows.append((f"{row['algorithm']} fast loop / env.rollout, B={row['batch']}",
                         fast["steps_per_second"] / row["steps_per_second"]))
    if "reference_reproduction_seconds" in out:
        rows.append(("reproduction: plain Python / batched (same 18 cells)",
                     out["reference_reproduction_seconds"] / out["reproduction_seconds"]))
    best = max((r for r in out["throughput"] if r["algorithm"] == "modified"), key=lambda r: r["steps_per_second"])
    rows.append((f"modified best agent-steps/s (M), classic 9, B={best['batch']}", best["steps_per_second"] / 1e6))
    return rows


def write_bench_report(out: dict, folder: Path) -> Path:
    """``BENCH.md`` and ``figures/bench_throughput.png`` in ``folder``."""
    from .plots import plot_bench_throughput

    folder.mkdir(parents=True, exist_ok=True)
    plot_bench_throughput(out, folder / "figures" / "bench_throughput.png")

    lines = ["# Benchmark", "", f"Device: `{out['spec']['device']}`, torch threads: {torch.get_num_threads()}. "
             "Every figure below comes from one run of `scripts/bench.py`.", "",
             "## Fast loop, classic 9", "", "| algorithm | B | agent-steps/s | us per batched step | state bytes/run | peak RSS (MiB) |",
             "|---|---|---|---|---|---|"]
    for r in out["throughput"]:
        lines.append(f"| {r['algorithm']} | {r['batch']} | {r['steps_per_second']:,.0f} | {r['us_per_batched_step']:.0f} "
                     f"| {r['state_bytes_per_run']} | {r['peak_rss_bytes'] / 2**20:.0f} |")
    lines += ["", f"## Fast loop vs grid size, B = {out['spec']['scaling_batch']}", "",
              "| algorithm | N | agent-steps/s | state bytes/run |", "|---|---|---|---|"]
    for r in out["scaling"]:
        lines.append(f"| {r['algorithm']} | {r['size']} | {r['steps_per_second']:,.0f} | {r['state_bytes_per_run']} |")
    lines += ["", "## TorchRL `env.rollout(policy=...)`, classic 9", "", "| algorithm | B | agent-steps/s |", "|---|---|---|"]
    for r in out["rollout"]:
        lines.append(f"| {r['algorithm']} | {r['batch']} | {r['steps_per_second']:,.0f} |")
    lines += ["", "## Plain-Python reference, classic 9", "", "| algorithm | runs | agent-steps/s |", "|---|---|---|"]
    for r in out["reference"]:
        lines.append(f"| {r['algorithm']} | {r['runs']} | {r['steps_per_second']:,.0f} |")
    lines += ["", "## Reproduction", "",
              f"Batched, 18 cells x {out['spec']['reproduction_runs']} runs, metrics included: "
              f"**{out['reproduction_seconds']:.2f} s** ({out['reproduction_agent_steps']:,} agent-steps)."]
    if "reference_reproduction_seconds" in out:
        lines.append(f"Plain-Python reference, the same 18 cells: **{out['reference_reproduction_seconds']:.2f} s** "
                     f"({out['reference_reproduction_agent_steps']:,} agent-steps).")
    lines += ["", "## Ratios (all measured in this run)", "", "| ratio | value |", "|---|---|"]
    for name, value in out["ratios"]:
        lines.append(f"| {name} | {value:.2f} |")
    lines += ["", f"Process peak RSS at the end: {out['peak_rss_bytes'] / 2**20:.0f} MiB.", "",
              "![throughput](figures/bench_throughput.png)", ""]
    path = folder / "BENCH.md"
    path.write_text("\n".join(lines))
    return path


def main(argv: list[str] | None = None) -> int:
    from .cli import Parser, check_device
    from .outputs import OutputError, check_target

    parser = Parser(prog="legiq bench", description="Benchmark the learners.")
    parser.add_argument("--quick", action="store_true", help="a small run for the tests")
    parser.add_argument("--out", type=Path, default=Path("reports"), help="folder of BENCH.md")
    parser.add_argument("--device", default="cpu", help="torch device")
    args = parser.parse_args(argv)
    try:
        check_device(args.device)
        check_target(args.out, {"BENCH.md": False, "figures": True}, swapped=False)
    except (OutputError, ValueError) as error:
        parser.error(str(error))
    torch.set_num_threads(1)  # as the reproduction does: the batched step is overhead-bound
    spec = QUICK if args.quick else BenchSpec()
    spec = BenchSpec(**{**spec.__dict__, "device": args.device})
    out = run_bench(spec)
    path = write_bench_report(out, args.out)
    print()
    for name, value in out["ratios"]:
        print(f"{name:60s} {value:10.2f}")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
