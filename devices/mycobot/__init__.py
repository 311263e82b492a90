"""The Elephant Robotics myCobot 280 over its native serial frames."""
