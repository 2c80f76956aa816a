"""Fixed-wing dynamics: kinematic model with inner-loop lags."""
