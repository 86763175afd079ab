# Whole chain, the demo's slow severe push alone (its residual rises over 5 s, so little stands
# above the baseline at the identification, which names the diagonal partner 4 with low
# confidence): renamed 8 by the pair check, its management moved there, only 8 paid out.
name: safety_slow_push
description: The demo's slow severe push on cable 8 (33.0 s, rise 5 s), trajectory moving.
duration: 36.0
seed: 23
trajectory: craft_8phase
collisions:
  - {cable: 8, start: 33.0, duration: 10.0, depth: 0.2, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 5.0}
management: auto
