"""The project's notebooks: committed clean, parameterised as the house style asks, and
executed end to end on the ci profile (through the runner, as `make reproduce PROFILE=ci`)."""

from __future__ import annotations

import ast
import json
import subprocess
import sys

import nbformat
import pytest
import yaml

from dreyeve import paths, profiles, runner

NOTEBOOKS = runner.discover_notebooks()
IDS = [p.stem for p in NOTEBOOKS]


def test_there_are_notebooks():
    assert NOTEBOOKS and NOTEBOOKS[0].stem == "00_dataset_overview"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_committed_without_outputs_with_one_parameters_cell(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert all(not c.get("outputs") and c.get("execution_count") is None for c in code), \
        f"{path} has outputs: strip them (executed copies belong in reports/)"
    assert len(runner.parameters_cells(path)) == 1
    assert nb.cells[0].cell_type == "markdown" and nb.cells[0].source.startswith("# ")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_parameters_cell_holds_typed_commented_literals(path):
    nb = nbformat.read(path, as_version=4)
    cell = nb.cells[runner.parameters_cells(path)[0]]
    for lineno, line in enumerate(cell.source.splitlines(), start=1):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        node = ast.parse(line).body[0]
        assert isinstance(node, ast.AnnAssign), f"{path} parameters line {lineno}: name: type = value"
        ast.literal_eval(node.value)  # literals only: derived values go in the next cell
        assert "  # " in line, f"{path} parameters line {lineno}: say what it means in a comment"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=IDS)
def test_notebook_defaults_are_the_default_profile(path):
    """Opened in JupyterLab without papermill, a notebook runs as the default profile does."""
    default = profiles.load_profile("default")
    declared = runner.declared_parameters(path)
    for name, info in declared.items():
        if name in default:
            assert ast.literal_eval(info["default"]) == default[name], (path.stem, name)


@pytest.mark.parametrize("profile", profiles.available_profiles())
def test_every_profile_plans_every_notebook(profile):
    plans = runner.plan_run(profile, NOTEBOOKS, all_notebooks=NOTEBOOKS)
    assert [p.name for p in plans] == IDS
    raw = yaml.safe_load((paths.PARAMS_DIR / f"{profile}.yaml").read_text())
    assert all(not isinstance(v, dict) for v in raw.values())


@pytest.fixture(scope="module")
def ci_reports():
    """`make reproduce PROFILE=ci`, through the same runner entry point."""
    manifest = runner.run("ci", progress=False)
    return paths.reports_dir("ci"), manifest


@pytest.mark.notebooks
def test_every_notebook_runs_on_the_ci_profile(ci_reports):
    out, manifest = ci_reports
    assert set(manifest["notebooks"]) >= set(IDS)
    for name in IDS:
        entry = manifest["notebooks"][name]
        assert entry["status"] == "ok", f"{name}: {entry.get('error')}"
        for key in ("executed", "html", "html_full"):
            assert (out / entry[key]).is_file()
    assert (out / "index.html").is_file()
    on_disk = json.loads((out / "manifest.json").read_text())
    assert on_disk["dataset"].get("sha256"), on_disk["dataset"]


@pytest.mark.notebooks
def test_overview_products(ci_reports):
    out, _ = ci_reports
    for name in ("tab_3_1_summary", "tab_3_3_3_4_design", "run_statistics",
                 "subsequence_summary"):
        assert (out / "tables" / f"{name}.csv").is_file(), name
    for name in ("fig_3_1_sample_frames", "run_statistics"):
        assert (out / "figures" / f"{name}.png").stat().st_size > 10_000, name


@pytest.mark.notebooks
def test_executed_notebooks_replay_under_nbval(ci_reports):
    """nbval re-executes each executed ci notebook; cells marked NBVAL_CHECK_OUTPUT must give
    the same output again (determinism of the tables)."""
    out, _ = ci_reports
    executed = [str(out / f"{name}.ipynb") for name in IDS]
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "--nbval-lax", "-q", "-p", "no:cacheprovider",
         "--rootdir", str(out), *executed],
        cwd=paths.NOTEBOOKS_DIR, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]


#: Tables the issues name, with the columns they must have (index column first).
NAMED_TABLES = {
    "tab_3_5_trajectory": ["landscape", "still", "straight", "curving"],
    "annotated_share": [],
    "registration_error": ["group", "median_px", "p95_px", "failed_share"],
    "pipeline_vs_oracle": ["split", "cc_mean", "kld_mean"],
    "drift_detection": ["precision", "recall", "detected_share", "annotated_share"],
    "tab_3_6_baselines": ["baseline", "cc", "cc_lo", "cc_hi", "kld", "kld_lo", "kld_hi", "ig",
                          "cc_drift", "cc_drift_lo", "kld_drift", "kld_drift_hi"],
    "tab_3_8_baselines": ["baseline", "cc", "kld", "ig", "cc_acting", "kld_acting",
                          "ig_acting", "ig_acting_lo", "ig_acting_hi"],
    "tab_3_5_trajectory_speed_course": [],
    "tab_3_7_speed_spread": [],
    "tab_3_9_semantic_classes": [],
    "sec_3_1_3_statements": ["statement", "thesis", "measured", "holds"],
}


@pytest.mark.notebooks
@pytest.mark.parametrize("name", sorted(NAMED_TABLES))
def test_named_tables_exist_with_their_columns(ci_reports, name):
    import pandas as pd

    out, _ = ci_reports
    table = pd.read_csv(out / "tables" / f"{name}.csv")
    assert len(table) > 0
    missing = [c for c in NAMED_TABLES[name] if c not in table.columns]
    assert not missing, f"{name}: missing columns {missing}"


@pytest.mark.notebooks
def test_registration_table_rows(ci_reports):
    import pandas as pd

    out, _ = ci_reports
    table = pd.read_csv(out / "tables" / "registration_error.csv", index_col=0)
    assert "overall" in table.index
    assert any(i.startswith("landscape=") for i in table.index)
    assert any(i.startswith("time_of_day=") for i in table.index)
    assert table.loc["overall", "median_px"] < 10  # a few roof pixels, not a broken pipeline
