"""From pictures to geometry: the thesis solver, least squares with sigmas, validation on
held-out poses and joint-variable offsets."""
