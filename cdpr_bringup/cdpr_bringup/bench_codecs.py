"""``cdpr bench --only codecs``: each hand-written CDR codec against the library path it replaces.

Figures returned, never asserted on time.

Per message [us], best of ``repeats`` means over ``iterations``: ``<case>_codec_us`` the
codec the nodes run (``cdpr_msgs_py.convert`` / ``residuals`` / ``management``, layouts from
``cdpr_msgs_py.wire``), ``<case>_rclpy_us`` the validated converter and
``rclpy.serialization`` doing the same (encode: arrays -> bytes; decode: bytes -> validated
arrays). ``*_repeat`` cases are the management command of the idle ticks (same arrays, new
stamp). ``bag_<topic>_arrays_us`` is ``bag_io.joint_arrays`` / ``pose_arrays`` on a list of
``messages`` raw messages, per message, and ``bag_<topic>_typestore_us`` the rosbags type
store decoding each and collecting the same arrays.
"""

import time

import numpy as np


def _us(function, iterations: int, repeats: int) -> float:
    """Best of ``repeats`` mean wall times [us] of ``function()``."""
    best = float('inf')
    for _ in range(repeats):
        start = time.perf_counter_ns()
        for _ in range(iterations):
            function()
        best = min(best, (time.perf_counter_ns() - start) / iterations / 1000.0)
    return round(best, 3)


def _alternating(first, second):
    """Return a function returning ``first``, ``second``, ``first``, ... (cache misses)."""
    items = [first, second]
    state = [0]

    def next_item():
        state[0] ^= 1
        return items[state[0]]
    return next_item


def _live_cases() -> dict:
    """Case -> (codec function, rclpy function)."""
    from cdpr_msgs_py import convert as cv
    from cdpr_msgs_py.management import ManagementCommand, ManagementCommandCdr
    from cdpr_msgs_py.names import CABLE_NAMES
    from cdpr_msgs_py.residuals import Residuals, ResidualsCdr
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    values, p, v = np.linspace(0.5, 4.0, 8), np.array([0.1, 0.2, 0.3]), np.arange(6.0)
    rotation = cv.quaternion_to_matrix(0.1, -0.2, 0.3, 0.927)
    joints, pose = cv.JointStateCdr(CABLE_NAMES), cv.PoseStampedCdr()
    twist, wrench, point = cv.TwistStampedCdr(), cv.WrenchStampedCdr(), cv.PointStampedCdr()
    residuals = ResidualsCdr()
    joint_raw = joints.encode(1, position=values, velocity=values, effort=values)
    pose_raw = pose.encode(1, p, rotation)
    residuals_raw = residuals.encode(1, values, values, p)
    nominal = ManagementCommand.nominal(1, 100.0)
    managed = ManagementCommand(1, -0.01 * values, np.full(8, 0.5), np.full(8, 80.0))
    sender, receiver = ManagementCommandCdr(), ManagementCommandCdr()
    command_raws = [ManagementCommandCdr().encode(c) for c in (nominal, managed)]
    other_command, other_raw = _alternating(nominal, managed), _alternating(*command_raws)
    restamped = nominal.with_stamp(2)
    return {
        'joint_state_encode': (
            lambda: joints.encode(1, position=values, velocity=values, effort=values),
            lambda: serialize_message(cv.arrays_to_joint_state(1, CABLE_NAMES, values, values,
                                                               values))),
        'joint_state_decode': (
            lambda: joints.decode(joint_raw),
            lambda: cv.joint_state_to_arrays(deserialize_message(joint_raw, JointState),
                                             CABLE_NAMES)),
        'pose_encode': (lambda: pose.encode(1, p, rotation),
                        lambda: serialize_message(cv.arrays_to_pose(1, p, rotation))),
        'pose_decode': (lambda: pose.decode(pose_raw),
                        lambda: cv.pose_to_arrays(deserialize_message(pose_raw, PoseStamped))),
        'twist_encode': (lambda: twist.encode(1, v),
                         lambda: serialize_message(cv.array_to_twist(1, v))),
        'wrench_encode': (lambda: wrench.encode(1, p, p),
                          lambda: serialize_message(cv.arrays_to_wrench(1, p, p))),
        'point_encode': (lambda: point.encode(1, p),
                         lambda: serialize_message(cv.array_to_point(1, p))),
        'residuals_encode': (
            lambda: residuals.encode(1, values, values, p),
            lambda: serialize_message(Residuals(1, values, values, p).to_msg())),
        'residuals_decode': (
            lambda: residuals.decode(residuals_raw),
            lambda: Residuals.from_msg(deserialize_message(residuals_raw, Float64MultiArray))),
        'management_encode': (lambda: sender.encode(other_command()),
                              lambda: serialize_message(other_command().to_msg())),
        'management_encode_repeat': (lambda: sender.encode(restamped),
                                     lambda: serialize_message(restamped.to_msg())),
        'management_decode': (
            lambda: receiver.decode(other_raw()),
            lambda: ManagementCommand.from_msg(deserialize_message(other_raw(), JointState))),
        'management_decode_repeat': (
            lambda: receiver.decode(command_raws[0]),
            lambda: ManagementCommand.from_msg(deserialize_message(command_raws[0],
                                                                   JointState))),
    }


def _bag_figures(messages: int, repeats: int) -> dict:
    """Vectorised bag arrays against the rosbags type store, per message [us]."""
    from cdpr_bringup import bag_io
    from cdpr_msgs_py import convert as cv
    from cdpr_msgs_py.names import CABLE_NAMES, JOINT_STATE, POSE_STAMPED

    joints, pose = cv.JointStateCdr(CABLE_NAMES), cv.PoseStampedCdr()
    joint_raws = [joints.encode(k, position=np.full(8, k), velocity=np.ones(8),
                                effort=np.ones(8)) for k in range(messages)]
    pose_raws = [pose.encode(k, np.ones(3), np.eye(3)) for k in range(messages)]
    store = bag_io.typestore()

    def joint_state_typestore():
        decoded = [store.deserialize_cdr(raw, JOINT_STATE) for raw in joint_raws]
        return [np.array([getattr(msg, field) for msg in decoded])
                for field in ('position', 'velocity', 'effort')]

    def pose_typestore():
        decoded = [store.deserialize_cdr(raw, POSE_STAMPED).pose for raw in pose_raws]
        return (np.array([(m.position.x, m.position.y, m.position.z) for m in decoded]),
                np.array([(m.orientation.x, m.orientation.y, m.orientation.z,
                           m.orientation.w) for m in decoded]))

    per_message = {
        'bag_joint_state_arrays_us': lambda: bag_io.joint_arrays(joint_raws),
        'bag_joint_state_typestore_us': joint_state_typestore,
        'bag_pose_arrays_us': lambda: bag_io.pose_arrays(pose_raws),
        'bag_pose_typestore_us': pose_typestore,
    }
    return {name: round(_us(function, 1, repeats) / messages, 4)
            for name, function in per_message.items()}


def run(iterations: int = 2000, messages: int = 2000, repeats: int = 3) -> dict:
    """Time every hand-written codec and its library counterpart; returns the figures."""
    figures = {}
    for case, (codec, library) in _live_cases().items():
        figures[f'{case}_codec_us'] = _us(codec, iterations, repeats)
        figures[f'{case}_rclpy_us'] = _us(library, iterations, repeats)
    figures.update(_bag_figures(messages, repeats))
    return figures


if __name__ == '__main__':
    print(run())
