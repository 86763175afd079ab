"""Tests of the bag writer in a child process (cdpr_bringup.bag_spool)."""

import signal
import subprocess
import sys
import textwrap

from cdpr_bringup import bag_io
from cdpr_bringup.bag_spool import SpooledBagWriter
import pytest

JOINT_STATE = 'sensor_msgs/msg/JointState'


def _joint_state_bytes(value: float) -> bytes:
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    return serialize_message(JointState(name=['w'] * 8, effort=[value] * 8))


def _read_all(path):
    return [(topic, stamp, bytes(raw))
            for topic, _, stamp, raw in bag_io.open_bag(path).raw_messages()]


def test_writes_the_same_bag_as_bag_writer(tmp_path):
    """The spool writes the same bag as BagWriter.

    Batches of every size (a flush every 7 messages, and the rest at close) arrive in order, with
    their stamps, on their topics; counts and metadata as BagWriter's.
    """
    messages = [('/a' if k % 3 else '/b', 1000 * k, _joint_state_bytes(float(k)))
                for k in range(100)]
    results = {}
    for name, writer in (('spooled', SpooledBagWriter(tmp_path / 'spooled', flush_messages=7)),
                         ('direct', bag_io.BagWriter(tmp_path / 'direct'))):
        with writer:
            writer.add_topic('/a', JOINT_STATE, bag_io.make_qos(depth=1000))
            writer.add_topic('/b', JOINT_STATE)
            for topic, stamp, raw in messages:
                writer.write(topic, stamp, raw)
        results[name] = (_read_all(tmp_path / name), writer.counts)
        assert (tmp_path / name / 'metadata.yaml').is_file()
    assert results['spooled'] == results['direct']
    assert results['spooled'][1] == {'/a': 66, '/b': 34}
    assert results['spooled'][0] == messages


def test_errors_are_raised_in_the_parent(tmp_path):
    with pytest.raises(bag_io.BagFormatError, match='storage'):
        SpooledBagWriter(tmp_path / 'x', storage='zip')
    (tmp_path / 'taken').mkdir()
    with pytest.raises(bag_io.BagError, match='taken'):
        SpooledBagWriter(tmp_path / 'taken').open()
    writer = SpooledBagWriter(tmp_path / 'bag').open()
    with pytest.raises(bag_io.BagFormatError, match="'/c'.*no_msgs/msg/Nope"):
        writer.add_topic('/c', 'no_msgs/msg/Nope')
    with pytest.raises(bag_io.BagError, match="'/d' was not added"):
        writer.write('/d', 0, b'')
    writer.add_topic('/a', JOINT_STATE)
    with pytest.raises(bag_io.BagError, match='added twice'):
        writer.add_topic('/a', JOINT_STATE)
    writer.close()
    writer.close()      # idempotent


def test_a_dead_writer_process_is_named(tmp_path):
    writer = SpooledBagWriter(tmp_path / 'bag', flush_messages=1).open()
    writer.add_topic('/a', JOINT_STATE)
    writer._process.kill()
    writer._process.wait()
    with pytest.raises(bag_io.BagError, match='bag writer process exited with code -9'):
        for k in range(10):     # the pipe may take a write or two before it breaks
            writer.write('/a', k, _joint_state_bytes(1.0))
    with pytest.raises(bag_io.BagError, match='exited with code -9'):
        writer.close()


def test_the_writer_process_ignores_sigint_and_finishes_the_bag(tmp_path):
    writer = SpooledBagWriter(tmp_path / 'bag').open()
    writer.add_topic('/a', JOINT_STATE)
    writer._process.send_signal(signal.SIGINT)
    writer._process.send_signal(signal.SIGTERM)
    for k in range(200):
        writer.write('/a', k, _joint_state_bytes(float(k)))
    writer.close()
    assert writer.counts == {'/a': 200}
    assert len(_read_all(tmp_path / 'bag')) == 200


def test_the_bag_is_finished_when_the_parent_dies(tmp_path):
    """The bag is finished when the parent dies.

    A parent killed without closing: the child sees its pipe end and closes the bag with every
    batch it was sent.
    """
    script = textwrap.dedent(f"""
        import os
        from cdpr_bringup.bag_spool import SpooledBagWriter
        from rclpy.serialization import serialize_message
        from sensor_msgs.msg import JointState
        writer = SpooledBagWriter({str(tmp_path / 'bag')!r}, flush_messages=10).open()
        writer.add_topic('/a', {JOINT_STATE!r})
        raw = serialize_message(JointState(effort=[1.0] * 8))
        for k in range(50):
            writer.write('/a', k, raw)
        print(writer._process.pid, flush=True)
        os._exit(3)
    """)
    parent = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            timeout=60)
    assert parent.returncode == 3, parent.stderr
    child = int(parent.stdout.split()[-1])
    assert _wait_exited(child, 30.0), 'the writer process did not exit after its parent died'
    assert (tmp_path / 'bag' / 'metadata.yaml').is_file()
    assert len(_read_all(tmp_path / 'bag')) == 50


def _wait_exited(pid: int, timeout_s: float) -> bool:
    """Wait until process ``pid`` (not our child: no handle to wait on) is gone or a zombie."""
    import time
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            state = open(f'/proc/{pid}/stat').read().rsplit(')', 1)[1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            return True
        if state in ('Z', 'X'):
            return True
        time.sleep(0.02)
    return False
