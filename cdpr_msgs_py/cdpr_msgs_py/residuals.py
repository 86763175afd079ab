"""The monitor's per-tick residuals and verdict as a labelled std_msgs/Float64MultiArray.

Layout (docs/INTERFACES.md §3.3): the data is the concatenation of labelled segments, in
this order, each a ``MultiArrayDimension(label, size, stride=size)``, ``data_offset = 0``:
``dtau`` (8) [N] = tau_m - tau_d, ``g`` (8) [N] eq. (16), ``f_eq`` (3) [N] eq. (17) in world,
``stamp`` (2: sec, nanosec of the tick; exact in float64), ``verdict`` (4: phase code, cable
1..8 or 0, severity code, strategy 0/1/2). The layout is checked on decode.

:class:`ResidualsCdr` is the 1 kHz path (monitor -> arbiter): serialised bytes straight from
and to the fields, with the same checks and errors as :class:`Residuals` and ``from_msg``.
"""

import array
from dataclasses import dataclass
import itertools
import math

from cdpr_msgs_py import wire
from cdpr_msgs_py.collision_state import check_cable, check_strategy, Phase, Severity
from cdpr_msgs_py.convert import (
    checked_vector, deserialize_raw, LayoutError, NonFiniteError, NS_PER_S, ns_to_stamp,
    OutOfRangeError, WrongLengthError
)
from cdpr_msgs_py.names import CABLE_NAMES, N_CABLES
import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

#: (label, size) of each segment, in wire order
LAYOUT = (('dtau', N_CABLES), ('g', N_CABLES), ('f_eq', 3), ('stamp', 2), ('verdict', 4))
DATA_LENGTH = sum(size for _, size in LAYOUT)
VERDICT_FIELDS = ('phase_code', 'cable', 'severity_code', 'strategy')
_CODES_START = DATA_LENGTH - 6  # stamp (2) + verdict (4)
_DATA_LABELS = tuple(f'{label}[{index}]' for label, size in LAYOUT for index in range(size))
_PHASE_CODES = frozenset(int(member) for member in Phase)
_SEVERITY_CODES = frozenset(int(member) for member in Severity)
#: every valid (phase_code, cable, severity_code, strategy): one set lookup per tick checks a
#: verdict of plain ints (anything else goes through _check_verdict for its typed error)
_VALID_VERDICTS = frozenset(itertools.product(sorted(_PHASE_CODES), range(N_CABLES + 1),
                                              sorted(_SEVERITY_CODES), (0, 1, 2)))
_INT32_LIMIT = 2 ** 31     # stamp.sec must fit in int32 (as in ns_to_stamp)


def _frozen(vector: np.ndarray) -> np.ndarray:
    vector = vector.copy()
    vector.setflags(write=False)
    return vector


