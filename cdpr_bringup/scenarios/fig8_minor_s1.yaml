# Paper Fig. 8: minor push on cable 8 held for 8 s, managed by Strategy 1: the collided
# cable's measured tension ends near 5 N (drive friction holds it at tau_min + f_c / r_d).
name: fig8_minor_s1
description: Minor constant push on cable 8, Strategy 1.
duration: 16.0
seed: 17
trajectory: craft_8phase
collisions:
  - {cable: 8, start: 4.0, duration: 8.0, depth: 0.06, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 0.3}
management: strategy1
