"""Camera drivers: OpenCV capture, a recorded session's pictures replayed, GenICam."""
