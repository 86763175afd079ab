"""The composed cell: hw_bridge, controller, monitor, arbiter (and the recorder) in one process.

``cdpr sim --composed`` starts this module instead of one process per node. The nodes are the
same classes with the same parameters (``--params-file``) and names, in the namespace given by
the ROS arguments, spun by one :class:`~cdpr_msgs_py.node_runtime.LeanExecutor` on one thread:
no process switches and no cross-process DDS hop on the 1 kHz chain. With ``--record BAG_DIR``
the recorder joins them: every stream then stays inside the process (a subscriber in another
process costs each publish of a 1 kHz stream tens of microseconds, the largest share of the
messaging cost of a lockstep tick); the recorder closes its bag when the process stops. Usage::

    python -m cdpr_bringup.composed_cell [--record BAG_DIR] --ros-args -r __ns:=/cdpr \\
        --params-file params.yaml
"""

from __future__ import annotations

import argparse
import sys

from rclpy.utilities import remove_ros_args

from cdpr_msgs_py.node_runtime import run_node

#: (package, executable) of the nodes composed here, as in ``cell_graph.cell_nodes``
COMPOSED = (('cdpr_hw_bridge', 'hw_bridge'), ('cdpr_control', 'controller'),
            ('cdpr_collision', 'monitor'), ('cdpr_collision', 'arbiter'))
#: (package, executable) of the recorder, composed with ``--record``
RECORDER = ('cdpr_bringup', 'recorder')


def make_nodes(record_to: str | None = None) -> list:
    """Build the four cell nodes (after ``rclpy.init``) in the order of :data:`COMPOSED`, and
    last the recorder writing the bag directory ``record_to`` (when given)."""
    from cdpr_collision.arbiter_node import ArbiterNode
    from cdpr_collision.monitor_node import MonitorNode
    from cdpr_control.controller_node import ControllerNode
    from cdpr_hw_bridge.bridge_node import HwBridgeNode

    nodes = [HwBridgeNode(), ControllerNode(), MonitorNode(), ArbiterNode()]
    if record_to is not None:
        from cdpr_bringup.recorder_node import RecorderNode
        nodes.append(RecorderNode(record_to))
    return nodes


def main(args: list[str] | None = None) -> int:
    """Spin the composed cell until SIGINT / SIGTERM; return the exit code."""
    argv = sys.argv if args is None else ['composed_cell', *args]
    parser = argparse.ArgumentParser(prog='composed_cell', description=__doc__.split('\n\n')[0])
    parser.add_argument('--record', metavar='BAG_DIR', default=None,
                        help='compose the recorder too, writing this bag directory (MCAP)')
    own = parser.parse_args(remove_ros_args(argv)[1:])
    return run_node(lambda: make_nodes(own.record), argv)


if __name__ == '__main__':
    sys.exit(main())
