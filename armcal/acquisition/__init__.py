"""Taking the pictures: the device protocols and driver registry, the runner that executes a
plan on a robot and a camera, re-aiming (centring), and the crash-safe session on disk."""
