# Operate on the patient (thesis 3.1, 5.3.1): the trainee operates the two-arm trainer on the
# virtual cholecystectomy patient. The left port holds the grasping forceps (Hartmann's pouch);
# the right port changes tool between the subtasks (hook electrode, curved forceps, clip
# applicator, scissors). The patient's tissue force is rendered to the hands (passive mode), its
# events (grasp/release, cautery, clips, division, bleeding, perfusion) are timestamped into the
# recorded trial, and `iras assess TRIAL` prints the basic assessment afterwards.
# Units: SI (m, rad, s, N). The `patient:` section is iras_drake.patient.config.PatientConfig;
# every key is optional (defaults shown for the main ones).
name: operate_on_patient
description: Trainee operates on the virtual cholecystectomy patient; tissue forces, events, assessment
mode:
  kind: passive
hand:
  mode: intent
visualizer:
  enabled: true
# What the trainee watches (docs/architecture.md, "The laparoscope view"): a 30 deg scope in a port
# 0.10 m caudal of the instrument ports; Meshcat's camera follows it, the outside view one button
# ("Outside view / laparoscope") away. Video beside every trial: enabled: true.
laparoscope:
  scope: 30deg
  video: {enabled: false, rate_hz: 10.0, width: 640, height: 480}
logging:
  rate_hz: 100.0
patient:
  scene: ''                     # "" = models/patient/cholecystectomy.yaml
  volume: ''                    # a labelled NIfTI volume for a patient-specific scene instead
  labels: {}                    # organ -> label value ({} = iras_drake.patient.volume.DEFAULT_LABELS)
  include_cystic_artery: false
  left_tool: grasping_forceps
  rendering: direct             # or force_control (motors render it through eq 3.10-3.12)
  update_period_s: 0.002        # interaction sample period, s (500 Hz)
  scene_period_s: 0.0333        # Meshcat drawing period, s
  force_limit_n: 8.0            # the tissue force saturates here, N
  grasp_bite_m: 0.0015
  duct_capture_m: 0.003
  grasp_close_rad: 0.1745       # 10 deg
  release_open_rad: 0.3491      # 20 deg
  handle_open_threshold_rad: 0.7854   # 45 deg: opening a grasp tool wider in tissue tears it
  collision_depth_m: 0.003      # sharp/energised tip this deep in a vascular structure bleeds
  blunt_collision_depth_m: 0.010
  pressure_threshold_pa: 250000.0     # contact pressure that causes perfusion
