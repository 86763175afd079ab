# Demonstration: the Table I sequence (8 -> 4 -> 7, minor pushes) then one severe push on
# cable 8, with automatic detection, identification, classification and management.
name: demo
description: Minor pushes on cables 8, 4, 7 then a severe push on cable 8, management auto.
duration: 50.0
seed: 23
trajectory: craft_8phase
collisions:
  - {cable: 8, start: 3.0, duration: 4.0, depth: 0.06, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 0.3}
  - {cable: 4, start: 13.0, duration: 4.0, depth: 0.06, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 0.3}
  - {cable: 7, start: 23.0, duration: 4.0, depth: 0.06, position: 0.5,
     direction: [-1.0, -1.0, 0.0], rise: 0.3}
  - {cable: 8, start: 33.0, duration: 10.0, depth: 0.2, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 5.0}
management: auto
