"""ros2 launch cdpr_bringup cell.launch.py scenario:=demo [out:=DIR] [time_mode:=realtime].

The same nodes and parameters as ``cdpr sim`` (both come from ``cdpr_bringup.cell_graph``), in
the namespace ``cdpr`` with ``use_sim_time``. The hardware bridge configures and activates
itself here (``autostart``); ``cdpr sim`` instead activates it once every node is up.
"""

from pathlib import Path

from cdpr_bringup.cell_graph import cell_nodes, default_params_file
from cdpr_msgs_py.paths import resolve_named, share_dir
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node


def _nodes(context):
    def arg(name):
        return LaunchConfiguration(name).perform(context)

    out = Path(arg('out')) if arg('out') else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    specs = cell_nodes(resolve_named('scenario', arg('scenario')),
                       resolve_named('robot', arg('robot')),
                       share_dir('cdpr_hw_bridge') / 'config' / 'mock_hardware.yaml',
                       out, time_mode=arg('time_mode'), management=arg('management'))
    actions = []
    for spec in specs:
        params = [str(default_params_file()), spec.parameters]
        node_class = LifecycleNode if spec.name == 'hw_bridge' else Node
        if spec.name == 'hw_bridge':
            params.append({'autostart': True})
        actions.append(node_class(package=spec.package, executable=spec.executable,
                                  name=spec.name, namespace=arg('namespace'),
                                  arguments=list(spec.arguments),
                                  parameters=params, output='screen'))
    return actions


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument('scenario', default_value='demo', description='name or YAML'),
        DeclareLaunchArgument('robot', default_value='craft', description='name or YAML'),
        DeclareLaunchArgument('out', default_value='', description='events + bag directory'),
        DeclareLaunchArgument('time_mode', default_value='lockstep',
                              description='lockstep | realtime'),
        DeclareLaunchArgument('management', default_value='auto',
                              description='auto | off | strategy1 | strategy2'),
        DeclareLaunchArgument('namespace', default_value='cdpr'),
        OpaqueFunction(function=_nodes),
    ])
