# Profile `paper`: the real DR(eye)VE release at the thesis's settings.
# Point dataset_root at your download (the folder holding dr(eye)ve_design.txt and 01..74/),
# or leave it empty and export DREYEVE_ROOT=/path/to/DREYEVE_DATA.

dataset_source: external           # never written by this project
skip_notebooks: [01_synthetic_world, 11_vehicle_world]  # document the synthetic worlds only
dataset_root: ""
seed: 0
dask_scheduler: ""                 # address of an existing dask cluster (tcp://host:8786) for the per-run stages; empty: a local cluster, one process per core

# 00_dataset_overview
sample_runs: 6
sample_frame_fraction: 0.5
progress: true

# 03_metrics_and_baselines
n_bootstrap: 1000
gaussian_sigma_frac: 0.25
mean_map_step: 5

# 02_fixation_maps
workers: 0
registration_equalise: false
map_step: 5
transfer_runs: 0
ablation_runs: 3

# 04_attention_analysis
map_source: release                # release: video_saliency.avi; pipeline: maps of 02
analysis_height: 135
analysis_width: 240
frame_step: 5
segmentation_source: probability_maps
segmentation_dir: ""               # probability maps <dir>/<run:02d>/<frame:06d>.npz (real data)
example_run: 2
strip_step: 30
strip_rows: 8
trend_tau_cut: 0.5
trajectory_tolerance_pp: 10.0
vp_cut_frac: 0.1

# 01_synthetic_world
synthetic_example_run: 2

# 05_model_inputs
flow_method: dis                   # OpenCV estimator of the flow inputs: dis or farneback
dis_preset: medium                 # DIS preset: ultrafast, fast or medium
compare_flow_methods: false        # measure every estimator against the true motion field (synthetic only)
segmentation_kind: files          # segmentation inputs: probability files under ROOT/segmentation (no weights can be downloaded)
segmentation_step: 25              # every n-th frame of each run enters the segmentation quality
example_clips: 3                   # clips shown in Fig. 3.15
clip_full_size: 448                # side (px) of the last frame and the refined target (paper 448)
clip_precrop_size: 256             # side (px) of the frames the cropped stream is cut from (paper 256)
clip_stream_size: 112              # side (px) of the resized and cropped streams (paper 112)
crop_runs: 2                       # training runs whose samples show the crop policy's effect
crop_samples: 300                  # training samples drawn for the target-centre histograms

# 06_coarse_fine and 07_multibranch: the models at the thesis's settings (a GPU is used when present)
model_preset: paper                # architecture: paper (the thesis's C3D) fast (C3D on every 2nd frame) or separable
model_width: 1.0                   # channel multiplier of every layer (paper 1.0: C3D 64..512)
model_input_scale: 1.0               # RGB and flow inputs times this before the first layer (1.0: the original scale, as C3D's weights expect; 1/128 trains faster from scratch)
train_batch_size: 32               # clips per step of COARSE, COARSE+FINE and each branch (thesis 32; the released code 16)
train_learning_rate: 0.0001        # Adam (thesis 1e-4)
train_steps_per_epoch: 512         # steps per epoch (the released code's 512)
train_epochs: 20                   # epochs at most (thesis: until convergence, code 20)
train_val_samples: 1024            # validation clips per epoch, evenly spaced (0: all)
early_stopping_patience: 4         # epochs without a better validation loss before training stops
finetune_batch_size: 4             # clips per step of the multi-branch fine-tuning (thesis 4)
finetune_learning_rate: 0.00001    # Adam during the fine-tuning (thesis 1e-5)
finetune_steps_per_epoch: 512      # steps per fine-tuning epoch
finetune_epochs: 10                # fine-tuning epochs at most
train_processes: 1                 # training processes (torchrun, DistributedDataParallel); one per GPU
eval_batch_size: 8                 # clips per forward pass when predicting the test frames
keras_weights: ""                  # an original Keras 1 .h5 (C3D Sports-1M or DR(eye)VE) for the encoders; paper preset at width 1 only
example_frames: 4                  # test frames of Figs. 3.13 and 3.20
fast_width: 1.0                    # 07: channel multiplier of the fast preset's multi-branch model
realtime_clips_per_s: 25.0         # 07: the CPU-real-time target of the fast preset (clips/s on 2 cores)

