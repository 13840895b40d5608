# The parameters every profile starts from: each key once, with what it means and its unit.
#
# A profile is three flat layers, merged shallowly (later wins), as papermill merges its -f files:
#   1. params/base.yaml                        this file: every key, at the default profile's values
#                                              (the values the notebooks' parameters cells hold);
#   2. params/<profile>.yaml                   the profile's delta: only what differs, each line
#                                              saying why (ci.yaml, default.yaml, paper.yaml);
#   3. params/<profile>/<notebook>.yaml        optional per-notebook overrides.
# Each notebook receives the keys its parameters cell declares (dreyeve.study.profiles), and
# `python -m dreyeve.study.runner --profile ci --list` prints what each one gets. By hand,
# `papermill NB.ipynb OUT.ipynb -f params/base.yaml -f params/ci.yaml -p profile ci` gives a
# notebook the same values (papermill warns about the keys that notebook does not declare).
#
# Rules, checked before anything runs:
#   - a key here must be declared by some notebook's parameters cell, or read by the runner;
#   - a delta may only set keys listed here, except the profile's own dataset (dataset_source,
#     dataset_root, synthetic_*, skip_notebooks: profiles.PROFILE_OWN_KEYS), which only deltas set;
#   - an override may only set keys its notebook declares; no file sets a key twice; no nesting.
#
# Order: by notebook, each key in the section of the first notebook that declares it; a section
# opens with a line "# <notebook stem>: what it does" (the keys the runner reads: "# runner").
# To add a key: one line in its notebook's section here, plus a line in each delta whose value
# differs. To remove one: delete its line here (a delta still setting it is then reported with
# its file and line).

# runner: read before any notebook runs
seed: 0                            # one seed for everything random: the synthetic world, weights, batches, bootstrap (integer)
dask_scheduler: ""                 # address (tcp://host:8786) of an existing dask cluster for the per-run stages; empty: a local cluster, one process per core

# 00_dataset_overview: Tables 3.1, 3.3/3.4, Fig. 3.1
sample_runs: 4                     # runs in the sample-frame grid of Fig. 3.1 (count)
sample_frame_fraction: 0.5         # position of each sample frame within its run (0: first frame, 1: last)
progress: false                    # progress bars while scanning runs, registering, training (every notebook)

# 01_synthetic_world: the world that stands in for the release
synthetic_example_run: 2           # run number shown in the single-run figures (must be in the world)

# 02_fixation_maps: gaze registration and fixation maps (Sec. 3.1.2)
workers: 0                         # processes registering runs (02) and making stimulus clips (10); 0: one per CPU core
registration_equalise: true        # CLAHE contrast equalisation before SIFT (the original pipeline: false); rescues the synthetic night runs
registration_features: 500         # SIFT keypoints kept per frame, strongest first (count; 0: all, as the original)
registration_max_height: 190       # SIFT on frames at most this many rows (px): the 270-row roof near the 180-row glasses (the original: 540)
map_step: 5                        # every n-th frame enters the map comparisons against the oracle (frames)
transfer_runs: 4                   # runs registered with every pair for the roof-homography comparison (count)
ablation_runs: 3                   # night runs in the CLAHE comparison (count)
projection_frames: 6               # garmin frames timed per stage at the release resolution (release_projection table)

# 03_metrics_and_baselines: the metrics and baselines of Tables 3.6 and 3.8
n_bootstrap: 1000                  # bootstrap resamples of the test runs for the 95% intervals (count)
gaussian_sigma_frac: 0.25          # centre-Gaussian baseline: sigma as a fraction of each image side
mean_map_step: 5                   # every n-th frame of each training run enters the mean training map (frames)

# 04_attention_analysis: the dataset analyses of Sec. 3.1.3
map_source: release                # fixation maps analysed: release (video_saliency.avi) or pipeline (the maps of 02)
analysis_height: 135               # analysis resolution, rows (px); maps and labels are resized to it (04, 09)
analysis_width: 240                # analysis resolution, columns (px)
frame_step: 5                      # every n-th garmin frame of each run is analysed (frames)
segmentation_source: oracle        # semantic labels: oracle (the world's truth), degraded, files or none
segmentation_dir: ""               # probability maps <dir>/<run:02d>/<frame:06d>.npz (files only); empty: ROOT/segmentation
example_run: 2                     # run of the single-run panel and the strip (thesis Fig. 3.6 uses 02; first run if absent)
strip_rows: 5                      # frames shown in the Fig. 3.8 strip (count)
strip_step: 30                     # garmin frames between strip rows (frames; thesis Fig. 3.8 uses 30)
trend_tau_cut: 0.5                 # Kendall tau beyond which a class share counts as rising or falling
trajectory_tolerance_pp: 10.0      # percentage points within which a straight-road share matches the thesis
vp_cut_frac: 0.1                   # a peak within this fraction of the width of the vanishing point counts as attraction

