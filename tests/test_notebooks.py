"""The project's notebooks: committed clean, parameterised as the house style asks, and
executed end to end on the ci profile (through the runner, as `make reproduce PROFILE=ci`)."""

from __future__ import annotations

import ast
import html
import json
import re
import subprocess
import sys

import nbformat
import pytest
import yaml

from dreyeve import paths
from dreyeve.study import profiles, runner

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


def test_every_notebook_marks_result_cells():
    """Each notebook has cells whose output nbval compares on replay (its tables)."""
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        marked = [c for c in nb.cells if c.cell_type == "code"
                  and c.source.startswith("# NBVAL_CHECK_OUTPUT")]
        assert marked, f"{path.name}: mark its result cells with # NBVAL_CHECK_OUTPUT"


#: Calls whose results differ from run to run by design: a cell nbval compares must not use them.
WALL_CLOCK_CALLS = ("perf_counter", "time.time(", "monotonic(", "datetime.now", "process_time")


def test_result_cells_do_not_show_the_wall_clock():
    """A cell marked NBVAL_CHECK_OUTPUT prints nothing timed: its output must replay exactly."""
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        for index, cell in enumerate(nb.cells):
            if cell.cell_type == "code" and cell.source.startswith("# NBVAL_CHECK_OUTPUT"):
                used = [call for call in WALL_CLOCK_CALLS if call in cell.source]
                assert not used, f"{path.name} cell {index}: {used} in a checked cell"


#: Notebooks whose replay costs more than it checks: with the run's cache they reload their
#: trained models, so a replay would repeat their evaluations (about three minutes on ci) to
#: check what the models' own tests check (tests/test_models.py: a resumed and an uninterrupted
#: training reach the same weights, torch.equal).
REPLAY_SKIPPED = {"06_coarse_fine", "07_multibranch", "08_competitors_and_ablation",
                  "09_model_analysis", "10_perceptual_experiment"}


@pytest.mark.notebooks
def test_executed_notebooks_replay_under_nbval(ci_reports):
    """nbval re-executes each executed ci notebook on the run's own cache; cells marked
    NBVAL_CHECK_OUTPUT must give the same output again: the tables are a deterministic function
    of the cached stages (bootstraps, statistics and figures recomputed, the cache's entries
    served back). The stages' own recomputation is pinned where it is cheaper, without
    executing a notebook twice: the world (tests/test_synth_files.py, two generations
    identical), registration and clips (tests/test_parallel.py, cluster equal to serial),
    training (tests/test_models.py)."""
    out, _ = ci_reports
    executed = [str(out / f"{name}.ipynb") for name in IDS if name not in REPLAY_SKIPPED]
    result = subprocess.run(
        [sys.executable, "-m", "pytest", "--nbval-lax", "-q", "-p", "no:cacheprovider",
         "-p", "no:xdist", "--nbval-sanitize-with",
         str(paths.REPO_ROOT / "tests" / "nbval_sanitize.cfg"),
         "--rootdir", str(out), *executed],
        cwd=paths.NOTEBOOKS_DIR, capture_output=True, text=True, timeout=1200)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-2000:]
    assert " passed" in result.stdout, result.stdout[-3000:]


