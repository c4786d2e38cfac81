"""The robotic trainer: kinematics (eq 3.1-3.3), plant, friction (eq 3.16-3.17), sensors."""
