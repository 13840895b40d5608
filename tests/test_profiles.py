"""Profiles: a commented base plus per-profile deltas, flat files, dataset provisioning, stale
generated datasets remade."""

from __future__ import annotations

import json
import re

import pytest
import yaml

from dreyeve import data, paths
from dreyeve.study import profiles, runner


def synthetic_params(root, seed=0):
    return {"profile": "t", "dataset_source": "synthetic", "dataset_root": str(root),
            "seed": seed, "synthetic_runs": [2], "synthetic_frames_per_run": 12,
            "synthetic_scale": 0.1, "synthetic_workers": 1}


@pytest.mark.slow
def test_stale_generated_dataset_is_made_again(tmp_path, monkeypatch):
    monkeypatch.setattr(paths, "DATA_DIR", tmp_path / "data")
    root = tmp_path / "data" / "synthetic" / "t"
    profiles.ensure_dataset(synthetic_params(root, seed=0), progress=False)
    assert data.open_dataset(root).run(2).n_frames == 12
    profiles.ensure_dataset(synthetic_params(root, seed=1), progress=False)
    generation = json.loads((root / "_truth" / "generation.json").read_text())
    assert generation["seed"] == 1


@pytest.mark.slow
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
    (tmp_path / "base.yaml").write_text("seed: 0\nanalysis_height: 135\nstep: 1\n")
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
    (tmp_path / "base.yaml").write_text("seed: 0\nruns: []\nname: ''\nanchor: 0\n")
    (tmp_path / "fine.yaml").write_text("anchor: &b {}\nseed: 3\nruns: [1, 2]\n"
                                        "dataset_source: fixture\n")
    with pytest.raises(profiles.ProfileError, match=r"fine\.yaml, line 1: parameter 'anchor' "
                                                    r"is a nested mapping"):
        profiles.load_profile("fine", params_dir=tmp_path)
    (tmp_path / "fine.yaml").write_text("seed: 3\nruns: [1, 2]\nname: 'x'\n")
    assert profiles.load_profile("fine", params_dir=tmp_path) == {
        "seed": 3, "runs": [1, 2], "name": "x", "anchor": 0, "profile": "fine"}
    for name in profiles.available_profiles():  # the project's own profiles
        assert profiles.load_profile(name)["profile"] == name


@pytest.mark.slow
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


# --------------------------------------------------------------------------------------------
# base.yaml plus deltas: the loader


def write_params(folder, base: str, **deltas: str):
    folder.mkdir(exist_ok=True)
    (folder / "base.yaml").write_text(base)
    for name, text in deltas.items():
        (folder / f"{name}.yaml").write_text(text)
    return folder


def test_a_profile_is_base_then_its_delta_and_says_where_each_value_came_from(tmp_path):
    params = write_params(tmp_path, "seed: 0  # s\nstep: 5  # frames\nwidth: 0.5  # x\n",
                          small="# a comment\nstep: 2  # why\ndataset_root: d  # own\n")
    resolved = profiles.read_profile("small", params)
    assert resolved.values == {"seed": 0, "step": 2, "width": 0.5, "dataset_root": "d",
                               "profile": "small"}
    base, delta = params / "base.yaml", params / "small.yaml"
    assert resolved.origins["step"] == (profiles.Origin(base, 2), profiles.Origin(delta, 2))
    assert resolved.origins["seed"] == (profiles.Origin(base, 1),)
    assert resolved.origins["dataset_root"] == (profiles.Origin(delta, 3),)
    assert str(resolved.origins["step"][-1]) == f"{delta}, line 2"
    assert profiles.load_profile("small", params) == resolved.values
    assert profiles.available_profiles(params) == ["small"]  # base.yaml is not a profile


def test_a_delta_key_not_in_base_is_an_error_naming_file_and_line(tmp_path):
    params = write_params(tmp_path, "seed: 0\nstep: 5\n", small="step: 2\n\nsetp: 3\n")
    with pytest.raises(profiles.ProfileError) as info:
        profiles.load_profile("small", params)
    message = str(info.value)
    assert message.startswith(f"{params / 'small.yaml'}, line 3: parameter 'setp' is not in "
                              f"{params / 'base.yaml'}")


def test_the_profiles_own_dataset_keys_are_set_in_deltas_only(tmp_path):
    """PROFILE_OWN_KEYS need not be in base.yaml (each profile says its own) and may not be."""
    own = "dataset_source: fixture\ndataset_root: x\nskip_notebooks: [01_a]\nsynthetic_runs: all\n"
    params = write_params(tmp_path, "seed: 0\n", small=own)
    assert profiles.load_profile("small", params)["skip_notebooks"] == ["01_a"]
    assert {"dataset_source", "dataset_root", "skip_notebooks",
            "synthetic_runs"} <= profiles.PROFILE_OWN_KEYS
    (params / "base.yaml").write_text("seed: 0\ndataset_root: data/x\n")
    with pytest.raises(profiles.ProfileError,
                       match=r"base\.yaml, line 2: 'dataset_root' is each profile's own"):
        profiles.load_profile("small", params)
    (params / "base.yaml").write_text("profile: small\nseed: 0\n")
    with pytest.raises(profiles.ProfileError, match=r"base\.yaml, line 1: 'profile'"):
        profiles.load_profile("small", params)


