"""Velocity observers: the finite-time (27) and sliding-mode (43) observers, the model-free
differentiator, the Kalman filter, the time base of real streams, and the baselines."""
