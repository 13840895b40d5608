"""Model inputs (thesis Sec. 3.3.1): optical flow (``flow``), semantic segmentation
(``segmentation``), and the 16-frame clip loader with its per-run caches (``clips``)."""
