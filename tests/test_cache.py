"""Cache keys cannot go stale: they cover the code an entry depends on (recursively) and the
versions of the libraries that wrote it. Entries check themselves: a damaged one is named,
deleted and recomputed; a computed value that is not what its caller declared is not stored."""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from dreyeve import paths
from dreyeve.study import cache

from conftest import private_data

PROBE = textwrap.dedent("""
    import sys
    import numpy as np
    from dreyeve.evaluation import protocol
    from dreyeve.study import cache
    calls = []
    def compute():
        calls.append(1)
        return np.arange(3)
    key = cache.make_key(code=(protocol,), what="probe")
    cache.cached_array("probe", key, compute)
    print("computed" if calls else "served")
""")


def _probe(package_root, data_dir) -> str:
    env = {**os.environ, "PYTHONPATH": str(package_root), "DREYEVE_DATA_DIR": str(data_dir)}
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, check=True,
                         capture_output=True, text=True, cwd=package_root)
    return out.stdout.strip()


@pytest.mark.slow
def test_editing_a_constant_two_imports_away_misses_the_cache(tmp_path):
    """``evaluation.protocol`` reads the map window's length from ``data.layout`` through
    ``data``: editing it in a copy of the package gives a new key; editing a module it does not
    import does not."""
    root = tmp_path / "lib"
    shutil.copytree(paths.REPO_ROOT / "lib" / "dreyeve", root / "dreyeve",
                    ignore=shutil.ignore_patterns("__pycache__"))
    data_dir = tmp_path / "data"
    assert _probe(root, data_dir) == "computed"
    assert _probe(root, data_dir) == "served"

    unrelated = root / "dreyeve" / "synth" / "render.py"
    unrelated.write_text(unrelated.read_text() + "\n# an edit elsewhere\n")
    assert _probe(root, data_dir) == "served"

    layout = root / "dreyeve" / "data" / "layout.py"
    text = layout.read_text()
    assert "MAP_WINDOW_FRAMES = 25\n" in text
    layout.write_text(text.replace("MAP_WINDOW_FRAMES = 25\n", "MAP_WINDOW_FRAMES = 24\n"))
    assert _probe(root, data_dir) == "computed"
    assert _probe(root, data_dir) == "served"


def test_dependencies_are_found_recursively():
    files = {p.relative_to(cache.PACKAGE_DIR).as_posix()
             for p in cache.dependency_files(["dreyeve.evaluation.protocol"])}
    assert {"evaluation/protocol.py", "evaluation/metrics.py", "evaluation/baselines.py",
            "data/protocol.py", "data/reader/__init__.py", "data/reader/runs.py", "data/layout.py", "study/cache.py",
            "evaluation/__init__.py", "__init__.py"} <= files
    # the harness stands below the fixation-map pipeline and the generator
    assert not any(f.startswith(("synth/", "fixmaps/")) for f in files)


def test_an_explicit_version_string_keys_instead_of_the_code():
    assert cache.make_key(code="v1", a=1) == cache.make_key(code="v1", a=1)
    assert cache.make_key(code="v1", a=1) != cache.make_key(code="v2", a=1)
    assert cache.make_key(code="v1", a=1) != cache.make_key(code="v1", a=2)


def test_library_versions_are_part_of_the_entry(monkeypatch, tmp_path):
    monkeypatch.setattr(paths, "DATA_DIR", tmp_path)
    key = cache.make_key(code="v1")
    calls = []

    def table():
        calls.append(1)
        return pd.DataFrame({"a": [1, 2]})

    cache.cached_table("t", key, table)
    cache.cached_table("t", key, table)
    assert len(calls) == 1
    real = cache.library_versions
    monkeypatch.setattr(cache, "library_versions",
                        lambda names: {**real(names), "pandas": "0.0.1"})
    cache.cached_table("t", key, table)  # another pandas must not read this pickle
    assert len(calls) == 2
    assert cache.cached_array("a", key, lambda: np.ones(2)).tolist() == [1.0, 1.0]


# --------------------------------------------------------------------------------------------
# self-checking entries


@pytest.fixture
def isolated_cache(tmp_path, monkeypatch):
    monkeypatch.setattr(paths, "DATA_DIR", tmp_path / "data")
    return tmp_path / "data" / "cache"


