# Paper Fig. 8: minor push on cable 8 held for 8 s, managed by Strategy 1: the collided
# cable's desired tension falls to 1 N at once. In the paper the released, non-reversible drive
# holds the measured tension at tau_min + f_c / r_d (~5 N); with the position loop on
# (strategy1_feedback_factor 1) the hand's detour keeps ~8 N. The platform holds its pose
# (see trajectories/hold_start.yaml).
name: fig8_minor_s1
description: Minor constant push on cable 8, Strategy 1, platform holding its pose.
duration: 11.0
seed: 17
trajectory: trajectories/hold_start.yaml
collisions:
  - {cable: 8, start: 2.0, duration: 8.0, depth: 0.06, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 0.3}
management: strategy1
