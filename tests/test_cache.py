"""Cache keys cannot go stale: they cover the code an entry depends on (recursively) and the
versions of the libraries that wrote it."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pandas as pd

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
