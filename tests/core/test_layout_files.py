"""The layout files' names and folder: LEGIQ_LAYOUTS, the task names a folder holds, and what a name may be."""

from __future__ import annotations

import pytest

from legiq_torch.core.layout_files import LayoutError, available_sizes, check_task_name, layout_names, layout_path, layouts_dir


def test_the_layouts_variable_s_former_name_is_refused_not_ignored(monkeypatch):
    # LEGIQ_ENVS was renamed LEGIQ_LAYOUTS with the layouts' move into the package.
    monkeypatch.delenv("LEGIQ_LAYOUTS", raising=False)
    monkeypatch.setenv("LEGIQ_ENVS", "/nowhere")
    with pytest.raises(ValueError, match="^LEGIQ_ENVS: renamed LEGIQ_LAYOUTS"):
        layouts_dir()


def test_a_layouts_folder_that_is_not_a_folder_is_named(tmp_path, monkeypatch):
    monkeypatch.setenv("LEGIQ_LAYOUTS", str(tmp_path / "nowhere"))
    with pytest.raises(LayoutError, match=f"^LEGIQ_LAYOUTS: {tmp_path / 'nowhere'} is not a folder; expected the"):
        layouts_dir()


@pytest.mark.parametrize("name", ["sub/classic", "../layouts/classic", ".hidden", "", "a\0b"])
def test_a_task_name_that_is_a_path_is_refused(name):
    # Before: "../layouts/classic" found the package's classic layout by a path outside the folder.
    with pytest.raises(LayoutError, match=r"expected a layout's name .*without '/' or a leading '\.'"):
        check_task_name(name)
    with pytest.raises(LayoutError, match="expected a layout's name"):
        layout_path(name, 3)


def test_layout_path_names_an_unknown_task_or_a_missing_size():
    with pytest.raises(LayoutError, match="^unknown task 'nope'; expected one of classic, behind, between, "):
        layout_path("nope", 3)
    with pytest.raises(LayoutError, match="classic_7.txt: no layout for task 'classic' at size 7$"):
        layout_path("classic", 7)
    assert layout_names()[:3] == ["classic", "behind", "between"] and 9 in available_sizes("classic")
