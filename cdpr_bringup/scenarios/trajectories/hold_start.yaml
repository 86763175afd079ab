# Stationary "trajectory": the platform holds the robot's initial pose for 60 s. Used by the
# management figure scenarios (fig8/fig9/fig11): a released (Strategy 1) winch drive is
# non-reversible, so a moving platform would load or slacken the collided cable by itself;
# holding the pose isolates what the hand and the management do, like the paper's figures.
# Kept in a sub-folder so that scenario listings (scenarios/*.yaml) do not see it.
start: {position_m: [1.7839, 2.2297, 0.8689], rpy_rad: [-0.025, -0.05, 0.032]}
phases:
  - {duration_s: 60.0, position_m: [1.7839, 2.2297, 0.8689], rpy_rad: [-0.025, -0.05, 0.032]}
