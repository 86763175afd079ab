"""Tick scheduling of the hardware bridge (no rclpy).

One tick = 1 ms of sim / target time; wall time is the monotonic clock [ns] the core is given
(``time.monotonic_ns``: CLOCK_MONOTONIC, the clock of the node's steady timers).
:class:`BridgeCore` runs the bridge between a backend (:mod:`cdpr_hw_bridge.backends`) and the
node: every measurement the backend produces gets finite tensions
(:class:`~cdpr_hw_bridge.tension_guard.TensionGuard`), goes to the node for publication with
the mask of the readings held and is answered with one torque of the
:class:`~cdpr_hw_bridge.watchdog.CommandSupervisor` (the latest command; the holding law before
the first one, after a watchdog trip and on request). The answer goes out:

- lockstep: when the command answering the tick is admitted, or after ``lockstep_timeout_ms``
  of wall time without one (a deadline miss). Until the first command, tick 0 is published
  again every :data:`STARTUP_REPUBLISH_S` (time does not move). Over UDP, a torque the target
  has not answered within ``resend_ms`` is sent again (a datagram was lost);
- real time, sim backend: at every call of the 1 kHz timer (zero-order hold), or at once when a
  command answers the latest measurement (the timer then only publishes the result). A timer
  call more than a tick late advances one tick and counts the skipped ones as deadline misses:
  under load sim time lags wall time, it never jumps;
- real time, UDP backend: as soon as each streamed measurement is polled.

At ``duration`` the tick stamped there is published and nothing is stepped after it; the run
is finished once the command answering it is in, or ``lockstep_timeout_ms`` later.
The start gate (:meth:`BridgeCore.gate`) holds the first tick until the node's gate opens or
``gate_wait_s`` has passed; the loop figures are a :class:`~cdpr_hw_bridge.loop_stats.LoopStats`.
"""

from __future__ import annotations

from collections.abc import Callable
import dataclasses
import enum
import time
from typing import Protocol

from cdpr_hw_bridge.backends import Backend
from cdpr_hw_bridge.loop_stats import LoopStats
from cdpr_hw_bridge.tension_guard import TensionGuard
from cdpr_hw_bridge.watchdog import CommandSupervisor, HoldingLaw, SupervisorState
import numpy as np

TICK_NS = 1_000_000
#: lockstep start-up: tick 0 is published again this often [s] until a command answers it
STARTUP_REPUBLISH_S = 0.1
#: longest period [s] of the lockstep timer, which only looks for timeouts
LOCKSTEP_POLL_S = 0.01


class Gate(enum.Enum):
    """Verdict of the start gate."""

    WAIT = 'wait'
    OPEN = 'open'
    TIMED_OUT = 'timed_out'     # start anyway: the node warns with what is missing


class BridgeOutputs(Protocol):
    """What the core hands to the node, which publishes and logs."""

    def publish_measurement(self, sample, held: np.ndarray, cables: bool, clock: bool) -> None:
        """Publish the tick ``sample``.

        ``held`` (8,) bool: its tension readings the guard held; ``cables``: cables/measured (and
        its held mask) too; ``clock``: /clock too.
        """

    def publish_tension_status(self) -> None:
        """Publish the tension status, for people.

        The held tension readings changed with the tick about to be published.
        """

    def deadline_missed(self, stamp_ns: int, last_tick: bool) -> None:
        """No command answered the tick ``stamp_ns`` [ns] within the lockstep timeout."""

    def run_finished(self, stamp_ns: int) -> None:
        """Report the run's end at the tick ``stamp_ns`` [ns]: nothing is stepped any more."""


