# CRAFT-like 8-cable CDPR (LS2N), nominal robot model for controller, monitor and simulator.
# Units: SI (m, kg, N, rad, s). Frames: `world` (CDPR base), `platform` (moving platform).
# Loaded and validated by cdpr_control.robot.load_robot.
#
# Facts (from the CRAFT geometry of the public simulator of the paper's first author): exit points A_i, platform anchors B_i, initial pose, 10 kg platform with
# inertia diag(0.01) kg m^2, tensions in [1, 100] N (the paper's eq. (5) bounds).
#
# ASSUMPTIONS (not public CRAFT data; plausible values chosen by us):
# - centre of mass at the platform origin;
# - swivel pulley radius 0.025 m; the swivel axis is vertical through the exit point and the
#   cable arrives from the winch along that axis from below; `pulley.axis` is the unit vector
#   from the exit point towards where the cable comes from (the winch side);
#   `pulley.radius: 0` gives point anchors (cable straight from A_i to B_i);
# - drum radius 0.05 m; cable axial stiffness ES = 4.0e4 N;
# - unstretched cable length between drum and anchor at winch angle q = 0: 6.0 m
#   (l_u = zero_angle_length_m - drum_radius * q);
# - motor + gearbox inertia at the drum 0.01 kg m^2, Coulomb friction 0.1 N m,
#   viscous friction 0.05 N m s/rad, motor torque limit 10 N m (at the drum).

cables:          # i: exit point A_i in `world` [m]; anchor B_i in `platform` [m]
  1: {exit: [0.3792, 0.0103, 2.7797], anchor: [0.1211, -0.1718, -0.0829]}
  2: {exit: [0.0579, 0.3134, 2.7774], anchor: [-0.1730, 0.1128, 0.0956]}
  3: {exit: [0.0532, 3.9347, 2.7818], anchor: [-0.1703, -0.1114, -0.0728]}
  4: {exit: [0.3653, 4.2519, 2.7846], anchor: [0.1140, 0.1721, 0.0937]}
  5: {exit: [3.3729, 4.2498, 2.7860], anchor: [-0.1178, 0.1723, -0.0730]}
  6: {exit: [3.6890, 3.9502, 2.7839], anchor: [0.1731, -0.1091, 0.0898]}
  7: {exit: [3.6981, 0.3154, 2.7874], anchor: [0.1719, 0.1174, -0.0740]}
  8: {exit: [3.3858, 0.0087, 2.7821], anchor: [-0.1097, -0.1727, 0.0911]}

platform:
  mass_kg: 10.0
  inertia_kg_m2: [[0.01, 0.0, 0.0], [0.0, 0.01, 0.0], [0.0, 0.0, 0.01]]  # about the CoM
  center_of_mass_m: [0.0, 0.0, 0.0]     # in `platform` (assumption)

gravity_m_s2: [0.0, 0.0, -9.81]         # in `world`

tension_min_n: 1.0
tension_max_n: 100.0

initial_pose:
  position_m: [1.7839, 2.2297, 0.8689]
  rpy_rad: [-0.025, -0.05, 0.032]       # R = Rz(yaw) Ry(pitch) Rx(roll)

pulley:                                 # assumption, same for all eight cables
  radius: 0.025                         # m
  axis: [0.0, 0.0, -1.0]                # unit, from the exit point towards the winch side

cable:
  es_n: 4.0e4                           # axial stiffness E*S [N] (assumption)

winch:                                  # assumptions, same for all eight winches
  drum_radius_m: 0.05
  zero_angle_length_m: 6.0
  inertia_kg_m2: 0.01                   # motor + gearbox, reflected at the drum
  coulomb_friction_nm: 0.1
  viscous_friction_nm_s_per_rad: 0.05
  torque_limit_nm: 10.0
