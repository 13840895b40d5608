"""The synthetic dataset on disk: release layout read by the real reader, determinism, resume,
oracle maps against the truth, and SIFT registration between the two views."""

from __future__ import annotations

import hashlib
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from dreyeve import data, synth
from dreyeve.data.truth import load_run_truth
from dreyeve.fixmaps import homography

TINY = dict(runs=[2, 13], frames_per_run=12, scale=0.1, seed=3)


def _digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("synth") / "tiny"
    synth.generate(root, workers=1, progress=False, **TINY)
    return root


@pytest.mark.slow
def test_layout_and_plain_readback(tiny):
    assert (tiny / "dr(eye)ve_design.txt").read_text() == synth.design_text()
    for run in TINY["runs"]:
        names = {p.name for p in (tiny / f"{run:02d}").iterdir()}
        assert names == {"video_garmin.avi", "video_etg.avi", "video_saliency.avi", "etg_samples.txt",
                         "speed_course_coord.txt", "mean_frame.png", "mean_gt.png", ".complete"}
    counts = synth.check_dataset(tiny)
    assert counts[2] == {"frames": 12, "etg_frames": 14, "samples": 28}
    assert synth.is_complete(tiny, **TINY)


def test_real_reader_opens_it(tiny):
    ds = data.open_dataset(tiny)
    assert ds.runs == TINY["runs"]
    run = ds.run(13)
    assert (run.design.time_of_day, run.design.weather, run.design.landscape) == ("Night", "Rainy", "Downtown")
    assert run.n_frames == 12 and run.n_etg_frames == 14
    sc = run.speed_course()
    assert len(sc) == 12 and sc["lat"].notna().sum() == 1
    gz = run.gaze()
    assert len(gz) == 28 and gz["frame_gar"].max() == 11 and gz["frame_etg"].max() == 13
    roof_h, roof_w = synth.load_meta(tiny, 13)["roof_size"]
    assert run.garmin_frame(3).shape == (roof_h, roof_w, 3)
    assert run.saliency_frame(3).ndim == 2
    etg_h, etg_w = synth.load_meta(tiny, 13)["etg_size"]
    assert run.etg_frame(5).shape == (etg_h, etg_w, 3)
    # subsequences: the reader's 0-based ranges are the truth's episodes.
    sub = ds.subsequences()
    for r in TINY["runs"]:
        want = [tuple(e) for e in synth.load_meta(tiny, r)["episodes"]]
        got = [(int(a), int(b), t) for a, b, t in sub[sub.run == r][["start", "end", "type"]].itertuples(index=False)]
        assert got == want
    # speed/course as written equal the truth (2 decimals).
    fr = synth.load_frames(tiny, 13)
    assert np.allclose(sc["speed_kmh"], fr["speed_kmh"], atol=0.006)


@pytest.mark.slow
def test_two_generations_are_identical(tiny, tmp_path):
    other = tmp_path / "again"
    synth.generate(other, workers=2, progress=False, **TINY)
    assert _digest(other) == _digest(tiny)
    # A run's content does not depend on the other runs generated.
    alone = tmp_path / "alone"
    synth.generate(alone, runs=[13], frames_per_run=12, scale=0.1, seed=3, workers=1, progress=False)
    a, b = _digest(alone), _digest(tiny)
    assert all(a[k] == b[k] for k in a if k.startswith("13/") or k.startswith("_truth/13/"))
    # Another seed gives another world.
    seed4 = tmp_path / "seed4"
    synth.generate(seed4, runs=[13], frames_per_run=12, scale=0.1, seed=4, workers=1, progress=False)
    assert _digest(seed4)["13/etg_samples.txt"] != b["13/etg_samples.txt"]


def _file_states(root: Path) -> dict[str, tuple[int, int, int]]:
    """Every path under ``root`` -> (inode, size, mtime in ns): a file rewritten in place or
    replaced by a rename changes its entry, a new one adds one."""
    return {str(p.relative_to(root)): (p.stat().st_ino, p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob("*"))}


@pytest.mark.slow
def test_resume_keeps_finished_runs_and_redoes_partial_ones(tiny, tmp_path):
    root = tmp_path / "resume"
    shutil.copytree(tiny, root)
    before = _digest(root)
    kept = (root / "02" / "video_garmin.avi").stat()
    # Simulate an interruption: run 13 lost its marker and a worker's temp folder was left over.
    (root / "13" / ".complete").unlink()
    (root / "13" / "video_etg.avi").write_bytes(b"half")
    (root / ".tmp_13_999").mkdir()
    (root / ".tmp_13_999" / "junk").write_text("x")
    assert not synth.is_complete(root, **TINY)
    synth.generate(root, workers=1, progress=False, **TINY)
    assert _digest(root) == before
    assert not (root / ".tmp_13_999").exists()
    now = (root / "02" / "video_garmin.avi").stat()
    assert (now.st_ino, now.st_mtime_ns) == (kept.st_ino, kept.st_mtime_ns)
    # A second call with the same arguments does nothing: no file written, replaced or added
    # (its speed is a figure of benchmarks/bench_synth.py, not an assertion under load).
    on_disk = _file_states(root)
    synth.generate(root, workers=1, progress=False, **TINY)
    assert _file_states(root) == on_disk
    # Other parameters for an existing root are refused.
    with pytest.raises(ValueError, match="another root"):
        synth.generate(root, runs=[2], frames_per_run=13, scale=0.1, seed=3, progress=False)


