"""The papermill runner: parameter checks, reports, manifest, failure handling, one runner per
profile, unwritable reports folders, files that are not notebooks."""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import nbformat
import pytest

from dreyeve.study import runner

#: Every test notebook prints a fresh token, so a report can be traced to the execution it shows.
TOKEN_CELL = "import uuid\nprint('token', uuid.uuid4().hex)"


def make_notebook(path: Path, *, params: str | None, body: str, params_cells: int = 1) -> Path:
    cells = [nbformat.v4.new_markdown_cell(f"# {path.stem}")]
    for _ in range(params_cells):
        cell = nbformat.v4.new_code_cell(params or "")
        if params is not None:
            cell.metadata["tags"] = ["parameters"]
        cells.append(cell)
    cells.append(nbformat.v4.new_code_cell(body))
    cells.append(nbformat.v4.new_code_cell(TOKEN_CELL))
    nb = nbformat.v4.new_notebook(cells=cells)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nbformat.write(nb, path)
    return path


@pytest.fixture
def project(tmp_path):
    """A miniature project: notebooks/, params/ and reports/ in a temporary folder."""
    nbs, params, reports = tmp_path / "notebooks", tmp_path / "params", tmp_path / "reports"
    for d in (nbs, params, reports):
        d.mkdir()
    make_notebook(nbs / "00_first.ipynb",
                  params='profile: str = "x"  # profile\nanswer: int = 1  # a number',
                  body="# CODE_MARKER\nprint('answer is', answer * 2)\nassert profile == 'mini'")
    make_notebook(nbs / "01_second.ipynb", params='scale: float = 1.0  # a scale',
                  body="print('scale', scale)")
    (params / "base.yaml").write_text("answer: 1  # a number\nscale: 1.0  # a scale\n")
    (params / "mini.yaml").write_text("dataset_source: external\nanswer: 21\nscale: 0.5\n")
    return {"notebooks_dir": nbs, "params_dir": params, "reports_root": reports}


def run(project, profile="mini", notebooks=None, **options):
    return runner.run(profile, notebooks, ensure_data=False, progress=False, **project, **options)


def printed(executed: nbformat.NotebookNode) -> str:
    return "".join(o.get("text", "") for c in executed.cells if c.cell_type == "code"
                   for o in c.get("outputs", []))


def assert_consistent(out: Path) -> dict:
    """The manifest, the results page and every notebook's three reports describe the same runs:
    each entry's executed notebook carries the entry's run id, both HTML reports show that
    execution's token, the page was written with this manifest; no working folder is left."""
    manifest = json.loads((out / "manifest.json").read_text())
    index = (out / "index.html").read_text()
    assert manifest["updated_at"] in index
    for name, entry in manifest["notebooks"].items():
        executed = nbformat.read(out / entry["executed"], as_version=4)
        assert executed.metadata["dreyeve"]["run_id"] == entry["run_id"], name
        tokens = re.findall(r"token ([0-9a-f]{32})", printed(executed))
        assert len(tokens) == 1, name
        for key in ("html", "html_full"):
            assert tokens[0] in (out / entry[key]).read_text(), (name, key)
        assert f"{name}.html" in index
    assert not list(out.glob(f"{runner.WORK_DIR_PREFIX}*"))
    return manifest


def snapshot(out: Path) -> dict[str, bytes]:
    """Every file of a reports folder (the lock file aside) and its bytes."""
    return {p.relative_to(out).as_posix(): p.read_bytes() for p in sorted(out.rglob("*"))
            if p.is_file() and p.name != runner.LOCK_FILE}


#: A runner in its own process: ``python -c RUN_SCRIPT <project folder> [notebook ...]``; exit
#: status 3 and the message on stderr for a RunnerError.
RUN_SCRIPT = textwrap.dedent("""
    import sys
    from pathlib import Path
    from dreyeve.study import runner
    root = Path(sys.argv[1])
    try:
        runner.run("mini", sys.argv[2:] or None, notebooks_dir=root / "notebooks",
                   params_dir=root / "params", reports_root=root / "reports",
                   ensure_data=False, progress=False)
    except runner.RunnerError as exc:
        print(exc, file=sys.stderr)
        raise SystemExit(3)
""")


