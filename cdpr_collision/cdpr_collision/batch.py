"""The collision monitor over a whole recording at once (offline analysis, no rclpy).

:func:`residuals` computes, vectorised over N ticks, what `CollisionMonitor.step` reports on a
tick with no collision on record: eq. (8) `dtau = tau_m - tau_d`, eq. (16) `g` and
`f_eq = U_d dtau` (no cable left out) [N], `U_d` the desired unit vectors (world).

:func:`run_offline` gives exactly the events and states of calling `CollisionMonitor.step` on
every tick, but steps the monitor only where it can change state. Why that is exact: with
nothing on record (state `idle`) and no `delta_tau_i` above `T_h` (the monitor's
`params.detection_threshold_n`), `step` takes its fast path: it only clears the detector's
debounce count and reports idle with the residuals above and no event. Call the monitor's
state after such a step *at rest*; a fast-path step from rest leaves it at rest. So once the
monitor is at rest, quiet ticks are skipped (their outputs are the vectorised residuals) until
the next tick with some `delta_tau_i > T_h`; every tick from there on is stepped until a step
is again a fast path (idle before it, quiet tick). The only monitor internals relied on are
that fast path and that `state.phase == 'idle'` means nothing on record; the equivalence tests
in test_batch.py guard both.
"""

from dataclasses import dataclass

import numpy as np

NUM_CABLES = 8


@dataclass
class OfflineRun:
    """Monitor outputs over N ticks.

    dtau, g (N, 8) and f_eq (N, 3) [N] as the monitor reported them; `stepped` (K,) the tick
    indices where the monitor was stepped, `states` (K,) its MonitorState after each of them
    (every other tick is idle); `events` in tick order.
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
    total = np.matmul(unit_d, dtau[:, :, None])          # (N, 3, 1) = U_d dtau
    others = total - unit_d * dtau[:, None, :]
    return np.sqrt(np.add.reduce(others * others, axis=1)) - np.abs(dtau)


def residuals(tau_m, tau_d, unit_d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """dtau (N, 8), g (N, 8), f_eq = U_d dtau (N, 3) [N] of tau_m, tau_d (N, 8) [N] and
    unit_d (N, 3, 8); raises ValueError naming the field on a bad shape or NaN / inf."""
    return _residuals(*_check(tau_m, tau_d, unit_d))


def _residuals(tau_m, tau_d, unit_d):
    dtau = tau_m - tau_d
    return dtau, g_values_batch(unit_d, dtau), np.matmul(unit_d, dtau[:, :, None])[:, :, 0]


def run_offline(monitor, t, tau_m, tau_d, unit_d, progress=None) -> OfflineRun:
    """Feed N ticks to `monitor` (a `CollisionMonitor`); same events as stepping every tick.

    t (N,) [s] increasing; tau_m, tau_d (N, 8) [N]; unit_d (N, 3, 8) desired unit vectors
    (world). `progress(done, total)` is called about 100 times. The monitor is left in the
    state of the last tick (at rest when that was skipped).
    """
    t = np.asarray(t, dtype=float)
    tau_m, tau_d, unit_d = _check(tau_m, tau_d, unit_d)
    dtau, g, f_eq = _residuals(tau_m, tau_d, unit_d)
    n = len(t)
    if t.shape != (n,) or n != len(dtau):
        raise ValueError(f't: expected shape ({len(dtau)},), got {t.shape}')
    hot = dtau.max(axis=1) > monitor.params.detection_threshold_n if n else np.zeros(0, bool)
    hot_ticks = np.flatnonzero(hot)
    stepped, states, found = [], [], []
    report_every = max(1, n // 100)
    next_report = report_every
    at_rest = False                 # a monitor handed in may hold anything: step tick 0
    k = 0
    while k < n:
        if at_rest:
            j = int(np.searchsorted(hot_ticks, k))
            k = int(hot_ticks[j]) if j < len(hot_ticks) else n
            if k == n:
                break
        idle_before = monitor.state.phase == 'idle'
        out = monitor.step(float(t[k]), tau_m[k], tau_d[k], unit_d[k])
        dtau[k], g[k], f_eq[k] = out.dtau, out.g, out.f_eq
        stepped.append(k)
        states.append(out.state)
        found.extend(out.events)
        at_rest = idle_before and not hot[k]
        k += 1
        if progress is not None and k >= next_report:
            progress(k, n)
            next_report = (k // report_every + 1) * report_every
    if progress is not None and n:
        progress(n, n)
    return OfflineRun(dtau, g, f_eq, np.array(stepped, dtype=np.int64), states, found)
