"""Session-wide test isolation, the node-test fixtures every package uses, and test bags.

Every test run gets its own ROS domain, discovery on localhost; the bags are the ones the
bag-reading tests open.
"""

import os
from pathlib import Path
import time

import pytest

ROSBAG2_FIXTURES = Path(__file__).resolve().parents[1] / 'shared' / 'fixtures' / 'rosbag2'
CHATTER = ('/chatter', 'std_msgs/msg/String')


def pytest_configure(config):
    """Isolate the run's ROS domain; property tests get no per-example deadline.

    A ROS_DOMAIN_ID of its own, so two runs on one machine never hear each other. Speed is
    measured by the benchmarks, never asserted: on a loaded 2-core machine a single
    hypothesis example (its first, importing) can stall for hundreds of ms.
    """
    from cdpr_msgs_py.isolation import isolate_ros_environment
    from hypothesis import settings
    isolate_ros_environment(os.environ)
    settings.register_profile('no_deadline', deadline=None)
    settings.load_profile('no_deadline')


def spin_until(executor, condition, timeout_s: float = 10.0) -> bool:
    """Spin until `condition()` is true or the timeout [s] passes; return condition()."""
    deadline = time.monotonic() + timeout_s
    while not condition() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
    return condition()


@pytest.fixture
def ros_context():
    """Yield a fresh rclpy Context on its own localhost-only domain; shut down afterwards."""
    from cdpr_msgs_py.isolation import isolate_ros_environment
    import rclpy
    from rclpy.context import Context
    domain_id = isolate_ros_environment(os.environ)
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    yield context
    rclpy.try_shutdown(context=context)


@pytest.fixture
def spin():
    """Return the `spin_until(executor, condition, timeout_s)` helper."""
    return spin_until


@pytest.fixture(scope='session')
def rosbag2_fixtures():
    """Return the rosbag2 fixtures folder beside the repo, if present.

    Bags rosbag2 itself recorded.
    """
    if not ROSBAG2_FIXTURES.is_dir():
        pytest.skip(f'rosbag2 fixtures folder beside the repo absent ({ROSBAG2_FIXTURES})')
    return ROSBAG2_FIXTURES


@pytest.fixture(scope='session')
def chatter_bag(tmp_path_factory):
    """Return a sqlite3 bag of ten std_msgs/String on /chatter and no CDPR topic."""
    from cdpr_bringup import bag_io
    path = tmp_path_factory.mktemp('bags') / 'chatter'
    store = bag_io.typestore()
    with bag_io.BagWriter(path, storage='sqlite3') as bag:
        bag.add_topic(*CHATTER)
        for k in range(10):
            message = store.types[CHATTER[1]](data=f'hello {k}')
            bag.write(CHATTER[0], k * 1_000_000, bag_io.serialize(message, CHATTER[1], store))
    return path


@pytest.fixture(scope='session')
def empty_bag(tmp_path_factory):
    """Return a sqlite3 bag with one topic and no message."""
    from cdpr_bringup import bag_io
    path = tmp_path_factory.mktemp('bags') / 'empty'
    with bag_io.BagWriter(path, storage='sqlite3') as bag:
        bag.add_topic(*CHATTER)
    return path


@pytest.fixture(scope='session')
def wrong_format_bag(tmp_path_factory):
    """Return a sqlite3 bag whose one message is serialised as 'wrong_format', not CDR."""
    from cdpr_bringup import bag_io
    from rosbags.rosbag2 import Writer
    path = tmp_path_factory.mktemp('bags') / 'wrong_format'
    with Writer(path, version=bag_io.METADATA_VERSION) as writer:
        connection = writer.add_connection(*CHATTER, typestore=bag_io.typestore(),
                                           serialization_format='wrong_format')
        writer.write(connection, 0, b'not cdr')
    return path
