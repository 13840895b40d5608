# Profile `default`: the main job, on the synthetic DR(eye)VE world (make reproduce).
# Flat keys shared by all notebooks: each notebook receives those its parameters cell declares.
# Per-notebook overrides may go in params/default/<notebook>.yaml.

# Dataset: where it lives and how the runner makes it when missing (see dreyeve.study.profiles).
dataset_source: synthetic          # the synthetic DR(eye)VE world (dreyeve.synth), generated when missing
dataset_root: data/synthetic/default
seed: 0
synthetic_runs: all                # the 74 runs of thesis Tables 3.3/3.4
synthetic_frames_per_run: 300      # 12 s per run at 25 fps
synthetic_scale: 0.25              # 480x270 roof camera, 240x180 glasses
synthetic_workers: 0
dask_scheduler: ""                 # address of an existing dask cluster (tcp://host:8786) for the per-run stages; empty: a local cluster, one process per core

# 00_dataset_overview
sample_runs: 4
sample_frame_fraction: 0.5
progress: false

# 03_metrics_and_baselines
n_bootstrap: 1000
gaussian_sigma_frac: 0.25
mean_map_step: 5

# 02_fixation_maps
workers: 0
registration_equalise: true   # CLAHE before SIFT: rescues the synthetic night runs (see 02)
map_step: 5
transfer_runs: 4
ablation_runs: 3

# 04_attention_analysis
map_source: release                # release: video_saliency.avi; pipeline: maps of 02
analysis_height: 135
analysis_width: 240
frame_step: 5
segmentation_source: synthetic
segmentation_dir: ""               # probability maps <dir>/<run:02d>/<frame:06d>.npz (real data)
example_run: 2
strip_step: 30
strip_rows: 5
trend_tau_cut: 0.5
trajectory_tolerance_pp: 10.0
vp_cut_frac: 0.1

# 01_synthetic_world
synthetic_example_run: 2

# 05_model_inputs
flow_method: dis                   # OpenCV estimator of the flow inputs: dis or farneback
dis_preset: medium                 # DIS preset: ultrafast, fast or medium
compare_flow_methods: true         # measure every estimator against the true motion field (synthetic only)
segmentation_kind: degraded       # segmentation inputs: oracle or degraded (synthetic world), files or model
segmentation_step: 25              # every n-th frame of each run enters the segmentation quality
example_clips: 3                   # clips shown in Fig. 3.15
clip_full_size: 64                 # side (px) of the last frame and the refined target (paper 448)
clip_precrop_size: 64              # side (px) of the frames the cropped stream is cut from (paper 256)
clip_stream_size: 32               # side (px) of the resized and cropped streams (paper 112)
crop_runs: 6                       # training runs whose samples show the crop policy's effect
crop_samples: 300                  # training samples drawn for the target-centre histograms

# 06_coarse_fine and 07_multibranch: the models (sizes chosen so that both train within 15 minutes on 2 cores)
model_preset: paper                # architecture: paper (the thesis's C3D) fast (C3D on every 2nd frame) or separable
model_width: 0.125                 # channel multiplier of every layer (paper 1.0: C3D 64..512)
model_input_scale: 0.0078125         # RGB and flow inputs times this before the first layer (1.0: the original scale, as C3D's weights expect; 1/128 trains faster from scratch)
train_batch_size: 8                # clips per step of COARSE, COARSE+FINE and each branch (thesis 32)
train_learning_rate: 0.001         # Adam (thesis 1e-4, from C3D's weights; from scratch on the ci world 120 steps reach CC 0.24 at 1e-3, 0.00 at 1e-4)
train_steps_per_epoch: 100         # steps per epoch (thesis code 512)
train_epochs: 8                    # epochs at most (thesis: until convergence, code 20); 4 x 50 steps left the multi-branch below the mean map (CC 0.52 vs 0.57), 8 x 100 reached 0.64
train_val_samples: 96              # validation clips per epoch, evenly spaced (0: all)
early_stopping_patience: 2         # epochs without a better validation loss before training stops
finetune_batch_size: 4             # clips per step of the multi-branch fine-tuning (thesis 4)
finetune_learning_rate: 0.0001     # Adam during the fine-tuning (thesis 1e-5: a tenth of the branches' rate)
finetune_steps_per_epoch: 20       # steps per fine-tuning epoch
finetune_epochs: 16                # fine-tuning epochs at most; early stopping ends it (paper preset 220 steps, fast 180); a cap of 4 stopped the fast preset at CC 0.592, 16 let it reach 0.623
train_processes: 1                 # training processes (torchrun, DistributedDataParallel); 1: in the notebook
eval_batch_size: 32                # clips per forward pass when predicting the test frames
keras_weights: ""                  # an original Keras 1 .h5 (C3D Sports-1M or DR(eye)VE) for the encoders; paper preset at width 1 only
example_frames: 4                  # test frames of Figs. 3.13 and 3.20
fast_width: 0.125                  # 07: channel multiplier of the fast preset's multi-branch model
realtime_clips_per_s: 25.0         # 07: the CPU-real-time target of the fast preset (clips/s on 2 cores)

