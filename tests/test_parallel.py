"""The parallel backend (dreyeve.study.parallel) on a 2-worker dask LocalCluster: the per-run
stages give byte-identical outputs to a serial run, and a worker killed in the middle of a stage
changes nothing in what the stage leaves behind."""

from __future__ import annotations

import hashlib
import os
import signal
import time
from pathlib import Path

import pytest

from dreyeve import data, paths, synth
from dreyeve.fixmaps import pipeline
from dreyeve.preprocess import clips
from dreyeve.study import parallel
from dreyeve.synth import writer

from conftest import private_data

#: Two runs (train 2, test 38), small enough for seconds of work per stage.
WORLD = dict(runs=[2, 38], frames_per_run=40, scale=0.1, seed=0)
CLIP_SPEC = clips.ClipSpec(full_size=40, precrop_size=32, stream_size=16, statistics_step=10,
                           segmentation_source="oracle")


def _digest(folder: Path) -> dict[str, str]:
    """Relative path -> SHA-256 of every file under ``folder`` (hidden ones included)."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


# --------------------------------------------------------------------------------------------
# tasks (module-level: the workers import them from this module)


def _job_facts(number: int, sleep_s: float) -> dict:
    import cv2

    time.sleep(sleep_s)
    return {"number": number, "pid": os.getpid(), "data_dir": str(paths.DATA_DIR),
            "cv2_threads": cv2.getNumThreads(), "omp": os.environ.get("OMP_NUM_THREADS")}


def _fails_on_three(number: int) -> int:
    if number == 3:
        raise ValueError(f"run {number} is broken")
    return number


def _first_attempt(marker: Path) -> bool:
    """True exactly once per marker (the first caller creates it, with its pid inside)."""
    try:
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        return False
    os.write(fd, str(os.getpid()).encode())
    os.close(fd)
    return True


def _generate_dying_once(args):
    """The generator's task, except that its first attempt at run 2 kills its own worker with
    SIGKILL once the run's videos and gaze are written, before its commit point."""
    run, root = args[0], Path(args[1])
    if run == 2 and _first_attempt(root.parent / "killed-generation"):
        real = writer._write_text

        def dying(path: Path, text: str) -> None:
            if path.name == "speed_course_coord.txt":
                os.kill(os.getpid(), signal.SIGKILL)
            real(path, text)

        writer._write_text = dying
    return writer._worker(args)


def _register_dying_once(root: str, number: int, params: pipeline.GazeParams) -> int:
    """The registration's task, except that its first attempt at run 2 kills its own worker
    with SIGKILL half-way through writing the cache entry (half of it is on disk)."""
    from dreyeve.study import cache

    marker = Path(paths.DATA_DIR).parent / "killed-registration"
    if number == 2 and _first_attempt(marker):
        def dying(path, parts):
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            partial = path.parent / f".{path.name}.killed.tmp"  # atomic's temporary names
            with open(partial, "wb") as fh:
                fh.write(b"".join(bytes(p) for p in parts)[:100])
            os.kill(os.getpid(), signal.SIGKILL)

        cache.atomic_write_parts = dying
    return pipeline._register_worker(root, number, params)


# --------------------------------------------------------------------------------------------
# fixtures


@pytest.mark.slow
def test_one_worker_runs_in_this_process_without_a_cluster():
    parallel.shutdown()
    results = list(parallel.map_jobs(_job_facts, [(1, 0.0), (2, 0.0)], workers=1,
                                     progress=False))
    assert [r["number"] for r in results] == [1, 2]
    assert {r["pid"] for r in results} == {os.getpid()}
    assert not parallel._session  # no client, no cluster
    single = list(parallel.map_jobs(_job_facts, [(5, 0.0)], workers=0, progress=False))
    assert single[0]["pid"] == os.getpid() and not parallel._session


@pytest.fixture(scope="module")
def cluster():
    """A fresh 2-worker local cluster for this module (whatever ran in this process before)."""
    parallel.shutdown()
    with pytest.MonkeyPatch.context() as patch:
        patch.delenv(parallel.SCHEDULER_ENV_VAR, raising=False)
        parallel.configure(scheduler="")
        client = parallel.client(2)
        client.wait_for_workers(2, timeout=60)
        assert len(client.scheduler_info()["workers"]) == 2
        yield client
        parallel.shutdown()
        parallel.configure(scheduler=None)


