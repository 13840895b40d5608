# Profile `default`: the main job, on the synthetic DR(eye)VE world (make reproduce).
#
# A delta on params/base.yaml: this file holds only what differs from base.yaml, each line saying
# why; every other key is base.yaml's (whose values are this profile's: the notebooks' defaults).
# Merged shallowly: base.yaml, then this file, then params/default/<notebook>.yaml if present.
# The dataset keys (dataset_source, dataset_root, synthetic_*, skip_notebooks) are each profile's
# own and set here only; any other key set here must be in base.yaml.

# runner: the dataset, and how the runner makes it when missing (dreyeve.study.profiles)
dataset_source: synthetic          # the synthetic DR(eye)VE world (dreyeve.synth), generated when missing
dataset_root: data/synthetic/default  # the world's folder, relative to the repository root
synthetic_runs: all                # the 74 runs of thesis Tables 3.3/3.4
synthetic_frames_per_run: 300      # roof frames per run: 12 s at 25 fps
synthetic_scale: 0.25              # of the release's 1920x1080: a 480x270 roof camera, 240x180 glasses
synthetic_workers: 0               # generator processes; 0: one per CPU core


# 05_model_inputs (issue 30's gap study in notebook 07: at 32-px streams the branches' COARSE ends
# on a 4 x 4 map, and the ceiling seen through a grid that coarse scores below the mean training
# map; the crop keeps the thesis's ratio of about 2 between the precrop and the stream)
clip_full_size: 96                 # the last frame and the refined output (base 64)
clip_precrop_size: 96              # frames the cropped stream is cut from (base 64)
clip_stream_size: 48               # resized and cropped streams: a 6 x 6 coarse map (base 32: 4 x 4)

# 06_coarse_fine
model_preset: fast                 # C3D on every 2nd frame: buys the 48-px streams at about the 32-px paper preset's cost

# 07_multibranch
gap_variants: [{name: fast_dense, changes: {model_preset: fast_dense}, note: "encoder stride 4: a 12 x 12 coarse map"}, {name: epochs_16, changes: {train_epochs: 16}, note: "twice the steps (1,600)"}, {name: width_0.25, changes: {model_width: 0.25}, note: "twice the channels"}]  # the RGB branch with twice the coarse cells a side, trained twice as long, twice as wide (each 2-6 min)
