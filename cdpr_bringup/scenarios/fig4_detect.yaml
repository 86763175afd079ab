# Paper Fig. 4: a hand pushes cable 8 aside; detection only (no management).
# Depth 0.06 m at mid-cable lengthens the path by ~2 mm: delta_tau_8 well above T_h = 5 N.
name: fig4_detect
description: Cable 8 pushed at mid-length for 3 s, management off.
duration: 8.0
seed: 11
trajectory: craft_8phase
collisions:
  - {cable: 8, start: 3.5, duration: 3.0, depth: 0.06, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 0.3}
management: 'off'