# 10_perceptual_experiment
stimulus_clips: 400                # clips in the stimulus pool (thesis Sec. 3.4.1)
stimulus_clip_frames: 1000         # frames per clip at 25 fps: 40 s
stimulus_height: 540               # frames foveated and encoded at (1080x1920 halved, as the experiment)
stimulus_width: 960
stimulus_codec: vp8                # WebM codec: vp8 or vp9 (VP9 encodes ~5x slower here)
stimulus_map_step: 1               # a map every n frames, held in between (1: every frame, as the experiment)
stimulus_prediction: multi_branch  # source of the prediction clips: multi_branch (notebook 07's model) or a stand-in: mean_train_gt, gaussian
answers_export: ""                 # CSV export of real participants' answers; empty: simulated participants
simulated_participants: 50         # simulated participants answering the server (thesis 50 people)
simulation_concurrency: 8          # simulated participants answering at once
speed_frames: 8                    # 540x960 frames of the foveation speed measurement
kept_pairs_step: 25                # every n-th frame of each clip in the paired kept-resolution comparison

# 08_competitors_and_ablation and 09_model_analysis (the competitors train with the train_* keys above)
mlnet_width: 1.0                   # channel multiplier of the MLNet-like network (1.0: VGG's 64..512)
rmdn_width: 1.0                    # channel multiplier of the RMDN-like encoder and LSTM (1.0: C3D, 256 units)
rmdn_steps: 8                      # clips per RMDN sequence (the LSTM's time steps; a choice of this project)
rmdn_batch_size: 4                 # sequences per RMDN step: 4 x rmdn_steps 8 = 32 clips, as many as a branch's step (train_batch_size)
rmdn_stride: 8                     # frames between the ends of consecutive clips of a sequence
ablation_segmentation: ""          # the real release has no oracle segmentation: the second ablation is skipped
semantic_frame_step: 5             # 09: every n-th evaluated test frame enters Fig. 3.23
svm_frame_step: 15                 # 09: candidate clips of Fig. 3.24, every n-th frame of each test run
svm_max_clips_per_action: 1250     # 09: clips per action after balancing (thesis: 5000 clips in all)
svm_folds: 5                       # 09: folds of the run-grouped cross-validation of the SVM
expected_map_draws: 32             # 09: unused on the real data (the ceiling needs the synthetic world's truth)

# 02_fixation_maps: registration speed and the full-release projection (issue 14)
registration_features: 0         # SIFT keypoints kept per frame, strongest first; 0: all (the original pipeline)
registration_max_height: 540       # SIFT on frames at most this many rows (the original: half of 1080p)
projection_frames: 6              # garmin frames timed per stage at the release resolution (release_projection table)

# 11_vehicle_world: skipped on paper (see skip_notebooks); the vehicle world is synthetic on
# every profile, so these are the default profile's sizes
vehicle_models_per_family: 40      # models per family (issue 25: at least 40)
vehicle_grid_views: 12             # Sec. 4.3.3 rig: (camera, target) pairs per model
vehicle_grid_image_px: 128         # pose rig image side (the original renderer's 128)
vehicle_turntable_elevations: [10.0, 30.0]  # degrees, 12 azimuths each
vehicle_turntable_distances: [3.0] # multiples of the model's length
vehicle_turntable_image_px: 128    # turntable image side (thesis Sec. 4.4: 128)
vehicle_workers: 0                 # 0: one process per CPU core
vehicle_gallery_per_family: 6      # models per family in the gallery
vehicle_traffic_locations: 4       # Sec. 4.1 traffic cameras: locations (thesis 4)
vehicle_traffic_cameras: 2         # static cameras per location
vehicle_traffic_fleet: 6           # identities through every location
vehicle_traffic_frames: 40         # frames per camera at 10 fps
vehicle_sva_runs: 4                # Sec. 4.2 pairs: runs (thesis 300)
vehicle_sva_frames: 10             # frame pairs per run
vehicle_rig_width_px: 320          # traffic and pair frame width (16:9; thesis 1920)
