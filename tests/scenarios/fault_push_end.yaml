# Monitor restart pickup: a minor push on cable 8 from 1 s to 3 s, so a test can kill and restart
# the monitor while the cable is managed and still see the end (about 3.8 s) and the recovery.
name: fault_push_end
description: Minor push on cable 8 from 1 s to 3 s on the 8-phase trajectory, Strategy 1.
duration: 8.0
seed: 5
trajectory: craft_8phase
collisions:
  - {cable: 8, start: 1.0, duration: 2.0, depth: 0.06, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 0.3}
management: strategy1
