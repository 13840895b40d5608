"""Fixation maps from the raw release (thesis Sec. 3.1.2): SIFT homographies (``homography``), the
registration of a whole run (``registration``), the Eq. 3.1 renderer (``render``), the pipeline
from gaze samples to maps with its cache (``pipeline``), attention drifts (``drifts``), checks
against the synthetic world's truth (``truth_checks``), the full release's projected cost
(``projection``) and figures (``plots``)."""
