# Complete guidance from a learned skill (thesis chapter 4 -> 3.2.5): the robot replays the GMR mean
# (eq 4.13) of a skill model, time-scaled to trajectory.duration_s, with the computed-torque
# controller (eq 3.9). Units: SI (s, m, rad, N).
# The model must exist first:  iras learn --builtin tissue_division --out models/skills/tissue_division
# (trajectory.path is relative to the working directory).
name: guidance_skill_model
description: Replay of the tissue-division skill learned from 22 synthetic demonstrations of S1.
mode:
  kind: complete_guidance
  trajectory:
    source: skill_model
    path: models/skills/tissue_division
    duration_s: 30.0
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