def test_oracle_maps_come_from_the_true_gaze(tiny):
    run = data.open_dataset(tiny).run(2)
    fr = synth.load_frames(tiny, 2)
    meta = synth.load_meta(tiny, 2)
    with np.load(tiny / "_truth" / "02" / "gaze.npz") as z:
        world, frame_gar = z["world"], z["frame_gar"]
    h, w = meta["roof_size"]
    valid = np.isfinite(world).all(1)
    for t in (0, 6, 11):
        sel = valid & (np.abs(frame_gar - t) <= 12)
        pc = (world[sel] - fr["roof_C"][t]) @ fr["roof_R"][t].T
        uv = pc[:, :2] / pc[:, 2:3] * np.diag(fr["roof_K"])[:2] + fr["roof_K"][:2, 2]
        want = synth.fixation_map(uv[pc[:, 2] > 0.15], (h, w), meta["sigma_px"])
        got = run.saliency_frame(t).astype(float) / 255
        assert got.max() > 0.9
        assert np.abs(got - want).mean() < 0.02
    # The true roof gaze of a sample lies where its world point projects in its own frame.
    with np.load(tiny / "_truth" / "02" / "gaze.npz") as z:
        k = int(np.where(valid)[0][5])
        f = int(z["frame_gar"][k])
        pc = (world[k] - fr["roof_C"][f]) @ fr["roof_R"][f].T
        uv = pc[:2] / pc[2] * np.diag(fr["roof_K"])[:2] + fr["roof_K"][:2, 2]
        assert np.allclose(uv, z["roof_xy"][k], atol=0.01)


def test_written_gaze_is_the_measured_glasses_gaze(tiny):
    gz = data.open_dataset(tiny).run(2).gaze()
    with np.load(tiny / "_truth" / "02" / "gaze.npz") as z:
        true_xy, event = z["etg_xy"], z["event"]
    blink = event == "Blink"
    assert gz["x"][blink].isna().all()
    ok = gz["x"].notna().to_numpy() & np.isfinite(true_xy[:, 0])
    err = np.hypot(gz["x"][ok] - true_xy[ok, 0], gz["y"][ok] - true_xy[ok, 1])
    # Measurement noise is small outside error episodes (0.25 deg ~ 0.4 px at this scale).
    assert np.median(err) < 2.0


@pytest.fixture(scope="module")
def sift_world(tmp_path_factory) -> Path:
    """Eight frames of run 2 (daytime highway) at 480x270 (roof) and 240x180 (glasses)."""
    root = tmp_path_factory.mktemp("sift") / "world"
    synth.generate(root, runs=[2], frames_per_run=8, scale=0.25, seed=0, workers=1, progress=False)
    return root


@pytest.mark.slow
@pytest.mark.parametrize("max_height", [540, 150])
def test_sift_registers_glasses_to_roof(sift_world, max_height):
    """The library's own SIFT path (``homography.detect`` / ``register``) on glasses / roof pairs
    of a daytime highway run, against the truth: the homography the generator fitted to the two
    views (``H_etg_to_roof``) and the true roof position of every gaze sample.

    ``max_height=540`` is the original setting (no downscaling at this 270-row size);
    ``max_height=150`` detects on the roof frame at 0.556 and on the glasses frame at 0.833 of
    their size, so the points must be mapped back to each video's own pixels with its own scale.

    The views are not related by a true homography (the scene has depth, the cameras different
    centres): the truth's least-squares homography itself misses the true gaze points by 6.5 px
    (median) and fits its own points with an RMS of 4.6-6.2 px on these frames. So the
    agreement with it is bounded by that, and the gaze-point errors are the tight check.
    """
    run = data.open_dataset(sift_world).run(2)
    fr = synth.load_frames(sift_world, 2)
    truth = load_run_truth(sift_world, 2)
    params = homography.RegistrationParams(max_height=max_height)
    probe = np.array([[80.0, 60.0], [160.0, 60.0], [120.0, 90.0]])  # glasses px (240x180)
    probe_errors, gaze_errors = [], []
    for t in range(8):
        roof = run.garmin_frame(t)
        glasses = run.etg_frame(int(fr["etg_frame_of_gar"][t]))
        est = homography.register(homography.detect(glasses, params),
                                  homography.detect(roof, params), params)
        assert est.ok and est.inliers >= 8, (t, est.matches, est.inliers)  # measured >= 9 (generator 1.4; 12 on 1.3)
        probe_errors.append(np.linalg.norm(homography.apply(est.H, probe)
                                           - homography.apply(fr["H_etg_to_roof"][t], probe),
                                           axis=1).mean())
        samples = (truth.frame_gar == t) & np.isfinite(truth.etg_xy).all(axis=1)
        assert samples.any()
        gaze_errors.append(np.linalg.norm(homography.apply(est.H, truth.etg_xy[samples])
                                          - truth.roof_xy[samples], axis=1))
    probe_errors = np.array(probe_errors)
    gaze_errors = np.concatenate(gaze_errors)
    assert gaze_errors.size == 20 and np.isfinite(gaze_errors).all()
    # Measured (px at 480x270), max_height 540 / 150: mean probe distance to the truth's
    # homography per frame at most 7.96 / 8.95, median over frames 7.34 / 7.43.
    assert probe_errors.max() < 10.0 and np.median(probe_errors) < 8.0, probe_errors
    # Measured: true gaze points through the estimate vs their true roof positions, median
    # 1.24 / 1.09, max 4.19 / 2.38 (1.19 / 1.08, 4.16 / 2.36 before detect removed SIFT's
    # 0.25 px offset: within the parallax these views carry).
    assert np.median(gaze_errors) < 1.6 and gaze_errors.max() < 5.0, gaze_errors


