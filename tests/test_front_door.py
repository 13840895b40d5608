"""The front door's two commands install what they run.

`make reproduce` once ran for 1 h 47 min on a fresh machine and then failed at notebook 10: the
questionnaire server it starts needs the front end (`npm ci` in apps/questionnaire), which only
`make test` installed. These tests read make's own database of the Makefile (`make -pRrq`), follow
a target's prerequisites, and check that every web app whose files a notebook reaches (through
its code cells and every `dreyeve` module they import, recursively) has its `npm ci` among them.
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

from dreyeve import paths
from dreyeve.study import cache

APPS = paths.REPO_ROOT / "apps"
RULE = re.compile(r"^([^#\s=:][^=:]*?):(?![=:])\s*(.*)$")


@dataclass(frozen=True)
class Rule:
    prerequisites: tuple[str, ...]
    recipe: str


def make_database(makefile: Path) -> dict[str, Rule]:
    """Every explicit rule of ``makefile`` as make itself reads it (variables expanded in the
    prerequisites; recipes as written), by target."""
    out = subprocess.run(["make", "-pRrq", "-f", str(makefile), ":"], cwd=makefile.parent,
                         capture_output=True, text=True).stdout
    rules: dict[str, Rule] = {}
    lines = out.splitlines()
    i = 0
    while i < len(lines):
        match = RULE.match(lines[i])
        i += 1
        if not match or match.group(1).startswith("."):
            continue
        recipe = []
        while i < len(lines) and lines[i].strip():
            if lines[i].startswith("\t"):
                recipe.append(lines[i][1:])
            i += 1
        for target in match.group(1).split():
            rules[target] = Rule(tuple(match.group(2).split()), "\n".join(recipe))
    return rules


def recipes_run_by(target: str, rules: dict[str, Rule]) -> str:
    """The recipes of ``target`` and of every prerequisite it reaches, joined."""
    seen: set[str] = set()
    todo = [target]
    while todo:
        name = todo.pop()
        if name in seen or name not in rules:
            continue
        seen.add(name)
        todo.extend(rules[name].prerequisites)
    return "\n".join(rules[name].recipe for name in sorted(seen))


def notebook_sources(notebook: Path) -> list[Path]:
    """The notebook itself and every library file its code cells import, recursively."""
    cells = json.loads(notebook.read_text(encoding="utf-8"))["cells"]
    modules: set[str] = set()
    for cell in cells:
        if cell["cell_type"] != "code":
            continue
        source = "".join(cell["source"])
        tree = ast.parse("\n".join(line for line in source.splitlines()
                                   if not line.lstrip().startswith(("%", "!"))))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                modules.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module:
                modules.add(node.module)
                modules.update(f"{node.module}.{a.name}" for a in node.names)
    ours = [m for m in modules if m.split(".")[0] == "dreyeve"]
    return [notebook, *cache.dependency_files(ours)]


def web_apps() -> list[Path]:
    """The apps whose front end is installed from an npm lock file."""
    return sorted(p.parent for p in APPS.glob("*/package-lock.json"))


def installs_front_end(recipes: str, app: Path) -> bool:
    rel = app.relative_to(paths.REPO_ROOT).as_posix()
    return any(f"cd {rel}" in line and "npm ci" in recipes[recipes.index(line):]
               for line in recipes.splitlines())


def missing_setup(target: str, rules: dict[str, Rule], notebooks: list[Path]) -> list[str]:
    """'notebook needs app' for every web app a notebook reaches that ``target`` leaves
    uninstalled."""
    recipes = recipes_run_by(target, rules)
    missing = []
    for notebook in notebooks:
        text = "\n".join(p.read_text(encoding="utf-8") for p in notebook_sources(notebook))
        for app in web_apps():
            rel = app.relative_to(paths.REPO_ROOT).as_posix()
            if f"{rel}/" in text and not installs_front_end(recipes, app):
                missing.append(f"{notebook.stem} needs {rel}'s front end")
    return missing


NOTEBOOKS = sorted(paths.NOTEBOOKS_DIR.glob("*.ipynb"))


def test_the_questionnaire_is_an_app_that_a_notebook_reaches():
    """The check below has something to check: the perceptual experiment's notebook starts the
    questionnaire server (a guard against the scan silently finding nothing)."""
    assert APPS / "questionnaire" in web_apps()
    reached = [nb.stem for nb in NOTEBOOKS
               if any("apps/questionnaire/" in p.read_text(encoding="utf-8")
                      for p in notebook_sources(nb))]
    assert "10_perceptual_experiment" in reached


@pytest.mark.parametrize("target", ["reproduce", "test"])
def test_each_command_installs_what_its_notebooks_need(target):
    rules = make_database(paths.REPO_ROOT / "Makefile")
    assert target in rules
    assert not missing_setup(target, rules, NOTEBOOKS)


def test_the_check_fails_on_the_old_reproduce_target(tmp_path):
    """The Makefile of the failed fresh-machine run (reproduce on env alone) is caught."""
    makefile = tmp_path / "Makefile"
    makefile.write_text(
        ".PHONY: env reproduce web-env\n"
        "env:\n\techo venv\n"
        "reproduce: env\n\techo run\n"
        "web-env:\n\tcd apps/questionnaire && npm ci\n", encoding="utf-8")
    rules = make_database(makefile)
    assert rules["reproduce"].prerequisites == ("env",)
    missing = missing_setup("reproduce", rules, NOTEBOOKS)
    assert "10_perceptual_experiment needs apps/questionnaire's front end" in missing
    assert not missing_setup("web-env", rules, NOTEBOOKS)


def test_make_lab_runs_as_root():
    """JupyterLab refuses root without --allow-root; the recipe adds it when make runs as root."""
    rules = make_database(paths.REPO_ROOT / "Makefile")
    assert "--allow-root" in rules["lab"].recipe
