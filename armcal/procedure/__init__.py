"""The calibration procedure as data: plans and their steps, the thesis plan builder and the
view geometry it uses."""
