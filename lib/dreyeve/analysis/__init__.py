"""Where drivers look (thesis Secs. 3.1.2-3.1.3): the dataset overview (``overview``), the car's
trajectory (``trajectory``), the attention analyses (``attention``), the vanishing point
(``vanishing_point``), segmentation sources (``segmentation``) and their figures (``plots``).

Importing this package loads neither torch nor the synthetic world's renderer.
"""