def fresh_array() -> np.ndarray:
    return np.random.default_rng(3).normal(size=(4, 5)).astype(np.float32)


def damage(path: Path, how: str) -> None:
    """Damage a stored entry the way disks, copies and people do."""
    data = bytearray(path.read_bytes())
    if how == "truncated":
        path.write_bytes(data[: len(data) - 7])
    elif how == "emptied":
        path.write_bytes(b"")
    elif how == "payload-bit-flipped":
        data[-3] ^= 0x10  # in the last float: still a valid array of the right shape
        path.write_bytes(data)
    elif how == "header-bit-flipped":
        data[data.index(b'"shape"') + 10] ^= 0x01  # a digit of the recorded shape
        path.write_bytes(data)
    elif how == "replaced-by-wrong-shape":
        buf = io.BytesIO()
        np.save(buf, np.zeros((5, 4), np.float32))
        path.write_bytes(buf.getvalue())
    elif how == "replaced-by-zeros":
        buf = io.BytesIO()
        np.save(buf, np.zeros((4, 5), np.float32))
        path.write_bytes(buf.getvalue())
    else:
        raise ValueError(how)


def served_without_warning(get):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return get()


@pytest.mark.parametrize("how", ["truncated", "emptied", "payload-bit-flipped",
                                 "header-bit-flipped", "replaced-by-wrong-shape",
                                 "replaced-by-zeros"])
def test_a_damaged_array_entry_is_named_deleted_and_recomputed(isolated_cache, how):
    calls = []

    def compute():
        calls.append(1)
        return fresh_array()

    key = cache.make_key(code="v1", what="damage")

    def get():
        return cache.cached_array("arrays", key, compute, shape=(4, 5), finite=True)

    np.testing.assert_array_equal(get(), fresh_array())
    path = cache.entry_file("arrays", key, cache.NPY_CODEC)
    assert path.parent == isolated_cache / "arrays" and path.suffix == ".npy"
    damage(path, how)
    with pytest.warns(cache.CacheWarning, match=re.escape(str(path))):
        again = get()
    np.testing.assert_array_equal(again, fresh_array())
    assert len(calls) == 2
    np.testing.assert_array_equal(served_without_warning(get), fresh_array())  # stored again
    assert len(calls) == 2


def test_an_intact_entry_of_the_wrong_shape_is_recomputed(isolated_cache):
    """An entry stored before its caller declared the shape (or by a caller expecting another)
    passes its checksum but not the caller's expectation."""
    key = cache.make_key(code="v1", what="shape")
    cache.cached_array("arrays", key, lambda: np.zeros((2, 2), np.float32))
    path = cache.entry_file("arrays", key, cache.NPY_CODEC)
    with pytest.warns(cache.CacheWarning, match=re.escape(str(path)) + r".*has shape \(2, 2\), "
                      r"expected \(4, any\)"):
        value = cache.cached_array("arrays", key, fresh_array, shape=(4, None))
    np.testing.assert_array_equal(value, fresh_array())


def test_the_header_records_key_checksum_shape_and_dtype(isolated_cache):
    key = cache.make_key(code="v1", what="header")
    cache.cached_array("arrays", key, fresh_array)
    lines = cache.entry_file("arrays", key, cache.NPY_CODEC).read_bytes().split(b"\n", 2)
    header = json.loads(lines[1])
    assert header["key"] == key and header["kind"] == "arrays" and header["codec"] == "npy"
    assert header["value"] == {"shape": [4, 5], "dtype": "float32"}
    assert header["sha256"] == hashlib.sha256(lines[2]).hexdigest()
    assert header["payload_bytes"] == len(lines[2])


def test_a_computed_value_that_is_not_an_answer_is_not_stored(isolated_cache):
    key = cache.make_key(code="v1", what="unfit")
    nan_map = np.full((2, 3), np.nan, np.float32)
    with pytest.raises(cache.UnfitValueError, match="6 non-finite value"):
        cache.cached_array("maps", key, lambda: nan_map, shape=(2, 3), finite=True)
    with pytest.raises(cache.UnfitValueError, match=r"shape \(3, 2\), expected \(2, 3\)"):
        cache.cached_array("maps", key, lambda: np.ones((3, 2)), shape=(2, 3))
    with pytest.raises(cache.UnfitValueError, match="dtype float64, expected uint16"):
        cache.cached_array("maps", key, lambda: np.ones((2, 3)), dtype=np.uint16)
    with pytest.raises(cache.UnfitValueError, match="lacks the column"):
        cache.cached_table("tables", key, lambda: pd.DataFrame({"a": [1]}), columns=["a", "b"])
    assert not [p for p in isolated_cache.rglob("*") if p.is_file()]


