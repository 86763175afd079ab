"""Tension-sensor health (no rclpy): flag a dynamometer that lies.

So the monitor leaves its cable out instead of taking the lie for a collision.

Checks per tick and cable on tau_m (measured) and tau_d (desired) [N]:
- ``nan``: the reading is not finite, or the bridge marks it held (it replaced a non-finite
  reading by the last finite one, `cdpr_hw_bridge.tension_guard`);
- ``dropout``: tau_m fell below `sensor_dropout_threshold_n` by a step of more than
  `sensor_dropout_step_n` in one tick (a tension falls < 1 N per tick: a cable going slack
  gets there gradually and is no fault) while tau_d is above `sensor_dropout_expected_n` and
  the cable is not under management, and stays there for `sensor_dropout_hold_s` (at once
  when the step was a spike), reading flat when the sensor is known to be noisy (a slack
  cable's reading still carries the sensor's noise);
- ``spike``: abs(tau_m(k) - tau_m(k-1)) above `sensor_spike_step_n`, a step no cable tension
  makes in one tick (on the mock hardware the true tension moves < 1 N per 1 ms tick; the
  tick-to-tick noise has a std of 0.85 N), on a cable not under management (a managed
  cable's tension follows its command, which can snap a paid-out cable slack and taut), and
  alone: when another cable's reading stepped by more than half that bound within the last
  `sensor_spike_company_s`, the step is the mechanism (the platform snapping back as a hand
  lets go, a slack cable coming taut), which moves several cables at once, while a sensor's
  outlier moves its own reading only;
- ``stuck``: bit-identical readings for `sensor_stuck_hold_s`, checked only when the readings
  are known to be noisy (`sensor_noise_std_n` > 0: then a repeat is no coincidence).
A cable flagged by any check becomes faulty (event ``sensor_fault`` {cable, kind, tau_d and
tau_m when finite}; kind: the first check in the order above that fired); it is re-admitted
once no check has flagged it for `sensor_readmit_hold_s` (event ``sensor_recovered`` {cable,
kind, duration [s]}). Spikes smaller than `sensor_spike_step_n` are not told from the signal.
"""

from dataclasses import dataclass, fields
import math

from cdpr_msgs_py.events import make_event
import numpy as np

TIME_EPS_S = 1e-9    # ticks are float seconds: holds end at the tick within this


@dataclass(frozen=True)
class SensorHealthParams:
    """Thresholds [N] and holds [s] of the sensor-health checks; 0 turns a check off."""

    sensor_spike_step_n: float = 10.0
    sensor_spike_company_s: float = 0.05
    sensor_dropout_threshold_n: float = 0.5
    sensor_dropout_expected_n: float = 3.0
    sensor_dropout_hold_s: float = 0.02
    sensor_dropout_step_n: float = 3.0
    sensor_noise_std_n: float = 0.0
    sensor_stuck_hold_s: float = 0.05
    sensor_readmit_hold_s: float = 0.5

    def __post_init__(self):
        for field in fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0.0:
                raise ValueError(f'{field.name}: expected a finite number >= 0, got {value!r}')
        if 0.0 < self.sensor_dropout_expected_n <= self.sensor_dropout_threshold_n:
            raise ValueError(f'sensor_dropout_expected_n: expected > sensor_dropout_threshold_n '
                             f'({self.sensor_dropout_threshold_n}), got '
                             f'{self.sensor_dropout_expected_n}')


