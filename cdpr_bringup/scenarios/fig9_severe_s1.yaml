# Paper Fig. 9: severe push on cable 8 -- the hand keeps pushing deeper for 8 s (long rise),
# beyond the 5 s management window -- managed by Strategy 1 alone: the released,
# non-reversible drive pays out too slowly and the tension stays high.
name: fig9_severe_s1
description: Severe, continuing push on cable 8, Strategy 1 only, platform holding its pose.
duration: 12.0
seed: 19
trajectory: trajectories/hold_start.yaml
collisions:
  - {cable: 8, start: 2.0, duration: 20.0, depth: 0.22, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 8.0}
management: strategy1
