"""dreyeve: the library of the dreyeve-study notebooks; one room per stage of the study.

Rooms: ``data`` (the release: reader, layout, sub-sequences, fixture, truth reader),
``fixmaps`` (gaze registration and Eq. 3.1 maps), ``analysis`` (where drivers look),
``evaluation`` (metrics, baselines, protocol), ``preprocess`` (model inputs: flow,
segmentation, clips), ``foveation`` (the perceptual experiment's foveated frames),
``perception`` (its questionnaire's participants and answers), ``models`` (the networks),
``training`` (the fit loop, the model cache, the predictor, the recipes), ``competitors``
(Table 3.8's re-implemented competitors), ``experiments`` (what notebooks 06-09 report, the
ablation, the model analysis, loading a notebook's trained models), ``study`` (profiles,
runner, reports, cache, parallel), ``synth`` (the synthetic world); ``paths``,
``thesis`` (reference values) and ``viz`` (shared drawing) beside them.
"""

__version__ = "0.2.0"
