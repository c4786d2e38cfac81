# Passive mode (thesis 3.2.5, eq 3.10-3.12, Fig 3-8): the user operates the trainer along the
# built-in path while the robot renders a haptic force -- here a constant 2 N resisting the left
# instrument's insertion, like tissue resistance -- with friction compensation. Units: SI.
name: passive_haptics
description: 'Passive mode: force control renders haptic output while the user operates; friction compensated'
mode:
  kind: passive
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
  kvf: 0.0
  # N per axis, project order: left pitch yaw roll translation grasp, right ...
  desired_force_n: [0.0, 0.0, 0.0, -2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
compensation:
  method: dob
  observer_bandwidth_hz: 20.0
supervisor:
  hold_time_constant_s: 0.005
