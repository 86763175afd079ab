# 60 s, eight-phase trajectory through CRAFT's workspace (our design; the paper's waypoints are
# not public). Each phase is a fifth-order polynomial (zero velocity and acceleration at both
# ends) on position [m] (`world`) and roll-pitch-yaw [rad] (R = Rz Ry Rx), from the previous
# waypoint to the phase's waypoint. Starts and ends at the initial pose of
# cdpr_bringup/config/craft.yaml. Translations up to 0.3 m, rotations up to 5 deg.
# Checked wrench-feasible with tensions in [tension_min, tension_max] at load
# (cdpr_control.trajectory.Trajectory.load).
start: {position_m: [1.7839, 2.2297, 0.8689], rpy_rad: [-0.025, -0.05, 0.032]}
phases:
  - {duration_s: 7.5, position_m: [2.0839, 2.2297, 0.8689], rpy_rad: [-0.0250, -0.0500, 0.0320]}
  - {duration_s: 7.5, position_m: [2.0839, 2.5297, 0.9689], rpy_rad: [-0.0250, -0.0500, 0.0320]}
  - {duration_s: 7.5, position_m: [1.7839, 2.5297, 1.0689], rpy_rad: [-0.0250, -0.0500, 0.1193]}
  - {duration_s: 7.5, position_m: [1.4839, 2.5297, 0.9689], rpy_rad: [0.0274, -0.0500, 0.0320]}
  - {duration_s: 7.5, position_m: [1.4839, 2.0297, 0.8689], rpy_rad: [-0.0250, 0.0024, -0.0553]}
  - {duration_s: 7.5, position_m: [1.7839, 1.9297, 0.7689], rpy_rad: [-0.0250, -0.0500, 0.0320]}
  - {duration_s: 7.5, position_m: [1.9839, 2.1297, 0.9689], rpy_rad: [-0.0774, -0.1024, 0.0320]}
  - {duration_s: 7.5, position_m: [1.7839, 2.2297, 0.8689], rpy_rad: [-0.025, -0.05, 0.032]}