# 05_model_inputs: flow, segmentation and the 16-frame clips (Sec. 3.3.1, Fig. 3.15)
flow_method: dis                   # OpenCV optical-flow estimator of the flow inputs: dis or farneback
dis_preset: medium                 # DIS preset: ultrafast, fast or medium
compare_flow_methods: true         # measure every estimator against the true motion field (synthetic world only)
segmentation_kind: degraded        # segmentation inputs: oracle or degraded (synthetic world), files (real data)
segmentation_step: 25              # every n-th frame of each run enters the segmentation quality (frames)
example_clips: 3                   # clips shown in Fig. 3.15 (count)
clip_full_size: 64                 # side (px) of the last frame and the refined target (paper 448)
clip_precrop_size: 64              # side (px) of the frames the cropped stream is cut from (paper 256)
clip_stream_size: 32               # side (px) of the resized and cropped streams (paper 112)
crop_runs: 6                       # training runs whose samples show the crop policy's effect (count)
crop_samples: 300                  # training samples drawn for the target-centre histograms (count)

# 06_coarse_fine: the Sec. 3.2 network and the training every model shares (sizes chosen so that 06 and 07 train within 15 minutes on 2 cores)
model_preset: paper                # architecture: paper (the thesis's C3D), fast (C3D on every 2nd frame), fast_dense (fast, encoder stride 4) or separable
model_width: 0.125                 # channel multiplier of every layer (paper 1.0: C3D 64..512)
model_input_scale: 0.0078125       # RGB and flow inputs times this before the first layer (1.0: the original scale, as C3D's weights expect; 1/128 trains faster from scratch)
train_batch_size: 8                # clips per step of COARSE, COARSE+FINE and each branch (thesis 32)
train_learning_rate: 0.001         # Adam learning rate (thesis 1e-4, from C3D's weights; 1e-3 from scratch)
train_steps_per_epoch: 100         # optimiser steps per epoch (thesis code 512)
train_epochs: 8                    # epochs at most (thesis: until convergence, code 20)
train_val_samples: 96              # validation clips per epoch, evenly spaced (count; 0: all)
early_stopping_patience: 2         # epochs without a better validation loss before training stops
train_processes: 1                 # training processes (torchrun, DistributedDataParallel); 1: in the notebook's kernel
eval_batch_size: 32                # clips per forward pass when predicting the test frames
keras_weights: ""                  # an original Keras 1 .h5 (C3D Sports-1M or DR(eye)VE) for the encoders; paper preset at width 1 only; empty: from scratch
example_frames: 4                  # test frames of Figs. 3.13 (06) and 3.20 (08) (count)

# 07_multibranch: the multi-branch model (Sec. 3.3, Alg. 1, Table 3.8)
finetune_batch_size: 4             # clips per step of the multi-branch fine-tuning (thesis 4)
finetune_learning_rate: 0.0001     # Adam during the fine-tuning (thesis 1e-5: a tenth of the branches' rate)
finetune_steps_per_epoch: 20       # optimiser steps per fine-tuning epoch
finetune_epochs: 16                # fine-tuning epochs at most; early stopping ends it
fast_width: 0.125                  # channel multiplier of the fast preset's multi-branch model
fast_preset: fast                  # the cheaper model's preset (fast, or fast_dense)
realtime_clips_per_s: 25.0         # the CPU-real-time target of the fast preset (clips/s on 2 cores)
expected_map_draws: 32             # other gaze draws averaged into each frame's expected map (the ceiling; synthetic world only)
gap_grid_sides: [4, 8, 16, 32]     # the gap study: the ceiling seen through grids of these many cells a side
gap_variants: []                   # the gap study's variants tried (dicts: name, builder, modality, changes, note); none: only the profile's models

