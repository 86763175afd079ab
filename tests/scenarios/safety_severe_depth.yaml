# Whole chain, severe rigid push on cable 2 while the platform moves (management auto):
# detected, named 2, relieved within 1 s, ended after the hand let go (5.0 s), recovered.
name: safety_severe_depth
description: Severe depth-driven push on cable 2 from 2.0 s to 5.0 s, trajectory moving.
duration: 8.0
seed: 31
trajectory: craft_8phase
collisions:
  - {cable: 2, start: 2.0, duration: 3.0, depth: 0.12, position: 0.5,
     direction: [-1.0, -1.0, -0.5], rise: 0.2, release: 0.3, hand: depth}
management: auto