# 10_perceptual_experiment
stimulus_clips: 60                 # clips in the stimulus pool (paper 400)
stimulus_clip_frames: 75           # frames per clip at 25 fps (paper 1000: 40 s; the synthetic runs are 300 frames)
stimulus_height: 270               # frames foveated and encoded at (paper 540x960)
stimulus_width: 480
stimulus_codec: vp8                # WebM codec: vp8 or vp9 (VP9 encodes ~5x slower here)
stimulus_map_step: 1               # a map every n frames, held in between (1: every frame, as the experiment)
stimulus_prediction: multi_branch  # source of the prediction clips: multi_branch (notebook 07's model) or a stand-in: mean_train_gt, gaussian
answers_export: ""                 # CSV export of real participants' answers; empty: simulated participants
simulated_participants: 200        # simulated participants answering the server (thesis 50 people)
simulation_concurrency: 8          # simulated participants answering at once
speed_frames: 8                    # 540x960 frames of the foveation speed measurement
kept_pairs_step: 5                 # every n-th frame of each clip in the paired kept-resolution comparison

# 08_competitors_and_ablation and 09_model_analysis (the competitors train with the train_* keys above)
mlnet_width: 0.125                 # channel multiplier of the MLNet-like network (1.0: VGG's 64..512)
rmdn_width: 0.125                  # channel multiplier of the RMDN-like encoder and LSTM (1.0: C3D, 256 units)
rmdn_steps: 4                      # clips per RMDN sequence (the LSTM's time steps)
rmdn_batch_size: 2                 # sequences per RMDN step: 2 x rmdn_steps 4 = 8 clips, as many as a branch's step (train_batch_size)
rmdn_stride: 5                     # frames between the ends of consecutive clips of a sequence
ablation_segmentation: oracle      # segmentation the S branch is retrained on for the second ablation ("": skip)
semantic_frame_step: 2             # 09: every n-th evaluated test frame enters Fig. 3.23
svm_frame_step: 1                  # 09: candidate clips of Fig. 3.24, every n-th frame of each test run (turns are rare: 19 LEFT clips at 5)
svm_max_clips_per_action: 150      # 09: clips per action after balancing (thesis 5000 clips in all)
svm_folds: 5                       # 09: folds of the run-grouped cross-validation of the SVM
expected_map_draws: 32             # 09: other gaze draws averaged into each frame's expected map (the ceiling; synthetic world only)

# 02_fixation_maps: registration speed and the full-release projection (issue 14)
registration_features: 500         # SIFT keypoints kept per frame, strongest first; 0: all (the original pipeline)
registration_max_height: 190       # SIFT on frames at most this many rows: the 270-row roof near the 180-row glasses (the original: 540, both cameras at one height); see 02
projection_frames: 6              # garmin frames timed per stage at the release resolution (release_projection table)

# 11_vehicle_world (Chapter 4's synthetic vehicle world)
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