#: Tables the issues name, with the columns they must have (index column first).
NAMED_TABLES = {
    "tab_3_5_trajectory": ["landscape", "still", "straight", "curving", "thesis_still",
                           "thesis_straight", "thesis_curving"],
    "annotated_share": [],
    "registration_error": ["group", "median_px", "p95_px", "failed_share"],
    "pipeline_vs_oracle": ["split", "cc_mean", "kld_mean"],
    "drift_detection": ["precision", "recall", "detected_share", "annotated_share"],
    "tab_3_6_baselines": ["baseline", "cc", "cc_lo", "cc_hi", "kld", "kld_lo", "kld_hi", "ig",
                          "cc_drift", "cc_drift_lo", "kld_drift", "kld_drift_hi"],
    "tab_3_8_baselines": ["baseline", "cc", "kld", "ig", "cc_acting", "kld_acting",
                          "ig_acting", "ig_acting_lo", "ig_acting_hi", "cc_thesis",
                          "kld_acting_thesis"],
    "fig_3_6_vanishing_point": ["panel", "vp_x", "vp_y", "peak_x", "peak_y"],
    "fig_3_7_speed_spread": ["speed_range_kmh", "det_sigma"],
    "fig_3_9_semantic_classes": ["class", "kendall_tau", "trend", "thesis_trend"],
    "sec_3_1_3_statements": ["claim", "thesis", "ours", "holds"],
    "baseline_statements": ["claim", "thesis", "ours", "holds"],
    "tab_3_6_models": ["model", "cc", "cc_sd", "cc_lo", "cc_hi", "kld", "kld_sd", "kld_lo",
                       "kld_hi", "cc_drift", "kld_drift_sd", "cc_thesis", "kld_drift_thesis"],
    "tab_3_8_models": ["model", "cc", "kld", "ig", "cc_acting", "kld_acting", "ig_acting",
                       "ig_acting_lo", "kld_double_eps", "kld_double_eps_acting", "cc_thesis",
                       "ig_acting_thesis"],
    "learning_curves_sec_3_2": ["model", "step", "epoch", "loss", "lr", "val_loss"],
    "learning_curves_sec_3_3": ["model", "step", "epoch", "loss", "lr", "val_loss"],
    "fig_3_14_speed_ranges": ["speed_range_kmh", "frames", "det_sigma_prediction",
                              "precision_error_share", "recall_error_share"],
    "fig_3_22_speed_ranges": ["speed_range_kmh", "frames", "det_sigma_prediction",
                              "precision_error_share", "recall_error_share"],
    "sec_3_3_statements": ["claim", "thesis", "ours", "interval", "holds"],
    "model_efficiency": ["model", "preset", "params", "clips_per_s", "cc", "kld"],
    "fig_3_26_confusion": ["truth", "human", "machine", "answers"],
    "fig_3_28_safety": ["subset", "source", "score", "count", "share", "answers"],
    "fig_3_29_composition": ["score", "TP", "TN", "FP", "FN", "n"],
    "kept_resolution_ratio": ["measure", "ours", "thesis"],
    "ordinal_regression": ["term", "estimate", "se", "low", "high", "p"],
    "effect_recovery": ["model", "term", "simulated", "estimate", "low", "high", "within"],
    "foveation_speed": ["build", "fps"],
    "perception_statements": ["claim", "thesis", "ours", "holds"],
    "tab_3_8": ["model", "kind", "thesis_row", "cc", "cc_lo", "cc_hi", "kld", "ig",
                "cc_acting", "kld_acting", "ig_acting", "ig_acting_hi", "cc_thesis",
                "ig_acting_thesis"],
    "rmdn_kld_to_mean": ["model", "kld_to_mean", "kld_to_ground_truth", "frames",
                         "closer_to_mean", "thesis_kld_to_mean"],
    "tab_3_9": ["branches", "cc", "cc_lo", "kld", "kld_hi", "ig", "cc_acting", "kld_acting",
                "ig_acting", "cc_thesis", "kld_acting_thesis"],
    "ablation_segmentation": ["segmentation", "branches", "cc", "kld", "ig", "cc_acting"],
    "ablation_segmentation_gains": ["segmentation", "metric", "S_alone", "gain_S_over_IF"],
    "competitors_and_ablation_statements": ["claim", "thesis", "ours", "holds"],
    "fig_3_21_kld_by_condition": ["model", "condition", "value", "mean", "std", "frames",
                                  "thesis_mean_baseline"],
    "fig_3_23_semantic_histograms": ["class", "ground_truth", "prediction", "true_gaze"],
    "fig_3_23_kendall": ["series", "kendall_tau", "p_value", "thesis"],
    "fig_3_24_actions": ["run", "frame", "action", "heading_change_deg", "speed_kmh"],
    "fig_3_24_action_svm": ["features_of", "clips", "actions", "accuracy", "chance",
                            "binomial_p", "thesis_accuracy"],
    "gap_to_ceiling": ["model", "kind", "cc", "cc_gap_share", "kld", "kld_gap_share"],
    "truth_driver_preferences": ["driver", "group", "ground_truth", "prediction", "true_gaze"],
    "truth_driver_summary": ["group", "drivers", "tau_prediction_vs_truth", "sign_agreement"],
    "model_analysis_statements": ["claim", "thesis", "ours", "holds"],
    "vehicle_world_statistics": ["family", "models", "models_train", "models_val", "models_test",
                                 "triangles_min", "pose_images", "turntable_images",
                                 "pose_keypoints_visible"],
    "vehicle_world_checks": ["check", "ours", "bound", "holds"],
    "tab_4_1_sva_statistics": ["statistic", "ours", "thesis"],
    "tab_4_3_pose": ["model", "examples", "accuracy", "miou", "miou_lo", "miou_hi", "miou_thesis",
                     "mve_deg", "mve_deg_thesis", "acc_pi6", "acc_pi6_thesis"],
    "tab_4_4_pose_resolution": ["resolution", "examples", "d_iou", "d_iou_lo", "d_iou_hi",
                                "d_v_deg", "d_t", "d_iou_thesis"],
    "fig_4_19_renderer_fidelity": ["resolution", "iou_widest", "iou_all", "s_forward",
                                   "s_backward", "s_pyvista"],
    "pose_statements": ["claim", "thesis", "ours", "holds"],
    "tab_4_1_birdseye_pairs": ["statistic", "ours", "thesis"],
    "birdseye_filter_quality": ["rule", "rejected", "bad", "true_rejections", "precision",
                                "recall", "bad_share_kept"],
    "tab_4_2_birdseye": ["model", "pairs", "ordered", "iou", "iou_lo", "iou_hi", "iou_thesis",
                         "cd_px", "cd_px_thesis", "he", "he_thesis", "we", "we_thesis", "are",
                         "are_thesis"],
    "fig_4_11_iou_by_distance": ["model", "bin_lo", "bin_hi", "pairs", "iou", "iou_lo", "iou_hi"],
    "birdseye_statements": ["claim", "thesis", "ours", "holds"],
    "birdseye_error_by_family": ["model", "family", "pairs", "iou", "cd_px"],
    "birdseye_error_by_orientation": ["model", "orientation", "pairs", "iou", "cd_px"],
    "reid_tracking_quality": ["sequence", "detections", "fn", "fp", "id_switches", "mota",
                              "idf1", "kept_tracklets"],
    "reid_label_errors": ["negatives", "triplets", "wrong_positive", "wrong_negative",
                          "wrong_any", "pure_tracklets"],
    "reid_retrieval": ["method", "queries", "map", "map_lo", "map_hi", "rank1", "rank5",
                       "rank10"],
    "reid_median_vs_mean": ["representation", "queries", "map", "rank1"],
    "reid_matching": ["theta", "chosen", "groups", "right_groups", "tdr"],
    "reid_statements": ["claim", "thesis", "ours", "holds"],
}