class SensorHealth:
    """Per-cable fault state over a stream of ticks (see the module docstring)."""

    def __init__(self, params: SensorHealthParams | None = None, count: int = 8):
        self.count = count
        self.params = params or SensorHealthParams()
        self.reset()

    def set_params(self, params: SensorHealthParams) -> None:
        """Apply new parameters (at run time too); the fault state is kept."""
        self.params = params

    def reset(self) -> None:
        """Forget every reading and fault."""
        n = self.count
        self._previous = np.zeros(n)
        self._step = np.zeros(n)
        self._started = False
        self._tracking = False      # a dropout or stuck hold is counting
        self._low_since = np.full(n, np.inf)
        self._low_by_step = np.zeros(n, dtype=bool)    # the low run began with a big fall
        self._same_since = np.full(n, np.inf)
        self._faulty = np.zeros(n, dtype=bool)
        self._any_faulty = False
        self._kind = [''] * n
        self._t_fault = np.zeros(n)
        self._clear_since = np.full(n, np.inf)
        self._moved_at = np.full(n, -np.inf)    # [s] last step above half the spike bound

    @property
    def faults(self) -> dict[int, str]:
        """Faulty cables now: {cable 1..8: kind}."""
        return {c + 1: self._kind[c] for c in np.flatnonzero(self._faulty)}

    def update(self, t: float, tau_m: np.ndarray, tau_d: np.ndarray, held=None,
               managed=None):
        """Step one tick.

        t [s], tau_m, tau_d (8,) [N], held (8,) bool (the bridge's held readings, or None), managed
        (8,) bool (cables under management, or None).

        Returns (faulty (8,) bool or None when every cable is healthy, events).
        """
        tau_m = np.asarray(tau_m, dtype=float)
        if self._started and not self._any_faulty and (held is None or not held.any()):
            step = np.subtract(tau_m, self._previous, out=self._step)
            if self._quiet(tau_m, step):
                self._pass_quiet(tau_m)
                return None, ()
        return self._update_slow(t, tau_m, tau_d, held, managed)

    def _quiet(self, tau_m: np.ndarray, step: np.ndarray) -> bool:
        """Return True when no check can fire on this tick and nothing is left to track.

        This is the fast path: finite readings, steps within half the spike bound (a larger one is
        followed for its company), none low, none repeated.
        """
        p = self.params
        if p.sensor_spike_step_n > 0.0:     # a NaN or inf step fails the bound
            np.abs(step, out=step)
            if not step.max() <= 0.5 * p.sensor_spike_step_n:
                return False
        elif not math.isfinite(tau_m.sum()):
            return False
        if p.sensor_dropout_threshold_n > 0.0 and not tau_m.min() >= p.sensor_dropout_threshold_n:
            return False
        return not self._stuck_check() or bool(step.all())

    def _pass_quiet(self, tau_m: np.ndarray) -> None:
        """Take the state after a quiet tick: its reading is the last one, no hold is counting."""
        np.copyto(self._previous, tau_m)
        if self._tracking:
            self._low_since.fill(np.inf)
            self._same_since.fill(np.inf)
            self._tracking = False

    def quiet_ticks(self, tau_m: np.ndarray) -> np.ndarray:
        """Return (N,) bool: the ticks of tau_m (N, 8) [N] that `update` passes as quiet.

        tau_m holds finite readings; `update` is fed them in turn with no cable faulty and no
        reading held; quiet is its fast path: no event, no fault, nothing to track. Tick 0 follows
        the last reading fed (never quiet before the first one).
        """
        p = self.params
        tau_m = np.asarray(tau_m, dtype=float)
        step = np.empty_like(tau_m)
        if len(tau_m):
            np.subtract(tau_m[1:], tau_m[:-1], out=step[1:])
            step[0] = tau_m[0] - self._previous
        quiet = np.full(len(tau_m), True)
        if p.sensor_spike_step_n > 0.0:
            quiet &= np.abs(step).max(axis=1) <= 0.5 * p.sensor_spike_step_n
        else:
            quiet &= np.isfinite(tau_m.sum(axis=1))
        if p.sensor_dropout_threshold_n > 0.0:
            quiet &= tau_m.min(axis=1) >= p.sensor_dropout_threshold_n
        if self._stuck_check():
            quiet &= step.all(axis=1)
        if len(quiet) and not self._started:
            quiet[0] = False
        return quiet

    def skip_quiet(self, tau_m: np.ndarray) -> None:
        """Take the state `update` leaves after quiet ticks (see `quiet_ticks`).

        The last reading of them is tau_m (8,) [N]; they are not fed one by one.
        """
        if not self._started or self._any_faulty:
            raise RuntimeError('skip_quiet: needs a first reading and no faulty cable')
        self._pass_quiet(np.asarray(tau_m, dtype=float))

    def _stuck_check(self) -> bool:
        return self.params.sensor_noise_std_n > 0.0 and self.params.sensor_stuck_hold_s > 0.0

    def _update_slow(self, t, tau_m, tau_d, held, managed):
        p = self.params
        finite = np.isfinite(tau_m)
        nan = ~finite if held is None else ~finite | held
        if not self._started:
            np.copyto(self._previous, np.where(finite, tau_m, tau_d))
            self._started = True
        step = np.where(finite, tau_m - self._previous, 0.0)
        size = np.abs(step)
        spike = (size > p.sensor_spike_step_n) if p.sensor_spike_step_n > 0.0 \
            else np.zeros(self.count, dtype=bool)
        low = finite & (tau_m < p.sensor_dropout_threshold_n) \
            & (tau_d > p.sensor_dropout_expected_n)
        if self._stuck_check():     # a noisy sensor that lost its signal reads flat
            low &= (step == 0.0) | (self._low_since == np.inf)
        if managed is not None:     # the management moves these tensions fast: no fault
            low &= ~managed
            spike &= ~managed
        if p.sensor_dropout_threshold_n <= 0.0:
            low[:] = False
        entering = low & (self._low_since == np.inf)
        self._low_by_step = np.where(entering, step < -p.sensor_dropout_step_n,
                                     self._low_by_step & low)
        self._low_since = np.where(low, np.minimum(self._low_since, t), np.inf)
        dropout = low & self._low_by_step & (
            spike | (t - self._low_since >= p.sensor_dropout_hold_s - TIME_EPS_S))
        if self._stuck_check():
            same = finite & (step == 0.0)
            self._same_since = np.where(same, np.minimum(self._same_since, t), np.inf)
            stuck = same & (t - self._same_since >= p.sensor_stuck_hold_s - TIME_EPS_S)
        else:
            same = stuck = np.zeros(self.count, dtype=bool)
        if p.sensor_spike_step_n > 0.0:
            spike &= ~self._in_company(t, size, nan | dropout)
        self._tracking = bool(low.any() or same.any())
        np.copyto(self._previous, tau_m, where=finite)
        flagged = nan | dropout | spike | stuck
        events = []
        for c in np.flatnonzero(flagged | self._faulty):
            if flagged[c]:
                self._clear_since[c] = np.inf
                if not self._faulty[c]:
                    kind = ('nan' if nan[c] else 'dropout' if dropout[c]
                            else 'spike' if spike[c] else 'stuck')
                    self._fault(t, int(c), kind, tau_m[c], tau_d[c], events)
            elif self._clear_since[c] == np.inf:
                self._clear_since[c] = t
            elif t - self._clear_since[c] >= p.sensor_readmit_hold_s - TIME_EPS_S:
                self._faulty[c] = False
                self._clear_since[c] = np.inf
                events.append(make_event('sensor_recovered', t, cable=int(c) + 1,
                                         kind=self._kind[c],
                                         duration=round(t - self._t_fault[c], 6)))
                self._kind[c] = ''
        self._any_faulty = bool(self._faulty.any())
        return (self._faulty.copy() if self._any_faulty else None), events

    def _in_company(self, t, size, lying) -> np.ndarray:
        """Return (8,) bool: cables another cable kept company with a large step.

        A step above half the spike bound [N] (`size`: abs steps (8,)) within the last
        sensor_spike_company_s [s], this tick included. A cable flagged now (`lying`) or faulty
        keeps no company: its step is its sensor's.
        """
        p = self.params
        moved = (size > 0.5 * p.sensor_spike_step_n) & ~lying & ~self._faulty
        self._moved_at[moved] = t
        recent = t - self._moved_at <= p.sensor_spike_company_s + TIME_EPS_S
        return recent.sum() - recent > 0

    def _fault(self, t, c, kind, reading, desired, events) -> None:
        self._faulty[c] = True
        self._kind[c] = kind
        self._t_fault[c] = t
        extra = {'tau_m': round(float(reading), 4)} if math.isfinite(reading) else {}
        events.append(make_event('sensor_fault', t, cable=c + 1, kind=kind,
                                 tau_d=round(float(desired), 4), **extra))
