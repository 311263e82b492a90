"""ArmCal core: kinematics, error model, camera and targets, procedure, solvers, sessions.

Imports no Qt, no pyserial and no driver (checked by import-linter in `make test`)."""

__version__ = "0.1.0"