@pytest.fixture(scope="module")
def serial_world(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("serial") / "world"
    synth.generate(root, workers=1, progress=False, **WORLD)
    return root


@pytest.fixture(scope="module")
def serial_caches(serial_world, tmp_path_factory) -> Path:
    """Registrations and clip caches of the serial world, made in this process."""
    with private_data(tmp_path_factory.mktemp("serial-data")) as cache_dir:
        dataset = data.open_dataset(serial_world)
        assert pipeline.register_dataset(dataset, workers=1, progress=False) == [2, 38]
        clips.build_caches(dataset, CLIP_SPEC, workers=1)
    return cache_dir


# --------------------------------------------------------------------------------------------
# the map itself


@pytest.mark.slow
def test_results_come_in_completion_order_with_this_process_data_folder(cluster, tmp_path,
                                                                        monkeypatch):
    monkeypatch.setattr(paths, "DATA_DIR", tmp_path / "elsewhere")
    jobs = [(0, 4.0)] + [(n, 0.0) for n in range(1, 5)]  # 4 s: the short jobs finish first also on a loaded machine
    results = list(parallel.map_jobs(_job_facts, jobs, workers=2, progress=False))
    assert sorted(r["number"] for r in results) == list(range(5))
    assert results[-1]["number"] == 0  # the slow job, submitted first, completes last
    assert len({r["pid"] for r in results}) == 2 and os.getpid() not in {r["pid"] for r in results}
    assert {r["data_dir"] for r in results} == {str(tmp_path / "elsewhere")}
    assert {(r["cv2_threads"], r["omp"]) for r in results} == {(1, "1")}


def test_a_job_error_ends_the_map_with_that_error(cluster):
    with pytest.raises(ValueError, match="run 3 is broken"):
        list(parallel.map_jobs(_fails_on_three, [(n,) for n in range(6)], workers=2,
                               progress=False))
    # the cluster is still usable
    assert sorted(parallel.map_jobs(_fails_on_three, [(1,), (2,)], workers=2,
                                    progress=False)) == [1, 2]


# --------------------------------------------------------------------------------------------
# stages: byte-identical to serial, also when a worker dies in the middle


@pytest.mark.slow
def test_generation_on_the_cluster_equals_the_serial_one(cluster, serial_world, tmp_path):
    root = tmp_path / "world"
    synth.generate(root, workers=2, progress=False, **WORLD)
    assert _digest(root) == _digest(serial_world)


@pytest.mark.slow
def test_a_worker_killed_mid_generation_changes_nothing(cluster, serial_world, tmp_path,
                                                        monkeypatch):
    root = tmp_path / "world"
    monkeypatch.setattr(writer, "_worker", _generate_dying_once)
    workers_before = set(cluster.scheduler_info()["workers"])
    synth.generate(root, workers=2, progress=False, **WORLD)
    killed = int((tmp_path / "killed-generation").read_text())
    assert not _alive(killed)
    assert set(cluster.scheduler_info()["workers"]) != workers_before  # one was replaced
    found = _digest(root)
    assert found == _digest(serial_world)  # no leftover temporary folder either
    assert synth.is_complete(root, **WORLD)


@pytest.mark.slow
def test_registration_and_clip_caches_on_the_cluster_equal_the_serial_ones(
        cluster, serial_world, serial_caches, tmp_path):
    with private_data(tmp_path / "data") as cache_dir:
        dataset = data.open_dataset(serial_world)
        assert sorted(pipeline.register_dataset(dataset, workers=2, progress=False)) == [2, 38]
        report = clips.build_caches(dataset, CLIP_SPEC, workers=2)
        assert {modality for r in report.values() for modality in r.values()} == {"built"}
    assert _digest(cache_dir) == _digest(serial_caches)


@pytest.mark.slow
def test_a_worker_killed_mid_registration_leaves_only_complete_entries(
        cluster, serial_world, serial_caches, tmp_path, monkeypatch):
    monkeypatch.setattr(pipeline, "_register_worker", _register_dying_once)
    with private_data(tmp_path / "data") as cache_dir:
        dataset = data.open_dataset(serial_world)
        assert sorted(pipeline.register_dataset(dataset, workers=2, progress=False)) == [2, 38]
        for number in (2, 38):  # what the notebooks read back
            reg = pipeline.registration_for(dataset.run(number))
            assert reg.n_frames == WORLD["frames_per_run"]
    assert not _alive(int((tmp_path / "killed-registration").read_text()))
    expected = {name: digest for name, digest in _digest(serial_caches).items()
                if name.startswith("gaze/registration/")}
    found = _digest(cache_dir)
    leftovers = {name for name in found if name not in expected}
    # the dead worker's half-written file is a temporary, under a name the cache never reads
    assert [Path(name).name for name in leftovers] and all(
        Path(name).name.startswith(".") and name.endswith(".tmp") for name in leftovers)
    assert {name: found[name] for name in expected} == expected


@pytest.mark.slow
def test_an_existing_cluster_named_by_the_environment_runs_the_map(monkeypatch):
    """The runner exports a profile's ``dask_scheduler`` as DREYEVE_DASK_SCHEDULER: maps then
    run on that cluster (here: a separate one-worker cluster) and start none of their own."""
    from distributed import LocalCluster

    parallel.shutdown()
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as external:
        monkeypatch.setenv(parallel.SCHEDULER_ENV_VAR, external.scheduler_address)
        parallel.configure(scheduler=None)
        try:
            results = list(parallel.map_jobs(_job_facts, [(1, 0.0), (2, 0.0), (3, 0.0)],
                                             progress=False))
            assert sorted(r["number"] for r in results) == [1, 2, 3]
            assert parallel._session["cluster"] is None  # ours: none started
            assert parallel._session["address"] == external.scheduler_address
            assert len({r["pid"] for r in results}) == 1  # its one worker process
            assert os.getpid() not in {r["pid"] for r in results}
        finally:
            parallel.shutdown()
