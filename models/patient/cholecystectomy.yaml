# The built-in virtual patient of the cholecystectomy segment (thesis 5.3.1), world frame, metres.
# World: z up, trocars at z = 0 (left x = -0.05, right x = +0.05), y towards the patient's head.
# The liver is lifted and the gallbladder exposed under it; the cystic duct runs towards -y from
# the Hartmann's pouch. Positions agree with iras_drake/patient/landmarks.py (default_landmarks).
# Tissue: stiffness = k_hap of eq 3.11 (N/m), damping N*s/m, hold_stiffness = retraction spring
# of grasped tissue (N/m). Soft-tissue indentation stiffness of a few hundred N/m is the order
# reported for liver and gallbladder under a 5 mm probe.
schema_version: 1
name: cholecystectomy
organs:
  - name: liver
    shape: ellipsoid
    centre: [0.0, 0.075, -0.150]
    radii: [0.100, 0.065, 0.020]
    axis: [1.0, 0.0, 0.0]
    tissue: {stiffness_n_per_m: 250.0, damping_ns_per_m: 2.0, hold_stiffness_n_per_m: 150.0,
             vascular: true, graspable: false}
    color: [0.50, 0.13, 0.10, 1.0]
  - name: liver_bed
    shape: box
    centre: [0.0, 0.028, -0.1610]
    half_extents: [0.012, 0.026, 0.0015]
    tissue: {stiffness_n_per_m: 400.0, damping_ns_per_m: 2.0, vascular: true, graspable: false}
    color: [0.62, 0.20, 0.18, 1.0]
  - name: gallbladder
    shape: ellipsoid
    centre: [0.0, 0.025, -0.172]
    radii: [0.030, 0.011, 0.011]
    axis: [0.0, 1.0, 0.15]
    tissue: {stiffness_n_per_m: 150.0, damping_ns_per_m: 1.5, hold_stiffness_n_per_m: 60.0,
             vascular: false, graspable: true}
    group: gallbladder
    color: [0.35, 0.55, 0.25, 1.0]
  - name: hartmann_pouch
    shape: sphere
    centre: [0.0, -0.004, -0.175]
    radius: 0.0065
    tissue: {stiffness_n_per_m: 150.0, damping_ns_per_m: 1.5, hold_stiffness_n_per_m: 60.0,
             vascular: false, graspable: true}
    group: gallbladder
    color: [0.30, 0.50, 0.22, 1.0]
  - name: cystic_duct
    shape: capsule
    a: [0.0, -0.012, -0.178]   # duct_start, gallbladder side
    b: [0.0, -0.050, -0.178]   # duct_end, common-duct side
    radius: 0.003
    tissue: {stiffness_n_per_m: 200.0, damping_ns_per_m: 1.0, hold_stiffness_n_per_m: 80.0,
             vascular: false, graspable: true}
    color: [0.85, 0.80, 0.55, 1.0]
  - name: cystic_artery
    shape: capsule
    a: [0.008, -0.010, -0.171]
    b: [0.010, -0.048, -0.174]
    radius: 0.0015
    tissue: {stiffness_n_per_m: 400.0, damping_ns_per_m: 1.0, vascular: true, graspable: false}
    color: [0.80, 0.10, 0.10, 1.0]
    optional: true
