# Acquisition (thesis 1.2, 3.2.5): the operator's hand on the two handles drives the trainer and the
# recorder records what the plant did, with the plan's tools, footswitch and labels. In
# simulation the operator is a synthetic surgeon whose hand follows a planned trial
# (iras synth --acquire, iras record --synthetic); the plan is set per trial in the context.
# hold: gravity_off (unpowered trainer, gravity compensated; fast) or passive_mode (the thesis'
# passive mode: force control with zero haptic output, friction compensation, supervisor).
# Units: SI (s, m, rad, N).
name: acquisition
description: "Acquisition: a synthetic surgeon's hand drives the passive trainer; the recorder records"
mode:
  kind: acquisition
  hold: gravity_off
hand:
  mode: intent
  stiffness: 400.0
  damping: 8.0
  roll_stiffness: 0.2
  roll_damping: 0.004
  grasp_stiffness: 0.2
  grasp_damping: 0.002
recorder:
  rate_hz: 100.0
