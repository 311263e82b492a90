"""ArmCal's version (also in pyproject.toml), kept at the bottom layer so that every module
can name it without importing the package's public API."""

__version__ = "0.1.0"
