# Restart pickup: a minor push on cable 8 held long enough that a test kills and restarts the
# arbiter while the cable is managed (the platform holds its start pose).
name: fault_push
description: Long minor push on cable 8 from 1 s, Strategy 1, platform holding its pose.
duration: 60.0
seed: 5
trajectory: ../../cdpr_bringup/scenarios/trajectories/hold_start.yaml
collisions:
  - {cable: 8, start: 1.0, duration: 55.0, depth: 0.06, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 0.3}
management: strategy1
