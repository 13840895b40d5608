# Profile `paper`: the real DR(eye)VE release at the thesis's settings.
# Point dataset_root at your download (the folder holding dr(eye)ve_design.txt and 01..74/),
# or leave it empty and export DREYEVE_ROOT=/path/to/DREYEVE_DATA.
#
# A delta on params/base.yaml: this file holds only what differs from base.yaml (the default
# profile's values, sized for the synthetic world on 2 cores), each line saying why; every other
# key is base.yaml's. Merged shallowly: base.yaml, then this file, then
# params/paper/<notebook>.yaml if present. The dataset keys (dataset_source, dataset_root,
# synthetic_*, skip_notebooks) are each profile's own and set here only; any other key set here
# must be in base.yaml.

# runner: the dataset (dreyeve.study.profiles)
dataset_source: external           # a real download, never written by this project
dataset_root: ""                   # empty: $DREYEVE_ROOT
skip_notebooks: [01_synthetic_world, 11_vehicle_world]  # they document the synthetic worlds only

# 00_dataset_overview
sample_runs: 6                     # the release's 74 runs: a larger grid
progress: true                     # hours-long stages: show progress bars

# 02_fixation_maps
registration_equalise: false       # the original pipeline (CLAHE rescued the synthetic night runs only)
registration_features: 0           # all keypoints, as the original pipeline
registration_max_height: 540       # the original: half of 1080p, both cameras at one height
transfer_runs: 0                   # the release's roof homographies are not known to compare against

# 04_attention_analysis
segmentation_source: files         # the release has no label truth: probability files (segmentation_dir, default ROOT/segmentation)
strip_rows: 8                      # the thesis's Fig. 3.8 strip

# 05_model_inputs
compare_flow_methods: false        # needs the synthetic world's true motion field
segmentation_kind: files           # probability files under ROOT/segmentation (no weights can be downloaded)
clip_full_size: 448                # the thesis's sizes
clip_precrop_size: 256             # the thesis's sizes
clip_stream_size: 112              # the thesis's sizes
crop_runs: 2                       # the release's frames are large: fewer runs for the histograms

# 06_coarse_fine (a GPU is used when present)
model_width: 1.0                   # the thesis's C3D, 64..512 channels
model_input_scale: 1.0             # the original scale, as C3D's weights expect
train_batch_size: 32               # the thesis's 32 (the released code 16)
train_learning_rate: 0.0001        # the thesis's 1e-4
train_steps_per_epoch: 512         # the released code's 512
train_epochs: 20                   # the released code's 20
train_val_samples: 1024            # a validation set in proportion to the release
early_stopping_patience: 4         # longer epochs: more patience before stopping
eval_batch_size: 8                 # 448-px clips: a smaller batch fits a GPU's memory

# 07_multibranch
finetune_learning_rate: 0.00001    # the thesis's 1e-5
finetune_steps_per_epoch: 512      # as train_steps_per_epoch
finetune_epochs: 10                # half the branches' epochs
fast_width: 1.0                    # as model_width

# 08_competitors_and_ablation
mlnet_width: 1.0                   # VGG's 64..512
rmdn_width: 1.0                    # C3D, 256 LSTM units
rmdn_steps: 8                      # longer sequences (a choice of this project)
rmdn_batch_size: 4                 # 4 x rmdn_steps 8 = 32 clips, as train_batch_size
rmdn_stride: 8                     # frames between the ends of consecutive clips at the release's length
ablation_segmentation: ""          # the release has no oracle segmentation: the second ablation is skipped

# 09_model_analysis
semantic_frame_step: 5             # the release's many test frames: every 5th is plenty
svm_frame_step: 15                 # as many candidate clips as the release's runs need
svm_max_clips_per_action: 1250     # 4 actions x 1250 = the thesis's 5000 clips

# 10_perceptual_experiment
stimulus_clips: 400                # the thesis's pool (Sec. 3.4.1)
stimulus_clip_frames: 1000         # the thesis's 40 s at 25 fps
stimulus_height: 540               # 1080x1920 halved, as the experiment
stimulus_width: 960                # 1080x1920 halved, as the experiment
simulated_participants: 50         # the thesis's 50 people
kept_pairs_step: 25                # 1000-frame clips: one frame a second gives enough pairs

# 13_birdseye (the synthetic vehicle world: no SVA release can be had here)
birdseye_parts: 75                 # 75 parts of 4 runs: the thesis's 300 runs (Table 4.1)