@dataclass(frozen=True, eq=False)
class Residuals:
    """Residuals of one tick: dtau (8,) [N], g (8,) [N], f_eq (3,) [N] and the verdict codes."""

    stamp_ns: int
    dtau: np.ndarray
    g: np.ndarray
    f_eq: np.ndarray
    phase_code: int = int(Phase.IDLE)
    cable: int = 0
    severity_code: int = int(Severity.NONE)
    strategy: int = 0

    def __post_init__(self):
        if isinstance(self.stamp_ns, bool) or not isinstance(self.stamp_ns, (int, np.integer)):
            raise TypeError(f'stamp_ns: expected integer nanoseconds, got {self.stamp_ns!r}')
        object.__setattr__(self, 'stamp_ns', int(self.stamp_ns))
        object.__setattr__(self, 'dtau', _frozen(checked_vector(self.dtau, 'dtau', N_CABLES,
                                                                CABLE_NAMES)))
        object.__setattr__(self, 'g', _frozen(checked_vector(self.g, 'g', N_CABLES,
                                                             CABLE_NAMES)))
        object.__setattr__(self, 'f_eq', _frozen(checked_vector(self.f_eq, 'f_eq', 3)))
        _check_verdict(self.phase_code, self.cable, self.severity_code, self.strategy, '')
        for field in VERDICT_FIELDS:
            object.__setattr__(self, field, int(getattr(self, field)))

    @property
    def phase(self) -> Phase:
        """Return the phase as a :class:`Phase`."""
        return Phase(self.phase_code)

    @property
    def severity(self) -> Severity:
        """Return the severity as a :class:`Severity`."""
        return Severity(self.severity_code)

    def to_msg(self, msg: Float64MultiArray | None = None) -> Float64MultiArray:
        """Fill ``msg`` (a new Float64MultiArray if None) with the labelled layout and data."""
        msg = Float64MultiArray() if msg is None else msg
        dims = msg.layout.dim
        if len(dims) != len(LAYOUT) or any(
                dim.label != label or dim.size != size or dim.stride != size
                for dim, (label, size) in zip(dims, LAYOUT)):
            msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=size)
                              for label, size in LAYOUT]
        msg.layout.data_offset = 0
        sec, nanosec = divmod(self.stamp_ns, NS_PER_S)
        data = array.array('d')
        data.frombytes(self.dtau.tobytes())
        data.frombytes(self.g.tobytes())
        data.frombytes(self.f_eq.tobytes())
        data.extend((float(sec), float(nanosec), float(self.phase_code), float(self.cable),
                     float(self.severity_code), float(self.strategy)))
        msg.data = data
        return msg

    @classmethod
    def from_msg(cls, msg: Float64MultiArray) -> 'Residuals':
        """Decode and validate (layout, finiteness, codes); MessageError subclasses if bad."""
        check_layout(msg)
        return cls._from_data(np.array(msg.data, dtype=np.float64))

    @classmethod
    def _from_data(cls, data: np.ndarray) -> 'Residuals':
        """Return the validated residuals of the DATA_LENGTH doubles of a message.

        The residuals hold a fresh array.
        """
        if not math.isfinite(data.sum()):
            for index, value in enumerate(data.tolist()):
                if not math.isfinite(value):
                    raise NonFiniteError('data', f'data[{index}] ({_DATA_LABELS[index]}) '
                                                 f'is {value}')
        codes = data[_CODES_START:].tolist()
        integers = [int(code) for code in codes]
        if integers != codes:           # a code with a fraction
            offset = next(i for i, code in enumerate(codes) if not code.is_integer())
            index = _CODES_START + offset
            raise OutOfRangeError('data', f'data[{index}] ({_DATA_LABELS[index]}): '
                                          f'expected an integer, got {codes[offset]!r}')
        sec, nanosec, phase, cable, severity, strategy = integers
        if not 0 <= nanosec < NS_PER_S:
            raise OutOfRangeError('data', f'data[{_CODES_START + 1}] (stamp[1]): nanosec '
                                          f'{nanosec} not in [0, 1e9)')
        stamp_ns = sec * NS_PER_S + nanosec
        if not -_INT32_LIMIT <= sec < _INT32_LIMIT:
            ns_to_stamp(stamp_ns)       # raises its OutOfRangeError
        if (phase, cable, severity, strategy) not in _VALID_VERDICTS:
            _check_verdict(phase, cable, severity, strategy)
        data.setflags(write=False)
        residuals = object.__new__(cls)  # fields validated above: skip the re-validation
        residuals.__dict__.update(stamp_ns=stamp_ns, dtau=data[0:8], g=data[8:16],
                                  f_eq=data[16:19], phase_code=phase, cable=cable,
                                  severity_code=severity, strategy=strategy)
        return residuals