@pytest.mark.parametrize("how", ["truncated", "payload-bit-flipped"])
def test_a_damaged_table_entry_is_recomputed(isolated_cache, how):
    def table():
        return pd.DataFrame({"run": [1, 2, 3], "cc": [0.5, 0.25, 0.125]})

    key = cache.make_key(code="v1", what="table")
    cache.cached_table("tables", key, table, columns=["run", "cc"])
    path = cache.entry_file("tables", key, cache.TABLE_CODEC)
    damage(path, how)
    with pytest.warns(cache.CacheWarning, match=re.escape(str(path))):
        again = cache.cached_table("tables", key, table, columns=["run", "cc"])
    pd.testing.assert_frame_equal(again, table())


def assert_same_registration(a, b):
    for f in dataclasses.fields(a):
        np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), err_msg=f.name)


@pytest.mark.parametrize("how", ["truncated", "payload-bit-flipped", "plain-npz"])
def test_a_damaged_run_registration_is_registered_again(release, isolated_cache, how):
    from dreyeve import data
    from dreyeve.fixmaps import pipeline, registration

    run = data.open_dataset(release).run(1)
    first = pipeline.registration_for(run)
    path = pipeline.registration_path(run)
    assert path.is_file()
    if how == "plain-npz":  # a bare RunRegistration.save, as entries were written before
        registration.RunRegistration.save(first, path)
    else:
        damage(path, how)
    with pytest.warns(cache.CacheWarning, match=re.escape(str(path))):
        again = pipeline.registration_for(run)
    params = pipeline.GazeParams()
    fresh = registration.register_run(
        run, params.registration, pipeline.direct_offsets(params.roof_homographies,
                                                          params.half_window))
    assert_same_registration(again, fresh)
    assert_same_registration(served_without_warning(lambda: pipeline.registration_for(run)),
                             fresh)


# ============================================================================================
# What each cached quantity's key follows (and what it must not follow)
#
# For every cached quantity of the study, its key changes when something it depends on
# changes, and stays when an irrelevant setting or file changes. Keys are read off the cache
# itself (every entry goes through ``cache.cached_value``), so the quantities are computed for
# real, at tiny map sizes: on the 50-frame fixture release, or where the pipeline's maps must
# not be empty (the fixture's scenes do not register) on a 16-frame synthetic world.

from dreyeve import data, synth  # noqa: E402
from dreyeve.evaluation import baselines, protocol  # noqa: E402
from dreyeve.fixmaps import homography, pipeline  # noqa: E402


@pytest.fixture(scope="module")
def key_cache(tmp_path_factory):
    """One private cache for this section (registrations of the pristine release are shared
    between its tests)."""
    with private_data(tmp_path_factory.mktemp("key-data")) as folder:
        yield folder


@pytest.fixture(scope="module")
def _pristine_world(tmp_path_factory) -> Path:
    """Two training runs (1, 2) and a test run (38) of the synthetic world, 16 frames each:
    unlike the fixture release's scenes, they register, so the pipeline's maps are not empty."""
    root = tmp_path_factory.mktemp("key-world") / "synth"
    synth.generate(root, runs=[1, 2, 38], frames_per_run=16, scale=0.25, seed=0, workers=1,
                   progress=False)
    return root


@pytest.fixture
def world(_pristine_world, tmp_path) -> Path:
    """A copy of the world that a test may change."""
    root = tmp_path / "world"
    shutil.copytree(_pristine_world, root)
    return root


@pytest.fixture
def asked(key_cache, monkeypatch):
    """(kind, key) of every cache entry asked for, in order; the real cache serves them."""
    seen: list[tuple[str, str]] = []
    real = cache.cached_value

    def spy(kind, key, compute, **kwargs):
        seen.append((kind, key))
        return real(kind, key, compute, **kwargs)

    monkeypatch.setattr(cache, "cached_value", spy)
    return seen


