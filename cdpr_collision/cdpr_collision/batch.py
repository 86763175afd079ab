"""The collision monitor over a whole recording at once (offline analysis, no rclpy).

:func:`residuals` computes, vectorised over N ticks, what `CollisionMonitor.step` reports on a
tick with no collision on record: eq. (8) `dtau = tau_m - tau_d`, eq. (16) `g` and
`f_eq = U_d dtau` (no cable left out) [N], `U_d` the desired unit vectors (world).

:func:`run_offline` gives exactly the events and states of calling `CollisionMonitor.step` on
every tick, but steps the monitor only where it can change state. Why that is exact: call a
tick *quiet* when no `delta_tau_i` exceeds `T_h` (the monitor's `params.detection_threshold_n`).
With no collision pending (detected, not yet identified) and none active (identified, not yet
ended), a quiet step only clears the detector's debounce count, reports `U_d dtau` as f_eq
and leaves the state as it is (idle, or recovering records waiting out `recovery_time_s`),
with no event. Such a *waiting* monitor stays waiting over quiet ticks, so they are skipped
(their outputs are the vectorised residuals, their state the last stepped one) until the next
tick above T_h or until a recovering record is due to retire (stepped from `RETIRE_MARGIN_S`
before `t_ended + recovery_time_s` to as long after). The monitor keeps a history of dtau on
every tick (its learned baseline before a detection): every tick within that history's span
(`MonitorParams.history_span_s`, plus `WARM_UP_MARGIN_S`) before a tick above T_h is stepped
too, so the history the monitor sees at a detection holds the same ticks. A tick where a cable
reads slack (below `slack_guard_n` with dtau below minus it) is stepped: while records recover
it holds off second detections (`CollisionMonitor`'s slack guard). The monitor's
sensor-health check runs first in every step: a skipped tick must also be one it passes as quiet
(`SensorHealth.quiet_ticks`: no spike, no low or repeated reading), the ticks it would check
and those with a reading the source marks held are stepped, no tick is skipped while a sensor
is faulty, and after skipped ticks the check takes their last reading
(`SensorHealth.skip_quiet`). Pending and active collisions and faulty sensors are followed
through the monitor's own events (`collision_detected`, `cable_identified`, `cable_renamed`,
`collision_ended`, `sensor_fault`, `sensor_recovered`) and, for a detection while records
recover (silent until identified), `CollisionMonitor.detection_pending`; a monitor handed in
with a collision on record is stepped every tick until it is idle after a step. The
equivalence tests in test_batch.py guard these assumptions.
"""

from dataclasses import dataclass

import numpy as np

NUM_CABLES = 8
_CHUNK = 2048             # ticks per vectorised step (cache-sized temporaries)
RETIRE_MARGIN_S = 0.01    # recovering records: step every tick this close to retirement
WARM_UP_MARGIN_S = 0.01   # history: step this much more than its span before a hot tick


@dataclass
class OfflineRun:
    """Monitor outputs over N ticks.

    dtau, g (N, 8) and f_eq (N, 3) [N] as the monitor reported them; `stepped` (K,) the tick
    indices where the monitor was stepped, `states` (K,) its MonitorState after each of them
    (a skipped tick has the state of the last stepped tick before it; tick 0 is always
    stepped); `events` in tick order.
    """

    dtau: np.ndarray
    g: np.ndarray
    f_eq: np.ndarray
    stepped: np.ndarray
    states: list
    events: list


