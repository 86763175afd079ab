# Paper Fig. 11 / 12: the severe push of fig9_severe_s1 managed by Strategy 2 (tau_max ramp
# plus the eq. (19) pay-out through a q_d shift, position loop kept on): tension relieved.
name: fig11_severe_s2
description: Severe, continuing push on cable 8, Strategy 2, platform holding its pose.
duration: 12.0
seed: 19
trajectory: trajectories/hold_start.yaml
collisions:
  - {cable: 8, start: 2.0, duration: 20.0, depth: 0.22, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 8.0}
management: strategy2