# 08_competitors_and_ablation: Tables 3.8-3.9, Fig. 3.20 (the competitors train with the train_* keys above)
mlnet_width: 0.125                 # channel multiplier of the MLNet-like network (1.0: VGG's 64..512)
rmdn_width: 0.125                  # channel multiplier of the RMDN-like encoder and LSTM (1.0: C3D, 256 units)
rmdn_steps: 4                      # clips per RMDN sequence (the LSTM's time steps)
rmdn_batch_size: 2                 # sequences per RMDN step: 2 x rmdn_steps 4 = 8 clips, as many as a branch's step (train_batch_size)
rmdn_stride: 5                     # frames between the ends of consecutive clips of a sequence
ablation_segmentation: oracle      # segmentation the S branch is retrained on for the second ablation ("": skip it)

# 09_model_analysis: Figs. 3.21-3.24 and the ceiling
semantic_frame_step: 2             # every n-th evaluated test frame enters Fig. 3.23 (frames)
svm_frame_step: 1                  # candidate clips of Fig. 3.24: every n-th frame of each test run (turns are rare: every frame gives enough LEFT clips)
svm_max_clips_per_action: 150      # clips per action after balancing (thesis 5000 clips in all)
svm_folds: 5                       # folds of the run-grouped cross-validation of the SVM

# 10_perceptual_experiment: foveated stimuli and the questionnaire (Sec. 3.4)
stimulus_clips: 60                 # clips in the stimulus pool (paper 400)
stimulus_clip_frames: 75           # frames per clip at 25 fps (paper 1000: 40 s; the synthetic runs are 300 frames)
stimulus_height: 270               # rows (px) the frames are foveated and encoded at (paper 540)
stimulus_width: 480                # columns (px) the frames are foveated and encoded at (paper 960)
stimulus_codec: vp8                # WebM codec: vp8 or vp9 (VP9 encodes several times slower)
stimulus_map_step: 1               # a map every n frames, held in between (1: every frame, as the experiment)
stimulus_prediction: multi_branch  # source of the prediction clips: multi_branch (notebook 07's model) or a stand-in: mean_train_gt, gaussian
answers_export: ""                 # CSV export of real participants' answers; empty: simulated participants
simulated_participants: 200        # simulated participants answering the server (thesis 50 people)
simulation_concurrency: 50         # simulated participants watching and answering at once (each waits out its clips)
speed_frames: 8                    # 540x960 frames of the foveation speed measurement (count)
kept_pairs_step: 5                 # every n-th frame of each clip in the paired kept-resolution comparison (frames)

# 11_vehicle_world: Chapter 4's synthetic vehicle world (meshes, rigs, renders; vehicles.scenes)
vehicle_models_per_family: 40      # procedural models per family (sedan, SUV, cargo)
vehicle_grid_views: 12             # Sec. 4.3.3 rig: (camera, target) pairs rendered per model
vehicle_grid_image_px: 128         # pose rig image side (px; the original renderer's 128)
vehicle_turntable_elevations: [10.0, 30.0]  # turntable elevations (degrees), 12 azimuths each
vehicle_turntable_distances: [3.0] # turntable camera distances (multiples of the model's length)
vehicle_turntable_image_px: 128    # turntable image side (px; thesis Sec. 4.4: 128)
vehicle_workers: 0                 # world-building processes; 0: one per CPU core
vehicle_gallery_per_family: 6      # models per family drawn in the gallery
vehicle_traffic_locations: 4       # Sec. 4.1 traffic cameras: locations (thesis 4)
vehicle_traffic_cameras: 2         # static cameras per location
vehicle_traffic_fleet: 6           # vehicle identities driving through every location
vehicle_traffic_frames: 40         # frames per camera (10 fps)
vehicle_sva_runs: 4                # Sec. 4.2 dashboard / bird's-eye pairs: runs (thesis 300)
vehicle_sva_frames: 10             # frame pairs per run
vehicle_rig_width_px: 320          # traffic and pair frame width (px, 16:9; thesis 1920)

