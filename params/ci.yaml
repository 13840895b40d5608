# Profile `ci`: seconds to minutes, executed by `make test`.
# Flat keys shared by all notebooks: each notebook receives those its parameters cell declares.
# Per-notebook overrides may go in params/ci/<notebook>.yaml.

# Dataset: where it lives and how the runner makes it when missing (see dreyeve.profiles).
dataset_source: fixture            # tiny release-layout fixture (dreyeve.fixture)
dataset_root: data/fixture/ci      # relative to the repository root
seed: 0                            # one seed for everything random

# 00_dataset_overview
sample_runs: 2
sample_frame_fraction: 0.5
progress: false

# 03_metrics_and_baselines
n_bootstrap: 200
gaussian_sigma_frac: 0.25
mean_map_step: 5
