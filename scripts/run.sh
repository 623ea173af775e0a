#!/usr/bin/env bash
# One-stop set-up and entry point: creates (or reuses) .venv, installs the CPU
# build of torch 2.13.0 first (it lies on disk on these machines; a plain
# `torch` requirement would pull a multi-GB CUDA build), then this package.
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
    "$venv/bin/python" -m pip install -q "torch==2.13.0"
    "$venv/bin/python" -m pip install -q -e ".[test]"
    echo "$want" > "$stamp"
fi
cmd="${1:-reproduce}"
shift || true
case "$cmd" in
    test) exec "$venv/bin/python" -m pytest -q "$@" ;;
    reproduce) exec "$venv/bin/python" scripts/reproduce.py "$@" ;;
    bench) exec "$venv/bin/python" scripts/bench.py "$@" ;;
    *) echo "usage: bash scripts/run.sh {reproduce|test|bench} [args]" >&2; exit 2 ;;
esac
