"""Execute the notebooks with papermill and render ``reports/<profile>/``.

Usage (the Makefile's ``reproduce`` and ``data`` targets call this)::

    python -m dreyeve.study.runner --profile default                 # every notebook, in order
    python -m dreyeve.study.runner --profile ci --notebook 00_dataset_overview
    python -m dreyeve.study.runner --profile ci --data-only          # only make the dataset

For each notebook ``NN_topic.ipynb`` it writes under ``reports/<profile>/``:

* ``NN_topic.ipynb``         the executed notebook (with the traceback when it failed),
* ``NN_topic.html``          the reader's report (no code),
* ``NN_topic.full.html``     the full report (code and outputs),

and after every notebook it rewrites ``manifest.json`` (per notebook: status ``ok``/``failed``,
duration, parameters; plus git commit, package versions and dataset identity) and
``index.html``, the results page (:mod:`dreyeve.study.results`). Notebooks write their figures to
``figures/`` and tables to ``tables/`` themselves (:mod:`dreyeve.study.report`).

Parameters: the flat profile ``params/<profile>.yaml`` (each notebook receives the keys it
declares) plus optional per-notebook overrides ``params/<profile>/<notebook>.yaml``. An override
a notebook does not declare, a profile key no notebook declares, and a notebook without exactly
one ``parameters``-tagged cell are rejected before anything runs.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import nbformat

from .. import paths
from ..data import DatasetError
from . import profiles, report, results
from .atomic import atomic_write_text

PARAMETERS_TAG = "parameters"


class RunnerError(RuntimeError):
    """A notebook or profile cannot be run as asked (nothing was executed)."""


class NotebookFailed(RuntimeError):
    """A notebook raised while executing; ``executed`` holds its traceback."""

    def __init__(self, notebook: str, executed: Path, detail: str):
        self.notebook = notebook
        self.executed = executed
        super().__init__(
            f"notebook {notebook} failed: {detail}\n"
            f"The traceback is in the executed notebook {executed} "
            f"(rendered as {executed.with_suffix('.full.html')}).")


@dataclass
class NotebookPlan:
    """One notebook to execute, with the parameters it will receive."""

    name: str
    path: Path
    declared: dict[str, dict[str, Any]]
    parameters: dict[str, Any] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------
# discovery and validation


def discover_notebooks(notebooks_dir: Path = paths.NOTEBOOKS_DIR) -> list[Path]:
    """The project's notebooks ``NN_topic.ipynb`` in run order."""
    return sorted(p for p in notebooks_dir.glob("[0-9][0-9]_*.ipynb"))


def select_notebooks(all_notebooks: list[Path], names: list[str] | None) -> list[Path]:
    """Pick notebooks by stem (``00_dataset_overview``), file name or number prefix (``00``)."""
    if not names:
        return all_notebooks
    chosen = []
    for name in names:
        stem = Path(name).name.removesuffix(".ipynb")
        matches = [p for p in all_notebooks if p.stem == stem or p.stem.split("_")[0] == stem]
        if len(matches) != 1:
            known = ", ".join(p.stem for p in all_notebooks)
            raise RunnerError(f"no single notebook matches {name!r} (known: {known})")
        chosen.append(matches[0])
    return chosen


def parameters_cells(path: Path) -> list[int]:
    """Indices of the cells tagged ``parameters``."""
    nb = nbformat.read(path, as_version=4)
    return [i for i, cell in enumerate(nb.cells)
            if PARAMETERS_TAG in cell.get("metadata", {}).get("tags", [])]


def declared_parameters(path: Path) -> dict[str, dict[str, Any]]:
    """Parameters the notebook declares, read with ``papermill.inspect_notebook``.

    Raises:
        RunnerError: when the notebook has no, or more than one, ``parameters``-tagged cell.
    """
    import papermill

    tagged = parameters_cells(path)
    if len(tagged) != 1:
        problem = "has no cell" if not tagged else f"has {len(tagged)} cells (cells {tagged})"
        raise RunnerError(
            f"{path}: {problem} tagged '{PARAMETERS_TAG}'; a notebook needs exactly one, holding "
            f"its literal parameters (without it papermill's values would be silently "
            f"overridden by the notebook's own)")
    return dict(papermill.inspect_notebook(str(path)))


