"""The management command (arbiter -> controller), one per tick, as a sensor_msgs/JointState.

Layout (docs/INTERFACES.md §3.2): names ``cable_1..cable_8``; ``position`` = delta_q_d
[rad] added to the desired winch angle (negative pays cable out); ``velocity`` =
joint-feedback factor [0..1] applied to the PID output Gamma_c; ``effort`` = tension ceiling
tau_max [N] (> 0); ``header.stamp`` = stamp of the tick it answers.
"""

from dataclasses import dataclass

from cdpr_msgs_py import wire
from cdpr_msgs_py.convert import (
    arrays_to_joint_state, checked_vector, joint_state_to_arrays, JointStateCdr, OutOfRangeError,
    raw_stamp_ns, split_stamp, stamp_to_ns
)
from cdpr_msgs_py.names import CABLE_NAMES, N_CABLES
import numpy as np
from sensor_msgs.msg import JointState


# The in-range tests of the 1 kHz path are done on Python floats (min / max of 8 floats
# cost less than one NumPy reduction); a failing one is located with NumPy below.
def _check_factor(factor: np.ndarray, field: str) -> None:
    values = factor.tolist()
    if min(values) >= 0.0 and max(values) <= 1.0:
        return
    bad = np.flatnonzero((factor < 0.0) | (factor > 1.0))
    if bad.size:
        index = int(bad[0])
        raise OutOfRangeError(field, f'{field}[{index}] ({CABLE_NAMES[index]}): feedback factor '
                                     f'{factor[index]:g} not in [0, 1]')


def _check_tau_max(tau_max: np.ndarray, field: str) -> None:
    if min(tau_max.tolist()) > 0.0:
        return
    bad = np.flatnonzero(tau_max <= 0.0)
    if bad.size:
        index = int(bad[0])
        raise OutOfRangeError(field, f'{field}[{index}] ({CABLE_NAMES[index]}): tau_max '
                                     f'{tau_max[index]:g} N must be > 0')


def _frozen(vector: np.ndarray) -> np.ndarray:
    vector = vector.copy()
    vector.setflags(write=False)
    return vector


