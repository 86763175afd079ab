"""The bridge's held tension readings (``cables/held``), one sensor_msgs/JointState per tick.

Layout (docs/INTERFACES.md §3.8): names ``cable_1..cable_8``; ``effort`` = :data:`HELD` (1.0)
where the effort of the ``cables/measured`` message with the same ``header.stamp`` is a held
value (the bridge replaced a non-finite reading by that cable's last finite one), else
:data:`NOT_HELD` (0.0); ``position`` and ``velocity`` empty. The bridge publishes one with
every ``cables/measured`` message, so a reader pairs them by stamp.

No rclpy: the nodes move the flags as CDR with ``convert.JointStateCdr(CABLE_NAMES,
FIELDS)``; the offline analysis reads them from bag arrays.
"""

from cdpr_msgs_py.names import CABLE_NAMES, N_CABLES
import numpy as np

HELD = 1.0
NOT_HELD = 0.0
#: the JointState arrays the message fills
FIELDS = ('effort',)


class HeldFlagError(ValueError):
    """A flag is neither HELD nor NOT_HELD; ``field`` names where."""

    def __init__(self, field: str, text: str):
        self.field = field
        super().__init__(text)


def to_flags(held) -> np.ndarray:
    """(..., 8) float64 flags (HELD / NOT_HELD) of a (..., 8) bool mask of held readings."""
    return np.where(held, HELD, NOT_HELD)


def from_flags(flags, field: str = 'effort') -> np.ndarray:
    """(..., 8) bool mask of held readings of (..., 8) flags.

    Raises HeldFlagError for another width than 8 and naming the first value that is neither
    HELD nor NOT_HELD, e.g. ``effort[3] (cable_4): 0.5 is not a held flag (1 or 0)``.
    """
    flags = np.asarray(flags, dtype=np.float64)
    if flags.ndim == 0 or flags.shape[-1] != N_CABLES:
        raise HeldFlagError(field, f'{field}: expected {N_CABLES} flags per tick, got shape '
                                   f'{flags.shape}')
    held = flags == HELD
    bad = ~held & (flags != NOT_HELD)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        where = ', '.join(map(str, index))
        raise HeldFlagError(field, f'{field}[{where}] ({CABLE_NAMES[index[-1]]}): '
                                   f'{float(flags[index])!r} is not a held flag (1 or 0)')
    return held
