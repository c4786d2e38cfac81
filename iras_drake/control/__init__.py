"""Controllers: computed torque (eq 3.9), force control (eq 3.10-3.12), haptic cue (eq 3.13)."""
