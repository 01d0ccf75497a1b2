"""hamrgen: from a legged microrobot's description to trusted on-board estimator and
controller firmware (HAMR: concomitant sensing, Kalman estimation, LQR tracking)."""

__version__ = "0.1.0"
