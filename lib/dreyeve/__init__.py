"""dreyeve: the library of the dreyeve-study notebooks; one room per stage of the study.

Rooms, lowest first; a room imports only rooms before it (``tests/test_layout.py`` enforces it):
``paths`` and ``thesis`` (paths; reference values), ``data`` (the release: reader, layout,
the protocol's frames, sub-sequences, fixture, truth reader), ``study`` (profiles, runner,
reports, cache, atomic writes, parallel), ``viz`` (shared drawing), ``preprocess`` (model
inputs: flow, segmentation, clips), ``evaluation`` (metrics, baselines, protocol), ``fixmaps``
(gaze registration and Eq. 3.1 maps, the release projection), ``analysis`` (where drivers
look), ``foveation`` (the perceptual experiment's foveated frames and stimuli), ``perception``
(its questionnaire's participants and answers), ``models`` (the networks), ``training`` (the
fit loop, the model cache, the predictor, the recipes), ``competitors`` (Table 3.8's
re-implemented competitors), ``experiments`` (what notebooks 06-09 report, the ablation, the
model analysis, loading a notebook's trained models), ``synth`` (the synthetic world, which
nothing else imports).
"""

__version__ = "0.2.0"
