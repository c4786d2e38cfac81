# Friction identification experiment of thesis 3.4.2 (iras friction-id).
# The simulated user pushes the left handle along pitch and the right one along yaw against
# haptic outputs of 1-7 N, 50 strokes per level at 0-0.125 m/s (contact velocity, 60 mm arcs).
# Rendering is open loop (kpf = 0): the force loop would hide the friction being identified.
name: friction_identification
description: 'Thesis 3.4.2: friction vs velocity and haptic output on pitch and yaw; eq 3.17 fit; compensation residuals'
mode:
  kind: friction_id
  experiment:
    levels_n: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    repetitions: 50
    axes: [pitch, yaw]
    v_min_mps: 0.002
    v_max_mps: 0.125
    ramp_s: 0.2
    settle_s: 0.0
    steady_s: 0.15
    sample_period_s: 0.01
    methods: [none, motion_based, dob]
    seed: 0
plant:
  time_step_s: 0.001
hand:
  mode: intent
  # a firm, well-damped grip at the handle: about 8 kN/m and 0.7 kN*s/m at the 60 mm contact
  stiffness: 270.0
  damping: 23.0
  rate_hz: 1000.0
logging:
  rate_hz: 1000.0
force_control:
  kpf: 0.0
  kvf: 0.0
compensation:
  method: none
