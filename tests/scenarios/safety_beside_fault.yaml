# Whole chain, a contact beside a faulty sensor: a rigid push on cable 2 from 2.0 s to 5.0 s
# while cable 5's dynamometer sticks from 2.5 s to 4.0 s (management auto).
name: safety_beside_fault
description: Push on cable 2 with cable 5's tension sensor stuck during it.
duration: 8.0
seed: 34
trajectory: craft_8phase
collisions:
  - {cable: 2, start: 2.0, duration: 3.0, depth: 0.1, position: 0.5,
     direction: [-1.0, -1.0, -0.5], rise: 0.3, release: 0.3, hand: depth}
management: auto
sensor_faults:
  - {cable: 5, kind: stuck, start: 2.5, duration: 1.5}