def test_base_is_required_and_is_not_a_profile(tmp_path):
    (tmp_path / "small.yaml").write_text("seed: 1\n")
    with pytest.raises(profiles.ProfileError, match=r"base\.yaml: missing"):
        profiles.load_profile("small", tmp_path)
    (tmp_path / "base.yaml").write_text("seed: 0\n")
    with pytest.raises(profiles.ProfileError, match="not a profile"):
        profiles.load_profile("base", tmp_path)
    with pytest.raises(profiles.ProfileError, match=r"no such profile \(available: small\)"):
        profiles.load_profile("nope", tmp_path)


def test_a_notebook_gets_its_declared_keys_with_its_overrides_in_its_order(tmp_path):
    params = write_params(tmp_path, "seed: 0\nstep: 5\nwidth: 0.5\n", small="step: 2\n")
    resolved = profiles.read_profile("small", params)
    declared = ["width", "profile", "step"]
    assert list(profiles.notebook_parameters(resolved, "00_nb", declared, params).items()) == [
        ("width", 0.5), ("profile", "small"), ("step", 2)]
    (params / "small").mkdir()
    (params / "small" / "00_nb.yaml").write_text("step: 1\n")
    assert profiles.notebook_parameters(resolved, "00_nb", declared, params)["step"] == 1
    (params / "small" / "00_nb.yaml").write_text("seed: 1\n")
    with pytest.raises(profiles.ProfileError, match=r"00_nb\.yaml: notebook 00_nb does not "
                                                    r"declare parameter\(s\) seed"):
        profiles.notebook_parameters(resolved, "00_nb", declared, params)


# --------------------------------------------------------------------------------------------
# base.yaml plus deltas: the project's own files

NOTEBOOKS = runner.discover_notebooks()
#: ``# runner`` or ``# NN_topic``: the line that opens a section of a params file.
SECTION = re.compile(r"^# (runner|\d\d_[a-z0-9_]+)\b")


def file_layout(path):
    """(key, line, section, text of the key's line) of a params file, in file order."""
    _, lines = profiles._read_flat_yaml(path)
    text = path.read_text().splitlines()
    sections, current = {}, None
    for number, line in enumerate(text, start=1):
        match = SECTION.match(line)
        current = match.group(1) if match else current
        sections[number] = current
    return [(key, n, sections[n], text[n - 1]) for key, n in sorted(lines.items(),
                                                                    key=lambda kv: kv[1])]


def first_users():
    """key -> the first notebook (in run order) whose parameters cell declares it."""
    users = {}
    for path in NOTEBOOKS:
        for key in runner.declared_parameters(path):
            users.setdefault(key, path.stem)
    return users


def test_base_holds_every_key_once_in_notebook_order_each_commented():
    """Keys the runner reads open the file (``# runner``); every other key sits in the section
    of the first notebook that declares it, sections in run order; every line says what the key
    means (a comment on its line)."""
    users = first_users()
    layout = file_layout(paths.PARAMS_DIR / "base.yaml")
    order = ["runner", *(p.stem for p in NOTEBOOKS)]
    for key, line, section, text in layout:
        expected = "runner" if key in profiles.DATASET_KEYS else users.get(key)
        assert section == expected, f"base.yaml, line {line}: {key} belongs under # {expected}"
        assert " # " in text, f"base.yaml, line {line}: say what {key} means, and its unit"
    positions = [order.index(section) for _, _, section, _ in layout]
    assert positions == sorted(positions)
    every_key = {k for p in profiles.available_profiles() for k in profiles.load_profile(p)}
    assert every_key - {"profile"} - profiles.PROFILE_OWN_KEYS == {k for k, *_ in layout}


@pytest.mark.parametrize("profile", profiles.available_profiles())
def test_a_delta_holds_only_what_differs_each_line_saying_why(profile):
    path = paths.PARAMS_DIR / f"{profile}.yaml"
    base = yaml.safe_load((paths.PARAMS_DIR / "base.yaml").read_text())
    base_order = list(base)
    layout = file_layout(path)
    assert {"dataset_source", "dataset_root"} <= {k for k, *_ in layout}, "say the dataset"
    shared = [key for key, *_ in layout if key in base]
    assert shared == sorted(shared, key=base_order.index), f"{path}: keys in base.yaml's order"
    delta = yaml.safe_load(path.read_text())
    base_sections = {k: s for k, _, s, _ in file_layout(paths.PARAMS_DIR / "base.yaml")}
    for key, line, section, text in layout:
        assert " # " in text, f"{path}, line {line}: say why {key} differs"
        if key in base:
            assert delta[key] != base[key] or type(delta[key]) is not type(base[key]), \
                f"{path}, line {line}: {key} repeats base.yaml's value; remove the line"
            assert section == base_sections[key], f"{path}, line {line}: {key}'s section"
