"""cell.launch.py, evaluated without a ROS 2 install.

`launch` and `launch_ros` cannot be installed from PyPI here, so this test puts recording
stand-ins for the five classes the file uses in ``sys.modules``, evaluates the launch
description as ``ros2 launch`` would (declared arguments, then the OpaqueFunction with the
arguments' values) and checks the nodes it asks for against ``cell_graph.cell_nodes``: the
same packages, executables, names, namespace and parameters as ``cdpr sim``. What it cannot
check, and a user with ``ros2 launch`` does: that launch_ros starts them.
"""

import importlib.util
from pathlib import Path
import sys
import types

from cdpr_bringup.cell_graph import cell_nodes, default_params_file
from cdpr_msgs_py.paths import resolve_named, share_dir
import pytest

LAUNCH_FILE = Path(__file__).resolve().parents[1] / 'cdpr_bringup' / 'launch' / 'cell.launch.py'


class _Recorded:
    """Keeps its constructor arguments, like the launch actions keep their configuration."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _LaunchConfiguration(_Recorded):
    def perform(self, context):
        return context[self.args[0]]


def _stand_ins() -> dict:
    modules = {name: types.ModuleType(name) for name in (
        'launch', 'launch.actions', 'launch.substitutions', 'launch_ros', 'launch_ros.actions')}
    modules['launch'].LaunchDescription = type('LaunchDescription', (_Recorded,), {})
    modules['launch.actions'].DeclareLaunchArgument = type('DeclareLaunchArgument',
                                                           (_Recorded,), {})
    modules['launch.actions'].OpaqueFunction = type('OpaqueFunction', (_Recorded,), {})
    modules['launch.substitutions'].LaunchConfiguration = _LaunchConfiguration
    modules['launch_ros.actions'].Node = type('Node', (_Recorded,), {})
    modules['launch_ros.actions'].LifecycleNode = type('LifecycleNode', (_Recorded,), {})
    return modules


@pytest.fixture
def launch_module(monkeypatch):
    for name, module in _stand_ins().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('cell_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _evaluate(module, **overrides):
    """Return (declared defaults, node actions) of the description with `overrides`.

    `overrides` as its arguments.
    """
    description = module.generate_launch_description()
    entities = description.args[0]
    declared = {e.args[0]: e.kwargs['default_value'] for e in entities
                if type(e).__name__ == 'DeclareLaunchArgument'}
    opaque = [e for e in entities if type(e).__name__ == 'OpaqueFunction']
    assert len(opaque) == 1
    context = {**declared, **overrides}
    return declared, opaque[0].kwargs['function'](context)


@pytest.mark.parametrize('overrides', [{}, {'time_mode': 'realtime', 'management': 'off',
                                            'namespace': 'cell_b', 'out': '{tmp}'}])
def test_the_launch_file_asks_for_the_runner_s_nodes(launch_module, tmp_path, overrides):
    overrides = {k: v.format(tmp=tmp_path / 'run') for k, v in overrides.items()}
    declared, actions = _evaluate(launch_module, **overrides)
    assert declared == {'scenario': 'demo', 'robot': 'craft', 'out': '', 'time_mode': 'lockstep',
                        'management': 'auto', 'namespace': 'cdpr'}
    args = {**declared, **overrides}
    out = Path(args['out']) if args['out'] else None
    expected = cell_nodes(resolve_named('scenario', args['scenario']),
                          resolve_named('robot', args['robot']),
                          share_dir('cdpr_hw_bridge') / 'config' / 'mock_hardware.yaml', out,
                          time_mode=args['time_mode'], management=args['management'])
    assert [a.kwargs['name'] for a in actions] == [s.name for s in expected]
    for action, spec in zip(actions, expected):
        kwargs = action.kwargs
        assert (kwargs['package'], kwargs['executable']) == (spec.package, spec.executable)
        assert kwargs['namespace'] == args['namespace']
        assert kwargs['arguments'] == list(spec.arguments)
        params = kwargs['parameters']
        assert params[0] == str(default_params_file()) and Path(params[0]).is_file()
        assert params[1] == spec.parameters
        if spec.name == 'hw_bridge':       # configures and activates itself under ros2 launch
            assert type(action).__name__ == 'LifecycleNode' and params[2] == {'autostart': True}
        else:
            assert type(action).__name__ == 'Node' and len(params) == 2
            assert spec.parameters.get('use_sim_time') is True or spec.name == 'hw_bridge'
    if out is not None:
        assert out.is_dir()      # made before the nodes start, for events.jsonl and the bag
