"""The architecture's rules, checked on the code (docs/architecture.md).

* the import-linter contracts of ``.importlinter`` hold, and fail on a wrong import;
* every package's lazy exports resolve, and ``import legiq_torch`` loads neither TorchRL nor numba;
* no module over 450 lines, and no function over 60 but the compiled step rule, which says why.
"""

from __future__ import annotations

import ast
import importlib
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "legiq_torch"
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")
PACKAGES = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())
# The one long function the project keeps whole: the compiled step rule, one run's loop.
LONG_FUNCTIONS = {("backends/cpu_kernel.py", "_learn_modified")}
MODULE_LINES, FUNCTION_LINES = 450, 60


def lint_imports(cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(LINT_IMPORTS), "--no-cache"], cwd=cwd, capture_output=True, text=True, timeout=120,
                          env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(cwd)})


def test_the_import_contracts_hold():
    done = lint_imports(ROOT)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert " 0 broken" in done.stdout


@pytest.mark.parametrize("module, wrong", [
    ("core/grid.py", "from legiq_torch.agents import learners"),  # a lower layer reaching up
    ("report/verdicts.py", "from legiq_torch.experiment import run"),  # report reading the experiment
    ("core/tasks.py", "import tensordict"),  # core beyond torch
])
def test_a_wrong_import_breaks_a_contract(tmp_path, module, wrong):
    shutil.copytree(PACKAGE, tmp_path / "legiq_torch", ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    shutil.copy(ROOT / ".importlinter", tmp_path / ".importlinter")
    path = tmp_path / "legiq_torch" / module
    path.write_text(path.read_text() + f"\n{wrong}  # deliberately wrong\n")
    done = lint_imports(tmp_path)
    assert done.returncode == 1, done.stdout[-3000:]
    assert "BROKEN" in done.stdout and module.replace("/", ".").removesuffix(".py") in done.stdout


@pytest.mark.parametrize("package", ["legiq_torch", *(f"legiq_torch.{name}" for name in PACKAGES)])
def test_every_export_resolves_to_its_module(package):
    module = importlib.import_module(package)
    assert module.__all__ == sorted(module._EXPORTS)
    for name in module.__all__:
        value = getattr(module, name)
        if callable(value):  # a class or function: defined where the table says
            assert value.__module__ == f"{package}.{module._EXPORTS[name]}", name


@pytest.mark.slow
def test_importing_the_package_loads_neither_torchrl_nor_numba():
    code = ("import sys, legiq_torch; from legiq_torch import LegibleQLearner, paper_config, paper_task; "
            "print(sorted(m for m in ('torchrl', 'tensordict', 'numba') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "[]"


def _sources():
    return sorted(p for p in PACKAGE.rglob("*.py") if "__pycache__" not in p.parts)


def test_no_module_is_over_450_lines():
    long = {p.relative_to(PACKAGE).as_posix(): len(p.read_text().splitlines()) for p in _sources()}
    assert {name: lines for name, lines in long.items() if lines > MODULE_LINES} == {}


def test_no_function_is_over_60_lines_but_the_stated_exceptions():
    long = []
    for path in _sources():
        name = path.relative_to(PACKAGE).as_posix()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines > FUNCTION_LINES and (name, node.name) not in LONG_FUNCTIONS:
                    long.append((name, node.name, lines))
    assert long == []


def test_each_long_exception_is_long_and_says_why_in_its_docstring():
    for module, function in LONG_FUNCTIONS:
        tree = ast.parse((PACKAGE / module).read_text())
        node = next(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == function)
        assert node.end_lineno - node.lineno + 1 > FUNCTION_LINES, (module, function)  # else off the list
        assert "why it stays one function" in " ".join(ast.get_docstring(node).split()), (module, function)


def _public_definitions(package: str) -> dict[str, str]:
    """``{name: module}`` of the public classes and functions defined at the top of ``package``'s modules."""
    found = {}
    for path in sorted((PACKAGE / package).glob("*.py")):
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, (ast.FunctionDef, ast.ClassDef)) and not node.name.startswith("_"):
                found.setdefault(node.name, path.stem)
    return found


@pytest.mark.parametrize("package", PACKAGES)
def test_every_package_exports_each_public_class_and_function_of_its_modules(package):
    module = importlib.import_module(f"legiq_torch.{package}")
    exported = {name: where for name, where in module._EXPORTS.items() if callable(getattr(module, name))}
    modules = {path.stem for path in (PACKAGE / package).glob("*.py")}
    # A function named as a module of its package (deep.run.run) is reached through the module: the
    # package's attribute of that name is the module once it is imported.
    definitions = {name: where for name, where in _public_definitions(package).items()
                   if where != "exports" and name not in modules}
    assert exported == definitions


def test_a_function_level_import_of_the_package_says_why_it_is_deferred():
    # A deferred import of one of the package's own modules is visible to the contracts (import-linter
    # reads function bodies too), and says on its line why it is not at the top: a heavy optional
    # dependency behind it (TorchRL, numba, matplotlib), or the time it would add to a light command;
    # the comment stands on the import's line or the line above it.
    silent = []
    for path in _sources():
        lines = path.read_text().splitlines()
        for function in ast.walk(ast.parse("\n".join(lines))):
            if not isinstance(function, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(function):
                if not (isinstance(node, ast.ImportFrom) and (node.module or "").startswith("legiq_torch")):
                    continue
                said = (lines[node.lineno - 1], lines[node.end_lineno - 1], lines[node.lineno - 2].strip()[:1])
                if "#" not in "".join(said):
                    silent.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert sorted(set(silent)) == []


def test_no_module_imports_another_module_s_private_name():
    private = []
    for path in _sources():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("legiq_torch"):
                private += [f"{path.relative_to(ROOT)}: {node.module}.{a.name}" for a in node.names
                            if a.name.startswith("_")]
    assert private == []


def test_the_version_of_a_source_tree_never_installed_is_unknown(monkeypatch):
    from importlib import metadata

    from legiq_torch.core.version import package_version

    assert package_version() == metadata.version("legiq-torch")

    def missing(name):
        raise metadata.PackageNotFoundError(name)

    monkeypatch.setattr(metadata, "version", missing)
    assert package_version() == "unknown"


def test_test_modules_have_distinct_basenames():
    # pytest imports test files by basename (no packages under tests/): two tests/*/test_x.py stop collection.
    names = [path.name for path in Path(__file__).parent.rglob("test_*.py")]
    assert sorted({n for n in names if names.count(n) > 1}) == []
