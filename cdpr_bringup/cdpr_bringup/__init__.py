"""Cell bringup: robot and parameter YAML, launch files, scenarios, the cell runner.

Also rosbag record, replay and offline analysis, rerun views and the paper's figures.
"""
