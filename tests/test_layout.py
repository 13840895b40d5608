"""The package's shape: one room per stage, no cycles through the generator, light imports."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from dreyeve import paths
from dreyeve.study import cache

PACKAGE = paths.REPO_ROOT / "lib" / "dreyeve"
ROOMS = ("study", "data", "fixmaps", "analysis", "evaluation", "preprocess", "foveation", "models",
         "training", "competitors", "experiments",
         "perception", "synth")


def _modules(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*.py") if "__pycache__" not in p.parts)


def test_rooms_exist_each_with_one_plots_module():
    for room in ROOMS:
        assert (PACKAGE / room / "__init__.py").is_file(), room
    # no flat modules beside the rooms except the shared ones
    assert sorted(p.name for p in PACKAGE.glob("*.py")) == [
        "__init__.py", "paths.py", "thesis.py", "viz.py"]
    # figures live in one plots.py per room, directly inside it
    plots = [p.relative_to(PACKAGE) for p in PACKAGE.rglob("*.py") if "plot" in p.name]
    assert all(p.name == "plots.py" and len(p.parts) == 2 for p in plots), plots
    assert {p.parts[0] for p in plots} >= {"analysis", "evaluation", "fixmaps", "synth"}


@pytest.mark.parametrize("path", [p for p in _modules(PACKAGE)
                                  if "synth" not in p.relative_to(PACKAGE).parts],
                         ids=lambda p: p.relative_to(PACKAGE).as_posix())
def test_the_core_never_imports_the_generator(path):
    """Every dreyeve module a core module imports, statically or inside a function, is outside
    ``dreyeve.synth`` (the runner starts the generator as ``python -m dreyeve.synth``)."""
    imported = cache._imported_modules(path, PACKAGE)
    assert not [m for m in imported if m == "dreyeve.synth" or m.startswith("dreyeve.synth.")]
    assert "import_module(" not in path.read_text(encoding="utf-8")  # no import by name either


@pytest.mark.parametrize("module", ["dreyeve.analysis", "dreyeve.analysis.attention",
                                    "dreyeve.analysis.vanishing_point",
                                    "dreyeve.analysis.overview", "dreyeve.evaluation.protocol",
                                    "dreyeve.data"])
def test_light_rooms_do_not_load_torch_or_the_renderer(module):
    code = (f"import {module}, sys; heavy = [m for m in ('torch', 'dreyeve.synth', "
            f"'dreyeve.fixmaps.render') if m in sys.modules]; assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_each_constant_is_defined_once():
    """Module-level UPPER_CASE names are bound once in the whole package (imports aside)."""
    where: dict[str, list[str]] = {}
    for path in _modules(PACKAGE):
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            targets = node.targets if isinstance(node, ast.Assign) else (
                [node.target] if isinstance(node, ast.AnnAssign) else [])
            for target in targets:
                if isinstance(target, ast.Name) and target.id.isupper() and len(target.id) > 2:
                    where.setdefault(target.id, []).append(path.relative_to(PACKAGE).as_posix())
    twice = {name: files for name, files in where.items() if len(files) > 1}
    assert not twice, twice


def test_images_are_sized_height_width():
    """No docstring or comment describes an image size as (W, H): sizes are (height, width)
    everywhere, OpenCV's own (width, height) arguments aside."""
    offenders = [p.relative_to(PACKAGE).as_posix() for p in _modules(PACKAGE)
                 if "(W, H)" in p.read_text(encoding="utf-8")]
    assert not offenders
