# Profile `default`: the main job, on the synthetic DR(eye)VE world (make reproduce).
# Flat keys shared by all notebooks: each notebook receives those its parameters cell declares.
# Per-notebook overrides may go in params/default/<notebook>.yaml.

# Dataset: where it lives and how the runner makes it when missing (see dreyeve.profiles).
dataset_source: fixture
dataset_root: data/synthetic/default
seed: 0

# 00_dataset_overview
sample_runs: 4
sample_frame_fraction: 0.5
progress: false

# 03_metrics_and_baselines
n_bootstrap: 1000
gaussian_sigma_frac: 0.25
mean_map_step: 5
