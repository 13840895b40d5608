"""The packages' shape: rooms in one order (a room imports only the rooms below it), one room
per stage, no cycles through the generator, light imports."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from dreyeve import paths
from dreyeve.study import cache

LIB = paths.REPO_ROOT / "lib"
PACKAGE = LIB / "dreyeve"

#: Each package's rooms, lowest first, as tiers: a module may import its own room and the rooms
#: of lower tiers, never a room of its own tier or a higher one (the order of
#: /work/notes/rooms.md and of the README's layout section). A room is a folder (subpackage) or a
#: flat module of the package; every one must be listed here.
ORDER: dict[str, tuple[tuple[str, ...], ...]] = {
    "dreyeve": (
        ("paths", "thesis"),      # shared leaves: constants, import nothing of the package
        ("data",),                # the release as downloaded, the protocol's frame rule
        ("study",),               # profiles, runner, reports, cache, atomic writes, parallel
        ("viz",),                 # drawing primitives of the rooms' plots.py
        ("preprocess",),          # model inputs: flow, segmentation, clips
        ("evaluation",),          # metrics, baselines, the harness
        ("fixmaps",),             # registration, Eq. 3.1 maps, drifts, the release projection
        ("analysis",),            # where drivers look
        ("foveation",),           # the perceptual experiment's frames
        ("perception",),          # the simulated participants
        ("models",),              # networks, layers, presets, Keras weights
        ("training",),            # the fit loop, the cache-or-train store, the Predictor
        ("competitors",),         # MLNet-like, RMDN-like, bottom-up stand-ins
        ("experiments",),         # ablation, model analysis, orchestration
        ("synth",),               # the generator: may import everything, imported by nothing
    ),
    "vehicles": (
        ("meshes",),
        ("scenes",),              # rigs, rendering, dataset writers and readers
        ("pose", "birdseye", "reid", "novelview"),  # the four systems, independent
        ("synth",),               # a world generator, if separate from scenes
    ),
}

#: What a package may import of the other packages (room prefixes); anything else is refused.
FOREIGN = {"dreyeve": (), "vehicles": ("dreyeve.paths", "dreyeve.study", "dreyeve.viz")}


def _tier_of(package: str) -> dict[str, int]:
    return {room: tier for tier, rooms in enumerate(ORDER[package]) for room in rooms}


#: The flat modules of ``dreyeve`` (shared leaves and drawing); every other room is a folder.
FLAT_MODULES = ("paths", "thesis", "viz")
ROOMS = tuple(room for room in _tier_of("dreyeve") if room not in FLAT_MODULES
              and (PACKAGE / room).is_dir())


def _module_name(path: Path, lib: Path) -> str:
    parts = path.relative_to(lib).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(name: str, lib: Path) -> bool:
    base = lib.joinpath(*name.split("."))
    return base.with_suffix(".py").is_file() or (base / "__init__.py").is_file()


def imported_modules(path: Path, lib: Path) -> set[str]:
    """Absolute names of the modules of ``ORDER``'s packages that a source file imports, at the
    top or inside functions (``from . import x`` resolved; ``from pkg import name`` also counted
    as ``pkg.name`` where that is a module)."""
    name = _module_name(path, lib)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(anchor + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names
                         if _is_module(f"{base}.{a.name}", lib))
    return {m for m in found if m.split(".")[0] in ORDER}


def _room(module: str) -> str | None:
    """The room of ``pkg.room.rest``; None for the bare package or one of its dunder names."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and not parts[1].startswith("__") else None


