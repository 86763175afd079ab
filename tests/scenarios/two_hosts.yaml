# Two-host test: a minor push on cable 8 early in a short hold, Strategy 1 management.
name: two_hosts
description: Cable 8 pushed at mid-length from 1.0 s, Strategy 1, platform holding its pose.
duration: 2.5
seed: 3
trajectory: ../../cdpr_bringup/scenarios/trajectories/hold_start.yaml
collisions:
  - {cable: 8, start: 1.0, duration: 1.5, depth: 0.06, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 0.2}
management: strategy1
