# Whole chain, a hand pushing cable 6 with a constant 20 N while the platform moves
# (management auto): named 6, managed once, no sensor fault, ended after the hand let go
# (5.0 s), recovered. The push follows the cable: its pay-out cannot relieve it.
name: safety_force_push
description: Force-driven 20 N push on cable 6 from 2.0 s to 5.0 s, trajectory moving.
duration: 9.5
seed: 32
trajectory: craft_8phase
collisions:
  - {cable: 6, start: 2.0, duration: 3.0, force: 20.0, position: 0.5,
     direction: [1.0, -1.0, 0.0], rise: 0.3, release: 0.2, hand: force}
management: auto
