"""Scenario file of the simulated cell (docs/INTERFACES.md §8) -> :class:`Scenario`.

Keys: ``duration`` [s] (> 0), ``seed`` (int >= 0), ``trajectory`` (a name such as
``craft_8phase`` or a path; a relative path is taken from the scenario file's folder),
``collisions`` (list of contacts, may be empty or absent), ``management`` (auto | off |
strategy1 | strategy2; an unquoted YAML ``off`` reads as false and is accepted as 'off'), and
optional ``name`` (default: the file stem), ``description``, ``realtime`` (default false).
Each contact: ``cable`` 1..8, ``start`` [s] >= 0 (before the end of the scenario),
``duration`` [s] > 0 (from the first touch to the moment the hand has let go, ramps included),
``position`` in (0, 1) (fraction along the cable from the platform anchor), ``direction`` (3,)
push direction, not zero (its component along the cable is removed at run time), ``rise`` [s]
>= 0 ramp in, optional ``release`` [s] >= 0 ramp out (default ``rise``), with rise + release <=
duration, and the hand model ``hand`` (default: ``depth`` when a depth is given, ``force`` when
a force is):
- ``depth``: a rigid obstacle; ``depth`` [m] > 0, the peak push-aside of the contact point;
- ``force``: a constant push of ``force`` [N] > 0 (peak) that follows the cable wherever it goes;
- ``compliant``: a person's arm: the posture moves by ``depth`` [m] > 0 (peak) through a posture
  spring ``stiffness`` [N/m] > 0 and damper ``damping`` [N s/m] >= 0 (default 20) in series with
  the body region's effective stiffness ``body_stiffness`` [N/m] > 0 (default 75000, ISO/TS
  15066 hand and fingers); the hand gives way as the cable does.
Contacts on one cable must not overlap in time; contacts on different cables may, each with its
own ramps. ``stiffness``, ``damping`` and ``body_stiffness`` are for the compliant hand only.
Optional ``sensor_faults`` (list, may be empty or absent): scripted
faults of one cable's dynamometer reading, each ``cable`` 1..8, ``kind`` (dropout | stuck | spike
| nan, defined in :class:`SensorFault`), ``start`` [s] >= 0 (before the end of the scenario),
``duration`` [s] > 0 and, for ``spike`` only, ``magnitude`` [N] > 0 and optional ``interval``
[s] > 0 (default 0.05); faults on one cable must not overlap in time. Unknown keys are refused;
errors name the field with 0-based list indices, e.g. ``collisions.1.cable: expected an integer
1..8, got 9`` or ``sensor_faults.0.kind: expected one of ...``.
"""

from dataclasses import dataclass
from pathlib import Path

from cdpr_msgs_py.names import N_CABLES
from cdpr_msgs_py.paths import resolve_named
from cdpr_msgs_py.yaml_fields import (
    ConfigError, get_bool, get_int, get_list, get_number, get_str, get_vector, join_path,
    load_yaml_mapping, reject_unknown_keys, to_mapping
)
import numpy as np

MANAGEMENT_MODES = ('auto', 'off', 'strategy1', 'strategy2')
SCENARIO_KEYS = ('name', 'description', 'duration', 'seed', 'trajectory', 'collisions',
                 'management', 'realtime', 'sensor_faults')
CONTACT_KEYS = ('cable', 'start', 'duration', 'depth', 'force', 'position', 'direction', 'rise',
                'release', 'hand', 'stiffness', 'damping', 'body_stiffness')
HAND_MODELS = ('depth', 'force', 'compliant')
#: ISO/TS 15066 effective spring constant of the hand and fingers [N/m]
DEFAULT_BODY_STIFFNESS_N_PER_M = 75_000.0
DEFAULT_HAND_DAMPING_N_S_PER_M = 20.0
SENSOR_FAULT_KINDS = ('dropout', 'stuck', 'spike', 'nan')
SENSOR_FAULT_KEYS = ('cable', 'kind', 'start', 'duration', 'magnitude', 'interval')
DEFAULT_SPIKE_INTERVAL_S = 0.05
_MIN_DIRECTION_NORM = 1e-9


