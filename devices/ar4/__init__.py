"""The Annin Robotics AR4 over the serial protocol of its ROS driver's Teensy firmware."""
