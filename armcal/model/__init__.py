"""What is being calibrated and with what: the robot model and its files, forward kinematics,
the linear error model and sensitivities, the camera, the targets and the rig."""
