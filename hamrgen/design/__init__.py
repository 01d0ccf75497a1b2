"""Offline design: calibration, estimator, controller, references, feed-forward."""
