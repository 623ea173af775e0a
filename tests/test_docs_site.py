"""The documentation site (``mkdocs.yml``): the guides of docs/ and the API reference of docs/api/.

* ``mkdocs build --strict`` builds it with no warning (what CI runs with the suite);
* every public name (each package's ``__all__``, from its ``_EXPORTS``) has a docstring and a heading
  in the built API pages, under the module that defines it;
* each package's API page documents every public module of the package, and the site's navigation
  holds every guide and every API page;
* the docstrings' Sphinx roles become cross-references where they resolve and code where not.
"""

from __future__ import annotations

import importlib
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import griffe
import pytest
import yaml

# One pytest-xdist worker runs them all (--dist loadgroup): the tests share the module's built site.
pytestmark = pytest.mark.xdist_group("docs_site")

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "legiq_torch"
PACKAGES = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())
API = ROOT / "docs" / "api"


def exported_paths() -> list[str]:
    """``legiq_torch.<package>.<module>.<name>`` of every name in every package's ``__all__``."""
    paths = set()
    for package in ["legiq_torch", *(f"legiq_torch.{name}" for name in PACKAGES)]:
        module = importlib.import_module(package)
        base = "legiq_torch" if package == "legiq_torch" else package
        paths.update(f"{base}.{module._EXPORTS[name]}.{name}" for name in module.__all__)
    return sorted(paths)


@pytest.fixture(scope="module")
def loaded() -> griffe.Module:
    """The package as griffe reads it (the source, not imported), as the API pages are built from it."""
    return griffe.load("legiq_torch", search_paths=[str(ROOT)])


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The site, built with ``mkdocs build --strict`` into a scratch folder; fails on any warning."""
    out = tmp_path_factory.mktemp("site")
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT)})
    log = done.stdout + done.stderr
    warnings = [line for line in log.splitlines() if line.startswith(("WARNING", "ERROR"))]
    assert done.returncode == 0 and not warnings, "\n".join(warnings) or log[-3000:]
    return out


@pytest.mark.slow
def test_the_site_builds_strict_with_every_public_name_in_the_api_pages(site):
    missing = []
    for path in exported_paths():
        package = path.split(".")[1]
        if f'id="{path}"' not in (site / "api" / package / "index.html").read_text(encoding="utf-8"):
            missing.append(path)
    assert not missing, "public names missing from the API pages:\n" + "\n".join(missing)
    assert (site / "index.html").is_file() and (site / "torchrl" / "index.html").is_file()


def test_every_public_name_has_a_docstring(loaded):
    undocumented = []
    for path in exported_paths():
        obj = loaded[path.removeprefix("legiq_torch.")]
        obj = obj.final_target if obj.is_alias else obj
        if obj.docstring is None or not obj.docstring.value.strip():
            undocumented.append(path)
    assert not undocumented, "public names without a docstring:\n" + "\n".join(undocumented)


@pytest.mark.parametrize("package", PACKAGES)
def test_each_api_page_documents_every_public_module_of_its_package(package):
    page = (API / f"{package}.md").read_text(encoding="utf-8")
    listed = re.findall(rf"^::: legiq_torch\.{package}\.(\w+)$", page, flags=re.MULTILINE)
    modules = sorted(p.stem for p in (PACKAGE / package).glob("*.py") if not p.stem.startswith("_"))
    assert sorted(listed) == modules and len(set(listed)) == len(listed)


def test_the_navigation_holds_every_guide_and_every_api_page():
    def pages(entries) -> list[str]:
        found = []
        for entry in entries:
            value = next(iter(entry.values())) if isinstance(entry, dict) else entry
            found += pages(value) if isinstance(value, list) else [value]
        return found

    # The plain loader, for mkdocs.yml holds no !tags.
    nav = pages(yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))["nav"])
    guides = [p.name for p in (ROOT / "docs").glob("*.md")]
    api = ["api/index.md", *(f"api/{package}.md" for package in PACKAGES)]
    assert sorted(nav) == sorted(guides + api)


def sphinx_roles():
    """The site's griffe extension (docs/api/sphinx_roles.py), loaded from its file."""
    spec = importlib.util.spec_from_file_location("sphinx_roles", API / "sphinx_roles.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("text, expected", [
    (":class:`~legiq_torch.core.tasks.Task`", "[`Task`][legiq_torch.core.tasks.Task]"),
    (":func:`legiq_torch.core.tasks.paper_task`", "[`legiq_torch.core.tasks.paper_task`][legiq_torch.core.tasks.paper_task]"),
    (":func:`paper_task`", "[`paper_task`][legiq_torch.core.tasks.paper_task]"),  # relative to the module
    (":mod:`legiq_torch.core`", "[`legiq_torch.core`][legiq_torch.core]"),
    (":class:`torch.Tensor`", "`torch.Tensor`"),  # outside the package: code
    (":func:`~legiq_torch.core.tasks.no_such_name`", "`no_such_name`"),
])
def test_sphinx_roles_become_cross_references_where_they_resolve(loaded, text, expected):
    assert sphinx_roles().rewrite(loaded, loaded["core.tasks.layout_task"], text) == expected
