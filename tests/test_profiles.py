"""Profiles: flat files, dataset provisioning, stale generated datasets remade."""

from __future__ import annotations

import json

import pytest

from dreyeve import data, paths
from dreyeve.study import profiles


def synthetic_params(root, seed=0):
    return {"profile": "t", "dataset_source": "synthetic", "dataset_root": str(root),
            "seed": seed, "synthetic_runs": [2], "synthetic_frames_per_run": 12,
            "synthetic_scale": 0.1, "synthetic_workers": 1}


def test_stale_generated_dataset_is_made_again(tmp_path, monkeypatch):
    monkeypatch.setattr(paths, "DATA_DIR", tmp_path / "data")
    root = tmp_path / "data" / "synthetic" / "t"
    profiles.ensure_dataset(synthetic_params(root, seed=0), progress=False)
    assert data.open_dataset(root).run(2).n_frames == 12
    profiles.ensure_dataset(synthetic_params(root, seed=1), progress=False)
    generation = json.loads((root / "_truth" / "generation.json").read_text())
    assert generation["seed"] == 1


def test_a_users_dataset_outside_data_is_never_deleted(tmp_path, monkeypatch):
    monkeypatch.setattr(paths, "DATA_DIR", tmp_path / "data")
    root = tmp_path / "elsewhere"
    profiles.ensure_dataset(synthetic_params(root, seed=0), progress=False)
    with pytest.raises(ValueError, match="seed"):
        profiles.ensure_dataset(synthetic_params(root, seed=1), progress=False)
    assert (root / "02").is_dir()


def test_external_dataset_missing_says_how_to_point_at_it(tmp_path, monkeypatch):
    monkeypatch.delenv(data.ROOT_ENV_VAR, raising=False)
    params = {"profile": "paper", "dataset_source": "external", "dataset_root": ""}
    with pytest.raises(profiles.ProfileError, match="DREYEVE_ROOT"):
        profiles.ensure_dataset(params)
    params["dataset_root"] = str(tmp_path / "nope")
    with pytest.raises(profiles.ProfileError, match="nope"):
        profiles.ensure_dataset(params)


def test_run_lists():
    assert data.parse_runs("all") == list(range(1, 75))
    assert data.parse_runs("1-3,38") == [1, 2, 3, 38]
    assert data.parse_runs([5, 6]) == [5, 6]


def test_a_key_set_twice_is_an_error_naming_file_key_and_lines(tmp_path):
    path = tmp_path / "twice.yaml"
    path.write_text("seed: 0\nanalysis_height: 135\n# comment\nseed: 1\n")
    with pytest.raises(profiles.ProfileError) as info:
        profiles.load_profile("twice", params_dir=tmp_path)
    message = str(info.value)
    assert str(path) in message and "'seed'" in message
    assert "line 4" in message and "first on line 1" in message
    overrides = tmp_path / "twice"
    overrides.mkdir()
    path.write_text("seed: 0\n")
    (overrides / "00_nb.yaml").write_text("step: 2\nstep: 2\n")  # even with the same value
    with pytest.raises(profiles.ProfileError, match=r"00_nb\.yaml, line 2: parameter 'step'"):
        profiles.load_overrides("twice", "00_nb", params_dir=tmp_path)


def test_profiles_without_repeated_keys_still_load(tmp_path):
    (tmp_path / "fine.yaml").write_text("base: &b {}\nseed: 3\nruns: [1, 2]\n"
                                        "dataset_source: fixture\n")
    with pytest.raises(profiles.ProfileError, match="nested mapping"):
        profiles.load_profile("fine", params_dir=tmp_path)
    (tmp_path / "fine.yaml").write_text("seed: 3\nruns: [1, 2]\nname: 'x'\n")
    assert profiles.load_profile("fine", params_dir=tmp_path) == {
        "seed": 3, "runs": [1, 2], "name": "x", "profile": "fine"}
    for name in profiles.available_profiles():  # the project's own profiles
        assert profiles.load_profile(name)["profile"] == name


def test_a_derived_world_holds_exactly_the_profile_runs(tmp_path, monkeypatch):
    """Runs dropped from a profile are removed from its generated world under data/ (and the
    root files rebuilt without them)."""
    monkeypatch.setattr(paths, "DATA_DIR", tmp_path / "data")
    root = tmp_path / "data" / "synthetic" / "p"
    params = {**synthetic_params(root), "synthetic_runs": [2, 13]}
    profiles.ensure_dataset(params, progress=False)
    assert data.open_dataset(root).runs == [2, 13]
    profiles.ensure_dataset({**params, "synthetic_runs": [2]}, progress=False)
    ds = data.open_dataset(root)
    assert ds.runs == [2] and not (root / "_truth" / "13").exists()
    assert set(ds.subsequences()["run"]) <= {2}
