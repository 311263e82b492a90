"""The bottom layer: homogeneous transforms, the user-facing error type, atomic file writes."""
