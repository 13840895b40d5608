"""The thesis's evaluation (Secs. 3.2.3, 3.3.3): saliency metrics (``metrics``), the baselines
(``baselines``), the protocol harness that scores any ``Predictor`` (``protocol``) and figures
(``plots``)."""
