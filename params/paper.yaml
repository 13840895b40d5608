# Profile `paper`: the real DR(eye)VE release at the thesis's settings.
# Point dataset_root at your download (the folder holding dr(eye)ve_design.txt and 01..74/),
# or leave it empty and export DREYEVE_ROOT=/path/to/DREYEVE_DATA.

dataset_source: external           # never written by this project
dataset_root: ""
seed: 0

# 00_dataset_overview
sample_runs: 6
sample_frame_fraction: 0.5
progress: true

# 03_metrics_and_baselines
n_bootstrap: 1000
gaussian_sigma_frac: 0.25
mean_map_step: 5
