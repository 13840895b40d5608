"""dreyeve: the library of the dreyeve-study notebooks; one room per stage of the study.

Rooms: ``data`` (the release: reader, layout, sub-sequences, fixture, truth reader),
``fixmaps`` (gaze registration and Eq. 3.1 maps), ``analysis`` (where drivers look),
``evaluation`` (metrics, baselines, protocol), ``preprocess`` (model inputs: flow,
segmentation, clips), ``foveation`` (the perceptual experiment's foveated frames), ``study``
(profiles, runner, reports, cache, parallel), ``synth`` (the synthetic world); ``paths``,
``thesis`` (reference values) and ``viz`` (shared drawing) beside them.
"""

__version__ = "0.2.0"
