"""Tables of the synthetic-world notebook, computed from the release files through the reader
(so they apply to real data as well): trajectory shares (thesis Table 3.5) and annotated shares."""

from __future__ import annotations

import pandas as pd

from .. import overview


def trajectory_table(dataset) -> pd.DataFrame:
    """Share of still / straight / curving garmin frames per landscape (fractions), with the
    thesis's Table 3.5 values in separate ``thesis_*`` columns (references, not results).

    The same measurement as :func:`dreyeve.stats.trajectory_table` (which reports percent)."""
    from .. import stats  # stats reads the trajectory rule from this package: import late

    shares = stats.trajectory_table(stats.run_trajectories(dataset)).sort_index()
    for k in ("still", "straight", "curving"):
        shares[k] /= 100.0
        shares[f"thesis_{k}"] /= 100.0
    columns = ["still", "straight", "curving", "frames",
               "thesis_still", "thesis_straight", "thesis_curving"]
    return shares[columns]


#: Kept here for the synthetic-world notebook; the computation is the reader-level one.
annotated_share_table = overview.annotated_shares
