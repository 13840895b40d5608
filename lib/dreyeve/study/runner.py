"""Execute the notebooks with papermill and render ``reports/<profile>/``.

Usage (the Makefile's ``reproduce`` and ``data`` targets call this)::

    python -m dreyeve.study.runner --profile default                 # every notebook, in order
    python -m dreyeve.study.runner --profile ci --notebook 00_dataset_overview
    python -m dreyeve.study.runner --profile ci --data-only          # only make the dataset

For each notebook ``NN_topic.ipynb`` it writes under ``reports/<profile>/``:

* ``NN_topic.ipynb``         the executed notebook (with the traceback when it failed),
* ``NN_topic.html``          the reader's report (no code),
* ``NN_topic.full.html``     the full report (code and outputs),

and after every notebook it updates ``manifest.json`` (per notebook: status ``ok``/``failed``,
duration, parameters, the id of the run that made it; plus git commit, package versions and
dataset identity) and ``index.html``, the results page (:mod:`dreyeve.study.results`).
Notebooks write their figures to ``figures/`` and tables to ``tables/`` themselves
(:mod:`dreyeve.study.report`). The terminal ends each notebook with one result line,
``[ci 3/11] 02_fixation_maps: ok in 1 min 40 s, report reports/ci/02_fixation_maps.html``; while
it runs, a terminal shows which cell of how many runs, the time so far beside the last run's
(from the manifest) and the tqdm bar of the notebook's current stage, and a pipe or a file gets
one start line ``[ci 3/11] 02_fixation_maps ...`` (:mod:`dreyeve.study.runner_terminal`). What
the notebook prints goes to its reports, and its kernel is started so that it has nothing
routine to say on the terminal (:func:`_kernel_manager_class`).

One runner at a time per profile: a runner holds ``reports/<profile>/.runner.lock``
(``fcntl.flock``, released by the kernel when its process ends, however it ends) from before the
dataset is made until its last notebook is reported. A second runner on the same profile waits
for it, saying which process it waits for, or with ``--no-wait`` stops with an error naming that
process. Each run works in its own folder ``reports/<profile>/.run-*/``; a notebook's three
reports are rendered there first, then replaced together with ``manifest.json`` (read, updated and
written under the lock) and ``index.html``; a failure on the way restores the previous set, so
the manifest, the results page and the reports always describe the same run. A reports folder
that cannot be written ends the run with a :class:`RunnerError` naming it.

Parameters: ``params/base.yaml``, then the profile's delta ``params/<profile>.yaml``, then
optional per-notebook overrides ``params/<profile>/<notebook>.yaml``, merged shallowly; each
notebook receives the keys it declares (:mod:`dreyeve.study.profiles`). An override a notebook
does not declare, a profile key no notebook declares (named with its file and line), a
notebook without exactly one ``parameters``-tagged cell, and a file ``NN_*.ipynb`` that is not a
notebook are rejected before anything runs.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as dt
import errno
import fcntl
import json
import os
import shutil
import socket
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import nbformat

from .. import paths
from ..data import DatasetError
from . import parallel, profiles, report, results, runner_terminal
from .atomic import atomic_write_text
from .progress import MIRROR_ENV_VAR

PARAMETERS_TAG = "parameters"
#: Held with ``flock`` by the runner working on a profile (in ``reports/<profile>/``).
LOCK_FILE = ".runner.lock"
#: Prefix of each run's private working folder in ``reports/<profile>/``.
WORK_DIR_PREFIX = ".run-"
#: The report files of one notebook, by their key in its manifest entry.
REPORT_SUFFIXES = {"executed": ".ipynb", "html": ".html", "html_full": ".full.html"}
#: Errors of a write that fail whatever is written (the folder is full or read-only).
_WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EROFS, errno.EFBIG, errno.EDQUOT})


class RunnerError(RuntimeError):
    """A notebook or profile cannot be run as asked, or its reports cannot be written (no
    report was replaced)."""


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


def discover_notebooks(notebooks_dir: Path | None = None) -> list[Path]:
    """The project's notebooks ``NN_topic.ipynb`` in run order (default folder: ``notebooks/``)."""
    return sorted((notebooks_dir or paths.NOTEBOOKS_DIR).glob("[0-9][0-9]_*.ipynb"))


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


