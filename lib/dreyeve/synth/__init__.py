"""The synthetic DR(eye)VE world: a dataset in exactly the public-release layout, with known truth.

``generate(root, runs=..., frames_per_run=..., scale=..., seed=...)`` writes, per run, a 3D road
scene seen by a roof camera (``video_garmin.avi``, 25 fps) and by the driver's eye-tracking
glasses (``video_etg.avi``, 30 fps, with the car interior), the driver's gaze at 60 Hz
(``etg_samples.txt``), speed / course / GPS (``speed_course_coord.txt``), oracle fixation maps
(``video_saliency.avi``), ``mean_frame.png``, ``mean_gt.png``; at the root
``dr(eye)ve_design.txt`` (all 74 runs, thesis Tables 3.3/3.4), ``subsequences.txt`` (1-based
inclusive garmin frames) and ``missing_gt.txt`` (``run<TAB>frame``, 0-based). Sizes: scale 1.0 is
1920x1080 roof / 960x720 glasses; gaze X/Y are pixels of ``video_etg.avi`` as written.

Modules: ``design`` (the 74-run table), ``motion`` (ego motion, road), ``world`` (boxes,
agents, ground raster), ``driver`` (attention model), ``rig`` (cameras, interior), ``render``
(rasteriser), ``raster`` (its compiled drawing pass: the boxes' geometry and fills, numba),
``sensor`` (the cameras' sensor noise), ``writer`` (files, resume, parallel), ``expected`` (each frame's expected oracle
map under the driver model, by Monte Carlo over gaze draws: the ceiling of notebook 09), ``check`` (a plain read-back of the files),
``plots`` (notebook figures). The truth folder is read by :mod:`dreyeve.data.truth`; the
trajectory rule (still / straight / curving) is the analysis's,
:func:`dreyeve.analysis.trajectory.trajectory_labels`. The generator imports the core; the core
never imports the generator (the runner starts ``python -m dreyeve.synth``).

Oracle maps (thesis Eq. 3.1, original code's settings): for garmin frame t, every non-blink TRUE
gaze sample of frames t-12..t+12 (clipped at the run's ends), whose world point is projected into
roof frame t with the true camera pose of t (the exact roof(t+i)->roof(t) motion); an isotropic
Gaussian of sigma = 31.6 px at 1080p (sqrt(40) at 1/5 scale,
:data:`dreyeve.data.SIGMA_FULL_RES_PX`) times
height/1080 (7.9 px at 480x270); pixel-wise MAX; divided by its max; < 1e-4 -> 0; 8-bit (255).
Frames with no such point are listed in ``missing_gt.txt`` and stored as black maps.
``mean_gt.png`` is the run's mean map rescaled to max 255; ``mean_frame.png`` the mean RGB frame.

Truth (``ROOT/_truth/``, not part of the real layout; only validation may read it):

* ``generation.json``: {version, frames, scale, seed} of the whole root.
* ``NN/meta.json``: run parameters, design row, ``roof_size``/``etg_size`` (H, W), ``sigma_px``
  (working resolution) and ``sigma_full_px``, ``window``, ``episodes`` [[start, end, type]]
  (0-based inclusive garmin frames), ``events`` [[kind, start, end, direction]] (stop, curve,
  lane_change), ``missing`` frames.
* ``NN/frames.npz`` (N = garmin frames, E = glasses frames): ``vp`` (N, 2) vanishing point in
  roof px (the ego lane 150 m ahead); ``roof_K``, ``etg_K`` (3, 3); ``roof_R`` (N, 3, 3)
  world->camera and ``roof_C`` (N, 3) centres (m; world X east, Y north, Z up; camera x right,
  y down, z forward); ``etg_R`` (E, 3, 3), ``etg_C`` (E, 3); ``etg_frame_of_gar`` (N,) the glasses
  frame nearest in time to each garmin frame; ``H_etg_to_roof`` (N, 3, 3) least-squares
  homography from that glasses frame to garmin frame t fitted on true 3D correspondences (depth
  >= 2 m, so it is only approximately a homography; RMS residual px in ``H_etg_to_roof_rms``);
  ``H_roof_next`` (N, 3, 3) roof(t)->roof(t+1), last row NaN, with ``H_roof_next_rms``;
  ``speed_kmh``, ``course_deg``, ``s_m``, ``d_m`` (N,); ``episode`` (N,) '' or k/i/u/e;
  ``trajectory`` (N,) still/straight/curving.
* ``NN/gaze.npz`` (S = 60 Hz samples): ``t``, ``frame_gar``, ``frame_etg``, ``roof_xy`` (S, 2)
  true gaze in roof px of ``frame_gar``, ``etg_xy`` (S, 2) true gaze in glasses px,
  ``written_xy`` (S, 2) as written to ``etg_samples.txt``, ``world`` (S, 3) fixated world point,
  ``event``, ``target_cls`` (class id, -1 road ahead, -2 scenery/sky, -3 road off-centre),
  ``target_oid``, ``episode``, ``head`` (S, 3) yaw/pitch/roll rad. NaN during blinks.
* ``NN/labels.npz``: ``labels`` (N, H, W) uint8 Cityscapes train ids 0..18 of the roof frames.
* ``NN/flow.npz``: the roof camera's true motion field for every frame f with f % 50 == 25:
  ``frames`` (K,), ``flow`` (K, H, W, 2) float16 px from frame f - 1 to f on f - 1's grid,
  ``valid`` (K, H, W) where it is exact (ground plane and sky; box faces carry one depth each
  and agents move, so they are left out).
* ``NN/objects.npz``: per drawn object box (classes pole and above, except vegetation/terrain):
  ``frame``, ``oid``, ``cls``, ``box`` (x0, y0, x1, y1 roof px), ``distance_m``.
* ``expected_maps/NN.npz`` (written on demand by :func:`write_expected_maps`, not by
  ``generate``): per evaluated frame the mean of the oracle maps of ``draws`` other draws of the
  driver's gaze, see :mod:`dreyeve.synth.expected`.

Determinism: every random draw comes from ``SeedSequence((seed, run, stage))``; a run's content
does not depend on the other runs generated. Two generations with one seed are byte-identical.
"""

from ..data.truth import load_frames, load_labels, load_meta, load_objects, true_gaze
from .check import check_dataset
from .design import DESIGN, RunDesign, design_of, design_text
from .driver import DriverParams, driver_params, simulate_gaze
from .expected import expected_maps_of_run, write_expected_maps
from .motion import THESIS_TABLE_3_5, simulate_motion
from .world import build_world
from .writer import SYNTH_VERSION, fixation_map, generate, is_complete, sigma_px, simulate_truth

__all__ = [
    "DESIGN", "DriverParams", "RunDesign", "SYNTH_VERSION", "THESIS_TABLE_3_5",
    "build_world", "check_dataset", "design_of", "design_text", "driver_params",
    "expected_maps_of_run", "fixation_map",
    "generate", "is_complete", "load_frames", "load_labels", "load_meta", "load_objects",
    "sigma_px", "simulate_gaze", "simulate_motion", "simulate_truth", "true_gaze",
    "write_expected_maps",
]
