"""The papermill runner: parameter checks, reports, manifest, failure handling."""

from __future__ import annotations

import json
from pathlib import Path

import nbformat
import pytest

from dreyeve.study import runner


def make_notebook(path: Path, *, params: str | None, body: str, params_cells: int = 1) -> Path:
    cells = [nbformat.v4.new_markdown_cell(f"# {path.stem}")]
    for _ in range(params_cells):
        cell = nbformat.v4.new_code_cell(params or "")
        if params is not None:
            cell.metadata["tags"] = ["parameters"]
        cells.append(cell)
    cells.append(nbformat.v4.new_code_cell(body))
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
    (params / "mini.yaml").write_text("dataset_source: external\nanswer: 21\nscale: 0.5\n")
    return {"notebooks_dir": nbs, "params_dir": params, "reports_root": reports}


def run(project, profile="mini", notebooks=None):
    return runner.run(profile, notebooks, ensure_data=False, progress=False, **project)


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
    outputs = "".join(o.get("text", "") for c in executed.cells if c.cell_type == "code"
                      for o in c.get("outputs", []))
    assert "answer is 42" in outputs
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


def test_single_notebook_by_name_or_number(project):
    manifest = run(project, notebooks=["01"])
    assert list(manifest["notebooks"]) == ["01_second"]
    manifest = run(project, notebooks=["00_first.ipynb"])
    assert set(manifest["notebooks"]) == {"00_first", "01_second"}  # earlier entry kept
    with pytest.raises(runner.RunnerError, match="no single notebook matches 'nope'"):
        run(project, notebooks=["nope"])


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


def test_profile_key_no_notebook_declares_is_rejected(project):
    (project["params_dir"] / "mini.yaml").write_text("answer: 1\nanwser: 2\n")
    with pytest.raises(runner.RunnerError, match="anwser"):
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


def test_profile_can_skip_notebooks(project):
    (project["params_dir"] / "mini.yaml").write_text(
        "dataset_source: external\nanswer: 21\nscale: 0.5\nskip_notebooks: [01_second]\n")
    assert list(run(project)["notebooks"]) == ["00_first"]
    assert "01_second" in run(project, notebooks=["01"])["notebooks"]  # by name: runs
