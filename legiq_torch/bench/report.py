"""The benchmark's report: ``BENCH.md`` and ``figures/bench_throughput.png`` from the measurements of
:func:`legiq_torch.bench.measure.run_bench`, with the performance targets beside them.

``BENCH.md`` also holds the DQN run's frames/s section, which ``legiq dqn`` writes between
:data:`BENCH_BEGIN` and :data:`BENCH_END` (:func:`legiq_torch.deep.report.write_bench_section`);
a bench run keeps it (:func:`kept_dqn_section`).

Examples:
    >>> BENCH_BEGIN
    '<!-- dqn-run: written by scripts/dqn.py -->'
"""

from __future__ import annotations

import os
from pathlib import Path

from legiq_torch.bench.measure import find_row
from legiq_torch.report.bench_figures import plot_bench_throughput

# The markers of the DQN run's section inside BENCH.md.
BENCH_BEGIN, BENCH_END = "<!-- dqn-run: written by scripts/dqn.py -->", "<!-- /dqn-run -->"


def write_bench_report(out: dict, folder: Path) -> Path:
    """``BENCH.md`` and ``figures/bench_throughput.png`` in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    plot_bench_throughput(out, folder / "figures" / "bench_throughput.png")
    lines = _header(out) + _fast_loop_tables(out) + _gpu_table(out) + _other_path_tables(out)
    lines += _reproduction_tables(out)
    lines += ["", "## Ratios (all measured in this run)", "", "| ratio | value |", "|---|---|"]
    for name, value in out["ratios"]:
        lines.append(f"| {name} | {value:.2f} |")
    lines += _targets(out)
    lines += ["", f"Process peak RSS at the end: {out['peak_rss_bytes'] / 2**20:.0f} MiB.", "",
              "Timings measured by hand, apart from this script (the reproduction as a user times it): "
              "[TIMINGS.md](TIMINGS.md).", "",
              "![throughput](figures/bench_throughput.png)", ""]
    path = folder / "BENCH.md"
    path.write_text("\n".join(lines) + kept_dqn_section(path))
    return path


def _header(out: dict) -> list[str]:
    """The title, where the run ran (device, threads, load), the JIT and the import times."""
    lines = ["# Benchmark", "", f"Device: `{out['spec']['device']}`, torch threads: {out['threads']['torch']}; "
             "`compiled xT` is the compiled backend on T threads. "
             "Every figure below comes from one run of `scripts/bench.py`. "
             f"Load average (1 min) at its start and end: {out['load_average'][0]:.1f}, {out['load_average'][1]:.1f} "
             f"on {os.cpu_count()} cores: other processes share the machine when it exceeds 1.", ""]
    if "jit_seconds" in out:
        lines += [f"Compiled backend, first call in a fresh process: **{out['jit_seconds']['cold']:.2f} s** with an "
                  f"empty numba cache (JIT), **{out['jit_seconds']['cached']:.2f} s** from the on-disk cache.", ""]
    return lines + [f"`import legiq_torch` in a fresh process: {out['import_seconds']:.2f} s.", ""]


def _fast_loop_tables(out: dict) -> list[str]:
    """The learning loops on classic 9 at each B, and against the grid size."""
    lines = ["## Fast loop, classic 9", "",
             "| backend | algorithm | B | agent-steps/s | us per batched step | state bytes/run | peak RSS (MiB) |",
             "|---|---|---|---|---|---|---|"]
    for r in out["throughput"]:
        lines.append(f"| {r['backend']} | {r['algorithm']} | {r['batch']} | {r['steps_per_second']:,.0f} "
                     f"| {r['us_per_batched_step']:.0f} | {r['state_bytes_per_run']} | {r['peak_rss_bytes'] / 2**20:.0f} |")
    lines += ["", f"## Fast loop vs grid size, B = {out['spec']['scaling_batch']}", "",
              "| backend | algorithm | N | agent-steps/s | state bytes/run |", "|---|---|---|---|---|"]
    for r in out["scaling"]:
        lines.append(f"| {r['backend']} | {r['algorithm']} | {r['size']} | {r['steps_per_second']:,.0f} "
                     f"| {r['state_bytes_per_run']} |")
    return lines


def _gpu_table(out: dict) -> list[str]:
    """The cuda backend's rows, or why it was not measured."""
    lines = ["", "## GPU backend (`cuda`, one CUDA thread per run), classic 9", ""]
    gpu = out.get("gpu", {"missing": "not run"})
    if "missing" in gpu:
        return lines + [f"Not measured: {gpu['missing']}."]
    lines += [f"Device: {gpu['device']}; first call (JIT, in this process): {gpu['jit_seconds']:.2f} s.", "",
              "| algorithm | B | agent-steps/s | us per batched step |", "|---|---|---|---|"]
    for r in gpu["rows"]:
        lines.append(f"| {r['algorithm']} | {r['batch']} | {r['steps_per_second']:,.0f} "
                     f"| {r['us_per_batched_step']:.1f} |")
    return lines


