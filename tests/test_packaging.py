"""The package as a user installs it: a built wheel, outside the checkout.

The wheel is built from a copy of the checkout (so no ``build/`` lands in
it) without build isolation, and installed with its console script into a
fresh venv that has no pip and no dependencies of its own: a ``.pth`` file
points the venv at the running interpreter's site-packages, so torch and the
rest are reused, not reinstalled. Those folders are added as plain paths, so
their ``.pth`` files (an editable install of this checkout among them) are
not processed, and the commands run from a temporary folder without
``PYTHONPATH``: what is imported is the wheel's copy.
"""

from __future__ import annotations

import json
import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

# One pytest-xdist worker runs them all (--dist loadgroup): the tests share the module's built wheel.
pytestmark = pytest.mark.xdist_group("packaging")

ROOT = Path(__file__).resolve().parent.parent
# What a source distribution holds; the rest of the checkout plays no part in a build.
BUILD_INPUTS = ("pyproject.toml", "README.md", "LICENSE", "legiq_torch")


def _run(command: list[str], cwd: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run(command, cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def clean_env() -> dict[str, str]:
    """The environment without the variables that would point imports or layouts at the checkout."""
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "LEGIQ_LAYOUTS", "PYTHONHOME")}


@pytest.fixture(scope="module")
def source_copy(tmp_path_factory) -> Path:
    """A copy of what a source distribution holds (so no build output lands in the checkout)."""
    source = tmp_path_factory.mktemp("source") / "legiq-torch"
    source.mkdir()
    for name in BUILD_INPUTS:
        origin = ROOT / name
        if origin.is_dir():
            shutil.copytree(origin, source / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(origin, source / name)
    return source


@pytest.fixture(scope="module")
def built_wheel(tmp_path_factory, source_copy, clean_env) -> tuple[Path, str]:
    """The wheel file and the build's output."""
    dist = tmp_path_factory.mktemp("dist")
    build = _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-w", str(dist), str(source_copy)],
        cwd=dist,
        env=clean_env,
    )
    assert build.returncode == 0, build.stdout + build.stderr
    wheels = list(dist.glob("legiq_torch-*.whl"))
    assert len(wheels) == 1, f"expected one wheel in {dist}, found {wheels}"
    return wheels[0], build.stdout + build.stderr


