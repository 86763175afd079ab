# Collision-free run of the whole 60 s trajectory: the false-alarm / noise-band reference.
name: nominal
description: 60 s eight-phase trajectory, no human contact.
duration: 60.0
seed: 7
trajectory: craft_8phase
collisions: []
management: auto
