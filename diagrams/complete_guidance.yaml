# Complete guidance (the thesis' active mode, 3.2.5 / 3.4.1): the robot replays a recorded
# trajectory with the computed-torque controller (eq 3.9). Units: SI (s, m, rad, N).
name: complete_guidance
description: Replay of the built-in two-arm trajectory with a user holding the handles.
mode:
  kind: complete_guidance
  trajectory:
    source: builtin
    duration_s: 20.0
    rate_hz: 100.0
plant:
  time_step_s: 0.001
  gravity: true
sensors:
  encoder_quantisation: true
  force_noise_std_n: 0.0125
controller:
  rate_hz: 1000.0
  zeta: 1.0
  ki: 20000.0
  inertia_scale: 1.0
  friction_scale: 1.0
hand:
  mode: lagging
  stiffness: 100.0
  damping: 2.0
  lag_s: 0.12
logging:
  rate_hz: 100.0
