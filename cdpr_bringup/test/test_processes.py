"""ProcessGroup: children stopped in order, none left running."""

import sys

from cdpr_bringup.processes import ProcessGroup

# A child that, on SIGINT, writes whether the marker of the other child exists, then exits.
CHILD = """
import pathlib, signal, sys, time
mine, other = map(pathlib.Path, sys.argv[1:3])
def stop(*_):
    mine.write_text('other gone' if other.exists() else 'other still there')
    sys.exit(0)
signal.signal(signal.SIGINT, stop)
pathlib.Path(str(mine) + '.ready').touch()
while True:
    time.sleep(0.01)
"""


def _wait_ready(*paths):
    import time
    deadline = time.monotonic() + 20.0
    while not all(p.exists() for p in paths):
        assert time.monotonic() < deadline, 'children did not start'
        time.sleep(0.01)


def test_children_named_first_are_stopped_before_the_others(tmp_path):
    recorder, bridge = tmp_path / 'recorder', tmp_path / 'bridge'
    group = ProcessGroup(tmp_path / 'logs', None)
    group.start('bridge', [sys.executable, '-c', CHILD, str(bridge), str(recorder)])
    group.start('recorder', [sys.executable, '-c', CHILD, str(recorder), str(bridge)])
    _wait_ready(tmp_path / 'recorder.ready', tmp_path / 'bridge.ready')
    codes = group.stop(grace=10.0, first=('recorder',))
    assert codes == {'bridge': 0, 'recorder': 0}
    assert recorder.read_text() == 'other still there'   # the bridge still ran meanwhile
    assert bridge.read_text() == 'other gone'
