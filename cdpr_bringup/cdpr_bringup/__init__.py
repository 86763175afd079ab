"""Robot and parameter YAML, launch files, scenarios, the cell runner, rosbag record, replay
and offline analysis, rerun views and the paper's figures."""
