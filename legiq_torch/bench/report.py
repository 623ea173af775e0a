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

from legiq_torch.bench.targets import anchor_ratios, target_rows
from legiq_torch.report.bench_figures import plot_bench_throughput

# The markers of the DQN run's section inside BENCH.md.
BENCH_BEGIN, BENCH_END = "<!-- dqn-run: written by scripts/dqn.py -->", "<!-- /dqn-run -->"


def write_bench_report(out: dict, folder: Path) -> Path:
    """``BENCH.md`` (and, when the learning loops' sections were measured, ``figures/bench_throughput.png``)
    in ``folder``; the targets' figures (``out["targets"]``, :func:`~legiq_torch.bench.targets.measure_targets`)
    come first."""
    folder.mkdir(parents=True, exist_ok=True)
    full = bool(out.get("throughput"))
    targets = out["targets"]
    lines = _header(out)
    if targets is None:
        lines += ["## Targets (issue 24)", "", "Not measured: numba is not installed (the 'compiled' extra).", ""]
    else:
        lines += _target_tables(targets, out.get("gpu", {"missing": "not run"}))
    if full:
        plot_bench_throughput(out, folder / "figures" / "bench_throughput.png")
        lines += _fast_loop_tables(out)
    lines += _gpu_table(out)
    if full:
        lines += _other_path_tables(out) + _reproduction_tables(out)
    lines += ["", "## Ratios (all measured in this run)", "", "| ratio | value |", "|---|---|"]
    for name, value in (anchor_ratios(targets) if targets else []) + out["ratios"]:
        lines.append(f"| {name} | {value:.2f} |")
    lines += ["", f"Process peak RSS at the end: {out['peak_rss_bytes'] / 2**20:.0f} MiB.", "",
              "Timings measured by hand, apart from this script (the reproduction as a user times it): "
              "[TIMINGS.md](TIMINGS.md).", ""]
    if full:
        lines += ["![throughput](figures/bench_throughput.png)", ""]
    path = folder / "BENCH.md"
    path.write_text("\n".join(lines) + kept_dqn_section(path))
    return path


def _target_tables(targets: dict, gpu: dict) -> list[str]:
    """The targets of issue 24 beside this run's figures (the GPU's from ``gpu``, :func:`~legiq_torch.bench.measure.gpu_rows`),
    then the compiled loops beside the anchor."""
    lines = ["## Targets (issue 24; 2 CPU cores, one run)", "",
             f"Compiled learners and the anchor on {targets['threads']} thread(s); the load average (1 min) after "
             f"the targets' rows: {targets['environment']['loadavg']:.1f} on {targets['environment']['cpus']} cores. "
             "Each figure is the fastest of the spec's repeats; the two N = 51 runs are measured in turn, as the "
             "loops beside the anchor are (more rounds while they took under the spec's target seconds).",
             "", "| figure | target | this run | met |", "|---|---|---|---|"]
    for row in target_rows(targets):
        met = "-" if row["met"] is None else ("yes" if row["met"] else "**no**")
        lines.append(f"| {row['name']} | {row['target']} | {row['value']} | {met} |")
    if gpu.get("rows"):
        best = max(gpu["rows"], key=lambda r: r["steps_per_second"])
        lines.append(f"| one GPU ({gpu['device']}), cuda backend, classic 9 | >= 100 M agent-steps/s "
                     f"| {best['steps_per_second'] / 1e6:.1f} M ({best['algorithm']}, B = {best['batch']:,}) "
                     f"| {'yes' if best['steps_per_second'] >= 100e6 else '**no**'} |")
    else:
        lines.append(f"| one H100 (when a GPU is lent), cuda backend | >= 100 M agent-steps/s "
                     f"| not measured: {gpu['missing']} | - |")
    lines += ["", "## Compiled learners beside the anchor, classic 9", "",
              "The anchor: plain tabular Q-learning (epsilon-greedy, one table per run, a lean per-run numba loop "
              "over threads, `legiq_torch.backends.bench_anchor`), with the original algorithm's paper config and the "
              "same steps per run as the learners' rows (`record=False` unless stated); its greedy ties go to the "
              "first action, and in its second row (random ties) to a uniform draw among the tied actions, as the "
              "paper's Q-learning and the learners break them. At each B the four loops are measured in turn, "
              "round after round (at least the spec's repeats, more while the rounds took under its target "
              "seconds), and each row is its loop's fastest: the original learns without records or a tally, "
              "so it does not track its model of the grid; its tally=True row (the model tracked and the "
              "metrics streamed, as the experiment runs it) is the fastest of the repeats.", "",
              "| loop | B | agent-steps/s | / anchor |", "|---|---|---|---|"]
    anchors = {r["batch"]: r["steps_per_second"] for r in targets["anchor"]}
    rows = (targets["anchor"] + targets.get("anchor_random_ties", []) + targets["loops"]
            + ([targets["record"]] if targets["record"] else []) + ([targets["tally"]] if targets.get("tally") else []))
    for r in sorted(rows, key=lambda r: (r["batch"], r["backend"].startswith("compiled"), r["algorithm"])):
        label = (f"{r['backend']} {r['algorithm']}" + (" record=True" if r.get("record") else "")
                 + (" tally=True" if r.get("tally") else ""))
        lines.append(f"| {label} | {r['batch']:,} | {r['steps_per_second']:,.0f} "
                     f"| {r['steps_per_second'] / anchors[r['batch']]:.2f} |")
    return lines + [""]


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