class ResidualsCdr:
    """Serialised residuals (the fixed layout) <-> fields, without a message per tick.

    :meth:`encode` gives the bytes of ``Residuals(...).to_msg()`` and raises as the
    constructor does; :meth:`decode` gives ``Residuals.from_msg`` of the message. The layout is
    ``wire.float64_multi_array``'s, the data its last DATA_LENGTH doubles; a message whose
    bytes before them are those :meth:`encode` writes (the layout, padding zeroed) is read at
    that offset, any other (another serialiser's padding, a bad layout) is deserialised and
    checked by ``from_msg``, so it is refused as there.
    """

    def __init__(self):
        layout = wire.float64_multi_array([(label, size, size) for label, size in LAYOUT],
                                          DATA_LENGTH)
        self._offset = layout.doubles['data']
        self._prefix = layout.template[:self._offset]
        self._buffer = bytearray(layout.template)
        self._data = np.frombuffer(self._buffer, np.float64, DATA_LENGTH, self._offset)

    def encode(self, stamp_ns: int, dtau, g, f_eq, phase_code: int = int(Phase.IDLE),
               cable: int = 0, severity_code: int = int(Severity.NONE),
               strategy: int = 0) -> bytes:
        """Return the serialised residuals of stamp_ns [ns] and the verdict codes.

        Residuals: dtau (8,), g (8,), f_eq (3,) [N].
        """
        if not (type(stamp_ns) is int and _is_float_vector(dtau, N_CABLES)
                and _is_float_vector(g, N_CABLES) and _is_float_vector(f_eq, 3)
                and math.isfinite(dtau.sum() + g.sum() + f_eq.sum())
                and (phase_code, cable, severity_code, strategy) in _VALID_VERDICTS
                and type(phase_code) is int and type(cable) is int
                and type(severity_code) is int and type(strategy) is int):
            checked = Residuals(stamp_ns, dtau, g, f_eq, phase_code, cable, severity_code,
                                strategy)   # raises the constructor's error, or converts
            stamp_ns, dtau, g, f_eq = checked.stamp_ns, checked.dtau, checked.g, checked.f_eq
            phase_code, cable = checked.phase_code, checked.cable
            severity_code, strategy = checked.severity_code, checked.strategy
        data = self._data
        data[0:8] = dtau
        data[8:16] = g
        data[16:19] = f_eq
        sec, nanosec = divmod(stamp_ns, NS_PER_S)
        data[_CODES_START:] = (sec, nanosec, phase_code, cable, severity_code, strategy)
        return bytes(self._buffer)

    def decode(self, raw: bytes) -> Residuals:
        """Return the validated residuals of a serialised message.

        Raises MessageError subclasses if it is bad.
        """
        offset = self._offset
        if len(raw) == len(self._buffer) and raw[:offset] == self._prefix:
            return Residuals._from_data(np.frombuffer(raw, np.float64, DATA_LENGTH, offset).copy())
        return Residuals.from_msg(deserialize_raw(raw, Float64MultiArray))


def _is_float_vector(values, length: int) -> bool:
    return type(values) is np.ndarray and values.dtype == np.float64 \
        and values.shape == (length,)


def _check_verdict(phase_code, cable, severity_code, strategy, prefix: str = 'verdict.'):
    if isinstance(phase_code, bool) or phase_code not in _PHASE_CODES:
        raise OutOfRangeError(f'{prefix}phase_code', f'{prefix}phase_code: expected one of '
                                                     f'{sorted(_PHASE_CODES)}, '
                                                     f'got {phase_code!r}')
    if isinstance(severity_code, bool) or severity_code not in _SEVERITY_CODES:
        raise OutOfRangeError(f'{prefix}severity_code', f'{prefix}severity_code: expected one '
                                                        f'of {sorted(_SEVERITY_CODES)}, '
                                                        f'got {severity_code!r}')
    check_cable(cable, f'{prefix}cable')
    check_strategy(strategy, f'{prefix}strategy')


def check_layout(msg: Float64MultiArray) -> None:
    """Raise LayoutError / WrongLengthError unless ``msg`` has the documented layout."""
    dims = msg.layout.dim
    if len(dims) != len(LAYOUT):
        raise LayoutError('layout.dim', f'layout.dim: expected {len(LAYOUT)} dimensions '
                                        f'({", ".join(label for label, _ in LAYOUT)}), '
                                        f'got {len(dims)}')
    for index, (dim, (label, size)) in enumerate(zip(dims, LAYOUT)):
        field = f'layout.dim[{index}]'
        if dim.label != label:
            raise LayoutError(f'{field}.label',
                              f'{field}.label: expected {label!r}, got {dim.label!r}')
        if dim.size != size or dim.stride != size:
            raise LayoutError(f'{field}.size', f'{field} ({label}): expected size and stride '
                                               f'{size}, got {dim.size} and {dim.stride}')
    if msg.layout.data_offset != 0:
        raise LayoutError('layout.data_offset',
                          f'layout.data_offset: expected 0, got {msg.layout.data_offset}')
    if len(msg.data) != DATA_LENGTH:
        raise WrongLengthError('data', f'data: expected {DATA_LENGTH} values, '
                                       f'got {len(msg.data)}')
