#!/usr/bin/env bash
# One-stop set-up and entry point: creates (or reuses) .venv, installs torch
# first, then this package in editable mode with its test extra (which holds
# the optional extras the tests exercise: numba for the compiled loop, ray for
# the ray engine, rliable for the report's across-task summaries; ray adds about 90 MB of downloads,
# 300 MB installed).
#
# torch is installed on its own, pinned to 2.13.0, so that the pin and the
# index pip uses decide which build arrives. From PyPI a plain `torch`
# requirement pulls a multi-GB CUDA build; set LEGIQ_TORCH_INDEX to PyTorch's
# CPU wheel index (https://download.pytorch.org/whl/cpu) to get the CPU build.
# Where pip is configured with a local wheel folder holding a CPU build, the
# pin alone resolves to it.
#
#   bash scripts/run.sh reproduce [args]   the paper's reproduction -> reports/
#   bash scripts/run.sh test [pytest args] the test suite
#   bash scripts/run.sh bench [args]       the benchmark -> reports/BENCH.md
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
python="${PYTHON:-python3}"
venv="${LEGIQ_VENV:-$root/.venv}"
if [ ! -x "$venv/bin/python" ]; then
    "$python" -m venv "$venv"
fi
stamp="$venv/.legiq-installed"
want="$(cat pyproject.toml | sha256sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
    "$venv/bin/python" -m pip install -q --upgrade pip
    "$venv/bin/python" -m pip install -q "torch==2.13.0" ${LEGIQ_TORCH_INDEX:+--index-url "$LEGIQ_TORCH_INDEX"}
    "$venv/bin/python" -m pip install -q -e ".[test]"
    # numba compiles the compiled backend's kernels once into its on-disk cache (about 20 s), here
    # rather than in the first reproduction
    "$venv/bin/legiq" compile
    echo "$want" > "$stamp"
fi
cmd="${1:-reproduce}"
shift || true
case "$cmd" in
    # Two pytest-xdist workers (CI has 2 cores); --dist loadgroup keeps each xdist_group (a module whose
    # tests share an expensive module fixture, the Ray tests) on one worker. -n 0 after it runs serially.
    test) exec "$venv/bin/python" -m pytest -q -n 2 --dist loadgroup "$@" ;;
    reproduce) exec "$venv/bin/python" scripts/reproduce.py "$@" ;;
    bench) exec "$venv/bin/python" scripts/bench.py "$@" ;;
    *) echo "usage: bash scripts/run.sh {reproduce|test|bench} [args]" >&2; exit 2 ;;
esac
