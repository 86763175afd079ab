# Paper Fig. 9: severe push on cable 8 -- the hand keeps pushing deeper for 7 s (long rise),
# through the whole 5 s management window -- managed by Strategy 1 alone: the non-backdrivable
# drive cannot pay out fast enough and the tension stays high.
name: fig9_severe_s1
description: Severe, continuing push on cable 8, Strategy 1 only.
duration: 16.0
seed: 19
trajectory: craft_8phase
collisions:
  - {cable: 8, start: 4.0, duration: 14.0, depth: 0.22, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 7.0}
management: strategy1