def _first_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {lines[0]}" if lines else type(exc).__name__


def read_notebook(path: Path) -> nbformat.NotebookNode:
    """The notebook at ``path``, as nbformat version 4.

    Raises:
        RunnerError: one line naming the file and what is wrong with it: unreadable, not JSON
            (with line and column), or JSON that is not a valid notebook.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RunnerError(f"{path}: cannot be read as a notebook ({_first_line(exc)})") from None
    try:
        json.loads(text)
    except json.JSONDecodeError as exc:
        raise RunnerError(f"{path}: line {exc.lineno}, column {exc.colno}: not valid JSON "
                          f"({exc.msg}), so not a notebook") from None
    try:
        notebook = nbformat.reads(text, as_version=4)
        nbformat.validate(notebook)
    except Exception as exc:  # nbformat raises ValidationError, AttributeError, TypeError, ...
        raise RunnerError(f"{path}: not a valid Jupyter notebook ({_first_line(exc)})") from None
    return notebook


def parameters_cells(path: Path) -> list[int]:
    """Indices of the cells tagged ``parameters``.

    Raises:
        RunnerError: when ``path`` is not a notebook (:func:`read_notebook`).
    """
    nb = read_notebook(path)
    return [i for i, cell in enumerate(nb.cells)
            if PARAMETERS_TAG in cell.get("metadata", {}).get("tags", [])]


def declared_parameters(path: Path) -> dict[str, dict[str, Any]]:
    """Parameters the notebook declares, read with ``papermill.inspect_notebook``.

    Raises:
        RunnerError: when the file is not a notebook, or has no, or more than one,
            ``parameters``-tagged cell.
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
             params_dir: Path | None = None) -> list[NotebookPlan]:
    """Validate everything and work out each notebook's parameters, before running any.

    Raises:
        RunnerError: naming file and line of a profile key that neither the runner nor any
            notebook of the project declares, or the override file that sets a key its
            notebook does not declare (and what :func:`declared_parameters` refuses).
        ProfileError: for a malformed profile (:func:`profiles.read_profile`).
    """
    params_dir = params_dir or paths.PARAMS_DIR
    resolved = profiles.read_profile(profile, params_dir)
    plans = [NotebookPlan(p.stem, p, declared_parameters(p)) for p in notebook_paths]
    # A profile key must be meant for someone: the runner or at least one notebook of the
    # project (not only those selected for this run, so a single-notebook run is not refused).
    everyone = {name for plan in plans for name in plan.declared}
    for other in all_notebooks or []:
        if other not in notebook_paths:
            everyone |= set(declared_parameters(other))
    unknown = sorted(set(resolved.values) - everyone - profiles.DATASET_KEYS - {"profile"})
    if unknown:
        where = "; ".join(f"{' and '.join(map(str, resolved.origins[key]))}: {key}"
                          for key in unknown)
        raise RunnerError(f"parameter(s) declared by no notebook's parameters cell (remove "
                          f"them, or declare them in the notebook that reads them): {where}")
    for plan in plans:
        try:
            plan.parameters = profiles.notebook_parameters(resolved, plan.name, plan.declared,
                                                           params_dir)
        except profiles.ProfileError as exc:
            raise RunnerError(str(exc)) from None
    return plans


# --------------------------------------------------------------------------------------------
# one runner per profile


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def _unwritable(out_dir: Path, exc: OSError) -> RunnerError:
    where = f" ({exc.filename})" if exc.filename else ""
    return RunnerError(f"{out_dir}: the reports folder cannot be written: "
                       f"{exc.strerror or exc}{where}; no report was replaced")


def _lock_holder(lock_path: Path) -> str:
    """Who holds the lock, as its holder recorded it in the lock file."""
    try:
        holder = json.loads(lock_path.read_text(encoding="utf-8"))
        return (f"the runner with pid {holder['pid']} on {holder['host']} "
                f"(holding it since {holder['since']})")
    except (OSError, ValueError, KeyError, TypeError):
        return "a runner that has not yet recorded its pid"


