# Haptic cue guidance (thesis 3.2.5, eq 3.13): the trainee follows the expert's path but strays
# sideways by up to 15 mm in the middle third; beyond the 5 mm threshold a force phi (t_m - t_n),
# bounded to 3 N and rate-limited to 30 N/s, pulls the tip back. t_m: nearest point ahead on the
# path (progress matching). Units: SI.
name: haptic_cue_practice
description: 'Haptic cue practice: eq 3.13 cues when the trainee strays from the expert path'
mode:
  kind: haptic_cue
  trajectory:
    source: builtin
    duration_s: 20.0
plant:
  time_step_s: 0.001
hand:
  mode: intent
  stiffness: 150.0
  damping: 2.0
logging:
  rate_hz: 100.0
force_control:
  kpf: 1.0
compensation:
  method: dob
haptic_cue:
  phi_n_per_m: 300.0
  threshold_m: 0.005
  max_force_n: 3.0
  rate_limit_n_per_s: 30.0
  reference_point: progress
  window_s: 0.5
  profile: thesis
  trainee_deviation_m: 0.015
