# Profile `ci`: every notebook in seconds to minutes, executed by `make test`.
#
# A delta on params/base.yaml: this file holds only what differs from base.yaml (the default
# profile's values), each line saying why; every other key is base.yaml's.
# Merged shallowly: base.yaml, then this file, then params/ci/<notebook>.yaml if present.
# The dataset keys (dataset_source, dataset_root, synthetic_*, skip_notebooks) are each profile's
# own and set here only; any other key set here must be in base.yaml.

# runner: the dataset, and how the runner makes it when missing (dreyeve.study.profiles)
dataset_source: synthetic          # the synthetic DR(eye)VE world (dreyeve.synth), generated when missing
dataset_root: data/synthetic/ci    # the world's folder, relative to the repository root
synthetic_runs: [2, 7, 8, 39, 48, 52]  # train and test, all landscapes, night and rain; test runs with acting frames
synthetic_frames_per_run: 80       # roof frames per run (25 fps): 3.2 s, enough for 16-frame clips
synthetic_scale: 0.25              # as default: the same 480x270 / 240x180 videos, so 02's SIFT settings carry over
synthetic_workers: 0               # generator processes; 0: one per CPU core

# 00_dataset_overview
sample_runs: 2                     # a small world: two runs fill the grid

# 02_fixation_maps
transfer_runs: 2                   # fewer registrations: the comparison's cost grows with every pair
ablation_runs: 1                   # one night run shows the CLAHE effect
projection_frames: 2               # timing only: two frames give the order of magnitude

# 03_metrics_and_baselines
n_bootstrap: 200                   # intervals for a smoke run need not be tight

# 05_model_inputs
clip_full_size: 32                 # half default's sides: clips cached and trained on in seconds
clip_precrop_size: 32              # half default's
clip_stream_size: 16               # half default's
crop_runs: 3                       # half the runs of default for the crop histograms
crop_samples: 100                  # a third of default's samples

# 06_coarse_fine
model_width: 0.0625                # half default's channels: seconds of training per model
train_batch_size: 4                # half default's: fits the small world's few clips
train_steps_per_epoch: 4           # a few steps prove training runs, not that it converges
train_epochs: 2                    # two epochs: validation and the best-epoch choice run twice
train_val_samples: 8               # a small validation set, evenly spaced
eval_batch_size: 16                # smaller batches for the smaller clips
example_frames: 2                  # two test frames show the figures' layout

# 07_multibranch
finetune_batch_size: 2             # half default's, as train_batch_size
finetune_steps_per_epoch: 4        # a few steps prove the fine-tuning runs
finetune_epochs: 1                 # one epoch
fast_width: 0.0625                 # as model_width
expected_map_draws: 6              # a rough ceiling is enough for a smoke run
gap_grid_sides: [4, 8]             # two grids make the gap study's rows
gap_variants: [{name: fast_preset, changes: {model_preset: fast}, note: the fast preset}]  # one variant exercises the table of what was tried

# 08_competitors_and_ablation
mlnet_width: 0.0625                # as model_width
rmdn_width: 0.0625                 # as model_width
rmdn_steps: 2                      # 2 x rmdn_batch_size 2 = 4 clips per step, as train_batch_size

# 09_model_analysis
semantic_frame_step: 1             # every evaluated frame: the small world has few
svm_frame_step: 5                  # fewer candidate clips: the SVM is only exercised
svm_max_clips_per_action: 20       # a few clips per action
svm_folds: 3                       # the six-run world has few test runs to fold

# 10_perceptual_experiment
stimulus_clips: 12                 # a small pool, encoded in seconds
stimulus_clip_frames: 24           # the ci runs hold acting-free windows of 24 frames (not 75)
simulated_participants: 50         # the thesis's 50 people: enough answers for the tables
speed_frames: 4                    # timing only
kept_pairs_step: 4                 # the short clips need a denser sampling for enough pairs