# 12_pose_rasterizer: Sec. 4.3's 6-DoF pose by differentiable rasterization (encoder, refinement; vehicles.pose)
pose_extra_views: 20               # extra grid-rig views rendered per training model (0: the world's only)
pose_input_px: 64                  # side (px) of the mask the encoder sees (thesis: unspecified)
pose_width_scale: 0.375            # multiplies the encoder's filters (32..512) and branch width (1024)
pose_angles: cos_sin               # pose head: cos_sin (ours, full circle) or cos (the thesis's cosines)
pose_epochs: 20                    # most encoder epochs; early stopping ends sooner (20: within the 8-minute budget)
pose_patience: 4                   # epochs without a better validation loss before stopping
pose_learning_rate: 0.001          # encoder's Adam learning rate (thesis 1e-5, "until convergence")
pose_batch_size: 64                # images per step (thesis 64)
pose_triangles: 1000               # widest triangles the renderer draws (thesis 1000)
pose_refine_steps: 30              # refinement steps (thesis 30)
pose_refine_px: 64                 # render resolution of the refinement (Table 4.3)
pose_refine_lr: 0.01               # refinement's Adam step (radians; normalised image units; log depth)
pose_refine_tau: 0.5               # squash tanh(g / tau) of the raw output before the comparison
pose_render_mesh_triangles: 1000   # triangles of each model's render mesh (quadric decimation; 0: the mesh as it is)
pose_refine_parameters: object     # object (object-centred: turn in place, slide, log depth) or camera (ZYX angles, position)
pose_refine_blur_px: 2.0           # Gaussian blur (px) of both silhouettes at the first step (coarse to fine)
pose_refine_blur_final_px: 0.5     # the blur at the last step (linear in between)
pose_refine_safeguard: true        # return the step of lowest unblurred alignment error (step 0 included)
pose_nano_steps: 150               # Adam steps of the nano-CNN's fit (trained apart once, then frozen)
pose_nano_examples: 120            # training-model rig images the nano-CNN is fitted on
pose_refine_examples: 48           # test images refined and scored in Table 4.3 (drawn by the seed)
pose_resolutions: [16, 32, 64, 128]  # Table 4.4's render resolutions (thesis 16..256)
pose_resolution_examples: 12       # test images refined per resolution in Table 4.4
pose_variant_examples: 8           # test images of the beyond-thesis variants and the ablation
pose_smooth_px: 1.0                # sigma (px) of the smooth renderer variant (not the thesis's)
pose_noise_px: [-2, 2]             # mask erosion (-) / dilation (+) of the noisy-mask variants (px)
pose_ablation: true                # also refine with each of our choices switched off in turn (the ablation rows)
pose_fidelity_resolutions: [16, 32, 64, 128, 256]  # Fig. 4.19(a, b)'s resolutions
pose_fidelity_examples: 4          # test images of Fig. 4.19(a, b) and Fig. 4.21
pose_triangle_counts: [100, 300, 1000, 3000, 0]  # Fig. 4.21's widest-triangle counts (0: all)
pose_bootstrap: 1000               # bootstrap resamples of every 95% interval
pose_overlay_examples: 3           # examples drawn in Fig. 4.18
pose_scene_objects: 4              # test images put together into the scene of Fig. 4.20
pose_voxel_side: 32                # occupancy grid side of the PTN-like voxel renderer (thesis 32)

# 13_birdseye: Sec. 4.2's bird's-eye mapping (SVA pairs, filter, homography / grid / MLP / SDPN; vehicles.birdseye)
birdseye_parts: 8                  # parts of the pairs, vehicle_sva_runs runs each (part 0: notebook 11's pairs; thesis 300 runs in all)
birdseye_split_shares: [0.6, 0.2, 0.2]  # train / val / test shares of the runs (thesis: unspecified)
birdseye_filter_size_ratio: 0.7    # filter: least box height x distance, as a share of its model's median
birdseye_filter_ground_tol: 0.03   # filter: largest rise of a box's bottom above the road (share of the frame's height)
birdseye_crop_px: 32               # side (px) of the frontal crops of SDPN's appearance branch (thesis 224)
birdseye_width_scale: 1.0          # multiplies every hidden width of SDPN and the MLP (1: Fig. 4.10's)
birdseye_encoder_dropout: 0.25     # dropout after each coordinate-encoder layer (thesis 0.25, as every layer; 0: none there)
birdseye_epochs: 80                # most training epochs of SDPN and the MLP; early stopping ends sooner
birdseye_batch_size: 64            # pairs per optimiser step (thesis: unspecified)
birdseye_patience: 10              # epochs without a better validation loss before training stops
birdseye_grid_factor: 10           # grid baseline: frame pixels per cell side (thesis: a 10x quantisation)
birdseye_resnet50_weights: ""      # a torchvision-style ImageNet ResNet50 state dict (.pth) for the thesis's frozen branch; empty: the from-scratch substitute
birdseye_bootstrap: 1000           # bootstrap resamples of every 95% interval
birdseye_example_frames: 3         # test frames drawn in Fig. 4.12 and the occupancy maps

