"""Robot dynamics: the two-link arm of (49), URDF models (Pinocchio), the compiled
rigid-body kernels of the plant, the encoder model."""