@dataclass(frozen=True, eq=False)
class ManagementCommand:
    """Per-cable management of one tick (arrays (8,), read-only).

    ``delta_q`` [rad] winch-angle shift, ``feedback_factor`` [0..1] on Gamma_c, ``tau_max`` [N]
    tension ceiling (> 0); ``stamp_ns`` the tick answered [ns].
    """

    stamp_ns: int
    delta_q: np.ndarray
    feedback_factor: np.ndarray
    tau_max: np.ndarray

    def __post_init__(self):
        if isinstance(self.stamp_ns, bool) or not isinstance(self.stamp_ns, (int, np.integer)):
            raise TypeError(f'stamp_ns: expected integer nanoseconds, got {self.stamp_ns!r}')
        object.__setattr__(self, 'stamp_ns', int(self.stamp_ns))
        delta_q = checked_vector(self.delta_q, 'delta_q', N_CABLES, CABLE_NAMES)
        factor = checked_vector(self.feedback_factor, 'feedback_factor', N_CABLES, CABLE_NAMES)
        tau_max = checked_vector(self.tau_max, 'tau_max', N_CABLES, CABLE_NAMES)
        _check_factor(factor, 'feedback_factor')
        _check_tau_max(tau_max, 'tau_max')
        object.__setattr__(self, 'delta_q', _frozen(delta_q))
        object.__setattr__(self, 'feedback_factor', _frozen(factor))
        object.__setattr__(self, 'tau_max', _frozen(tau_max))

    @classmethod
    def nominal(cls, stamp_ns: int, tau_max) -> 'ManagementCommand':
        """Return the nominal command: no shift, full feedback, ceiling ``tau_max`` [N].

        ``tau_max`` is a scalar or (8,) array (the robot's tau_max).
        """
        ceiling = np.broadcast_to(np.asarray(tau_max, dtype=np.float64), (N_CABLES,))
        return cls(stamp_ns, np.zeros(N_CABLES), np.ones(N_CABLES), ceiling)

    def is_nominal(self, tau_max) -> bool:
        """Return True when this is the nominal command for ceiling ``tau_max`` [N]."""
        return (not self.delta_q.any() and bool(np.all(self.feedback_factor == 1.0))
                and bool(np.all(self.tau_max == tau_max)))

    def to_msg(self, msg: JointState | None = None) -> JointState:
        """Fill ``msg`` (a new JointState if None) with this command."""
        return arrays_to_joint_state(self.stamp_ns, CABLE_NAMES, position=self.delta_q,
                                     velocity=self.feedback_factor, effort=self.tau_max,
                                     msg=msg)

    @classmethod
    def from_msg(cls, msg: JointState) -> 'ManagementCommand':
        """Decode and validate a management JointState (MessageError subclasses on bad input)."""
        return cls._from_arrays(stamp_to_ns(msg.header.stamp),
                                joint_state_to_arrays(msg, CABLE_NAMES))

    @classmethod
    def _from_arrays(cls, stamp_ns: int, arrays: dict) -> 'ManagementCommand':
        """Return the command of decoded JointState arrays, its factors and ceilings checked here.

        The arrays are finite, (8,), in cable order: checked by the decoder.
        """
        delta_q, factor, tau_max = arrays['position'], arrays['velocity'], arrays['effort']
        _check_factor(factor, 'velocity')
        _check_tau_max(tau_max, 'effort')
        delta_q.setflags(write=False)
        factor.setflags(write=False)
        tau_max.setflags(write=False)
        command = object.__new__(cls)  # fields validated above: skip the re-validation
        fields = command.__dict__
        fields['stamp_ns'] = stamp_ns
        fields['delta_q'] = delta_q
        fields['feedback_factor'] = factor
        fields['tau_max'] = tau_max
        return command

    def with_stamp(self, stamp_ns: int) -> 'ManagementCommand':
        """Return this command for another tick ``stamp_ns`` [ns] (the same read-only arrays)."""
        command = object.__new__(ManagementCommand)
        command.__dict__.update(self.__dict__, stamp_ns=int(stamp_ns))
        return command

    def __eq__(self, other):
        if not isinstance(other, ManagementCommand):
            return NotImplemented
        return (self.stamp_ns == other.stamp_ns
                and np.array_equal(self.delta_q, other.delta_q)
                and np.array_equal(self.feedback_factor, other.feedback_factor)
                and np.array_equal(self.tau_max, other.tau_max))

    __hash__ = None


class ManagementCommandCdr:
    """Serialised management JointState <-> :class:`ManagementCommand`.

    For the nodes' raw subscriptions and publisher; validated as
    :meth:`ManagementCommand.from_msg`.

    The arbiter sends the same command tick after tick, restamped: a command with the
    (read-only) arrays of the last one encoded only has the stamp of those bytes rewritten,
    and a message whose bytes after the stamp equal the last decoded one's gives that
    command's arrays again, with its own stamp, without decoding or checking them again.
    """

    def __init__(self):
        self._cdr = JointStateCdr(CABLE_NAMES)
        self._last_body: tuple[bytes, bytes] | None = None
        self._last: ManagementCommand | None = None
        self._sent: ManagementCommand | None = None
        self._sent_raw = bytearray()

    def encode(self, command: ManagementCommand) -> bytes:
        """Return the serialised JointState of ``command``."""
        sent = self._sent
        if sent is not None and command.delta_q is sent.delta_q \
                and command.feedback_factor is sent.feedback_factor \
                and command.tau_max is sent.tau_max:
            wire.STAMP.pack_into(self._sent_raw, wire.BODY, *split_stamp(command.stamp_ns))
            return bytes(self._sent_raw)
        raw = self._cdr.encode(command.stamp_ns, position=command.delta_q,
                               velocity=command.feedback_factor, effort=command.tau_max)
        self._sent, self._sent_raw = command, bytearray(raw)
        return raw

    def decode(self, raw: bytes) -> ManagementCommand:
        """Return the command of a serialised JointState.

        Raises a MessageError subclass naming the field of a malformed one.
        """
        # the encapsulation header (byte order) and everything after the stamp
        body = (raw[:wire.BODY], raw[wire.STAMP_END:])
        if body == self._last_body:
            return self._last.with_stamp(raw_stamp_ns(raw))
        command = ManagementCommand._from_arrays(*self._cdr.decode(raw))
        self._last_body, self._last = body, command
        return command