#: Columns that must hold a value in every row on ci (others may be empty by definition: an
#: absent class has no trend, an empty drift subset no mean, nothing detected no precision).
REQUIRED_VALUES = {
    "tab_3_5_trajectory": ["still", "straight", "curving", "thesis_straight"],
    "registration_error": ["median_px", "p95_px", "failed_share"],
    "pipeline_vs_oracle": ["cc_mean", "kld_mean"],
    "drift_detection": ["recall", "detected_share", "annotated_share"],
    "tab_3_6_baselines": ["cc", "cc_lo", "cc_hi", "kld", "kld_lo", "kld_hi", "ig"],
    "tab_3_8_baselines": ["cc", "kld", "ig", "cc_acting", "kld_acting", "ig_acting",
                          "ig_acting_lo", "ig_acting_hi"],
    "fig_3_6_vanishing_point": ["vp_x", "vp_y", "peak_x", "peak_y"],
    "fig_3_9_semantic_classes": ["trend"],
    "sec_3_1_3_statements": ["claim", "thesis", "ours", "holds"],
    "baseline_statements": ["claim", "thesis", "ours", "holds"],
    "tab_3_6_models": ["cc", "cc_sd", "kld", "kld_sd", "cc_lo", "kld_hi"],
    "tab_3_8_models": ["cc", "kld", "ig", "cc_acting", "kld_acting", "ig_acting",
                       "kld_double_eps", "ig_acting_lo", "ig_acting_hi"],
    "learning_curves_sec_3_2": ["model", "step", "loss", "lr"],
    "learning_curves_sec_3_3": ["model", "step", "loss", "lr"],
    "sec_3_3_statements": ["claim", "ours", "holds"],
    "model_efficiency": ["params", "clips_per_s", "cc", "kld"],
    "fig_3_26_confusion": ["human", "machine"],
    "fig_3_29_composition": ["n"],
    "kept_resolution_ratio": ["ours"],
    "ordinal_regression": ["estimate", "se"],
    "effect_recovery": ["estimate", "within"],
    "foveation_speed": ["fps"],
    "tab_3_8": ["cc", "cc_lo", "cc_hi", "kld", "ig", "cc_acting", "kld_acting", "ig_acting"],
    "rmdn_kld_to_mean": ["kld_to_mean", "kld_to_ground_truth", "frames"],
    "tab_3_9": ["cc", "cc_lo", "kld", "kld_hi", "ig", "cc_acting", "kld_acting", "ig_acting",
                "cc_thesis"],
    "ablation_segmentation": ["cc", "kld", "ig"],
    "competitors_and_ablation_statements": ["claim", "ours", "holds"],
    "fig_3_21_kld_by_condition": ["mean", "frames"],
    "fig_3_23_semantic_histograms": ["ground_truth", "prediction"],
    "fig_3_23_kendall": ["kendall_tau"],
    "fig_3_24_actions": ["action", "speed_kmh"],
    "fig_3_24_action_svm": ["clips", "accuracy", "chance"],
    "gap_to_ceiling": ["cc", "kld"],
    "truth_driver_preferences": ["ground_truth", "prediction", "true_gaze"],
    "model_analysis_statements": ["claim", "ours", "holds"],
    "vehicle_world_statistics": ["models", "triangles_min", "pose_images", "turntable_images"],
    "vehicle_world_checks": ["ours", "holds"],
    "tab_4_1_sva_statistics": ["ours"],
    "tab_4_3_pose": ["examples", "accuracy", "miou", "miou_lo", "miou_hi", "mve_deg", "acc_pi6"],
    "tab_4_4_pose_resolution": ["examples", "d_iou", "d_v_deg", "d_t"],
    "fig_4_19_renderer_fidelity": ["iou_widest", "iou_all", "s_forward", "s_pyvista"],
    "pose_statements": ["claim", "thesis", "ours", "holds"],
    "tab_4_1_birdseye_pairs": ["ours"],
    "birdseye_filter_quality": ["rejected", "bad", "true_rejections"],
    "tab_4_2_birdseye": ["pairs", "iou", "iou_lo", "iou_hi", "iou_thesis", "cd_px", "he", "we",
                         "are"],
    "fig_4_11_iou_by_distance": ["pairs"],
    "birdseye_statements": ["claim", "thesis", "ours", "holds"],
    "birdseye_error_by_family": ["pairs", "iou", "cd_px"],
    "reid_tracking_quality": ["detections", "mota", "idf1", "id_switches"],
    "reid_label_errors": ["triplets", "wrong_positive", "wrong_negative"],
    "reid_retrieval": ["queries", "map", "map_lo", "map_hi", "rank1", "rank5", "rank10"],
    "reid_matching": ["theta", "groups", "tdr"],
    "reid_statements": ["claim", "ours", "holds"],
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
    values = table[REQUIRED_VALUES.get(name, [])]
    if name == "fig_3_7_speed_spread":  # a speed range without frames has no spread
        values = table.loc[table["frames"] > 0, ["det_sigma"]]
    if name in ("fig_3_14_speed_ranges", "fig_3_22_speed_ranges"):
        values = table.loc[table["frames"] > 0, NAMED_TABLES[name][2:]]
    assert values.notna().all().all(), f"{name}: empty values in {list(values.columns)}"


@pytest.mark.notebooks
@pytest.mark.parametrize("name", ["tab_3_6_baselines", "tab_3_8_baselines"])
def test_baseline_tables_hold_real_values(ci_reports, name):
    """Every figure of the baseline rows is a number inside its own interval, in the metric's
    range: ci's test runs contain acting frames, so the acting columns are real too."""
    import pandas as pd

    out, _ = ci_reports
    table = pd.read_csv(out / "tables" / f"{name}.csv", index_col=0)
    values = [c for c in table.columns if not c.endswith(("_lo", "_hi", "_thesis"))]
    if name == "tab_3_6_baselines":  # the drift subset may be empty on a tiny world
        values = [c for c in values if not c.endswith("_drift") or table[c].notna().any()]
    for column in values:
        v, lo, hi = table[column], table[f"{column}_lo"], table[f"{column}_hi"]
        assert v.notna().all() and lo.notna().all() and hi.notna().all(), column
        assert ((lo <= v + 1e-9) & (v <= hi + 1e-9)).all(), column
        metric = column.split("_")[0]
        bounds = {"cc": (-1, 1), "kld": (-1, 20), "ig": (-20, 20)}[metric]
        assert v.between(*bounds).all(), column
    assert table.loc["mean_train_gt", "ig"] == pytest.approx(0.0, abs=1e-6)  # IG(B, B) = 0


@pytest.mark.notebooks
def test_model_tables_hold_trained_models(ci_reports):
    """The models' rows are real evaluations: numbers in the metric's range, inside their
    intervals, the thesis's values beside them, and the paper preset's sizes printed."""
    import pandas as pd

    out, _ = ci_reports
    tab_3_8 = pd.read_csv(out / "tables" / "tab_3_8_models.csv", index_col=0)
    assert {"gaussian", "mean_train_gt", "palazzi_2017", "multi_branch"} <= set(tab_3_8.index)
    assert tab_3_8.loc["multi_branch", "cc_thesis"] == pytest.approx(0.56)
    for column in ("cc", "kld", "ig", "cc_acting", "kld_acting", "ig_acting"):
        v, lo, hi = tab_3_8[column], tab_3_8[f"{column}_lo"], tab_3_8[f"{column}_hi"]
        assert ((lo <= v + 1e-9) & (v <= hi + 1e-9)).all(), column
    assert tab_3_8["cc"].between(-1, 1).all() and (tab_3_8["kld"] > -1).all()
    tab_3_6 = pd.read_csv(out / "tables" / "tab_3_6_models.csv", index_col=0)
    assert {"coarse", "coarse_fine"} <= set(tab_3_6.index)
    assert (tab_3_6.loc[["coarse", "coarse_fine"], "cc_sd"] > 0).all()
    curves = pd.read_csv(out / "tables" / "learning_curves_sec_3_3.csv")
    assert {"branch_rgb", "branch_flow", "branch_seg", "multibranch"} <= set(curves["model"])
    assert curves["val_loss"].notna().any()  # validation at epoch ends
    efficiency = pd.read_csv(out / "tables" / "model_efficiency.csv", index_col=0)
    assert efficiency.loc["multi_branch_fast", "preset"] == "fast"  # same layers, half the frames
    assert efficiency.loc["multi_branch_fast", "params"] <= efficiency.loc["multi_branch", "params"]
    executed = (out / "07_multibranch.ipynb").read_text()
    assert "40578441" in executed.replace(",", "")  # the paper preset's parameter count


@pytest.mark.notebooks
def test_registration_table_rows(ci_reports):
    import pandas as pd

    out, _ = ci_reports
    table = pd.read_csv(out / "tables" / "registration_error.csv", index_col=0)
    assert "overall" in table.index
    assert any(i.startswith("landscape=") for i in table.index)
    assert any(i.startswith("time_of_day=") for i in table.index)
    assert table.loc["overall", "median_px"] < 10  # a few roof pixels, not a broken pipeline


#: stderr a report may show: none. (Papermill's own kernel warnings go to the runner's log, not
#: into the notebook.)
EXPECTED_STDERR: tuple[str, ...] = ()


@pytest.mark.notebooks
@pytest.mark.parametrize("name", IDS)
def test_reports_carry_no_stray_warnings(ci_reports, name):
    """No executed notebook has stderr output or an error output that is not expected."""
    out, _ = ci_reports
    nb = nbformat.read(out / f"{name}.ipynb", as_version=4)
    stray = []
    for index, cell in enumerate(nb.cells):
        for output in cell.get("outputs", []):
            if output.get("output_type") == "error":
                stray.append((index, output.get("ename"), output.get("evalue")))
            elif output.get("name") == "stderr":
                text = output.get("text", "")
                if not any(pattern in text for pattern in EXPECTED_STDERR):
                    stray.append((index, "stderr", text[:300]))
    assert not stray, f"{name}: {stray}"


def _listed_products() -> dict[str, str]:
    """``reports/README.md``'s table: product file name -> notebook."""
    rows = {}
    for line in (paths.REPORTS_DIR / "README.md").read_text().splitlines():
        cells = [c.strip().strip("`") for c in line.strip().strip("|").split("|")]
        if len(cells) >= 3 and cells[0].endswith((".csv", ".png")):
            rows[cells[0]] = cells[1]
    return rows


@pytest.mark.notebooks
def test_every_product_is_listed_in_the_reports_readme(ci_reports):
    out, _ = ci_reports
    listed = _listed_products()
    made = {f"{p.parent.name}/{p.name}" for p in (out / "figures").glob("*.png")} | \
        {f"{p.parent.name}/{p.name}" for p in (out / "tables").glob("*.csv")}
    assert not sorted(made - set(listed)), "add to reports/README.md"
    stale = sorted(n for n in set(listed) - made if n != "tables/vanishing_point_validation.csv")
    assert not stale, "listed in reports/README.md but no longer made"
    for name, notebook in listed.items():
        assert notebook in IDS, (name, notebook)


@pytest.mark.notebooks
def test_output_names_follow_the_thesis(ci_reports):
    """``tab_3_N_*`` only for thesis tables (each with the thesis's values beside ours)."""
    import pandas as pd

    out, _ = ci_reports
    for path in (out / "tables").glob("tab_3_*.csv"):
        columns = pd.read_csv(path).columns
        assert any("thesis" in c for c in columns), f"{path.name}: no thesis column beside ours"
    assert not list((out / "figures").glob("tab_*"))


@pytest.mark.notebooks
def test_results_page(ci_reports):
    """index.html: thesis tables, merged claims, figure thumbnails linking into the reports,
    the synthetic caveat and the provenance."""
    from dreyeve.study import report, results

    out, manifest = ci_reports
    page = (out / "index.html").read_text()
    for table in (out / "tables").glob("tab_3_*.csv"):
        assert f"tables/{table.name}" in page
        assert results.thesis_item(table.stem) in page
    claims = results.claims_table(out / "tables", results.collect_products(out, manifest))
    assert len(claims) >= 8 and set(claims["notebook"]) >= {"03_metrics_and_baselines",
                                                             "04_attention_analysis"}
    for claim in claims["claim"]:
        assert html.escape(claim)[:40] in page
    for figure in (out / "figures").glob("*.png"):
        assert f'src="figures/{figure.name}"' in page
    anchors = re.findall(r'<a href="(\d\d_[a-z_]+\.html)#([^"]+)"><img', page)
    assert len(anchors) == len(list((out / "figures").glob("*.png")))
    for html_name, anchor in anchors:  # attribute values compared as a browser reads them
        ids = {html.unescape(i) for i in re.findall(r'id="([^"]+)"', (out / html_name).read_text())}
        assert html.unescape(anchor) in ids, (html_name, anchor)
    assert report.SYNTHETIC_DISCLAIMER in page and manifest["git_commit"] in page