# 14_reid: Sec. 4.1's unsupervised vehicle re-identification (traffic cameras, tracklets, triplet network, matching; vehicles.reid)
reid_locations: 4                  # traffic locations (thesis 4)
reid_cameras: 2                    # static cameras per location (thesis 2 to 6 videos per location)
reid_fleet: 12                     # identities driving through every location
reid_distractors: 6                # identities seen at one location only, per location
reid_frames: 80                    # frames per camera at 10 fps
reid_width_px: 320                 # frame width (px, 16:9; thesis 1920)
reid_detector: noisy_truth         # noisy_truth (the truth boxes with the rates below), background (median background, OpenCV masks) or file (<seq>/det/det.txt)
reid_miss_rate: 0.1                # noisy_truth: share of truth boxes missed
reid_jitter: 0.05                  # noisy_truth: std of each box side's shift (share of the side)
reid_false_rate: 0.05              # noisy_truth: false alarms per frame (Poisson mean)
reid_min_tracklet: 5               # least detections of a kept tracklet (released code: more than 5)
reid_crop_px: 32                   # side (px) of the crops the network sees (thesis 80)
reid_backbone: small               # small (a CNN from scratch, the substitute) or vgg16 (torchvision layout)
reid_weights: ""                   # a state dict (.pth) loaded before training (vgg16: ImageNet features.*); empty: random initialisation
reid_embedding_dim: 100            # embedding size d (thesis 100)
reid_cnn_width: 16                 # the small CNN's first channel count (then 2x, 4x, 4x)
reid_epochs: 10                    # training epochs (thesis 10)
reid_batch_size: 64                # triplets per step (thesis 64)
reid_lr: 0.01                      # SGD learning rate (thesis 0.01)
reid_momentum: 0.9                 # SGD momentum (thesis: Keras's default 0; 0.9 a choice)
reid_margin: 0.2                   # gamma of Eq. 4.4 on unit-norm embeddings (thesis: unspecified)
reid_triplets_per_epoch: 3200      # triplets drawn per epoch
reid_negatives: sequence           # sequence (the thesis's per-video negatives) or any (any other tracklet)
reid_theta: 0.9                    # the matching threshold on unit-norm distances (thesis 3,500 in its network's scale)
reid_bootstrap: 1000               # bootstrap resamples of every 95% interval

# 15_novel_views: Sec. 4.4's Warp and Learn (planar patches, symmetric homographies, sketches, the ICN; vehicles.novelview)
novelview_image_px: 64             # side (px) of the images every network sees and outputs (thesis 128; 64 for 2 CPU cores)
novelview_width: 8                 # first-level channels of the ICN (U-Net), the competitor and the feature network (then 2x, 4x, 4x)
novelview_epochs: 4                # ICN epochs over the training views (thesis 20)
novelview_ablation_epochs: 1       # epochs of each retrained ablation (no sketch, no prior), compared with ours after as many
novelview_encdec_epochs: 8         # epochs of the pure-learning competitor (cheaper per epoch than the ICN; one random target view per source per epoch)
novelview_feature_epochs: 3        # epochs of the metrics' from-scratch feature network
novelview_batch_size: 16           # examples per optimiser step (thesis 8)
novelview_lr: 0.001                # Adam's learning rate (thesis 2e-4 over 20 epochs of 4,081 images)
novelview_adv_weight: 0.02         # weight of the PatchGAN's least-squares term beside the L1 loss (thesis: 8 beside VGG-19)
novelview_source_azimuths: [30.0, 150.0, 210.0, 330.0]  # source views of each test model (oblique, Pascal-like)
novelview_elevation: 10.0          # elevation of the sources and of Table 4.5's twelve targets
novelview_bootstrap: 1000          # bootstrap resamples of every 95% interval
novelview_examples: 3              # test models in Fig. 4.26's rotation and rows of the failure cases