def key_of(asked: list[tuple[str, str]], kind: str, get) -> str:
    """The key of the ``kind`` entry that ``get()`` asks for (exactly one)."""
    asked.clear()
    get()
    keys = [key for k, key in asked if k == kind]
    assert len(keys) == 1, (kind, asked)
    return keys[0]


def _touch(path: Path, seconds: int = 1) -> None:
    """Move a file's modification time ``seconds`` later (its contents unchanged)."""
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + seconds * 1_000_000_000))


DEFAULT = pipeline.GazeParams()


def replace_params(change: dict) -> pipeline.GazeParams:
    return dataclasses.replace(DEFAULT, **change)


#: Settings of the registration, and the roof-homography modes: each is a new registration.
REGISTRATION_CHANGES = {
    "max_height": {"registration": homography.RegistrationParams(max_height=270)},
    "ratio": {"registration": homography.RegistrationParams(ratio=0.7)},
    "ransac_threshold": {"registration": homography.RegistrationParams(ransac_threshold=0.04)},
    "min_inliers": {"registration": homography.RegistrationParams(min_inliers=12)},
    "equalise": {"registration": homography.RegistrationParams(equalise=True)},
    "sift_features": {"registration": homography.RegistrationParams(sift_features=500)},
    "mode composed": {"roof_homographies": "composed"},
    "mode direct": {"roof_homographies": "direct"},
    "window (binary offsets 1, 2, 4 instead of 1, 2, 4, 8)": {"window": 9},
}

#: Settings of the maps alone: the registration is the same.
MAP_SETTINGS = {
    "sigma_full_px": {"sigma_full_px": 20.0},
    "cutoff": {"cutoff": 0.05},
    "lower_bound_mads": {"lower_bound_mads": 3.0},
    "lower_bound_min_fraction": {"lower_bound_min_fraction": 0.9},
}


def test_registration_key_follows_the_registration_settings(_pristine_release):
    run = data.open_dataset(_pristine_release).run(1)
    base = pipeline.registration_key(run, DEFAULT)
    assert pipeline.registration_key(run, pipeline.GazeParams()) == base  # deterministic
    keys = {name: pipeline.registration_key(run, replace_params(change))
            for name, change in REGISTRATION_CHANGES.items()}
    assert base not in keys.values()
    assert len(set(keys.values())) == len(keys)  # each change its own registration
    assert pipeline.registration_key(data.open_dataset(_pristine_release).run(2), DEFAULT) != base


@pytest.mark.parametrize("name", [*MAP_SETTINGS, "window in composed mode"])
def test_registration_key_ignores_the_map_settings(_pristine_release, name):
    run = data.open_dataset(_pristine_release).run(1)
    if name == "window in composed mode":  # composed mode estimates consecutive pairs only
        base = pipeline.registration_key(run, replace_params({"roof_homographies": "composed"}))
        other = replace_params({"roof_homographies": "composed", "window": 9})
    else:
        base, other = pipeline.registration_key(run, DEFAULT), replace_params(MAP_SETTINGS[name])
    assert pipeline.registration_key(run, other) == base


@pytest.mark.parametrize("name", [data.ETG_VIDEO, data.GARMIN_VIDEO, data.GAZE_FILE])
@pytest.mark.parametrize("how", ["contents", "mtime"])
def test_registration_key_follows_its_input_files(release, name, how):
    run = data.open_dataset(release).run(1)
    before = pipeline.registration_key(run, DEFAULT)
    path = run.file(name)
    if how == "contents":
        path.write_bytes(path.read_bytes() + b"\n")
    else:
        _touch(path)
    assert pipeline.registration_key(data.open_dataset(release).run(1), DEFAULT) != before


@pytest.mark.parametrize("name", [data.SALIENCY_VIDEO, data.SPEED_FILE, data.MEAN_FRAME_FILE,
                                  data.MEAN_GT_FILE])
def test_registration_key_ignores_other_files(release, name):
    run = data.open_dataset(release).run(1)
    before = pipeline.registration_key(run, DEFAULT)
    _touch(run.file(name))
    assert pipeline.registration_key(data.open_dataset(release).run(1), DEFAULT) == before


