"""Shared fixtures: small datasets written in the public-release layout."""

from __future__ import annotations

import contextlib
import shutil
from pathlib import Path

import pytest

from dreyeve import paths
from dreyeve.data import fixture

SPEC = fixture.FixtureSpec(runs=(1, 2, 38), n_frames=50)


@pytest.fixture(scope="session")
def _pristine_release(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("release") / "DREYEVE_DATA"
    fixture.write_fixture(root, SPEC)
    return root


@pytest.fixture
def release(_pristine_release, tmp_path) -> Path:
    """A fresh copy of a 3-run fixture release (runs 1, 2, 38; 50 roof frames each) that a test
    may corrupt."""
    root = tmp_path / "DREYEVE_DATA"
    shutil.copytree(_pristine_release, root)
    return root


@contextlib.contextmanager
def private_data(folder: Path):
    """``folder`` as the data folder of this process and of any worker it spawns (through
    ``DREYEVE_DATA_DIR``), so that no cache lands in the repository's ``data/``; yields the
    cache folder."""
    patch = pytest.MonkeyPatch()
    patch.setattr(paths, "DATA_DIR", folder)
    patch.setenv("DREYEVE_DATA_DIR", str(folder))
    try:
        yield folder / "cache"
    finally:
        patch.undo()


@pytest.fixture(scope="session")
def _pristine_tiny_world(tmp_path_factory) -> Path:
    from dreyeve import synth

    root = tmp_path_factory.mktemp("tiny_world") / "world"
    synth.generate(root, runs=[2, 38], frames_per_run=40, scale=0.1, seed=0, workers=1,
                   progress=False)
    return root


@contextlib.contextmanager
def tiny_world_with_private_data(pristine: Path, base: Path):
    """A copy of the 2-run synthetic world (run 2 training, run 38 test; 40 frames at a tenth
    of the release's size) under ``base``, with ``base / "data"`` as the data folder; yields
    ``root``, ``dataset`` and ``data_dir``."""
    from dreyeve import data

    root = base / "world"
    shutil.copytree(pristine, root)
    with private_data(base / "data"):
        yield {"root": root, "dataset": data.open_dataset(root), "data_dir": base / "data"}



@pytest.fixture(scope="session")
def ci_reports():
    """`make reproduce PROFILE=ci`, through the same runner entry point, once per session
    for every test file that reads the ci tables; yields ``(reports folder, manifest)``."""
    from dreyeve.study import runner

    manifest = runner.run("ci", progress=False)
    return paths.reports_dir("ci"), manifest


#: Fixtures that build a world, start a server, a cluster or a browser: a test that uses one
#: (directly or through another fixture) is slow, and ``make test-fast`` leaves it out.
SLOW_FIXTURES = frozenset({"world", "_pristine_tiny_world", "sift_world", "serial_world",
                           "truth_sample", "cluster", "live", "browser", "ci_reports"})


def pytest_collection_modifyitems(config, items):
    """Tests on a slow fixture are marked ``slow``; every test that reads the ci run goes to one
    xdist worker (``--dist loadgroup``), so the session's ci run happens once, beside the other
    tests on the other worker."""
    for item in items:
        fixtures = set(getattr(item, "fixturenames", ()))
        if fixtures & SLOW_FIXTURES:
            item.add_marker(pytest.mark.slow)
        if "ci_reports" in fixtures:
            item.add_marker(pytest.mark.xdist_group("ci"))