@contextlib.contextmanager
def profile_lock(out_dir: Path, *, wait: bool = True) -> Iterator[Path]:
    """Hold the lock of one profile's reports folder ``out_dir`` (:data:`LOCK_FILE`).

    The lock is an ``flock`` on the file, so the kernel releases it when the holding process
    ends, crashed or killed included: a lock file left by a dead runner never blocks. While it
    is held, the file records the holder's pid, host and start time.

    Args:
        wait: wait for the holder to finish (saying so on stderr); False: raise at once.
    Yields:
        The lock file's path.
    Raises:
        RunnerError: naming the holder when ``wait`` is False and the lock is held; naming the
            folder when it cannot be created or written.
    """
    lock_path = out_dir / LOCK_FILE
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise _unwritable(out_dir, exc) from exc
    with os.fdopen(fd, "r+", encoding="utf-8") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _lock_holder(lock_path)
            if not wait:
                raise RunnerError(f"{lock_path}: profile {out_dir.name} is being run by {holder}; "
                                  f"wait for it to finish or stop it") from None
            print(f"waiting for {holder}, which holds {lock_path} ...", file=sys.stderr,
                  flush=True)
            fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            # Written in place, not by a rename: the lock belongs to this file's inode.
            fh.seek(0)
            fh.truncate()
            fh.write(json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                 "since": _now()}) + "\n")
            fh.flush()
        except OSError as exc:
            raise _unwritable(out_dir, exc) from exc
        try:
            yield lock_path
        finally:
            with contextlib.suppress(OSError):
                fh.truncate(0)


def _make_work_dir(out_dir: Path) -> Path:
    """A fresh private working folder for this run, after removing those of earlier runs (only
    dead runners leave one: the caller holds the profile's lock)."""
    for stale in out_dir.glob(f"{WORK_DIR_PREFIX}*"):
        shutil.rmtree(stale, ignore_errors=True)
    try:
        work_dir = Path(tempfile.mkdtemp(prefix=WORK_DIR_PREFIX, dir=out_dir))
        # A first file: a folder that takes none fails here, before any notebook runs.
        atomic_write_text(work_dir / "owner.json", json.dumps({"pid": os.getpid()}))
    except OSError as exc:
        raise _unwritable(out_dir, exc) from exc
    return work_dir


# --------------------------------------------------------------------------------------------
# execution, rendering, and replacing a notebook's reports


def _kernel_manager_class() -> type:
    """The kernel manager of the notebooks' kernels: ``jupyter_client``'s asynchronous one
    (papermill's default), with two changes that keep the terminal to progress and results:

    * the kernel talks to the runner over IPC (Unix sockets in the Jupyter runtime folder, only
      this user's) instead of TCP on localhost, so ipykernel has no reason to warn that "Kernel is
      running over TCP without encryption" (``ipykernel.kernelapp.IPKernelApp.init_sockets``);
    * a kernel being shut down after its notebook finished is not first sent SIGINT (jupyter_client
      interrupts before every shutdown request, to stop code still running; papermill's kernels
      are idle by then), which the kernel reports as ``ERROR | KeyboardInterrupt caught in
      kernel`` when the signal lands while it handles a message. A kernel that does not stop is
      still terminated, then killed, by ``finish_shutdown``.

    Everything else the kernel writes to its stderr (a library's C-level warning, a crash) still
    reaches the terminal.
    """
    from jupyter_client.manager import AsyncKernelManager
    from traitlets import default

    class RunnerKernelManager(AsyncKernelManager):
        @default("transport")
        def _default_transport(self) -> str:
            return "ipc"

        async def _async_interrupt_kernel(self) -> None:
            if self.shutting_down:
                return
            await super()._async_interrupt_kernel()

        interrupt_kernel = _async_interrupt_kernel

    return RunnerKernelManager


