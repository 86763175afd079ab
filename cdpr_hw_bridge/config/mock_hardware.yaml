# Mock hardware of the simulated CRAFT cell (cdpr_hw_bridge.physics.CraftSimulator).
# Units SI (m, kg, N, N m, rad, s). Loaded and validated by cdpr_hw_bridge.mock_hardware.
# The "true" robot is the nominal robot YAML perturbed by `model_error`; the controller keeps
# the nominal numbers. Static model errors are drawn once from `model_error.seed` (the same
# physical robot every run); sensor noise is drawn from the scenario seed.

integration:
  substeps: 2                  # per 1 ms tick (0.5 ms): omega h <= 0.25 for the stiffest
                               # platform mode (~500 rad/s, rotation); symplectic Euler is
                               # stable up to omega h = 2; the stiff drum brake is implicit
  cable_damping_s: 2.0e-3      # cable damping time constant: damping [N s/m] = (ES/l_u) * this

model_error:                   # why small: 1 mm of length error is ~13 N on this robot
  seed: 2024
  exit_point_std_m: 5.0e-5     # per axis, frame calibration residual
  anchor_std_m: 5.0e-5         # per axis, platform anchor calibration residual
  pulley_radius_std_m: 2.0e-5  # swivel pulley radius error
  es_relative_std: 0.01        # axial stiffness identified to 1 %
  motor_inertia_relative: 1.05 # true / nominal drum-side inertia
  coulomb_friction_nm: 0.2     # true Coulomb friction at the drum (nominal model: 0.1 N m);
                               # with tau_min = 1 N this holds a released cable near
                               # 1 + 0.2 / 0.05 = 5 N (the paper's Fig. 8 end level)
  viscous_relative: 1.0        # true / nominal viscous friction

payload:                       # unmodelled communication cable hanging from the platform
  feed_point_m: [1.8, 2.2, 2.8]       # world, where the cable comes from
  attach_point_m: [0.0, 0.0, 0.10]    # platform frame, where it hangs on the platform
  linear_density_kg_per_m: 0.03
  carried_fraction: 0.5               # share of the hanging length carried by the platform

drive:                         # servo drive + gearbox, non-reversible (see winch.py)
  backdrive_damping_nm_s_per_rad: 17.5  # slip damping when backdriven: a cable pushed
                               # 5 mm/s deeper keeps ~35 N above the 5 N holding level
  overhaul_threshold_nm: 0.5   # r_d tau - Gamma above which a holding drive is overhauled
                               # (normal tracking: below 0.35 N m, i.e. friction only)
  release_torque_nm: 0.25      # motor torque below which the drive is "released" (normal
                               # tracking keeps Gamma ~ r_d tau_d >= 0.6 N m; Strategy 1 ends
                               # at r_d tau_min = 0.05 N m)
  engagement_ramp_nm: 0.1      # ramp of each engagement condition

sensors:
  encoder_counts_per_rev: 131072      # 2^17 counts per drum revolution
  velocity_filter_hz: 250.0           # first-order filter on the encoder difference
  dynamometer_noise_std_n: 0.6        # white, gives a +-1.8 N band (3 sigma)
  dynamometer_bias_std_n: 0.0         # per-cable offset after tare

hand:                          # human contact model
  force_mode_iterations: 6     # Newton steps per tick (warm-started) in `force:` contacts
  max_depth_fraction: 0.45     # depth limit as a fraction of the free cable length
