"""The ROS-workspace route: colcon builds the five packages; every executable resolves and runs.

Every executable resolves the way ``ros2 run`` resolves it (ament index ->
``<prefix>/lib/<pkg>/<exe>``), starts and stops cleanly.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys

from ament_index_python.packages import get_package_prefix
from cdpr_bringup.graph_watch import GraphWatcher
from cdpr_bringup.processes import ProcessGroup, resolve_executable
import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ['cdpr_msgs_py', 'cdpr_control', 'cdpr_collision', 'cdpr_hw_bridge', 'cdpr_bringup']
NAMESPACE = '/route_test'

#: (package, executable, args, node name or None for a command checked with --help);
#: for nodes the args go before ``--ros-args``
EXECUTABLES = [
    ('cdpr_control', 'controller', [], 'controller'),
    ('cdpr_collision', 'monitor', [], 'monitor'),
    ('cdpr_collision', 'arbiter', [], 'arbiter'),
    ('cdpr_hw_bridge', 'hw_bridge', [], 'hw_bridge'),
    ('cdpr_bringup', 'recorder', ['--output', '{tmp}/bag'], 'recorder'),
    ('cdpr_bringup', 'rerun_bridge', ['--save', '{tmp}/live.rrd'], 'rerun_bridge'),
    ('cdpr_hw_bridge', 'mock_rt_target', ['--help'], None),
    ('cdpr_bringup', 'replay', ['--help'], None),
    ('cdpr_bringup', 'cdpr', ['--help'], None),
    ('cdpr_bringup', 'cell', ['--help'], None),
]


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    """Build the packages with colcon in a temporary workspace; return the install prefix."""
    ws = tmp_path_factory.mktemp('colcon_ws')
    colcon = Path(sys.executable).parent / 'colcon'
    result = subprocess.run(
        [str(colcon), '--log-base', str(ws / 'log'), 'build', '--base-paths', str(REPO),
         '--build-base', str(ws / 'build'), '--install-base', str(ws / 'install')],
        cwd=ws, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return ws / 'install'


def _ros_env(install: Path) -> dict[str, str]:
    """Return the environment `source install/setup.bash` gives.

    For our isolated install layout.
    """
    env = dict(os.environ)
    prefixes = [str(install / pkg) for pkg in PACKAGES]
    site = [str(install / pkg / 'lib' / f'python{sys.version_info[0]}.{sys.version_info[1]}'
                / 'site-packages') for pkg in PACKAGES]
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(prefixes)
    env['PYTHONPATH'] = os.pathsep.join(site + [env.get('PYTHONPATH', '')])
    return env


def test_colcon_installs_every_package_into_the_ament_index(colcon_install):
    for pkg in PACKAGES:
        assert (colcon_install / pkg / 'share' / 'ament_index' / 'resource_index' / 'packages'
                / pkg).is_file()
        assert (colcon_install / pkg / 'share' / pkg / 'package.xml').is_file()
    assert (colcon_install / 'cdpr_bringup' / 'share' / 'cdpr_bringup' / 'config'
            / 'craft.yaml').is_file()
    assert (colcon_install / 'cdpr_bringup' / 'share' / 'cdpr_bringup' / 'launch'
            / 'cell.launch.py').is_file()


def test_every_executable_resolves_like_ros2_run(colcon_install, monkeypatch):
    env = _ros_env(colcon_install)
    monkeypatch.setenv('AMENT_PREFIX_PATH', env['AMENT_PREFIX_PATH'])
    for pkg, exe, _, _ in EXECUTABLES:
        # ros2 run: the ament index names the package's prefix, the executable is in lib/<pkg>
        prefix = Path(get_package_prefix(pkg))
        assert prefix == colcon_install / pkg
        assert os.access(prefix / 'lib' / pkg / exe, os.X_OK)
        # the cell runner resolves the same way
        assert Path(resolve_executable(pkg, exe)) == prefix / 'lib' / pkg / exe


@pytest.mark.parametrize('pkg,exe,args,node', EXECUTABLES, ids=[e[1] for e in EXECUTABLES])
def test_executable_starts_and_stops_cleanly(colcon_install, tmp_path, pkg, exe, args, node):
    env = _ros_env(colcon_install)
    path = colcon_install / pkg / 'lib' / pkg / exe
    args = [a.format(tmp=tmp_path) for a in args]
    if node is None:
        result = subprocess.run([str(path), *args], env=env, capture_output=True, text=True,
                                timeout=60)
        assert result.returncode == 0, result.stderr[-2000:]
        assert 'usage' in result.stdout.lower()
        return
    argv = [str(path), *args, '--ros-args', '-r', f'__ns:={NAMESPACE}']
    with ProcessGroup(tmp_path / 'logs', env) as group, GraphWatcher() as watcher:
        group.start(exe, argv)
        watcher.wait_for_nodes([f'{NAMESPACE}/{node}'], timeout=60, check=group.check_alive)
        group.children[exe].popen.send_signal(signal.SIGINT)
        code = group.wait_exit(exe, timeout=20)
        assert code == 0, group.children[exe].tail()