def _shown(path: Path) -> str:
    """A path as the terminal shows it: relative to the working folder when inside it."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _render_reports(executed: Path, run_id: str, profile: str) -> dict[str, Path]:
    """Stamp the executed notebook with the run's id and render both HTML reports beside it.

    Returns:
        The report files by manifest key (:data:`REPORT_SUFFIXES`), all in ``executed``'s folder.
    """
    from nbconvert import HTMLExporter

    notebook = nbformat.read(executed, as_version=4)
    notebook.metadata["dreyeve"] = {"run_id": run_id, "profile": profile}
    atomic_write_text(executed, nbformat.writes(notebook))
    name = executed.name.removesuffix(REPORT_SUFFIXES["executed"])
    files = {"executed": executed}
    for key, with_code in (("html", False), ("html_full", True)):
        exporter = HTMLExporter(exclude_input=not with_code, exclude_input_prompt=not with_code,
                                exclude_output_prompt=not with_code)
        body, _ = exporter.from_notebook_node(notebook)
        files[key] = atomic_write_text(executed.parent / f"{name}{REPORT_SUFFIXES[key]}", body)
    return files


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


def _replace_reports(out_dir: Path, work_dir: Path, profile: str, name: str,
                     new_files: dict[str, Path], entry: dict[str, Any],
                     run_info: dict[str, Any]) -> dict[str, Any]:
    """Put a notebook's new reports in place, with ``manifest.json`` (re-read and updated with
    ``entry``) and ``index.html``; all of them or, on any error, none (the previous files are
    restored). Old reports with no new counterpart (the notebook left none) are removed.

    Returns:
        The manifest now on disk.
    """
    backup_dir = work_dir / "previous" / name
    staged_dir = work_dir / "staged" / name
    undo: list[Callable[[], None]] = []

    def put(new: Path | None, target: Path) -> None:
        """Replace (or with ``new`` None remove) ``target``, keeping a way back."""
        if target.exists():
            backup = backup_dir / target.name
            try:  # a second name for the old file: target is never missing meanwhile
                os.link(target, backup)
            except OSError:  # a file system without hard links
                shutil.copy2(target, backup)
            undo.append(lambda: os.replace(backup, target))
        else:
            undo.append(lambda: target.unlink(missing_ok=True))
        if new is None:
            target.unlink(missing_ok=True)
        else:
            os.replace(new, target)

    try:
        backup_dir.mkdir(parents=True)
        staged_dir.mkdir(parents=True)
        for key, suffix in REPORT_SUFFIXES.items():
            put(new_files.get(key), out_dir / f"{name}{suffix}")
        manifest = _load_manifest(out_dir / "manifest.json", profile)
        manifest.update(run_info)
        manifest.setdefault("notebooks", {})[name] = entry
        manifest["updated_at"] = _now()
        staged_manifest = atomic_write_text(
            staged_dir / "manifest.json", json.dumps(manifest, indent=2, default=str) + "\n")
        staged_index = atomic_write_text(staged_dir / "index.html",
                                         results.render_index(out_dir, manifest))
        put(staged_manifest, out_dir / "manifest.json")
        put(staged_index, out_dir / "index.html")
    except BaseException as exc:  # interrupted too: never leave a half-replaced set behind
        for step in reversed(undo):
            try:
                step()
            except OSError as undo_error:  # pragma: no cover - the folder vanished meanwhile
                exc.add_note(f"restoring the previous reports failed too: {undo_error}")
        if isinstance(exc, OSError):
            raise _unwritable(out_dir, exc) from exc
        raise
    return manifest


@contextlib.contextmanager
def _mirrored_progress(folder: Path | None) -> Iterator[None]:
    """While the block runs, the kernels started record their progress bars in ``folder``
    (:data:`dreyeve.study.progress.MIRROR_ENV_VAR`, inherited through the environment)."""
    if folder is None:
        yield
        return
    before = os.environ.get(MIRROR_ENV_VAR)
    os.environ[MIRROR_ENV_VAR] = str(folder)
    try:
        yield
    finally:
        if before is None:
            os.environ.pop(MIRROR_ENV_VAR, None)
        else:
            os.environ[MIRROR_ENV_VAR] = before


def _is_reports_write_failure(exc: OSError, out_dir: Path) -> bool:
    if exc.errno in _WRITE_ERRNOS:
        return True
    return bool(exc.filename) and Path(exc.filename).resolve().is_relative_to(out_dir.resolve())


def _execute_locked(profile: str, plans: list[NotebookPlan], out_dir: Path, *,
                    kernel_name: str, progress: bool, dataset: dict[str, Any] | None,
                    live: bool | None = None) -> dict[str, Any]:
    """:func:`execute_plan`'s work, the caller holding the profile's lock."""
    import papermill

    work_dir = _make_work_dir(out_dir)
    run_id = f"{dt.datetime.now(dt.UTC):%Y%m%dT%H%M%SZ}-{os.getpid()}-{work_dir.name[-6:]}"
    run_info = {"git_commit": report.git_commit(), "packages": report.package_versions(),
                "dataset": dataset or {}}
    manifest = None
    kernel_manager_class = _kernel_manager_class()
    live = progress and (sys.stdout.isatty() if live is None else live)
    status: runner_terminal.NotebookStatus | None = None
    estimates = runner_terminal.last_durations(_load_manifest(out_dir / "manifest.json",
                                                              profile))
    try:
        for number, plan in enumerate(plans, start=1):
            step = f"[{profile} {number}/{len(plans)}] {plan.name}"
            mirror_dir = work_dir / plan.name / "progress" if live else None
            status = runner_terminal.NotebookStatus(step, estimate_s=estimates.get(plan.name),
                                                    live=live, mirror_dir=mirror_dir)
            scratch_dir = work_dir / plan.name
            executed = scratch_dir / f"{plan.name}{REPORT_SUFFIXES['executed']}"
            started = time.perf_counter()
            entry: dict[str, Any] = {
                "status": "running",
                "run_id": run_id,
                "started_at": _now(),
                "parameters": plan.parameters,
                "source": str(plan.path.relative_to(paths.REPO_ROOT)
                              if plan.path.is_relative_to(paths.REPO_ROOT) else plan.path),
            }
            error: BaseException | None = None
            try:
                scratch_dir.mkdir()
                if mirror_dir is not None:
                    mirror_dir.mkdir()
                if progress:
                    status.start()
                with _mirrored_progress(mirror_dir):
                    papermill.execute_notebook(
                        str(plan.path), str(executed), parameters=plan.parameters,
                        kernel_name=kernel_name, cwd=str(plan.path.parent), progress_bar=False,
                        report_mode=False, kernel_manager_class=kernel_manager_class,
                        engine_name=runner_terminal.engine(status if progress else None))
            except papermill.PapermillExecutionError as exc:
                error = exc
                entry["error"] = f"{exc.ename}: {exc.evalue}"
            except OSError as exc:
                if _is_reports_write_failure(exc, out_dir):
                    raise _unwritable(out_dir, exc) from exc
                error = exc
                entry["error"] = f"{type(exc).__name__}: {exc}"
            except Exception as exc:  # kernel died, ...
                error = exc
                entry["error"] = f"{type(exc).__name__}: {exc}"
            entry["duration_s"] = round(time.perf_counter() - started, 2)
            rendered: dict[str, Path] = {}
            if executed.exists():  # papermill saves its output cell by cell: complete only now
                status.rendering()
                try:
                    rendered = _render_reports(executed, run_id, profile)
                except OSError as exc:
                    raise _unwritable(out_dir, exc) from exc
            entry.update({key: f"{plan.name}{REPORT_SUFFIXES[key]}" for key in rendered})
            entry["status"] = "failed" if error else "ok"
            manifest = _replace_reports(out_dir, work_dir, profile, plan.name, rendered, entry,
                                        run_info)
            if progress:
                shown = out_dir / entry["html"] if "html" in entry else None
                status.finish(f"{step}: {entry['status']} in "
                              f"{results.format_duration(entry['duration_s'])}"
                              + (f", report {_shown(shown)}" if shown else ""))
            if error is not None:
                raise NotebookFailed(plan.name, out_dir / f"{plan.name}.ipynb",
                                     entry["error"]) from error
    finally:
        if status is not None:
            status.stop()
        shutil.rmtree(work_dir, ignore_errors=True)
    return manifest if manifest is not None else _load_manifest(out_dir / "manifest.json",
                                                                profile)


def execute_plan(profile: str, plans: list[NotebookPlan], *,
                 reports_root: Path | None = None, kernel_name: str = "python3",
                 progress: bool = True, dataset: dict[str, Any] | None = None,
                 wait: bool = True, live: bool | None = None) -> dict[str, Any]:
    """Execute the planned notebooks in order, holding the profile's lock
    (:func:`profile_lock`); stop at the first failure.

    Returns:
        The manifest written to ``reports/<profile>/manifest.json``.

    Raises:
        NotebookFailed: naming the executed notebook that holds the traceback.
        RunnerError: when the reports folder cannot be written, or (``wait`` False) another
            runner holds the profile.
    """
    out_dir = (reports_root or paths.REPORTS_DIR) / profile
    with profile_lock(out_dir, wait=wait):
        return _execute_locked(profile, plans, out_dir, kernel_name=kernel_name,
                               progress=progress, dataset=dataset, live=live)


def run(profile: str, notebooks: list[str] | None = None, *,
        notebooks_dir: Path | None = None, params_dir: Path | None = None,
        reports_root: Path | None = None, ensure_data: bool = True,
        progress: bool = True, wait: bool = True, live: bool | None = None) -> dict[str, Any]:
    """Validate, make the dataset if needed, execute, render. See the module docstring.

    Everything is validated before the profile's lock is taken; the dataset is made and the
    notebooks run under it (``wait``: see :func:`profile_lock`).
    """
    notebooks_dir = notebooks_dir or paths.NOTEBOOKS_DIR
    params_dir = params_dir or paths.PARAMS_DIR
    out_dir = (reports_root or paths.REPORTS_DIR) / profile
    all_notebooks = discover_notebooks(notebooks_dir)
    if not all_notebooks:
        raise RunnerError(f"{notebooks_dir}: no notebooks NN_topic.ipynb found")
    params = profiles.load_profile(profile, params_dir)
    chosen = select_notebooks(all_notebooks, notebooks)
    if not notebooks:  # a notebook asked for by name runs even if the profile skips it
        skipped = set(params.get("skip_notebooks") or [])
        chosen = [p for p in chosen if p.stem not in skipped]
    plans = plan_run(profile, chosen, all_notebooks=all_notebooks, params_dir=params_dir)
    scheduler = str(params.get("dask_scheduler") or "").strip()
    if scheduler:  # kernels and the generator inherit it (dreyeve.study.parallel)
        os.environ[parallel.SCHEDULER_ENV_VAR] = scheduler
    with profile_lock(out_dir, wait=wait):
        if ensure_data:
            profiles.ensure_dataset(params, progress=progress)
        return _execute_locked(profile, plans, out_dir, kernel_name="python3",
                               progress=progress, dataset=_dataset_identity(params), live=live)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m dreyeve.study.runner", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--profile", default="default", help="params/<profile>.yaml")
    parser.add_argument("--notebook", action="append", default=None,
                        help="run only this notebook (stem, file name or number); repeatable")
    parser.add_argument("--data-only", action="store_true",
                        help="only make sure the profile's dataset exists")
    parser.add_argument("--list", action="store_true", help="list notebooks and parameters")
    parser.add_argument("--no-wait", action="store_true",
                        help="stop with an error, instead of waiting, when another runner is "
                             "running the same profile")
    args = parser.parse_args(argv)
    try:
        if args.list:
            all_notebooks = discover_notebooks(paths.NOTEBOOKS_DIR)
            for plan in plan_run(args.profile, all_notebooks, all_notebooks=all_notebooks,
                                 params_dir=paths.PARAMS_DIR):
                print(f"{plan.name}: {json.dumps(plan.parameters, default=str)}")
            return 0
        if args.data_only:
            params = profiles.load_profile(args.profile, paths.PARAMS_DIR)
            with profile_lock(paths.REPORTS_DIR / args.profile, wait=not args.no_wait):
                root = profiles.ensure_dataset(params)
            print(f"dataset of profile {args.profile}: {root}")
            return 0
        notebooks = [n for n in (args.notebook or []) if n]
        manifest = run(args.profile, notebooks or None, notebooks_dir=paths.NOTEBOOKS_DIR,
                       params_dir=paths.PARAMS_DIR, reports_root=paths.REPORTS_DIR,
                       wait=not args.no_wait)
    except (RunnerError, profiles.ProfileError, NotebookFailed, FileNotFoundError,
            DatasetError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    out = paths.REPORTS_DIR / args.profile
    print(f"{len(manifest['notebooks'])} report(s) in {_shown(out)}; the results: "
          f"{_shown(out / 'index.html')}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
