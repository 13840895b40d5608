"""A plain read-back of a generated world: the release files parsed with string operations only.

Deliberately independent of :mod:`dreyeve.data` (no shared parser, literal rates and names), so the
reader and the writer check each other.
"""

from __future__ import annotations

from pathlib import Path

from .design import DESIGN, design_text


def check_dataset(root, runs=None) -> dict:
    """Read the release files back in plain Python and check their formats and counts.

    Raises AssertionError naming the file on the first problem; returns per-run counts
    {run: {'frames', 'etg_frames', 'samples'}}. Video frame counts are read with OpenCV.
    """
    import cv2

    root = Path(root)
    assert (root / "dr(eye)ve_design.txt").read_text() == design_text(), "dr(eye)ve_design.txt"
    runs = runs or [d.run for d in DESIGN if (root / f"{d.run:02d}").is_dir()]
    out = {}
    for line in (root / "subsequences.txt").read_text().splitlines():
        r, a, b, t = line.split("\t")
        assert int(a) >= 1 and int(b) >= int(a) and t in "kiue", f"subsequences.txt: {line!r}"
    for line in (root / "missing_gt.txt").read_text().splitlines():
        r, f = line.split("\t")
        int(r), int(f)
    for run in runs:
        d = root / f"{run:02d}"
        rows = (d / "speed_course_coord.txt").read_text().splitlines()
        n = len(rows)
        for i, row in enumerate(rows):
            f = row.split("\t")
            assert len(f) == 5 and int(f[0]) == i, f"{d}/speed_course_coord.txt line {i + 1}"
            assert 0 <= float(f[2]) < 360
            assert (f[3] != "") == (i % 25 == 0) and (f[4] != "") == (i % 25 == 0)
        lines = (d / "etg_samples.txt").read_text().splitlines()
        assert lines[0] == "frame_etg frame_gar X Y event_type code", f"{d}/etg_samples.txt header"
        n_etg = int(round(n * 30 / 25))
        assert len(lines) - 1 == 2 * n_etg, f"{d}/etg_samples.txt: {len(lines) - 1} samples"
        for k, line in enumerate(lines[1:]):
            fe, fg, x, y, ev, code = line.split(" ")
            assert int(fe) == k // 2 and int(fg) == min(int(k * 25 / 60), n - 1), f"{d}/etg_samples.txt line {k + 2}"
            assert ev in ("Fixation", "Saccade", "Blink", "-")
            assert (x == "NaN") == (y == "NaN")
        counts = {}
        for name, expect in (("video_garmin.avi", n), ("video_etg.avi", n_etg), ("video_saliency.avi", n)):
            cap = cv2.VideoCapture(str(d / name))
            counts[name] = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            cap.release()
            assert counts[name] == expect, f"{d}/{name}: {counts[name]} frames, expected {expect}"
        for name in ("mean_frame.png", "mean_gt.png"):
            assert cv2.imread(str(d / name)) is not None, f"{d}/{name}"
        out[run] = {"frames": n, "etg_frames": n_etg, "samples": len(lines) - 1}
    return out