# 11_vehicle_world
vehicle_models_per_family: 4       # a medoid plus one model each for train, val and test
vehicle_grid_views: 2              # a couple of rig views per model: the rig is only exercised
vehicle_grid_image_px: 64          # small renders, seconds in all
vehicle_turntable_elevations: [10.0]  # one elevation is enough for a smoke run
vehicle_turntable_image_px: 64     # small renders
vehicle_workers: 1                 # in the notebook's process: a cluster would cost more than it saves
vehicle_gallery_per_family: 2      # a short gallery
vehicle_traffic_locations: 2       # two locations still exercise matching across locations
vehicle_traffic_cameras: 1         # one camera per location
vehicle_traffic_fleet: 2           # two identities
vehicle_traffic_frames: 4          # a few frames per camera
vehicle_sva_runs: 1                # one run of pairs
vehicle_sva_frames: 4              # a few pairs
vehicle_rig_width_px: 128          # small frames

# 12_pose_rasterizer
pose_extra_views: 10               # a few extra views: the encoder is only exercised
pose_input_px: 32                  # small masks
pose_width_scale: 0.125            # an eighth of the widths: the encoder trains in seconds
pose_epochs: 3                     # a few epochs prove the fit runs
pose_patience: 2                   # as few as the epochs
pose_triangles: 300                # fewer triangles per render
pose_refine_steps: 6               # a few steps prove the refinement runs
pose_refine_px: 32                 # small renders
pose_render_mesh_triangles: 300    # render meshes as small as the triangles drawn
pose_nano_steps: 15                # a few steps prove the nano-CNN's fit runs
pose_nano_examples: 24             # a few training images
pose_refine_examples: 6            # the ci world's test images
pose_resolutions: [16, 32]         # two resolutions make a table
pose_resolution_examples: 3        # a few images per resolution
pose_variant_examples: 3           # a few images per variant
pose_noise_px: [2]                 # one noisy-mask variant
pose_ablation: false               # the ablation's settings are exercised by the unit tests; ci stays within 30 s
pose_fidelity_resolutions: [16, 32, 64]  # small renders
pose_fidelity_examples: 2          # two images
pose_triangle_counts: [100, 0]     # two counts
pose_bootstrap: 200                # rough intervals are enough for a smoke run
pose_overlay_examples: 2           # two examples
pose_scene_objects: 2              # a two-vehicle scene

# 13_birdseye
birdseye_parts: 3                  # three one-run parts: one run for each split
birdseye_crop_px: 16               # tiny crops: the appearance branch is only exercised
birdseye_width_scale: 0.0625       # a sixteenth of Fig. 4.10's widths: the networks train in a second
birdseye_epochs: 3                 # a few epochs prove the fit runs
birdseye_patience: 2               # as few as the epochs
birdseye_bootstrap: 200            # rough intervals are enough for a smoke run
birdseye_example_frames: 2         # two frames per figure

# 14_reid
reid_locations: 2                  # two locations still exercise matching across locations
reid_cameras: 1                    # one camera per location
reid_fleet: 3                      # a few identities at both locations
reid_distractors: 2                # and a couple at one
reid_frames: 24                    # each vehicle crosses the ROI in a couple of seconds
reid_width_px: 160                 # small frames
reid_min_tracklet: 3               # short clips make short tracklets
reid_crop_px: 16                   # tiny crops: the network is only exercised
reid_cnn_width: 8                  # a narrow CNN trains in seconds
reid_epochs: 2                     # a couple of epochs prove the fit runs
reid_triplets_per_epoch: 640       # ten steps per epoch
reid_bootstrap: 200                # rough intervals are enough for a smoke run

# 15_novel_views
novelview_image_px: 32             # tiny images: every fit takes seconds
novelview_width: 4                 # narrow networks: the fits are only exercised
novelview_epochs: 2                # a couple of epochs prove the fit runs
novelview_encdec_epochs: 2         # as the ICN
novelview_feature_epochs: 2        # as the ICN
novelview_batch_size: 8            # the ci world has a few dozen training views
novelview_source_azimuths: [30.0, 210.0]  # two sources per test model halve the evaluation
novelview_bootstrap: 200           # rough intervals are enough for a smoke run
novelview_examples: 2              # two rows per figure