class BridgeCore:
    """One configuration of the bridge: activations, ticks, commands, status."""

    def __init__(self, backend: Backend, holding: HoldingLaw, outputs: BridgeOutputs, *,
                 lockstep: bool, watchdog_ms: float, duration_s: float,
                 clock_period_ms: float, lockstep_timeout_ms: float, resend_ms: float,
                 poll_ms: float, gate_wait_s: float,
                 clock: Callable[[], int] = time.monotonic_ns):
        """Set up one configuration of the bridge: its backend, holding law and outputs.

        watchdog_ms: no valid command for this long (in whole ticks) -> safe hold; duration_s: run
        length in sim time, 0 = unlimited; clock_period_ms: /clock on the ticks whose stamp is a
        multiple of it; lockstep_timeout_ms, resend_ms: wall-time timeouts (attributes: a change
        applies at once); poll_ms: period of the UDP poll; gate_wait_s: longest wait of the start
        gate; clock: wall time [ns].
        """
        self.backend = backend
        self.outputs = outputs
        self.lockstep = lockstep
        self.supervisor = CommandSupervisor(
            holding, max(1, round(watchdog_ms * 1e6 / TICK_NS)), lockstep)
        self.duration_ns = round(duration_s * 1e9) if duration_s > 0 else None
        self.clock_period_ns = max(TICK_NS, round(clock_period_ms * 1e6))
        self.lockstep_timeout_ms = lockstep_timeout_ms
        self.resend_ms = resend_ms
        self._poll_s = poll_ms * 1e-3
        self._gate_wait_ns = round(gate_wait_s * 1e9)
        self._clock = clock
        self._publish_clock = backend.simulated or lockstep
        self.tension_guard = TensionGuard(holding.drum_radius.size)
        self.active = False
        self._reset()

    @property
    def time_mode(self) -> str:
        """'lockstep' | 'realtime' (the node's ``time_mode`` parameter)."""
        return 'lockstep' if self.lockstep else 'realtime'

    @property
    def ticking(self) -> bool:
        """Return True once the first measurement of an activation is out (commands are taken)."""
        return self.active and self.current is not None

    @property
    def tick_period_s(self) -> float:
        """Period [s] of the node's tick timer.

        It is the UDP poll, the real-time tick, or the lockstep look at its timeouts.
        """
        if not self.backend.simulated:
            return self._poll_s
        if not self.lockstep:
            return TICK_NS * 1e-9
        return min(LOCKSTEP_POLL_S, self.lockstep_timeout_ms * 1e-4)

    def _reset(self) -> None:
        """Forget the commands, the measurements and the figures of the previous run."""
        self.supervisor.reset()
        self.tension_guard.reset()
        self.tension_change_ns = 0
        self.current = None                 # the latest published measurement
        self._submitted = None              # the torque that answered it, and its stamp [ns]
        self._submitted_for_ns: int | None = None
        self._last_event_ns = self._clock()
        self.deadline_misses = 0
        self.target_timeouts = 0
        self.measured_dropped = 0
        self.ticks = 0
        self._status_ticks, self._status_ns = 0, self._last_event_ns
        self.finished = False
        self._last_tick_published = False   # the duration's tick is out, its answer not yet
        self.loop_stats = LoopStats(TICK_NS)
        self._gate_deadline_ns = self._last_event_ns + self._gate_wait_ns

    # ------------------------------------------------------------------ activation
    def activate(self) -> None:
        """Start a run: everything of the last one forgotten, the backend started.

        The backend's OSError passes; the core then stays inactive.
        """
        self._reset()
        self.backend.start()
        self.active = True

    def gate(self, opened: bool) -> Gate:
        """Return the start gate's state, given whether the node's gate is open.

        The node's gate: matched streams, ready nodes. OPEN or TIMED_OUT (``gate_wait_s`` after
        activate) start the ticking.
        """
        if opened:
            return Gate.OPEN
        return Gate.TIMED_OUT if self._clock() >= self._gate_deadline_ns else Gate.WAIT

    def start_ticking(self) -> None:
        """Publish the first measurement (the node's tick timer runs from now).

        The real-time tick's lateness counts from here: the start gate's wait is no skipped tick.
        """
        self._last_event_ns = self._clock()
        if self.backend.simulated and not self.lockstep:
            self.loop_stats.timer_started(self._last_event_ns)
        self._drain()

    def stop(self) -> bool:
        """End the activation and close the backend (idempotent); True when it was active."""
        was_active, self.active = self.active, False
        self.backend.close()
        return was_active

    # ------------------------------------------------------------------ ticking
    def on_timer(self) -> None:
        """Serve the node's fixed-rate timer: UDP poll, real-time sim tick, lockstep timeouts."""
        if self.finished:
            return
        if self._last_tick_published:
            if (self._clock() - self._last_event_ns) * 1e-6 >= self.lockstep_timeout_ms:
                self.deadline_misses += 1
                self.outputs.deadline_missed(self.current.stamp_ns, last_tick=True)
                self._finish()
            return
        if not self.backend.simulated:
            self._drain()
            if not self.lockstep:
                return
        elif not self.lockstep:
            self._realtime_tick()
            return
        self._lockstep_timeouts()

    def _realtime_tick(self) -> None:
        """One tick of the real-time sim: hold the last command unless stepped early."""
        now_ns = self._clock()
        self.loop_stats.tick(now_ns, self.supervisor.last_command_stamp_ns,
                             self.current.stamp_ns)
        late_ticks = (now_ns - self._last_event_ns) // TICK_NS - 1
        self.deadline_misses += max(0, late_ticks)
        if self._submitted_for_ns is None:
            self._advance()
        self._drain()

    def _lockstep_timeouts(self) -> None:
        """Lockstep: start-up republish, deadline miss, UDP resend, as their time has come."""
        waited_ms = (self._clock() - self._last_event_ns) * 1e-6
        if self.current is None or self.supervisor.last_command_stamp_ns is None:
            if waited_ms >= STARTUP_REPUBLISH_S * 1e3:
                self._republish_start()
        elif self._submitted_for_ns is None:
            if waited_ms >= self.lockstep_timeout_ms:
                self.deadline_misses += 1
                self.outputs.deadline_missed(self.current.stamp_ns, last_tick=False)
                self._advance()
                self._drain()
        elif waited_ms >= self.resend_ms:
            self.target_timeouts += 1
            self._last_event_ns = self._clock()
            self.backend.submit(self._submitted, self._submitted_for_ns)

    def _republish_start(self) -> None:
        """Lockstep start-up: tick 0 again until a controller answers (time does not move)."""
        self._last_event_ns = self._clock()
        if self.current is None:
            self.backend.request_state()
            self._drain()
        else:
            self._publish(self.current)

    def _drain(self) -> None:
        """Publish every measurement the backend has produced."""
        if not self.active:
            return
        while (sample := self.backend.poll()) is not None:
            self._on_sample(sample)

    def _on_sample(self, sample) -> None:
        if self.finished:
            return
        tension, changed = self.tension_guard.clean(sample.tension_measured)
        if tension is not sample.tension_measured:
            sample = _with_tension(sample, tension)
        if changed:
            self.tension_change_ns = sample.stamp_ns
            self.outputs.publish_tension_status()
        self.current = sample
        self._submitted_for_ns = None
        self._last_event_ns = self._clock()
        self.ticks += 1
        self._publish(sample)
        if self.duration_ns is not None and sample.stamp_ns >= self.duration_ns:
            self._last_tick_published = True    # finished with its answer (command)
        elif not self.lockstep and not self.backend.simulated:
            self._advance()

    def _publish(self, sample) -> None:
        stamp_ns = sample.stamp_ns
        clock = self._publish_clock and (stamp_ns % self.clock_period_ns == 0 or (
            self.duration_ns is not None and stamp_ns >= self.duration_ns))
        cables = not self.backend.cables_lost(stamp_ns)
        if not cables:
            self.measured_dropped += 1
        self.loop_stats.measurement_published(stamp_ns, self._clock())
        self.outputs.publish_measurement(sample, self.tension_guard.held, cables, clock)

    def _advance(self) -> None:
        """Answer the current measurement with the supervisor's torque."""
        current = self.current
        torque = self.supervisor.torque_for_tick(current.q, current.q_dot,
                                                 current.tension_measured)
        self._submitted = torque
        self._submitted_for_ns = current.stamp_ns
        self._last_event_ns = self._clock()
        self.backend.submit(torque, current.stamp_ns)

    def _finish(self) -> None:
        self.finished = True
        self.outputs.run_finished(self.current.stamp_ns)

    # ------------------------------------------------------------------ commands
    def refuse(self, reason: str) -> None:
        """Count a command refused before it could be read (malformed, not ticking)."""
        self.supervisor.refuse(reason)

    def command(self, stamp_ns: int, torque: np.ndarray) -> str | None:
        """Take a command answering the tick ``stamp_ns`` [ns]; return a refusal reason or None.

        The command is a torque (8,) [N m], taken while :attr:`ticking`; the reason is the
        supervisor's. In lockstep an admitted answer (also one refused as 'safe_hold') steps the
        backend.
        """
        self.loop_stats.command_received(stamp_ns, self._clock())
        current_ns = self.current.stamp_ns
        reason = self.supervisor.admit(stamp_ns, torque, current_ns)
        if reason not in (None, 'safe_hold'):
            return reason
        if self._last_tick_published:
            if stamp_ns == current_ns:
                self._finish()      # the chain answered the run's last tick
        elif self._submitted_for_ns is None:
            if self.lockstep:
                self._advance()
                self._drain()
            elif self.backend.simulated and stamp_ns == current_ns:
                self._advance()     # real time: step now, the tick only publishes the result
        return reason

    def request_hold(self) -> tuple[bool, str]:
        """Enter safe hold on request (the ``safe_hold`` service); return (success, message).

        After the finish it changes nothing: the bridge no longer drives the winches.
        """
        if self.finished:
            return True, 'run finished: the bridge no longer drives the winches'
        self.supervisor.request_hold('requested via ~/safe_hold')
        return True, f'safe hold ({self.supervisor.state.value})'

    # ------------------------------------------------------------------ figures
    def status(self) -> tuple[str, str, dict[str, str]]:
        """Return the bridge's /diagnostics status: (level, message, values).

        The level is 'OK' | 'WARN' | 'ERROR'; ``tick_rate_hz`` counts the ticks since the previous
        call.
        """
        sup = self.supervisor
        now_ns = self._clock()
        rate = (self.ticks - self._status_ticks) / max(1e-9, (now_ns - self._status_ns) * 1e-9)
        self._status_ticks, self._status_ns = self.ticks, now_ns
        if sup.state in (SupervisorState.TRIPPED, SupervisorState.HOLD_REQUESTED):
            level, message = 'ERROR', f'safe hold: {sup.hold_reason}'
        elif self.finished:
            level, message = 'OK', 'finished'
        elif sup.state is SupervisorState.WAITING:
            level, message = 'WARN', 'waiting for the first torque command'
        else:
            level, message = 'OK', 'running'
        values = {
            'state': sup.state.value, 'hold_reason': sup.hold_reason,
            'finished': str(self.finished).lower(), 'backend': self.backend.name,
            'time_mode': self.time_mode,
            't': '' if self.current is None else f'{self.current.stamp_ns * 1e-9:.3f}',
            'tick_rate_hz': f'{rate:.1f}', 'deadline_misses': str(self.deadline_misses),
            'target_timeouts': str(self.target_timeouts), 'watchdog_trips': str(sup.trips),
            'measured_dropped': str(self.measured_dropped),
            'refused_total': str(sum(sup.refused.values())),
            **{f'refused_{k}': str(v) for k, v in sorted(sup.refused.items())},
            **{f'udp_{k}': str(v) for k, v in sorted(self.backend.counters().items())},
            'tension_held_cables': ' '.join(map(str, self.tension_guard.held_cables)),
            'nonfinite_tension_readings': str(self.tension_guard.nonfinite_readings),
            **_loop_values(self.loop_stats.window()),
        }
        return level, message, values

    def tension_status(self) -> tuple[str, str, dict[str, str]]:
        """(level, message, values) of the held-tension status: WARN while one is held."""
        guard = self.tension_guard
        held = ' '.join(map(str, guard.held_cables))
        values = {'stamp_ns': str(self.tension_change_ns), 'held_cables': held,
                  'nonfinite_readings': str(guard.nonfinite_readings)}
        if held:
            return 'WARN', f'non-finite reading held on cables {held}', values
        return 'OK', 'ok', values

    def write_stats(self, path: str) -> None:
        """Write the run's loop figures as JSON to ``path`` (OSError / ValueError pass)."""
        self.loop_stats.write(path, time_mode=self.time_mode,
                              deadline_misses=self.deadline_misses,
                              t=self.current.stamp_ns * 1e-9 if self.current else 0.0)


def _with_tension(sample, tension: np.ndarray):
    """``sample`` (a SimMeasurement or a udp Measurement) with other tension readings."""
    if hasattr(sample, '_replace'):
        return sample._replace(tension_measured=tension)
    return dataclasses.replace(sample, tension_measured=tension)


def _loop_values(window: dict) -> dict[str, str]:
    """Diagnostic values of the loop figures of the last period ('' where nothing was timed)."""
    keys = ('fresh_command_ratio', 'loop_latency_ms_p50', 'loop_latency_ms_p99',
            'tick_lateness_ms_p99')
    return {key: '' if window[key] < 0 else f'{window[key]:.4g}' for key in keys}