def test_a_changed_input_is_registered_again(release, asked):
    run = data.open_dataset(release).run(1)
    first = key_of(asked, "gaze/registration", lambda: pipeline.registration_for(run))
    served = pipeline.registration_path(run)
    _touch(run.file(data.GAZE_FILE))
    run = data.open_dataset(release).run(1)
    second = key_of(asked, "gaze/registration", lambda: pipeline.registration_for(run))
    assert second != first and pipeline.registration_path(run) != served
    assert served.is_file() and pipeline.registration_path(run).is_file()


MAP_SIZE = (9, 16)

def _map_key(asked, release_root, params=DEFAULT, size=MAP_SIZE, frames=(0,)) -> str:
    run = data.open_dataset(release_root).run(1)
    return key_of(asked, "gaze/maps", lambda: pipeline.fixation_maps(run, frames, size, params))


def test_map_stack_key_follows_size_and_registration(_pristine_release, asked):
    base = _map_key(asked, _pristine_release)
    assert _map_key(asked, _pristine_release, size=(18, 32)) != base
    assert _map_key(asked, _pristine_release, replace_params(
        {"registration": homography.RegistrationParams(ratio=0.7)})) != base
    # which frames are read does not matter: the entry holds every frame of the run
    assert _map_key(asked, _pristine_release, frames=(3, 7)) == base
    assert _map_key(asked, _pristine_release, frames=None) == base


@pytest.mark.parametrize("name", [*MAP_SETTINGS, "window in composed mode"])
def test_map_stack_key_follows_the_map_settings(_pristine_release, asked, name):
    if name == "window in composed mode":
        base_params = replace_params({"roof_homographies": "composed"})
        other = replace_params({"roof_homographies": "composed", "window": 9})
    else:
        base_params, other = DEFAULT, replace_params(MAP_SETTINGS[name])
    assert _map_key(asked, _pristine_release, other) != _map_key(asked, _pristine_release,
                                                                 base_params)


@pytest.mark.slow
def test_maps_with_another_sigma_are_not_served_stale(_pristine_world, key_cache):
    run = data.open_dataset(_pristine_world).run(2)
    size = (27, 48)
    narrow = pipeline.fixation_maps(run, [5], size)[0]  # default sigma, now in the cache
    wide = replace_params({"sigma_full_px": 3 * DEFAULT.sigma_full_px})
    points, _, reg = pipeline.run_window_points(run, wide)
    expected = pipeline.maps_from_points(points, reg.roof_size, size, wide)[5]
    assert (expected > 0).sum() > 2 * (narrow > 0).sum() > 0  # a wider map, of real gaze
    got = pipeline.fixation_maps(run, [5], size, wide)[0]
    np.testing.assert_allclose(got, expected, atol=1 / 65535)


def _pipeline_mean_key(asked, root, params=DEFAULT, size=MAP_SIZE, step=5) -> str:
    ds = data.open_dataset(root)
    return key_of(asked, "gaze/mean_map",
                  lambda: pipeline.mean_of_training_pipeline_maps(ds, size, params, step=step))


@pytest.mark.slow
def test_mean_pipeline_map_key(world, asked):
    """Keyed by the step, the size and the training runs present with their inputs; not by a
    test run or by a file the pipeline does not read."""
    base = _pipeline_mean_key(asked, world)
    assert _pipeline_mean_key(asked, world) == base
    assert _pipeline_mean_key(asked, world, step=3) != base
    assert _pipeline_mean_key(asked, world, size=(18, 32)) != base
    _touch(world / "38" / data.GAZE_FILE)  # a test run: not averaged
    _touch(world / "01" / data.SALIENCY_VIDEO)  # the release maps: not read
    assert _pipeline_mean_key(asked, world) == base
    _touch(world / "01" / data.GAZE_FILE)  # a training run's gaze
    touched = _pipeline_mean_key(asked, world)
    assert touched != base
    shutil.rmtree(world / "02")  # one training run fewer
    assert _pipeline_mean_key(asked, world) not in (base, touched)


@pytest.mark.slow
def test_mean_pipeline_map_key_follows_the_map_settings(_pristine_world, asked):
    base = _pipeline_mean_key(asked, _pristine_world)
    assert _pipeline_mean_key(asked, _pristine_world, replace_params(
        MAP_SETTINGS["sigma_full_px"])) != base


