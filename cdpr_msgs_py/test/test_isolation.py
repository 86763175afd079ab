"""Each run gets its own ROS domain, discovery on localhost."""

from cdpr_msgs_py.isolation import isolate_ros_environment
import pytest


def test_picks_a_domain_and_localhost():
    env = {}
    domain_id = isolate_ros_environment(env)
    assert 1 <= domain_id <= 100
    assert env['ROS_DOMAIN_ID'] == str(domain_id)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'


def test_overrides_inherited_domain_unless_kept():
    env = {'ROS_DOMAIN_ID': '0', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    assert isolate_ros_environment(env) != 0
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    kept = {'ROS_DOMAIN_ID': '42', 'CDPR_KEEP_DOMAIN_ID': '1'}
    assert isolate_ros_environment(kept) == 42 and kept['ROS_DOMAIN_ID'] == '42'


def test_kept_domain_must_be_valid():
    with pytest.raises(ValueError, match='ROS_DOMAIN_ID'):
        isolate_ros_environment({'ROS_DOMAIN_ID': 'x', 'CDPR_KEEP_DOMAIN_ID': '1'})
