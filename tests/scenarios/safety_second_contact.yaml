# Whole chain, a second contact while the first is managed: a rigid push on cable 1 from
# 2.0 s to 6.0 s, a compliant hand on cable 4 from 3.5 s to 5.5 s (management auto).
name: safety_second_contact
description: Push on cable 1, then a compliant hand on cable 4 while cable 1 is managed.
duration: 9.0
seed: 33
trajectory: craft_8phase
collisions:
  - {cable: 1, start: 2.0, duration: 4.0, depth: 0.1, position: 0.4,
     direction: [1.0, 1.0, 0.0], rise: 0.3, release: 0.3, hand: depth}
  - {cable: 4, start: 3.5, duration: 2.0, depth: 0.25, position: 0.5,
     direction: [-1.0, 1.0, 0.0], rise: 0.3, release: 0.3, hand: compliant,
     stiffness: 800.0, damping: 20.0, body_stiffness: 75000.0}
management: auto