def _release_mean_key(asked, root, **kwargs) -> str:
    ds = data.open_dataset(root)
    kwargs = {"size": MAP_SIZE, "step": 5, "progress": False, **kwargs}
    return key_of(asked, "mean_map", lambda: protocol.mean_of_training_release_maps(ds, **kwargs))


def test_mean_release_map_key(release, asked):
    """Keyed by the step, the size, the runs averaged and the dataset's identity; not by the
    progress bar or the order the runs are named in."""
    base = _release_mean_key(asked, release)
    assert _release_mean_key(asked, release, progress=True) == base
    assert _release_mean_key(asked, release, runs=[2, 1]) == base  # the training runs present
    assert _release_mean_key(asked, release, step=10) != base
    assert _release_mean_key(asked, release, size=(18, 32)) != base
    assert _release_mean_key(asked, release, size=None) != base
    assert _release_mean_key(asked, release, runs=[1]) != base
    _touch(release / "01" / data.SALIENCY_VIDEO)  # another release of the maps
    assert _release_mean_key(asked, release) != base


def _evaluation_key(asked, root, predictor, baseline, **kwargs) -> str:
    ds = data.open_dataset(root)
    kwargs = {"progress": False, **kwargs}
    return key_of(asked, "evaluation", lambda: protocol.evaluate(
        ds, predictor, baseline_map=baseline, **kwargs))


def test_evaluation_key(release, asked):
    """Keyed by the protocol, the predictor (name and version), the baseline map and the
    dataset; not by the progress bar, nor by the predictor's callable when its version stays
    (the version is the predictor's promise, :class:`protocol.FunctionPredictor`)."""
    flat = np.ones((9, 16), np.float32)
    gauss = baselines.centre_gaussian(9, 16)
    pred = protocol.FunctionPredictor("p", lambda run, t: gauss, "v1")
    base = _evaluation_key(asked, release, pred, flat)
    assert _evaluation_key(asked, release, pred, flat, progress=True) == base
    same_version = protocol.FunctionPredictor("p", lambda run, t: flat, "v1")
    assert _evaluation_key(asked, release, same_version, flat) == base
    changed = {
        "version": _evaluation_key(asked, release, protocol.FunctionPredictor(
            "p", lambda run, t: gauss, "v2"), flat),
        "name": _evaluation_key(asked, release, protocol.FunctionPredictor(
            "q", lambda run, t: gauss, "v1"), flat),
        "baseline": _evaluation_key(asked, release, pred, gauss),
        "step": _evaluation_key(asked, release, pred, flat, protocol=protocol.Protocol(step=10)),
        "first frame": _evaluation_key(asked, release, pred, flat,
                                       protocol=protocol.Protocol(first_frame=20)),
        "resolution": _evaluation_key(asked, release, pred, flat,
                                      protocol=protocol.Protocol(resolution=(9, 16))),
        "runs": _evaluation_key(asked, release, pred, flat,
                                protocol=protocol.Protocol(runs=(1, 38))),
        "constant map": _evaluation_key(asked, release, protocol.ConstantPredictor("p", gauss),
                                        flat),
    }
    changed["another constant map"] = _evaluation_key(
        asked, release, protocol.ConstantPredictor("p", gauss[::-1].copy() + 1e-3), flat)
    assert base not in changed.values()
    assert len(set(changed.values())) == len(changed), changed
    (release / data.MISSING_GT_FILE).write_text("1\t0\n38\t20\n")  # the dataset changed
    assert _evaluation_key(asked, release, pred, flat) != base


def test_an_object_array_s_digest_is_its_items_not_their_addresses():
    import subprocess
    import sys

    names = np.array(["seq_a", "seq_b", "seq_a"], dtype=object)
    here = cache.array_digest(names)
    program = ("import numpy as np; from dreyeve.study import cache; "
               "junk = [str(i) * 3 for i in range(1000)]; "  # other addresses than here
               "print(cache.array_digest(np.array(['seq_a', 'seq_b', 'seq_a'], dtype=object)))")
    there = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True,
                           check=True).stdout.strip()
    assert here == there
    assert cache.array_digest(np.array(["seq_a", "seq_b", "seq_b"], dtype=object)) != here
    copied = np.array([str(s) + "" for s in ["seq_a", "seq_b", "seq_a"]], dtype=object)
    assert cache.array_digest(copied) == here  # equal strings at other addresses
