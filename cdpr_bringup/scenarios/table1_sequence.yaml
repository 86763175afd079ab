# Paper Fig. 5 / Table I, shortened: cable 8, then cable 4, then cable 7 (identification only).
name: table1_sequence
description: Three successive single-cable pushes (8, 4, 7), management off.
duration: 18.0
seed: 13
trajectory: craft_8phase
collisions:
  - {cable: 8, start: 2.5, duration: 3.0, depth: 0.06, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 0.3}
  - {cable: 4, start: 7.5, duration: 3.0, depth: 0.06, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 0.3}
  - {cable: 7, start: 12.5, duration: 3.0, depth: 0.06, position: 0.5,
     direction: [-1.0, -1.0, 0.0], rise: 0.3}
management: 'off'
