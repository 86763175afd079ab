"""The composed cell: hw_bridge, controller, monitor and arbiter in one process, one executor.

``cdpr sim --composed`` starts this module instead of one process per node (the recorder keeps
its own process: it is an observer, not part of the control loop). The nodes are the same
classes with the same parameters (``--params-file``) and names, in the namespace given by the
ROS arguments, spun by one :class:`~cdpr_msgs_py.node_runtime.LeanExecutor` on one thread:
no process switches and no cross-process DDS hop on the 1 kHz chain. Usage::

    python -m cdpr_bringup.composed_cell --ros-args -r __ns:=/cdpr --params-file params.yaml
"""

from __future__ import annotations

import sys

from cdpr_msgs_py.node_runtime import run_node

#: (package, executable) of the nodes composed here, as in ``cell_graph.cell_nodes``
COMPOSED = (('cdpr_hw_bridge', 'hw_bridge'), ('cdpr_control', 'controller'),
            ('cdpr_collision', 'monitor'), ('cdpr_collision', 'arbiter'))


def make_nodes() -> list:
    """Build the four cell nodes (after ``rclpy.init``) in the order of :data:`COMPOSED`."""
    from cdpr_collision.arbiter_node import ArbiterNode
    from cdpr_collision.monitor_node import MonitorNode
    from cdpr_control.controller_node import ControllerNode
    from cdpr_hw_bridge.bridge_node import HwBridgeNode

    return [HwBridgeNode(), ControllerNode(), MonitorNode(), ArbiterNode()]


def main(args: list[str] | None = None) -> int:
    """Spin the composed cell until SIGINT / SIGTERM; return the exit code."""
    return run_node(make_nodes, sys.argv if args is None else ['composed_cell', *args])


if __name__ == '__main__':
    sys.exit(main())
