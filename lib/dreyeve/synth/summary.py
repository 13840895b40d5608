"""Tables of the synthetic-world notebook, computed from the release files through the reader
(so they apply to real data as well): trajectory shares (thesis Table 3.5) and annotated shares."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .motion import THESIS_TABLE_3_5, trajectory_labels


def trajectory_table(dataset) -> pd.DataFrame:
    """Share of still / straight / curving garmin frames per landscape (fractions), with the
    thesis's Table 3.5 values in separate ``thesis_*`` columns (references, not results)."""
    labels: dict[str, list[np.ndarray]] = {}
    for r in dataset.runs:
        run = dataset.run(r)
        sc = run.speed_course()
        labels.setdefault(run.design.landscape, []).append(
            trajectory_labels(sc["speed_kmh"].to_numpy(), sc["course_deg"].to_numpy()))
    rows = []
    for land in sorted(labels):
        lab = np.concatenate(labels[land])
        ref = THESIS_TABLE_3_5.get(land, (np.nan,) * 3)
        rows.append({"landscape": land, "still": np.mean(lab == "still"), "straight": np.mean(lab == "straight"),
                     "curving": np.mean(lab == "curving"), "frames": lab.size, "thesis_still": ref[0],
                     "thesis_straight": ref[1], "thesis_curving": ref[2]})
    return pd.DataFrame(rows).set_index("landscape")


def annotated_share_table(dataset) -> pd.DataFrame:
    """Share of garmin frames inside annotated sub-sequences, per type (k, i, u, e) and in total."""
    sub = dataset.subsequences()
    runs = dataset.runs
    total = sum(dataset.run(r).n_frames for r in runs)
    marks = {r: np.full(dataset.run(r).n_frames, "", dtype="<U1") for r in runs}
    for row in sub.itertuples(index=False):
        if row.run in marks:
            marks[row.run][int(row.start):int(row.end) + 1] = row.type
    allm = np.concatenate([marks[r] for r in runs]) if runs else np.zeros(0, "<U1")
    rows = [{"type": t, "frames": int(np.sum(allm == t)), "share": float(np.mean(allm == t)) if total else np.nan}
            for t in ("k", "i", "u", "e")]
    rows.append({"type": "total", "frames": int(np.sum(allm != "")),
                 "share": float(np.mean(allm != "")) if total else np.nan})
    return pd.DataFrame(rows).set_index("type")