def test_cli(tmp_path, capsys):
    from dreyeve.synth.__main__ import main

    main(["--root", str(tmp_path / "cli"), "--runs", "2", "--frames", "6", "--scale", "0.1", "--seed", "0",
          "--workers", "1", "--no-progress"])
    assert "done" in capsys.readouterr().out
    assert synth.is_complete(tmp_path / "cli", runs=[2], frames_per_run=6, scale=0.1, seed=0)
    assert not synth.is_complete(tmp_path / "cli", runs=[2, 3], frames_per_run=6, scale=0.1, seed=0)


@pytest.mark.slow
def test_a_corrupted_committed_file_is_regenerated(tiny, tmp_path):
    """A rerun verifies the committed files (sizes and checksums in the marker), not the marker
    alone: a video cut in half, or a truth file edited, makes the run be generated again."""
    root = tmp_path / "corrupt"
    shutil.copytree(tiny, root)
    before = _digest(root)
    video = root / "02" / "video_garmin.avi"
    video.write_bytes(video.read_bytes()[: video.stat().st_size // 2])
    flow = root / "_truth" / "13" / "flow.npz"
    flow.write_bytes(flow.read_bytes()[:-10] + b"0123456789")
    assert not synth.is_complete(root, **TINY)
    synth.generate(root, workers=1, progress=False, **TINY)
    assert _digest(root) == before


@pytest.mark.slow
def test_root_files_list_every_run_present(tmp_path):
    """Without its generation record, a rerun of a subset keeps the other runs' sub-sequences
    and missing frames; a rerun with other settings is refused by the runs' own markers."""
    root = tmp_path / "subset"
    settings = dict(frames_per_run=80, scale=0.1, seed=0, workers=1, progress=False)
    synth.generate(root, runs=[2, 13], **settings)  # run 13 has an acting sub-sequence
    subsequences = (root / "subsequences.txt").read_text()
    assert any(line.startswith("13\t") for line in subsequences.splitlines())
    (root / "_truth" / "generation.json").unlink()
    (root / "subsequences.txt").unlink()
    synth.generate(root, runs=[2], **settings)
    assert (root / "subsequences.txt").read_text() == subsequences
    (root / "_truth" / "generation.json").unlink()
    with pytest.raises(ValueError, match="no generation record but run 02 was generated with"):
        synth.generate(root, runs=[2], **{**settings, "seed": 4})


def _descendants(pid: int) -> set[int]:
    found, todo = set(), [pid]
    while todo:
        parent = todo.pop()
        for task in Path(f"/proc/{parent}/task").glob("*"):
            try:
                children = (task / "children").read_text().split()
            except OSError:
                continue
            for child in map(int, children):
                if child not in found:
                    found.add(child)
                    todo.append(child)
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_workers_die_with_a_killed_parent(tmp_path):
    """SIGKILL of a generation's parent with 2 workers leaves no process behind within 10 s."""
    import signal
    import subprocess
    import sys

    root = tmp_path / "killed"
    parent = subprocess.Popen(
        [sys.executable, "-m", "dreyeve.synth", "--root", str(root), "--runs", "2,13,38,44",
         "--frames", "40", "--scale", "0.1", "--seed", "0", "--workers", "2", "--no-progress"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 60
    workers: set[int] = set()
    while time.time() < deadline and len(workers) < 2:
        workers = {p for p in _descendants(parent.pid)
                   if "spawn_main" in Path(f"/proc/{p}/cmdline").read_bytes().decode(
                       errors="replace")} if parent.poll() is None else workers
        time.sleep(0.2)
    assert len(workers) >= 2, "the generation did not start its workers"
    everyone = _descendants(parent.pid)
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.time() + 10
    while time.time() < deadline and any(_alive(p) for p in everyone):
        time.sleep(0.2)
    assert not [p for p in everyone if _alive(p)]
