# Paper Fig. 12: the end of a severe contact managed by Strategy 2 is detected from f_eq
# (|f_eq| < 5 N for 1 s). Same hand as fig11_severe_s2 but it pushes in 1 s, holds and lets go
# at 8.5 s, inside the run; the end should be detected within 1.2 s of 8.5 s.
name: fig12_end_s2
description: Severe push on cable 8 from 2.0 s to 8.5 s, Strategy 2, end detection (Fig. 12).
duration: 11.0
seed: 19
trajectory: trajectories/hold_start.yaml
collisions:
  - {cable: 8, start: 2.0, duration: 6.5, depth: 0.22, position: 0.5,
     direction: [1.0, 1.0, 0.0], rise: 1.0}
management: strategy2
