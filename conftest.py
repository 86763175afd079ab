"""Session-wide test isolation: every test run gets its own ROS domain, discovery on localhost."""

import os


def pytest_configure(config):
    """Pick a ROS_DOMAIN_ID for this run so two runs on one machine never hear each other."""
    from cdpr_msgs_py.isolation import isolate_ros_environment
    isolate_ros_environment(os.environ)