@dataclass(frozen=True, eq=False)
class Contact:
    """A human pushing cable ``cable`` (1..8) aside from ``start`` for ``duration`` [s]."""

    cable: int
    start: float
    duration: float
    depth: float | None
    force: float | None
    position: float
    direction: np.ndarray
    rise: float
    release: float | None = None
    hand: str | None = None
    stiffness: float | None = None
    damping: float | None = None
    body_stiffness: float | None = None

    def __post_init__(self):
        fields = {key: getattr(self, key) for key in CONTACT_KEYS}
        fields['direction'] = np.asarray(self.direction, dtype=np.float64).tolist()
        checked = _contact_fields({k: v for k, v in fields.items() if v is not None},
                                  'contact')
        for key, value in checked.items():
            object.__setattr__(self, key, value)

    @property
    def end(self) -> float:
        """Time the contact ends [s]."""
        return self.start + self.duration

    def to_mapping(self) -> dict:
        """Return the contact as a YAML-ready mapping (every field resolved)."""
        mapping = {key: getattr(self, key) for key in CONTACT_KEYS
                   if getattr(self, key) is not None}
        mapping['direction'] = self.direction.tolist()
        return mapping

    def __eq__(self, other):
        if not isinstance(other, Contact):
            return NotImplemented
        return all(np.array_equal(getattr(self, key), getattr(other, key))
                   if key == 'direction' else getattr(self, key) == getattr(other, key)
                   for key in CONTACT_KEYS)

    __hash__ = None


def _cable_field(node, path: str) -> int:
    """Return the required ``cable`` of ``node`` as an int 1..8."""
    if 'cable' not in node:
        raise ConfigError(join_path(path, 'cable'), 'required field is missing')
    cable = node['cable']
    if isinstance(cable, bool) or not isinstance(cable, (int, np.integer)) \
            or not 1 <= cable <= N_CABLES:
        raise ConfigError(join_path(path, 'cable'),
                          f'expected an integer 1..{N_CABLES}, got {cable!r}')
    return int(cable)


def _contact_fields(node, path: str) -> dict:
    """Validate one contact mapping; return its fields (direction as a read-only array)."""
    node = to_mapping(node, path)
    reject_unknown_keys(node, CONTACT_KEYS, path)
    cable = _cable_field(node, path)
    duration = get_number(node, 'duration', path, min_exclusive=0.0)
    fields = {
        'cable': cable,
        'start': get_number(node, 'start', path, min=0.0),
        'duration': duration,
        'depth': get_number(node, 'depth', path, min_exclusive=0.0, default=None),
        'force': get_number(node, 'force', path, min_exclusive=0.0, default=None),
        'position': get_number(node, 'position', path, min_exclusive=0.0, max_exclusive=1.0),
        'direction': get_vector(node, 'direction', path, 3),
        'rise': get_number(node, 'rise', path, min=0.0),
        'release': get_number(node, 'release', path, min=0.0, default=None),
        'hand': get_str(node, 'hand', path, choices=HAND_MODELS, default=None),
        'stiffness': get_number(node, 'stiffness', path, min_exclusive=0.0, default=None),
        'damping': get_number(node, 'damping', path, min=0.0, default=None),
        'body_stiffness': get_number(node, 'body_stiffness', path, min_exclusive=0.0,
                                     default=None),
    }
    if fields['depth'] is not None and fields['force'] is not None:
        raise ConfigError(join_path(path, 'force'), 'give depth or force, not both')
    if fields['hand'] is None:
        if fields['depth'] is None and fields['force'] is None:
            raise ConfigError(path, 'expected depth [m] or force [N]')
        fields['hand'] = 'depth' if fields['depth'] is not None else 'force'
    needed = 'force' if fields['hand'] == 'force' else 'depth'
    if fields[needed] is None:
        raise ConfigError(join_path(path, needed),
                          f"required for hand {fields['hand']} "
                          f"({'N' if needed == 'force' else 'm'})")
    if fields['hand'] != 'force' and fields['force'] is not None:
        raise ConfigError(join_path(path, 'force'), f"not for hand {fields['hand']}")
    if fields['hand'] == 'compliant':
        if fields['stiffness'] is None:
            raise ConfigError(join_path(path, 'stiffness'),
                              'required for hand compliant (posture spring [N/m])')
        if fields['damping'] is None:
            fields['damping'] = DEFAULT_HAND_DAMPING_N_S_PER_M
        if fields['body_stiffness'] is None:
            fields['body_stiffness'] = DEFAULT_BODY_STIFFNESS_N_PER_M
    else:
        for key in ('stiffness', 'damping', 'body_stiffness'):
            if fields[key] is not None:
                raise ConfigError(join_path(path, key),
                                  f"only for hand compliant, not {fields['hand']}")
    if fields['release'] is None:
        fields['release'] = fields['rise']
    if np.linalg.norm(fields['direction']) < _MIN_DIRECTION_NORM:
        raise ConfigError(join_path(path, 'direction'), 'must not be zero')
    if fields['rise'] + fields['release'] > duration:
        raise ConfigError(join_path(path, 'rise'),
                          f'rise + release ({fields["rise"] + fields["release"]:g} s) exceeds '
                          f'the contact duration ({duration:g} s)')
    fields['direction'].setflags(write=False)
    return fields