def plan_run(profile: str, notebook_paths: list[Path], *,
             all_notebooks: list[Path] | None = None,
             params_dir: Path = paths.PARAMS_DIR) -> list[NotebookPlan]:
    """Validate everything and work out each notebook's parameters, before running any."""
    params = profiles.load_profile(profile, params_dir)
    plans = [NotebookPlan(p.stem, p, declared_parameters(p)) for p in notebook_paths]
    # A profile key must be meant for someone: the runner or at least one notebook of the
    # project (not only those selected for this run, so a single-notebook run is not refused).
    everyone = {name for plan in plans for name in plan.declared}
    for other in all_notebooks or []:
        if other not in notebook_paths:
            everyone |= set(declared_parameters(other))
    unknown = sorted(set(params) - everyone - profiles.DATASET_KEYS - {"profile"})
    if unknown:
        raise RunnerError(
            f"{params_dir / (profile + '.yaml')}: parameter(s) {', '.join(unknown)} are declared "
            f"by no notebook's parameters cell")
    for plan in plans:
        override_path, overrides = profiles.load_overrides(profile, plan.name, params_dir)
        undeclared = sorted(set(overrides) - set(plan.declared))
        if undeclared:
            raise RunnerError(
                f"{override_path}: notebook {plan.name} does not declare parameter(s) "
                f"{', '.join(undeclared)} (it declares: {', '.join(sorted(plan.declared))})")
        merged = {**params, **overrides}
        plan.parameters = {k: v for k, v in merged.items() if k in plan.declared}
    return plans


# --------------------------------------------------------------------------------------------
# execution and rendering


def _render_html(executed: Path, out: Path, *, with_code: bool) -> None:
    from nbconvert import HTMLExporter

    exporter = HTMLExporter(exclude_input=not with_code, exclude_input_prompt=not with_code,
                            exclude_output_prompt=not with_code)
    body, _ = exporter.from_notebook_node(nbformat.read(executed, as_version=4))
    atomic_write_text(out, body)


def _dataset_identity(params: dict[str, Any]) -> dict[str, Any]:
    from ..data import open_dataset

    try:
        return open_dataset(profiles.dataset_root(params)).identity()
    except Exception as exc:  # provenance must not hide the real failure
        return {"error": str(exc)}


def _load_manifest(path: Path, profile: str) -> dict[str, Any]:
    if path.is_file():
        try:
            manifest = json.loads(path.read_text())
            if manifest.get("profile") == profile:
                return manifest
        except json.JSONDecodeError:
            pass
    return {"profile": profile, "notebooks": {}}


def _write_manifest(out_dir: Path, manifest: dict[str, Any]) -> None:
    manifest["updated_at"] = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
    atomic_write_text(out_dir / "manifest.json", json.dumps(manifest, indent=2,
                                                                   default=str) + "\n")
    atomic_write_text(out_dir / "index.html", results.render_index(out_dir, manifest))


