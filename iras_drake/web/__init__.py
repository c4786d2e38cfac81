"""The project's own servers (control channel, dashboard) and what they share: loopback by default,
a per-run secret for anything that changes state or moves the robot, an origin check."""
