# Composed-cell test: a short minor push on cable 8 with management, run both composed and as
# separate processes; lockstep makes the two runs' events identical.
name: composed_short
description: Cable 8 pushed for 1 s from t = 0.5 s, management auto, 3 s.
duration: 3.0
seed: 11
trajectory: craft_8phase
collisions:
  - {cable: 8, start: 0.5, duration: 1.0, depth: 0.06, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 0.2}
management: auto
