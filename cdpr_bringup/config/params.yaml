# Default parameters of the cell's nodes. `cdpr sim` and cell.launch.py overlay the run's own
# values (robot, scenario, output files, time mode) on these; see each package's README for the
# meaning, unit and range of every parameter.
/**:
  ros__parameters: {}
