# The training session (diagrams/training_session.yaml, the same settings) against a device:
# here `iras device-emulator --emulator-inputs`, whose plant the simulated trainee's hand pushes on
# through the emulator-only HAND input (docs/architecture.md, "Device interface"). Start the
# emulator with this file as its --scenario (the same plant, 500 Hz), then
#   iras session --scenario diagrams/device/training_session.yaml
# The key: key_file below, or $IRAS_DEVICE_KEY when it is empty. Trials run at the wall clock.
# A person at a real trainer instead: hand.mode none, station.device.emulated_hand false and
# patient.rendering force_control (docs/architecture.md, "A person at a trainer").
# The training loop (thesis 1.2, 5, 6.1.2): one Diagram with both controllers behind a
# phase switch (guided replay by computed torque; familiarisation, practice and tests in the
# passive mode with force control), the online intention estimator choosing the subtask model of
# the intention-aware haptic cue, the virtual patient and the recorder. `iras session` fills in
# mode.skill_model with the model it learns from the expert first; the defaults below are
# the models shipped in models/ (regenerate: see README).
# The session runs the trainer at 500 Hz (the data rates are 42 Hz); the 1 kHz and 20 kHz loops
# are measured by benchmarks/tracking.py. Units: SI (s, m, rad, N).
name: training_session_device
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
  # the link adds one control period (2 ms) between a measurement and the effort it causes: the
  # in-process gains (omega 120 rad/s) leave too little phase margin for it; half the bandwidth
  omega: {pitch: 60.0, yaw: 60.0, roll: 60.0, translation: 60.0, grasp: 60.0}
force_control:
  period_s: 0.002
supervisor:
  period_s: 0.002
  # the stop's hold settles with the link's delay (station.device.loop_delay_periods) from 17.4 ms:
  # the in-process 10 ms would ring up (check_hold)
  hold_time_constant_s: 0.02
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
# No laparoscope view here: it draws the simulated station's scene (a device has none in process).
station:
  kind: device
  device:
    endpoint: tcp://127.0.0.1:5600
    key_file: ""
    period_s: 0.002
    reply_wait_s: 0.0009  # up to ~half the period for the answer (it is then one period fresher)
    emulated_hand: true
    rt_priority: 10  # SCHED_FIFO for the trials when permitted (start the emulator with --rt-priority too)
