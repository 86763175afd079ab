# Fault-injection runs: the platform holds its start pose, no contact, management auto. Long
# enough that a test never reaches the end while it kills and restarts nodes.
name: fault_hold
description: Hold the start pose for 60 s without contact (fault-injection tests).
duration: 60.0
seed: 5
trajectory: ../../cdpr_bringup/scenarios/trajectories/hold_start.yaml
collisions: []
management: auto