def order_violations(lib: Path, package: str) -> list[str]:
    """One sentence per import against ``ORDER`` in the package ``lib/package``: a module that
    imports a room of its own tier or a higher one, or a package it may not import."""
    tier = _tier_of(package)
    found = []
    for path in _modules(lib / package):
        module = _module_name(path, lib)
        own = _room(module)
        where = path.relative_to(lib).as_posix()
        for other in sorted(imported_modules(path, lib)):
            target_package, target = other.split(".")[0], _room(other)
            if target_package != package:
                allowed = FOREIGN[package]
                if not any(other == a or other.startswith(a + ".") for a in allowed) and not (
                        allowed and other == target_package):
                    found.append(f"{where} imports {other}: {package} may import only "
                                 f"{', '.join(allowed) or 'nothing'} of other packages")
                continue
            if target is None or target == own or target not in tier:
                continue  # the package itself, its own room; unlisted rooms fail below
            if own is None:
                found.append(f"{where} (the package's __init__) imports the room {target}")
            elif own in tier and tier[target] >= tier[own]:
                found.append(f"{where} (room {own}) imports {other}: room {target} is "
                             f"{'beside' if tier[target] == tier[own] else 'above'} {own} in "
                             f"the order")
    return found


def _package_rooms(folder: Path) -> set[str]:
    """Folders holding Python files and flat modules of a package (``__init__`` aside)."""
    rooms = {p.stem for p in folder.glob("*.py") if p.name != "__init__.py"}
    rooms |= {d.name for d in folder.iterdir()
              if d.is_dir() and d.name != "__pycache__" and any(d.rglob("*.py"))}
    return rooms


def _present_packages() -> list[str]:
    return [name for name in ORDER if (LIB / name / "__init__.py").is_file()]


@pytest.mark.parametrize("package", list(ORDER))
def test_every_room_is_in_the_order(package):
    if not (LIB / package / "__init__.py").is_file():
        pytest.skip(f"lib/{package} does not exist yet (its work package creates it)")
    listed = set(_tier_of(package))
    rooms = _package_rooms(LIB / package)
    assert not rooms - listed, f"rooms of {package} missing from ORDER: {sorted(rooms - listed)}"
    absent = listed - rooms
    if package == "dreyeve":
        assert not absent, f"rooms of ORDER that {package} lacks: {sorted(absent)}"


@pytest.mark.parametrize("package", list(ORDER))
def test_imports_go_with_the_grain(package):
    """No module imports a room above its own (nor beside it in a tier), statically or inside a
    function; ``vehicles`` takes only paths, study and viz of ``dreyeve``; ``dreyeve`` nothing of
    ``vehicles``."""
    if not (LIB / package / "__init__.py").is_file():
        pytest.skip(f"lib/{package} does not exist yet (its work package creates it)")
    violations = order_violations(LIB, package)
    assert not violations, "imports against the rooms' order:\n" + "\n".join(violations)


def test_the_order_check_names_what_is_against_it(tmp_path):
    """The check itself, on a small package laid out as ``dreyeve`` is: an import of a higher
    room (inside a function), one of a same-tier room, and one of a forbidden package are each
    named; imports with the grain are not."""
    fake = tmp_path / "dreyeve"
    for folder in ("data", "study", "fixmaps"):
        (fake / folder).mkdir(parents=True)
        (fake / folder / "__init__.py").write_text("")
    (fake / "__init__.py").write_text("")
    (fake / "paths.py").write_text("from . import thesis\n")
    (fake / "thesis.py").write_text("")
    (fake / "study" / "ok.py").write_text("from .. import data\nfrom ..data import x\n")
    (fake / "study" / "bad.py").write_text(
        "def f():\n    from ..fixmaps import pipeline\n    import vehicles.meshes\n")
    found = order_violations(tmp_path, "dreyeve")
    assert len(found) == 3, found
    assert any("dreyeve/study/bad.py (room study) imports dreyeve.fixmaps" in f for f in found)
    assert any("dreyeve/paths.py (room paths) imports dreyeve.thesis" in f and "beside" in f
               for f in found)
    assert any("imports vehicles.meshes" in f for f in found)


def _modules(folder: Path) -> list[Path]:
    return sorted(p for p in folder.rglob("*.py") if "__pycache__" not in p.parts)


def test_rooms_exist_each_with_one_plots_module():
    for room in ROOMS:
        assert (PACKAGE / room / "__init__.py").is_file(), room
    # no flat modules beside the rooms except the shared ones
    assert sorted(p.stem for p in PACKAGE.glob("*.py")) == sorted(["__init__", *FLAT_MODULES])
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


@pytest.mark.slow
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
