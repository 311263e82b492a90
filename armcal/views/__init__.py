"""What the window draws, computed without Qt: the 3-D scene, the camera overlay, the
flowchart, plot series, the teaching mode's figures, rig editing."""