def _other_path_tables(out: dict) -> list[str]:
    """The same learning through TorchRL's ``env.rollout`` and in the plain-Python reference."""
    lines = ["", "## TorchRL `env.rollout(policy=...)`, classic 9", "", "| algorithm | B | agent-steps/s |", "|---|---|---|"]
    for r in out["rollout"]:
        lines.append(f"| {r['algorithm']} | {r['batch']} | {r['steps_per_second']:,.0f} |")
    lines += ["", "## Plain-Python reference, classic 9", "", "| algorithm | runs | agent-steps/s |", "|---|---|---|"]
    for r in out["reference"]:
        lines.append(f"| {r['algorithm']} | {r['runs']} | {r['steps_per_second']:,.0f} |")
    return lines


def _reproduction_tables(out: dict) -> list[str]:
    """The timed reproductions (and the reference's), and the rejected ``torch.compile`` candidate."""
    lines = ["", f"## Reproduction, 18 cells x {out['spec']['reproduction_runs']} runs", "",
             "In-process: `run_experiment`, metrics included; as a process: "
             "`legiq reproduce --no-ablation --no-controls --no-figures`, import and workers included.", "",
             "| backend | workers | in-process (s) | of which learning loops (s, summed) | as a process (s) | agent-steps |",
             "|---|---|---|---|---|---|"]
    for r in out["reproduction"]:
        process = f"{r['process_seconds']:.2f}" if r["process_seconds"] else "-"
        lines.append(f"| {r['backend']} | {r['workers']} | **{r['seconds']:.2f}** | {r['loop_seconds']:.2f} | {process} "
                     f"| {r['agent_steps']:,} |")
    lines.append("")
    if "reference_reproduction_seconds" in out:
        lines.append(f"Plain-Python reference, the same 18 cells: **{out['reference_reproduction_seconds']:.2f} s** "
                     f"({out['reference_reproduction_agent_steps']:,} agent-steps).")
    if "torch_compile" in out:
        lines += ["", "## Rejected candidate: `torch.compile` of the batched step", "",
                  "`torch.compile(dynamic=True)` of one batched step (modified, classic 9, masked updates).", "",
                  "| B | first call, compiling (s) | compiled us/step | eager us/step (same masked step) |",
                  "|---|---|---|---|"]
        for r in out["torch_compile"]:
            lines.append(f"| {r['batch']} | {r['compiled_first_seconds']:.1f} | {r['compiled_us_per_step']:.0f} "
                         f"| {r['eager_us_per_step']:.0f} |")
    return lines


def kept_dqn_section(path: Path) -> str:
    """The DQN run's frames/s section of the old ``BENCH.md`` (``scripts/dqn.py`` writes it, between
    its markers), kept so that a bench run does not drop it; ``""`` when there is none."""
    text = path.read_text() if path.exists() else ""
    if BENCH_BEGIN not in text or BENCH_END not in text:
        return ""
    return "\n" + BENCH_BEGIN + text.split(BENCH_BEGIN, 1)[1].split(BENCH_END, 1)[0] + BENCH_END + "\n"


def _targets(out: dict) -> list[str]:
    """The performance targets next to this run's figures (2 CPU cores)."""
    rows = []
    reproduction = min(out["reproduction"], key=lambda r: r["seconds"], default=None)
    if reproduction:
        rows.append((f"18 paper cells x {out['spec']['reproduction_runs']} runs in-process, metrics included",
                     "<= 2 s", f"{reproduction['seconds']:.2f} s ({reproduction['backend']}, "
                     f"{reproduction['workers']} worker(s); loops {reproduction['loop_seconds']:.2f} s)"))
    processes = [r for r in out["reproduction"] if r["process_seconds"]]
    if processes:
        best = min(processes, key=lambda r: r["process_seconds"])
        rows.append(("`legiq reproduce --no-ablation --no-controls --no-figures` as a process", "<= 8 s",
                     f"{best['process_seconds']:.2f} s ({best['backend']}, warm numba cache)"))
    large = [r for r in out["throughput"] if r["algorithm"] == "modified" and r["batch"] >= 1024]
    if large:
        best = max(large, key=lambda r: r["steps_per_second"])
        reference = find_row(out["reference"], algorithm="modified")["steps_per_second"]
        rows.append(("modified classic 9, B >= 1024", ">= 10 M agent-steps/s",
                     f"{best['steps_per_second'] / 1e6:.2f} M ({best['backend']}, B={best['batch']})"))
        rows.append(("same, against the plain-Python reference", ">= 50x",
                     f"{best['steps_per_second'] / reference:.1f}x"))
    gpu = out.get("gpu", {"missing": "not run"})
    gpu_modified = [r for r in gpu.get("rows", []) if r["algorithm"] == "modified"]
    if gpu_modified:
        best = max(gpu_modified, key=lambda r: r["steps_per_second"])
        gpu_value = f"{best['steps_per_second'] / 1e6:.1f} M ({gpu['device']}, B={best['batch']})"
    else:
        gpu_value = f"not measured: {gpu.get('missing', 'no modified row')}"
    rows.append(("one H100, large B (modified classic 9, cuda backend)", ">= 100 M agent-steps/s", gpu_value))
    per_run = {r["state_bytes_per_run"] for r in out["throughput"] if r["algorithm"] == "modified"}
    rows.append(("memory per run (modified, classic 9)", "unchanged or lower",
                 "the same tensors on every backend: " + ", ".join(f"{b} B" for b in sorted(per_run))))
    lines = ["", "## Targets (2 CPU cores)", "", "| figure | target | this run |", "|---|---|---|"]
    return lines + [f"| {name} | {target} | {value} |" for name, target, value in rows]