def _fresh_venv(folder: Path, env: dict[str, str]) -> Path:
    """A venv without pip whose ``.pth`` file reuses the running interpreter's packages."""
    venv = folder / "venv"
    made = _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=folder, env=env)
    assert made.returncode == 0, made.stderr
    where = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    purelib = _run([str(_venv_python(venv)), "-c", where], folder, env)
    assert purelib.returncode == 0, purelib.stderr
    (Path(purelib.stdout.strip()) / "legiq_test_dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    return venv


def _install(venv: Path, env: dict[str, str], *what: str) -> None:
    """``pip install --no-deps`` into ``venv`` with the running interpreter's pip."""
    command = [sys.executable, "-m", "pip", "--python", str(_venv_python(venv)), "install", "--no-deps", *what]
    installed = _run(command, cwd=venv.parent, env=env)
    assert installed.returncode == 0, installed.stdout + installed.stderr


@pytest.fixture(scope="module")
def wheel_venv(tmp_path_factory, built_wheel, clean_env) -> Path:
    """A fresh venv (outside the checkout) with the wheel installed; returns its folder."""
    venv = _fresh_venv(tmp_path_factory.mktemp("wheel-venv"), clean_env)
    _install(venv, clean_env, str(built_wheel[0]))
    return venv


def _venv_python(venv: Path) -> Path:
    return venv / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


def _venv_script(venv: Path, name: str) -> Path:
    return venv / ("Scripts" if os.name == "nt" else "bin") / name


@pytest.mark.slow
def test_wheel_builds_without_deprecation_warnings(built_wheel):
    _, output = built_wheel
    assert "deprecated" not in output.lower(), output


@pytest.mark.slow
def test_wheel_holds_every_layout_file_as_package_data(built_wheel):
    with zipfile.ZipFile(built_wheel[0]) as wheel:
        shipped = sorted(Path(name).name for name in wheel.namelist() if name.startswith("legiq_torch/core/layouts/"))
    assert shipped == sorted(path.name for path in (ROOT / "legiq_torch" / "core" / "layouts").glob("*.txt"))


@pytest.mark.slow
def test_wheel_holds_the_study_page_as_package_data(built_wheel):
    with zipfile.ZipFile(built_wheel[0]) as wheel:
        shipped = sorted(Path(name).name for name in wheel.namelist() if name.startswith("legiq_torch/observe/static/"))
    assert shipped == sorted(path.name for path in (ROOT / "legiq_torch" / "observe" / "static").iterdir())


@pytest.mark.slow
def test_installed_wheel_is_imported_and_reads_its_layouts(wheel_venv, clean_env, tmp_path):
    probe = (
        "import legiq_torch, legiq_torch.core.tasks as t, legiq_torch.core.layout_files as f; "
        "print(legiq_torch.__file__); print(f.layouts_dir()); "
        "print(t.paper_task('classic', 3).goals, f.available_sizes('between'))"
    )
    result = _run([str(_venv_python(wheel_venv)), "-c", probe], cwd=tmp_path, env=clean_env)
    assert result.returncode == 0, result.stderr
    module_file, layouts, details = result.stdout.strip().splitlines()
    assert ROOT not in Path(module_file).resolve().parents, f"imported the checkout: {module_file}"
    assert Path(module_file).resolve().is_relative_to(wheel_venv.resolve())
    assert Path(layouts).resolve().is_relative_to(wheel_venv.resolve())
    # classic_3: goals at the bottom corners, cells (2, 0) = 6 and (2, 2) = 8.
    assert details == "(6, 8) [3, 5, 9, 15, 25, 51]"


@pytest.mark.slow
def test_installed_wheel_selects_its_compiled_backend_and_caches_beside_it(wheel_venv, clean_env, tmp_path):
    # The compiled kernels ship in the wheel and numba's cache lands beside them (its `__pycache__`), without
    # compiling them here (about 20 s; tests/backends/test_numba_environment.py compiles them).
    probe = ("from legiq_torch.backends import selection; print(selection.select_backend('auto', 'cpu')); "
             "import legiq_torch.backends.cpu; from legiq_torch.backends.numba_environment import cache_folder; "
             "print(cache_folder())")
    env = {k: v for k, v in clean_env.items() if k != "NUMBA_CACHE_DIR"}  # numba's own choice of folder
    result = _run([str(_venv_python(wheel_venv)), "-c", probe], cwd=tmp_path, env=env)
    assert result.returncode == 0, result.stderr
    backend, cache = result.stdout.strip().splitlines()
    assert backend == "compiled"
    assert Path(cache).resolve().is_relative_to(wheel_venv.resolve()), cache


@pytest.mark.slow
def test_installed_console_script_reproduces_a_tiny_experiment(wheel_venv, clean_env, tmp_path):
    out = tmp_path / "out"
    command = [str(_venv_script(wheel_venv, "legiq")), "reproduce", "--runs", "2", "--sizes", "3"]
    # One process, on the torch loop: the wheel's copy of the kernels would compile afresh (about 20 s), and
    # the compiled backend's cache has tests of its own (tests/backends/test_numba_environment.py).
    options = ["--no-ablation", "--no-controls", "--workers", "1", "--backend", "torch", "--quiet", "--out", str(out)]
    result = _run(command + options, cwd=tmp_path, env=clean_env)
    assert result.returncode == 0, result.stdout + result.stderr
    document = json.loads((out / "results.json").read_text())
    # 3 tasks x 1 size x 2 algorithms = 6 cells of 2 runs each.
    cells = sorted((cell["task"], cell["size"], cell["algorithm"], cell["runs"]) for cell in document["cells"])
    tasks, algorithms = ("classic", "behind", "between"), ("original", "modified")
    expected = [(task, 3, algorithm, 2) for task in tasks for algorithm in algorithms]
    assert cells == sorted(expected)
    assert (out / "REPORT.md").is_file()


@pytest.mark.slow
def test_editable_install_reads_the_layouts_of_the_checkout(tmp_path, source_copy, clean_env):
    venv = _fresh_venv(tmp_path, clean_env)
    _install(venv, clean_env, "--no-build-isolation", "-e", str(source_copy))
    probe = (
        "import importlib.resources as r, legiq_torch.core.layout_files as f; "
        "print(r.files('legiq_torch.core') / 'layouts', f.layouts_dir())"
    )
    result = _run([str(_venv_python(venv)), "-c", probe], cwd=tmp_path, env=clean_env)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == [str(source_copy / "legiq_torch" / "core" / "layouts")] * 2


# Text that ties the repository to one machine or to files it does not hold.
# Written in pieces so that this file does not match itself.
_FOREIGN = (
    "/" + "work/",
    "/" + "root/",
    "/" + "tmp/",
    "../" + "shared",
    "DESIGN" + ".md",
    "issue" + " note",
    "these" + " machines",
    "the lead" + "'s",
)


def _repository_files() -> list[Path]:
    """The tracked files (``git ls-files``), or every file outside the usual build and venv folders without git."""
    listed = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    if listed.returncode == 0 and listed.stdout.strip():
        return [ROOT / line for line in listed.stdout.splitlines()]
    skip = {".git", ".venv", "build", "__pycache__", ".pytest_cache"}
    return [
        p for p in ROOT.rglob("*")
        if p.is_file() and not skip.intersection(p.relative_to(ROOT).parts) and ".egg-info" not in str(p)
    ]


def test_no_file_outside_reports_names_a_machine_path_or_a_file_the_repository_lacks():
    # Expected to fail until every module cites docs/ instead of the old
    # specification file (its sections 1-5 are docs/algorithms.md sections 1-5):
    # the failure lists each such citation, to be replaced in place.
    hits = []
    for path in _repository_files():
        relative = path.relative_to(ROOT)
        if relative.parts[0] == "reports" or not path.is_file():
            continue
        try:
            lines = path.read_text(encoding="utf-8").splitlines()
        except UnicodeDecodeError:
            continue  # a binary file (figures)
        for number, line in enumerate(lines, start=1):
            found = [text for text in _FOREIGN if text.lower() in line.lower()]
            if found:
                hits.append(f"{relative}:{number}: {', '.join(found)}: {line.strip()[:100]}")
    assert not hits, (
        "the repository must stand alone: cite docs/ (old specification sections 1-5 are docs/algorithms.md "
        "sections 1-5), and name no machine path or file the repository lacks; found:\n" + "\n".join(hits)
    )
