"""Simulated robot and camera drivers over one `SimWorld` (the model lives in armcal)."""
