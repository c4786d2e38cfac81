# The training loop (thesis 1.2, 5, 6.1.2): one Diagram with both controllers behind a
# phase switch (guided replay by computed torque; familiarisation, practice and tests in the
# passive mode with force control), the online intention estimator choosing the subtask model of
# the intention-aware haptic cue, the virtual patient and the recorder. `iras session` fills in
# mode.skill_model with the model it learns from the expert first; the defaults below are
# the models shipped in models/ (regenerate: see README).
# The session runs the trainer, its force chain and the hand at 500 Hz, the patient at 125 Hz, the
# cue at 50 Hz, the estimator and the recorder at the data rate (42 Hz); the 1 kHz and 20 kHz loops
# are measured by benchmarks/tracking.py. Units: SI (s, m, rad, N).
name: training_session
mode:
  kind: training
  skill_model: models/skills/cholecystectomy
  recognizer: models/recognizer/cholecystectomy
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
  # 50 Hz: above the estimator's 42 Hz that picks the subtask; a guidance force on the trainee's
  # time scale, rate-limited and rendered by the 500 Hz force controller (docs/architecture.md)
  period_s: 0.02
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
  # 125 Hz: tissue (up to 400 N/m) sampled every 8 ms stays passive against the hand's 8 N*s/m
  # (Colgate: k T / 2 + b_tissue <= 3.6 < 8); events resolve 0.4 mm of tip travel at 5 cm/s
  update_period_s: 0.008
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
