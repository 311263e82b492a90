"""Experiment design: poses chosen to minimise the predicted sigmas, cross-reference plans."""