@dataclass(frozen=True)
class SensorFault:
    """A scripted fault of one cable's dynamometer reading over a time window.

    The reading of cable ``cable`` (1..8) over [``start``, ``start + duration``) [s].

    Kinds (what the mock hardware then reports for that cable):
    - ``dropout``: the amplifier output is lost, the reading is exactly 0 N (no bias, no noise);
    - ``stuck``: the reading holds its last value before ``start`` exactly (bit-identical);
    - ``spike``: single-tick outliers of alternately +``magnitude`` and -``magnitude`` [N] added
      to the reading, the first at ``start``, then every ``interval`` [s];
    - ``nan``: the hardware hands a NaN.
    """

    cable: int
    kind: str
    start: float
    duration: float
    magnitude: float | None = None
    interval: float | None = None

    def __post_init__(self):
        fields = {key: getattr(self, key) for key in SENSOR_FAULT_KEYS
                  if getattr(self, key) is not None}
        for key, value in _sensor_fault_fields(fields, 'sensor_fault').items():
            object.__setattr__(self, key, value)

    @property
    def end(self) -> float:
        """Time the fault ends [s]."""
        return self.start + self.duration

    def to_mapping(self) -> dict:
        """Return the fault as a YAML-ready mapping."""
        return {key: getattr(self, key) for key in SENSOR_FAULT_KEYS
                if getattr(self, key) is not None}


