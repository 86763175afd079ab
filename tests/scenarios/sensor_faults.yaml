# Sensor-fault run: the platform holds its start pose, no contact, management auto; the four
# dynamometer fault kinds, each on its own cable. Expected: one sensor_fault per faulted cable
# with its kind, then sensor_recovered; no collision and no management.
name: sensor_faults
description: Hold the start pose; dropout, stuck, spike and NaN on cables 1, 3, 5 and 7.
duration: 3.5
seed: 5
trajectory: ../../cdpr_bringup/scenarios/trajectories/hold_start.yaml
collisions: []
management: auto
sensor_faults:
  - {cable: 1, kind: dropout, start: 1.0, duration: 1.0}
  - {cable: 3, kind: stuck, start: 1.0, duration: 1.0}
  - {cable: 5, kind: spike, start: 1.0, duration: 1.0, magnitude: 40.0, interval: 0.1}
  - {cable: 7, kind: nan, start: 1.0, duration: 1.0}
