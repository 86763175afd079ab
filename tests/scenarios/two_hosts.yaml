# Two-host test: a minor push on cable 8 in a short hold, Strategy 1 management. The push
# starts at 1.5 s so the monitor has its pre-contact baseline (0.4 s of history) even when the
# first ticks of the run were lost to discovery (see the open start-up race in #6).
name: two_hosts
description: Cable 8 pushed at mid-length from 1.5 s, Strategy 1, platform holding its pose.
duration: 3.0
seed: 3
trajectory: ../../cdpr_bringup/scenarios/trajectories/hold_start.yaml
collisions:
  - {cable: 8, start: 1.5, duration: 1.5, depth: 0.06, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 0.2}
management: strategy1