def execute_plan(profile: str, plans: list[NotebookPlan], *,
                 reports_root: Path = paths.REPORTS_DIR, kernel_name: str = "python3",
                 progress: bool = True, dataset: dict[str, Any] | None = None) -> dict[str, Any]:
    """Execute the planned notebooks in order; stop at the first failure.

    Returns:
        The manifest written to ``reports/<profile>/manifest.json``.

    Raises:
        NotebookFailed: naming the executed notebook that holds the traceback.
    """
    import papermill

    out_dir = reports_root / profile
    out_dir.mkdir(parents=True, exist_ok=True)
    work_dir = out_dir / ".running"
    work_dir.mkdir(exist_ok=True)
    manifest = _load_manifest(out_dir / "manifest.json", profile)
    manifest.update({
        "git_commit": report.git_commit(),
        "packages": report.package_versions(),
        "dataset": dataset or {},
    })
    for plan in plans:
        if progress:
            print(f"[{profile}] {plan.name} ...", flush=True)
        scratch = work_dir / f"{plan.name}.ipynb"
        executed = out_dir / f"{plan.name}.ipynb"
        started = time.perf_counter()
        entry: dict[str, Any] = {
            "status": "running",
            "started_at": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
            "parameters": plan.parameters,
            "source": str(plan.path.relative_to(paths.REPO_ROOT)
                          if plan.path.is_relative_to(paths.REPO_ROOT) else plan.path),
        }
        error: BaseException | None = None
        try:
            papermill.execute_notebook(
                str(plan.path), str(scratch), parameters=plan.parameters,
                kernel_name=kernel_name, cwd=str(plan.path.parent), progress_bar=False,
                report_mode=False)
        except papermill.PapermillExecutionError as exc:
            error = exc
            entry["error"] = f"{exc.ename}: {exc.evalue}"
        except Exception as exc:  # kernel died, bad notebook JSON, ...
            error = exc
            entry["error"] = f"{type(exc).__name__}: {exc}"
        entry["duration_s"] = round(time.perf_counter() - started, 2)
        if scratch.exists():
            # Only now, complete (papermill saves its output cell by cell), does it replace the
            # previous report of this notebook.
            shutil.move(scratch, executed)
            entry["executed"] = executed.name
            for out, with_code, key in ((executed.with_suffix(".html"), False, "html"),
                                        (executed.with_suffix(".full.html"), True, "html_full")):
                _render_html(executed, out, with_code=with_code)
                entry[key] = out.name
        entry["status"] = "failed" if error else "ok"
        manifest.setdefault("notebooks", {})[plan.name] = entry
        _write_manifest(out_dir, manifest)
        if progress:
            print(f"[{profile}] {plan.name}: {entry['status']} in {entry['duration_s']:.1f} s",
                  flush=True)
        if error is not None:
            raise NotebookFailed(plan.name, executed, entry["error"]) from error
    shutil.rmtree(work_dir, ignore_errors=True)
    return manifest


def run(profile: str, notebooks: list[str] | None = None, *,
        notebooks_dir: Path = paths.NOTEBOOKS_DIR, params_dir: Path = paths.PARAMS_DIR,
        reports_root: Path = paths.REPORTS_DIR, ensure_data: bool = True,
        progress: bool = True) -> dict[str, Any]:
    """Validate, make the dataset if needed, execute, render. See the module docstring."""
    all_notebooks = discover_notebooks(notebooks_dir)
    if not all_notebooks:
        raise RunnerError(f"{notebooks_dir}: no notebooks NN_topic.ipynb found")
    params = profiles.load_profile(profile, params_dir)
    chosen = select_notebooks(all_notebooks, notebooks)
    if not notebooks:  # a notebook asked for by name runs even if the profile skips it
        skipped = set(params.get("skip_notebooks") or [])
        chosen = [p for p in chosen if p.stem not in skipped]
    plans = plan_run(profile, chosen, all_notebooks=all_notebooks, params_dir=params_dir)
    if ensure_data:
        profiles.ensure_dataset(params, progress=progress)
    return execute_plan(profile, plans, reports_root=reports_root, progress=progress,
                        dataset=_dataset_identity(params))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dreyeve.study.runner", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--profile", default="default", help="params/<profile>.yaml")
    parser.add_argument("--notebook", action="append", default=None,
                        help="run only this notebook (stem, file name or number); repeatable")
    parser.add_argument("--data-only", action="store_true",
                        help="only make sure the profile's dataset exists")
    parser.add_argument("--list", action="store_true", help="list notebooks and parameters")
    args = parser.parse_args(argv)
    try:
        if args.list:
            all_notebooks = discover_notebooks()
            for plan in plan_run(args.profile, all_notebooks, all_notebooks=all_notebooks):
                print(f"{plan.name}: {json.dumps(plan.parameters, default=str)}")
            return 0
        if args.data_only:
            root = profiles.ensure_dataset(profiles.load_profile(args.profile))
            print(f"dataset of profile {args.profile}: {root}")
            return 0
        notebooks = [n for n in (args.notebook or []) if n]
        manifest = run(args.profile, notebooks or None)
    except (RunnerError, profiles.ProfileError, NotebookFailed, FileNotFoundError,
            DatasetError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    out = paths.reports_dir(args.profile)
    print(f"{len(manifest['notebooks'])} report(s) in {out}; open {out / 'index.html'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
