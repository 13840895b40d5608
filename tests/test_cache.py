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


def test_editing_a_constant_two_imports_away_misses_the_cache(tmp_path):
    """``evaluation.protocol`` reads the drift threshold from ``fixmaps.drifts``: editing it in a
    copy of the package gives a new key; editing a module it does not import does not."""
    root = tmp_path / "lib"
    shutil.copytree(paths.REPO_ROOT / "lib" / "dreyeve", root / "dreyeve",
                    ignore=shutil.ignore_patterns("__pycache__"))
    data_dir = tmp_path / "data"
    assert _probe(root, data_dir) == "computed"
    assert _probe(root, data_dir) == "served"

    unrelated = root / "dreyeve" / "synth" / "render.py"
    unrelated.write_text(unrelated.read_text() + "\n# an edit elsewhere\n")
    assert _probe(root, data_dir) == "served"

    drifts = root / "dreyeve" / "fixmaps" / "drifts.py"
    text = drifts.read_text()
    assert "DRIFT_CC_THRESHOLD = 0.3\n" in text
    drifts.write_text(text.replace("DRIFT_CC_THRESHOLD = 0.3\n", "DRIFT_CC_THRESHOLD = 0.25\n"))
    assert _probe(root, data_dir) == "computed"
    assert _probe(root, data_dir) == "served"


def test_dependencies_are_found_recursively():
    files = {p.relative_to(cache.PACKAGE_DIR).as_posix()
             for p in cache.dependency_files(["dreyeve.evaluation.protocol"])}
    assert {"evaluation/protocol.py", "evaluation/metrics.py", "evaluation/baselines.py",
            "fixmaps/drifts.py", "data/reader.py", "data/layout.py", "study/cache.py",
            "evaluation/__init__.py", "__init__.py"} <= files
    assert not any(f.startswith("synth/") for f in files)
    assert "fixmaps/render.py" not in files  # the Eq. 3.1 renderer is not the protocol's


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
