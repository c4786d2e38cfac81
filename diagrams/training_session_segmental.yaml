# The training loop of training_session.yaml with the causal segmental recogniser as the online
# intention estimator (docs/architecture.md, "Real recordings and recognition"): window posteriors
# decoded by the subtask grammar and duration model, one frame at a time, choosing the subtask
# model of the intention-aware cue (same ports as the stacked HMM). Run it with
# `iras session --scenario diagrams/training_session_segmental.yaml`; the model shipped in
# models/recognizer/ is regenerated as the README says. Units: SI (s, m, rad, N).
name: training_session_segmental
mode:
  kind: training
  skill_model: models/skills/cholecystectomy
  # the causal segmental recogniser (subtask labels, 42 Hz) instead of the stacked HMM
  estimator: {kind: segmental}
  recognizer: models/recognizer/cholecystectomy_segmental.npz
  min_confidence: 0.6
  estimator_rate_hz: 42.0
plant:
  time_step_s: 0.002
controller:
  rate_hz: 500.0
force_control:
  period_s: 0.002
supervisor:
  period_s: 0.002
  # the stop's hold (a PD of natural frequency 1/hold_time_constant_s) settles at 500 Hz from 8.2 ms
  # (the plant steps once on an effort first, and one period more for margin: check_hold)
  hold_time_constant_s: 0.01
  # the grasp rests closed at 0 rad: a narrow wall there, so the trainee's closed grip is not pushed open
  wall_width: [0.08, 0.08, 0.2, 0.01, 0.005]
haptic_cue:
  period_s: 0.01
  max_force_n: 3.0
  phi_n_per_m: 150.0
  threshold_m: 0.005
hand:
  mode: intent
  stiffness: 400.0
  damping: 8.0
  roll_stiffness: 0.2
  roll_damping: 0.004
  grasp_stiffness: 1.0
  grasp_damping: 0.01
  rate_hz: 500.0
patient:
  rendering: direct
  update_period_s: 0.004
recorder:
  rate_hz: 42.0
logging:
  rate_hz: 42.0
# What the trainee watches (docs/architecture.md, "The laparoscope view"): a 30 deg scope in a port
# 0.10 m caudal of the instrument ports; Meshcat's camera follows it and replay.html opens on it.
# Video beside every trial: enabled: true here, or `iras session --video`.
laparoscope:
  scope: 30deg
  video: {enabled: false, rate_hz: 10.0, width: 640, height: 480}