def _sensor_fault_fields(node, path: str) -> dict:
    """Validate one sensor-fault mapping; return its fields."""
    node = to_mapping(node, path)
    reject_unknown_keys(node, SENSOR_FAULT_KEYS, path)
    fields = {
        'cable': _cable_field(node, path),
        'kind': get_str(node, 'kind', path, choices=SENSOR_FAULT_KINDS),
        'start': get_number(node, 'start', path, min=0.0),
        'duration': get_number(node, 'duration', path, min_exclusive=0.0),
        'magnitude': get_number(node, 'magnitude', path, min_exclusive=0.0, default=None),
        'interval': get_number(node, 'interval', path, min_exclusive=0.0, default=None),
    }
    if fields['kind'] == 'spike':
        if fields['magnitude'] is None:
            raise ConfigError(join_path(path, 'magnitude'),
                              'required for kind spike (outlier size [N])')
        if fields['interval'] is None:
            fields['interval'] = DEFAULT_SPIKE_INTERVAL_S
    else:
        for key in ('magnitude', 'interval'):
            if fields[key] is not None:
                raise ConfigError(join_path(path, key),
                                  f"only for kind spike, not {fields['kind']!r}")
    return fields


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: run ``duration`` [s] of ``trajectory`` with ``collisions``."""

    duration: float
    seed: int
    trajectory: str
    collisions: tuple[Contact, ...] = ()
    management: str = 'auto'
    name: str | None = None
    description: str = ''
    realtime: bool = False
    sensor_faults: tuple[SensorFault, ...] = ()

    def __post_init__(self):
        object.__setattr__(self, 'collisions', tuple(self.collisions))
        object.__setattr__(self, 'sensor_faults', tuple(self.sensor_faults))
        _check_scenario(self, '')

    def to_mapping(self) -> dict:
        """Return the scenario as a YAML-ready mapping (loads back to an equal Scenario)."""
        mapping = {'duration': self.duration, 'seed': self.seed, 'trajectory': self.trajectory,
                   'collisions': [contact.to_mapping() for contact in self.collisions],
                   'management': self.management, 'description': self.description,
                   'realtime': self.realtime}
        if self.name is not None:
            mapping['name'] = self.name
        if self.sensor_faults:
            mapping['sensor_faults'] = [fault.to_mapping() for fault in self.sensor_faults]
        return mapping


def _check_scenario(scenario: Scenario, path: str) -> None:
    """Run the cross-field checks: modes, contacts and sensor faults.

    They must be within the run and not overlapping per cable.
    """
    node = {key: getattr(scenario, key) for key in ('duration', 'seed', 'trajectory',
                                                    'management', 'description', 'realtime')}
    get_number(node, 'duration', path, min_exclusive=0.0)
    get_int(node, 'seed', path, min=0)
    get_str(node, 'trajectory', path)
    get_str(node, 'management', path, choices=MANAGEMENT_MODES)
    get_str(node, 'description', path, allow_empty=True)
    get_bool(node, 'realtime', path)
    if scenario.name is not None:
        get_str({'name': scenario.name}, 'name', path)
    last_on_cable = {}
    for index, contact in enumerate(scenario.collisions):
        field = join_path(join_path(path, 'collisions'), index)
        if not isinstance(contact, Contact):
            raise ConfigError(field, f'expected a Contact, got {type(contact).__name__}')
        if contact.start >= scenario.duration:
            raise ConfigError(join_path(field, 'start'),
                              f'{contact.start:g} s is not before the end of the scenario '
                              f'({scenario.duration:g} s)')
    order = sorted(range(len(scenario.collisions)),
                   key=lambda i: (scenario.collisions[i].start, i))
    for index in order:
        contact = scenario.collisions[index]
        previous = last_on_cable.get(contact.cable)
        if previous is not None and contact.start < scenario.collisions[previous].end:
            other = scenario.collisions[previous]
            raise ConfigError(
                join_path(join_path(join_path(path, 'collisions'), index), 'start'),
                f'overlaps collisions.{previous} on cable {contact.cable} '
                f'({other.start:g}..{other.end:g} s)')
        last_on_cable[contact.cable] = index
    _check_sensor_faults(scenario, path)


def _check_sensor_faults(scenario: Scenario, path: str) -> None:
    """Sensor faults: inside the run, not overlapping on one cable."""
    base = join_path(path, 'sensor_faults')
    for index, fault in enumerate(scenario.sensor_faults):
        field = join_path(base, index)
        if not isinstance(fault, SensorFault):
            raise ConfigError(field, f'expected a SensorFault, got {type(fault).__name__}')
        if fault.start >= scenario.duration:
            raise ConfigError(join_path(field, 'start'),
                              f'{fault.start:g} s is not before the end of the scenario '
                              f'({scenario.duration:g} s)')
    faults = scenario.sensor_faults
    last_on_cable = {}
    for index in sorted(range(len(faults)), key=lambda i: (faults[i].start, i)):
        fault = faults[index]
        previous = last_on_cable.get(fault.cable)
        if previous is not None and fault.start < faults[previous].end:
            other = faults[previous]
            raise ConfigError(join_path(join_path(base, index), 'start'),
                              f'overlaps sensor_faults.{previous} on cable {fault.cable} '
                              f'({other.start:g}..{other.end:g} s)')
        last_on_cable[fault.cable] = index


def _trajectory_reference(text: str, source: Path | None) -> str:
    looks_like_path = '/' in text or text.endswith(('.yaml', '.yml'))
    if looks_like_path and source is not None and not Path(text).is_absolute():
        return str((source.parent / text).resolve())
    return text


def scenario_from_mapping(data, source: Path | None = None) -> Scenario:
    """Validate a scenario mapping (``source``: the file it came from, for name and paths)."""
    data = to_mapping(data, '')
    reject_unknown_keys(data, SCENARIO_KEYS, '')
    management = data.get('management', 'auto')
    if management is False:
        management = 'off'
    contacts = tuple(Contact(**_contact_fields(item, join_path('collisions', index)))
                     for index, item in enumerate(get_list(data, 'collisions', default=[])))
    sensor_faults = tuple(
        SensorFault(**_sensor_fault_fields(item, join_path('sensor_faults', index)))
        for index, item in enumerate(get_list(data, 'sensor_faults', default=[])))
    default_name = source.stem if source is not None else None
    return Scenario(
        duration=get_number(data, 'duration', min_exclusive=0.0),
        seed=get_int(data, 'seed', min=0),
        trajectory=_trajectory_reference(get_str(data, 'trajectory'), source),
        collisions=contacts,
        management=get_str({'management': management}, 'management', choices=MANAGEMENT_MODES),
        name=get_str(data, 'name', default=default_name),
        description=get_str(data, 'description', default='', allow_empty=True),
        realtime=get_bool(data, 'realtime', default=False),
        sensor_faults=sensor_faults,
    )


def load_scenario(path_or_name) -> Scenario:
    """Load a scenario file, or a named one (``demo`` -> cdpr_bringup/scenarios/demo.yaml)."""
    path = resolve_named('scenario', path_or_name)
    return scenario_from_mapping(load_yaml_mapping(path), Path(path))