def runner_process(project, *notebooks, prelude: str = "") -> subprocess.Popen:
    root = project["notebooks_dir"].parent
    return subprocess.Popen([sys.executable, "-c", prelude + RUN_SCRIPT, str(root), *notebooks],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_runs_every_notebook_and_writes_reports(project):
    manifest = run(project)
    out = project["reports_root"] / "mini"
    assert set(manifest["notebooks"]) == {"00_first", "01_second"}
    first = manifest["notebooks"]["00_first"]
    assert first["status"] == "ok"
    assert first["parameters"] == {"profile": "mini", "answer": 21}  # only declared keys
    assert manifest["notebooks"]["01_second"]["parameters"] == {"scale": 0.5}
    for name in ("00_first.ipynb", "00_first.html", "00_first.full.html", "index.html",
                 "manifest.json"):
        assert (out / name).is_file(), name
    executed = nbformat.read(out / "00_first.ipynb", as_version=4)
    assert "answer is 42" in printed(executed)
    full = (out / "00_first.full.html").read_text()
    reader = (out / "00_first.html").read_text()
    assert "CODE_MARKER" in full and "CODE_MARKER" not in reader  # reader's version hides code
    assert "answer is 42" in reader
    on_disk = json.loads((out / "manifest.json").read_text())
    assert {"git_commit", "packages", "dataset", "notebooks"} <= set(on_disk)
    assert on_disk["packages"]["papermill"]
    index = (out / "index.html").read_text()
    assert "00_first.html" in index and "01_second.html" in index and ">ok<" in index
    assert not (out / ".running").exists()
    assert_consistent(out)


@pytest.mark.slow
def test_single_notebook_by_name_or_number(project):
    manifest = run(project, notebooks=["01"])
    assert list(manifest["notebooks"]) == ["01_second"]
    manifest = run(project, notebooks=["00_first.ipynb"])
    assert set(manifest["notebooks"]) == {"00_first", "01_second"}  # earlier entry kept
    with pytest.raises(runner.RunnerError, match="no single notebook matches 'nope'"):
        run(project, notebooks=["nope"])


@pytest.mark.slow
def test_override_the_notebook_does_not_declare_is_rejected(project):
    override = project["params_dir"] / "mini" / "01_second.yaml"
    override.parent.mkdir()
    override.write_text("answer: 3\n")
    with pytest.raises(runner.RunnerError) as info:
        run(project)
    assert str(override) in str(info.value) and "answer" in str(info.value)
    assert not (project["reports_root"] / "mini").exists()  # rejected before running anything
    override.write_text("scale: 2.5\n")
    manifest = run(project)
    assert manifest["notebooks"]["01_second"]["parameters"] == {"scale": 2.5}


def test_profile_key_no_notebook_declares_is_rejected_naming_file_and_line(project):
    base = project["params_dir"] / "base.yaml"
    base.write_text("answer: 1\nscale: 1.0\nanwser: 2\n")
    (project["params_dir"] / "mini.yaml").write_text("answer: 1\nanwser: 3\n")
    with pytest.raises(runner.RunnerError) as info:
        run(project)
    assert str(info.value).endswith(f"{base}, line 3 and {project['params_dir'] / 'mini.yaml'}"
                                    f", line 2: anwser")
    assert not (project["reports_root"] / "mini").exists()  # rejected before running anything


def test_a_delta_key_base_does_not_list_is_rejected_naming_file_and_line(project):
    delta = project["params_dir"] / "mini.yaml"
    delta.write_text("dataset_source: external\nanswer: 2\n# typo below\nanwser: 3\n")
    with pytest.raises(ValueError, match=rf"^{re.escape(str(delta))}, line 4: parameter 'anwser'"):
        run(project)


def test_nested_profile_is_rejected(project):
    (project["params_dir"] / "mini.yaml").write_text("answer: 1\nnested:\n  a: 1\n")
    with pytest.raises(ValueError, match="nested"):
        run(project)


@pytest.mark.parametrize("cells", [0, 2])
def test_notebook_without_exactly_one_parameters_cell_is_rejected(project, cells):
    bad = project["notebooks_dir"] / "02_bad.ipynb"
    if cells == 0:
        make_notebook(bad, params=None, body="print(1)")
    else:
        make_notebook(bad, params="x: int = 1  # x", body="print(1)", params_cells=2)
    with pytest.raises(runner.RunnerError) as info:
        run(project)
    assert str(bad) in str(info.value) and "tagged 'parameters'" in str(info.value)
    assert not (project["reports_root"] / "mini").exists()


@pytest.mark.slow
def test_failing_notebook_stops_the_run_and_is_reported(project):
    run(project)  # a first, good run: its reports must survive the failure below
    out = project["reports_root"] / "mini"
    make_notebook(project["notebooks_dir"] / "01_second.ipynb",
                  params="scale: float = 1.0  # a scale",
                  body="raise RuntimeError('boom at scale %s' % scale)")
    make_notebook(project["notebooks_dir"] / "02_third.ipynb", params="answer: int = 0  # n",
                  body="print('should not run')")
    with pytest.raises(runner.NotebookFailed) as info:
        run(project)
    executed = out / "01_second.ipynb"
    assert str(executed) in str(info.value)
    assert "boom at scale 0.5" in str(info.value)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["notebooks"]["00_first"]["status"] == "ok"
    assert manifest["notebooks"]["01_second"]["status"] == "failed"
    assert "02_third" not in manifest["notebooks"]  # the run stopped
    assert "boom at scale 0.5" in executed.read_text()  # traceback kept in the notebook
    assert "answer is 42" in (out / "00_first.html").read_text()  # other reports intact
    assert ">failed<" in (out / "index.html").read_text()


def test_cli_reports_failure_with_exit_code(project, monkeypatch, capsys):
    monkeypatch.setattr(runner.paths, "NOTEBOOKS_DIR", project["notebooks_dir"])
    assert runner.main(["--profile", "does-not-exist", "--list"]) == 1
    assert "no such profile" in capsys.readouterr().err


@pytest.mark.slow
def test_profile_can_skip_notebooks(project):
    (project["params_dir"] / "mini.yaml").write_text(
        "dataset_source: external\nanswer: 21\nscale: 0.5\nskip_notebooks: [01_second]\n")
    assert list(run(project)["notebooks"]) == ["00_first"]
    assert "01_second" in run(project, notebooks=["01"])["notebooks"]  # by name: runs


# --------------------------------------------------------------------------------------------
# one runner per profile

#: Holds a profile's lock in its own process: prints ``locked``, then holds it until its stdin
#: is closed, or, with ``die``, is killed while holding it (leaving a working folder behind).
HOLD_SCRIPT = textwrap.dedent("""
    import os, signal, sys
    from pathlib import Path
    from dreyeve.study import runner
    out = Path(sys.argv[1])
    with runner.profile_lock(out):
        print("locked", flush=True)
        if sys.argv[2:] == ["die"]:
            (out / (runner.WORK_DIR_PREFIX + "of-a-killed-runner")).mkdir()
            os.kill(os.getpid(), signal.SIGKILL)
        sys.stdin.read()
""")


@pytest.mark.slow
def test_two_runners_started_together_both_keep_their_results(project):
    """Two processes on one profile, each running another notebook: neither loses its report
    or its manifest entry (the second waits for the first)."""
    out = project["reports_root"] / "mini"
    first, second = runner_process(project, "00"), runner_process(project, "01")
    for proc in (first, second):
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
    manifest = assert_consistent(out)
    entries = manifest["notebooks"]
    assert {name: e["status"] for name, e in entries.items()} == {"00_first": "ok",
                                                                 "01_second": "ok"}
    assert entries["00_first"]["run_id"] != entries["01_second"]["run_id"]
    assert "answer is 42" in (out / "00_first.html").read_text()


@pytest.mark.slow
def test_a_second_runner_names_the_holder_or_waits_for_it(project, capfd):
    out = project["reports_root"] / "mini"
    holder = subprocess.Popen([sys.executable, "-c", HOLD_SCRIPT, str(out)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        with pytest.raises(runner.RunnerError, match=rf"pid {holder.pid} "):
            run(project, notebooks=["01"], wait=False)
        assert not (out / "manifest.json").exists()  # nothing ran
        threading.Timer(1.0, holder.stdin.close).start()
        manifest = run(project, notebooks=["01"])  # waits until the holder lets go
        assert manifest["notebooks"]["01_second"]["status"] == "ok"
        assert f"waiting for the runner with pid {holder.pid} " in capfd.readouterr().err
    finally:
        holder.kill()
        holder.wait(timeout=30)
    assert_consistent(out)


@pytest.mark.slow
def test_the_lock_of_a_killed_runner_does_not_block(project):
    out = project["reports_root"] / "mini"
    killed = subprocess.run([sys.executable, "-c", HOLD_SCRIPT, str(out), "die"],
                            capture_output=True, text=True, timeout=60)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert json.loads((out / runner.LOCK_FILE).read_text())["pid"] != os.getpid()
    manifest = run(project, notebooks=["01"], wait=False)  # would raise if the lock still held
    assert manifest["notebooks"]["01_second"]["status"] == "ok"
    assert_consistent(out)  # the killed runner's working folder is gone too


# --------------------------------------------------------------------------------------------
# unwritable reports folders (tests run as root, for whom a chmod-read-only folder is writable:
# the failures are made another way)


def test_a_reports_folder_that_cannot_be_made_is_named_before_anything_runs(project, tmp_path):
    """Here the reports root is a regular file, so the profile's folder cannot exist."""
    blocker = tmp_path / "reports-is-a-file"
    blocker.write_text("not a folder\n")
    with pytest.raises(runner.RunnerError) as info:
        run({**project, "reports_root": blocker})
    message = str(info.value)
    assert message.startswith(f"{blocker / 'mini'}: the reports folder cannot be written")
    assert "\n" not in message


@pytest.mark.slow
def test_a_full_reports_folder_leaves_the_previous_reports_as_they_were(project, tmp_path):
    """A second run whose process may write no file above 64 kB (``RLIMIT_FSIZE``, which binds
    root too): its executed notebook is written, its HTML is not. The run ends in a RunnerError
    naming the folder and the first run's reports, manifest and page are left untouched."""
    run(project, notebooks=["01"])
    out = project["reports_root"] / "mini"
    before = snapshot(out)
    make_notebook(project["notebooks_dir"] / "01_second.ipynb",
                  params="scale: float = 1.0  # a scale", body="print('a new result')")
    prelude = textwrap.dedent("""
        import resource, signal
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG)
        resource.setrlimit(resource.RLIMIT_FSIZE, (64_000, 64_000))
    """)
    proc = runner_process(project, "01", prelude=prelude)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 3, err
    message = err.strip().splitlines()[-1]  # the kernel may warn on stderr before
    assert message.startswith(f"{out}: the reports folder cannot be written: File too large")
    assert snapshot(out) == before
    assert_consistent(out)


@pytest.mark.slow
def test_a_failure_while_replacing_restores_the_previous_set(project, monkeypatch):
    """The index cannot be written (a full disk, simulated by the write raising ENOSPC) after
    the notebook's new reports were moved in: they are moved out again."""
    run(project, notebooks=["01"])
    out = project["reports_root"] / "mini"
    before = snapshot(out)
    make_notebook(project["notebooks_dir"] / "01_second.ipynb",
                  params="scale: float = 1.0  # a scale", body="print('a new result')")
    real_write = runner.atomic_write_text

    def write(path, text):
        if Path(path).name == "index.html":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real_write(path, text)

    monkeypatch.setattr(runner, "atomic_write_text", write)
    with pytest.raises(runner.RunnerError, match="no report was replaced") as info:
        run(project, notebooks=["01"])
    assert str(out) in str(info.value)
    assert snapshot(out) == before
    assert_consistent(out)


# --------------------------------------------------------------------------------------------
# files that are not notebooks


@pytest.mark.parametrize("text, problem", [
    ("{ not json", "line 1, column 3: not valid JSON"),
    ('{"cells": 3}', "not a valid Jupyter notebook"),
    ("[1, 2]", "not a valid Jupyter notebook"),
])
def test_a_file_that_is_not_a_notebook_is_named_in_one_line(project, text, problem):
    bad = project["notebooks_dir"] / "02_broken.ipynb"
    bad.write_text(text)
    with pytest.raises(runner.RunnerError) as info:
        run(project, notebooks=["00"])  # a broken notebook not selected is still reported
    message = str(info.value)
    assert message.startswith(f"{bad}: ") and problem in message and "\n" not in message
    assert not (project["reports_root"] / "mini").exists()


def test_cli_names_a_broken_notebook_in_one_line(project, monkeypatch, capsys):
    bad = project["notebooks_dir"] / "02_broken.ipynb"
    bad.write_text('{"cells": [')
    for name, key in (("NOTEBOOKS_DIR", "notebooks_dir"), ("PARAMS_DIR", "params_dir"),
                      ("REPORTS_DIR", "reports_root")):
        monkeypatch.setattr(runner.paths, name, project[key])
    assert runner.main(["--profile", "mini", "--list"]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"error: {bad}: line 1, column 12") and err.count("\n") == 1


# --------------------------------------------------------------------------------------------
# what the terminal shows


@pytest.mark.slow
def test_the_terminal_shows_progress_and_one_result_line_per_notebook(project, capfd):
    """Nothing but a start line and a result line (status, duration, report) per notebook: no
    kernel warning on stderr (the kernels talk over IPC, not TCP)."""
    runner.run("mini", None, ensure_data=False, progress=True, **project)
    out, err = capfd.readouterr()
    assert err == ""
    lines = out.splitlines()
    assert len(lines) == 4, out
    assert lines[0] == "[mini 1/2] 00_first ..."
    assert re.fullmatch(r"\[mini 1/2\] 00_first: ok in \d+\.\d s, report \S*00_first\.html",
                        lines[1]), lines[1]
    assert lines[2] == "[mini 2/2] 01_second ..."


def test_kernels_are_not_interrupted_on_the_way_to_a_clean_shutdown():
    import asyncio

    manager = runner._kernel_manager_class()()
    assert manager.transport == "ipc"
    with pytest.raises(RuntimeError, match="No kernel is running"):
        asyncio.run(manager.interrupt_kernel())  # an interrupt asked for still goes through
    manager.shutting_down = True
    asyncio.run(manager._async_interrupt_kernel())  # the one before a shutdown does not


@pytest.mark.slow
def test_a_live_terminal_shows_cells_the_stage_bar_and_the_last_run(project, capfd):
    """In a terminal: the cell of how many, the time beside the last run's, the tqdm bar of the
    stage the kernel is in (even one the report does not show), then the block cleared and one
    result line; stderr stays empty."""
    make_notebook(project["notebooks_dir"] / "01_second.ipynb",
                  params='scale: float = 1.0  # a scale',
                  body="import time\nfrom dreyeve.study.progress import progress_bar\n"
                       "for _ in progress_bar(range(4), desc='slow stage', enabled=False):\n"
                       "    time.sleep(0.7)")
    runner.run("mini", ["01"], ensure_data=False, progress=True, live=True, **project)
    first, err = capfd.readouterr()
    assert err == ""
    runner.run("mini", ["01"], ensure_data=False, progress=True, live=True, **project)
    second, err = capfd.readouterr()
    assert err == ""
    screens = [part.replace("\x1b[K", "").replace("\x1b[1A", "").replace("\x1b[J", "")
               for part in second.split("\r")]
    assert any(re.match(r"\[mini 1/1\] 01_second: cell 3/4, \d+\.\d s \(last run \d+\.\d s\)",
                        screen) for screen in screens), screens
    assert re.search(r"\n  slow stage: +\d+%\|.*\| [1-3]/4 \[", second), second
    assert "(no earlier run to compare)" in first
    last = screens[-1]  # the block cleared, then the result line alone
    assert re.fullmatch(r"\[mini 1/1\] 01_second: ok in \d+\.\d s, report \S*01_second\.html\n",
                        last), last
    executed = nbformat.read(project["reports_root"] / "mini" / "01_second.ipynb", as_version=4)
    assert "slow stage" not in printed(executed)  # the report shows no disabled bar


def test_the_live_block_reads_the_last_run_and_the_recorded_bar(tmp_path, monkeypatch):
    """The status line and the stage bar as drawn, without a kernel: the last ok duration
    from a manifest, the bar a process recorded through dreyeve.study.progress."""
    import io

    from dreyeve.study import progress, runner_terminal

    manifest = {"notebooks": {"00_a": {"status": "ok", "duration_s": 75.0},
                              "01_b": {"status": "failed", "duration_s": 3.0}}}
    assert runner_terminal.last_durations(manifest) == {"00_a": 75.0}
    monkeypatch.setenv(progress.MIRROR_ENV_VAR, str(tmp_path))
    monkeypatch.setattr(progress, "MIRROR_INTERVAL_S", 0.0)  # record every display
    bar = progress.progress_bar(total=8, desc="registering", enabled=False, mininterval=0)
    bar.update(3)
    bar.refresh()
    stream = io.StringIO()
    status = runner_terminal.NotebookStatus("[ci 1/2] 00_a", estimate_s=75.0, live=True,
                                            mirror_dir=tmp_path, stream=stream)
    status.cell(4, 10)
    first, second = status.lines()
    assert re.fullmatch(r"\[ci 1/2\] 00_a: cell 4/10, \d+\.\d s \(last run 1 min 15 s\)", first)
    assert re.match(r"  registering: +38%\|.*\| 3/8 \[", second), second
    bar.close()
    assert status.lines() == [status.lines()[0]]  # a closed bar is no longer drawn
    status.finish("[ci 1/2] 00_a: ok in 1 min 14 s")
    assert stream.getvalue().endswith("[ci 1/2] 00_a: ok in 1 min 14 s\n")
