"""The human at the handles: simulated hand, browser teleoperation."""