def _check(tau_m, tau_d, unit_d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    tau_m, tau_d, unit_d = (np.asarray(a, dtype=float) for a in (tau_m, tau_d, unit_d))
    n = len(tau_m)
    for name, value, shape in (('tau_m', tau_m, (n, NUM_CABLES)),
                               ('tau_d', tau_d, (n, NUM_CABLES)),
                               ('unit_d', unit_d, (n, 3, NUM_CABLES))):
        if value.shape != shape:
            raise ValueError(f'{name}: expected shape {shape}, got {value.shape}')
        if not np.isfinite(value).all():
            raise ValueError(f'{name}: expected finite numbers')
    return tau_m, tau_d, unit_d


def g_values_batch(unit_d: np.ndarray, dtau: np.ndarray) -> np.ndarray:
    """Eq. (16) at N ticks: unit_d (N, 3, 8), dtau (N, 8) [N] -> g (N, 8) [N].

    g_x = |sum_{j != x} u_jd dtau_j| - |dtau_x|, as `identification.g_values` per tick.
    """
    total = np.matmul(unit_d, dtau[:, :, None])[:, :, 0]      # (N, 3) = U_d dtau
    return _g_values(unit_d, dtau, total, np.empty_like(dtau))


def _g_values(unit_d, dtau, total, out):
    """Write g (N, 8) [N] into ``out`` from total = U_d dtau (N, 3).

    g is the squared norm of total - u_x dtau_x summed component by component (in place, no
    (N, 3, 8) temporary).
    """
    part = np.empty_like(dtau)
    for component in range(3):
        np.multiply(unit_d[:, component], dtau, out=part)
        np.subtract(total[:, component, None], part, out=part)
        if component == 0:
            np.multiply(part, part, out=out)
        else:
            part *= part
            out += part
    np.sqrt(out, out=out)
    out -= np.abs(dtau)
    return out


def residuals(tau_m, tau_d, unit_d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return dtau (N, 8), g (N, 8), f_eq = U_d dtau (N, 3) [N].

    They are computed from tau_m, tau_d (N, 8) [N] and unit_d (N, 3, 8); raises ValueError naming
    the field on a bad shape or NaN / inf.
    """
    return _residuals(*_check(tau_m, tau_d, unit_d))


def _residuals(tau_m, tau_d, unit_d):
    dtau = tau_m - tau_d
    g, f_eq = np.empty_like(dtau), np.empty((len(dtau), 3))
    for start in range(0, len(dtau), _CHUNK):      # chunks that stay in the CPU cache
        chunk = slice(start, start + _CHUNK)
        f_eq[chunk] = np.matmul(unit_d[chunk], dtau[chunk, :, None])[:, :, 0]
        _g_values(unit_d[chunk], dtau[chunk], f_eq[chunk], g[chunk])
    return dtau, g, f_eq


class _Lifecycle:
    """Follow pending / active collisions, retirement times [s] and faulty sensors (cables 1..8).

    They are followed through the events.
    """

    def __init__(self, recovery_time_s: float, faulty) -> None:
        self.recovery_time_s = recovery_time_s
        self.pending = False
        self.active: set[int] = set()
        self.retire_at: list[float] = []
        self.faulty: set[int] = set(faulty)

    def update(self, events: list) -> None:
        for event in events:
            kind = event['event']
            if kind == 'collision_detected':
                self.pending = True
            elif kind == 'cable_identified':
                self.pending = False
                self.active.add(event['cable'])
            elif kind == 'cable_renamed':
                self.active.discard(event['renamed_from'])
                self.active.add(event['cable'])
            elif kind == 'collision_ended':
                self.active.discard(event['cable'])
                self.retire_at.append(event['t'] + self.recovery_time_s)
            elif kind == 'sensor_fault':
                self.faulty.add(event['cable'])
            elif kind == 'sensor_recovered':
                self.faulty.discard(event['cable'])

    @property
    def waiting(self) -> bool:
        return not (self.pending or self.active or self.faulty)

    def next_wake_s(self, t: float) -> float:
        """Earliest time [s] after `t` from which every tick must be stepped (retirement)."""
        self.retire_at = [r for r in self.retire_at if r + RETIRE_MARGIN_S >= t]
        return min(self.retire_at, default=np.inf) - RETIRE_MARGIN_S


def _with_history(t: np.ndarray, hot: np.ndarray, span_s: float) -> np.ndarray:
    """(N,) bool: the ticks of `hot` and every tick less than `span_s` [s] before one."""
    hot_ticks = np.flatnonzero(hot)
    starts = np.searchsorted(t, t[hot_ticks] - span_s)
    edges = (np.bincount(starts, minlength=len(t) + 1)
             - np.bincount(hot_ticks + 1, minlength=len(t) + 1))
    return np.cumsum(edges[:-1]) > 0


def run_offline(monitor, t, tau_m, tau_d, unit_d, progress=None,
                carry_on: bool = True, held=None) -> OfflineRun:
    """Feed N ticks to `monitor` (a `CollisionMonitor`); same events as stepping every tick.

    t (N,) [s] increasing; tau_m, tau_d (N, 8) [N]; unit_d (N, 3, 8) desired unit vectors
    (world); held (N, 8) bool: the readings the source marks held (None: none), the `held` of
    each step. `progress(done, total)` is called about 100 times. With `carry_on` the monitor
    is left as after stepping every tick (its history included), so a run can go on with the
    next ticks; without, the last history span is not stepped when quiet (the events, states
    and residuals are the same).
    """
    t = np.asarray(t, dtype=float)
    tau_m, tau_d, unit_d = _check(tau_m, tau_d, unit_d)
    dtau, g, f_eq = _residuals(tau_m, tau_d, unit_d)
    n = len(t)
    if t.shape != (n,) or n != len(dtau):
        raise ValueError(f't: expected shape ({len(dtau)},), got {t.shape}')
    if not (t[1:] > t[:-1]).all():
        raise ValueError('t: expected strictly increasing tick times')
    if held is not None:
        held = np.asarray(held, dtype=bool)
        if held.shape != (n, NUM_CABLES):
            raise ValueError(f'held: expected shape {(n, NUM_CABLES)}, got {held.shape}')
    hot = dtau.max(axis=1) > monitor.params.detection_threshold_n
    health = monitor.sensor_health
    warm_up_s = monitor.params.history_span_s + WARM_UP_MARGIN_S
    # the ticks a waiting monitor is stepped on: the hot ticks and the history span before
    # each, the ticks the sensor-health check looks at (a held reading among them), the ticks
    # a cable reads slack (the slack guard of recovering records), and the last one; to carry
    # on, the last history span (so the monitor ends as after stepping every tick)
    guard = monitor.params.slack_guard_n
    slack = ((tau_m < guard) & (dtau < -guard)).any(axis=1)
    needed = _with_history(t, hot, warm_up_s) | ~health.quiet_ticks(tau_m) | slack
    if held is not None:
        needed |= held.any(axis=1)
    needed[np.searchsorted(t, t[-1] - warm_up_s) if n and carry_on else n - 1:] = True
    needed_ticks = np.flatnonzero(needed)
    life = _Lifecycle(monitor.params.recovery_time_s, health.faults)
    known = monitor.state.phase == 'idle'      # idle: nothing on record, life is exact
    stepped, states, found = [], [], []
    report_every = max(1, n // 100)
    next_report = report_every
    skip = False
    k = 0
    while k < n:
        if skip and not needed[k]:
            wake = int(needed_ticks[np.searchsorted(needed_ticks, k)])   # the last is needed
            wake = min(wake, int(np.searchsorted(t, life.next_wake_s(float(t[k - 1])))))
            if wake > k:                    # the skipped ticks were quiet for the sensors
                health.skip_quiet(tau_m[wake - 1])
                k = wake
        waiting_before = known and life.waiting
        out = monitor.step(float(t[k]), tau_m[k], tau_d[k], unit_d[k],
                           None if held is None else held[k])
        dtau[k], g[k], f_eq[k] = out.dtau, out.g, out.f_eq
        stepped.append(k)
        states.append(out.state)
        found.extend(out.events)
        life.update(out.events)
        if not known and out.state.phase == 'idle':    # nothing on record any more
            known, life.pending = True, False
            life.active.clear()
        skip = waiting_before and life.waiting and not hot[k] and not monitor.detection_pending
        k += 1
        if progress is not None and k >= next_report:
            progress(k, n)
            next_report = (k // report_every + 1) * report_every
    if progress is not None and n:
        progress(n, n)
    return OfflineRun(dtau, g, f_eq, np.array(stepped, dtype=np.int64), states, found)
