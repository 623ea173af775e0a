"""The benchmark's figure (``BENCH.md``): throughput against the batch size and the grid size."""

from __future__ import annotations

from pathlib import Path

from legiq_torch.report.figure_style import ALGORITHMS, COLORS, figure, legend_outside


def plot_bench_throughput(out: dict, path) -> Path:
    """The benchmark figure: agent-steps/s against the batch (classic 9) and the grid size, one line per
    algorithm and backend (dashed for the compiled one), ticks at the values run."""
    fig, axes = figure(11, 4.2, 1, 2)
    left, right = axes[0]
    backends = sorted({r.get("backend", "torch") for r in out["throughput"]})
    for algorithm in ALGORITHMS:
        for backend in backends:
            style = "o--" if backend == "compiled" else "o-"
            label = f"{algorithm}, {backend}" if len(backends) > 1 else algorithm
            for ax, table, x in ((left, "throughput", "batch"), (right, "scaling", "size")):
                rows = [r for r in out[table] if r["algorithm"] == algorithm and r.get("backend", "torch") == backend]
                ax.plot([r[x] for r in rows], [r["steps_per_second"] for r in rows], style, color=COLORS[algorithm],
                        label=label)
    for r in out["reference"]:
        left.axhline(r["steps_per_second"], ls="--", lw=1, color=COLORS[r["algorithm"]],
                     label=f"plain Python ({r['algorithm']})")
    batches = sorted({r["batch"] for r in out["throughput"]})
    grid_sizes = sorted({r["size"] for r in out["scaling"]})
    for ax, ticks, xlabel in ((left, batches, "runs in the batch B (classic 9)"),
                              (right, grid_sizes, "grid side N (classic)")):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(ticks)
        ax.set_xticklabels([str(t) for t in ticks], fontsize=8)
        ax.minorticks_off()
        ax.set_xlabel(xlabel)
        ax.set_ylabel("agent-steps / s")
        ax.grid(True, alpha=0.3)
    left.set_title("Fast-loop throughput vs batch size", fontsize=10)
    right.set_title(f"Throughput vs grid size, B = {out['spec']['scaling_batch']}", fontsize=10)
    legend_outside(right)
    left.legend(fontsize=7, loc="lower right")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight", metadata={"Software": None})
    return path

