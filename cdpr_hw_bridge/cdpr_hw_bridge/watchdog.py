"""Command supervision of the bridge: admission, watchdog, safe hold (no rclpy).

One tick = 1 ms of sim / target time. The supervisor decides, every tick, which motor torque
(8,) [N m] answers the latest measurement:

- ``waiting`` (start-up, and after ``resume``): holding law until the first valid command;
- ``running``: the latest admitted command (zero-order hold between commands);
- ``tripped``: no valid command for ``watchdog_ticks`` ticks -> holding law, ERROR;
- ``hold_requested``: someone (the controller, an operator) asked for safe hold -> holding law.

Leaving ``tripped`` / ``hold_requested`` needs an explicit :meth:`CommandSupervisor.resume`.

Holding law (winches hold position): ``Gamma = r_d tau_m + kp (q_hold - q) - kd q_dot``,
clipped to the torque limit: the measured tension feed-forward balances the cable load at the
drum (``I_m q_ddot = Gamma - r_d tau - friction``), the stiff PD keeps q at the hold angles
captured when the hold began.
"""

from __future__ import annotations

from collections import Counter
import enum
import math

import numpy as np


class SupervisorState(enum.Enum):
    """What the bridge does with commands; see the module docstring."""

    WAITING = 'waiting'
    RUNNING = 'running'
    TRIPPED = 'tripped'
    HOLD_REQUESTED = 'hold_requested'


HOLDING_STATES = (SupervisorState.WAITING, SupervisorState.TRIPPED,
                  SupervisorState.HOLD_REQUESTED)


class HoldingLaw:
    """Stiff PD on the winch angles plus the measured-tension feed-forward (per winch)."""

    def __init__(self, drum_radius, torque_limit, kp: float, kd: float):
        """drum_radius (8,) [m], torque_limit (8,) [N m], kp [N m/rad], kd [N m s/rad]."""
        if not (np.isfinite(kp) and kp >= 0.0 and np.isfinite(kd) and kd >= 0.0):
            raise ValueError(f'hold gains: expected finite kp, kd >= 0, got {kp}, {kd}')
        self.drum_radius = np.asarray(drum_radius, dtype=np.float64)
        self.torque_limit = np.asarray(torque_limit, dtype=np.float64)
        self.kp = float(kp)
        self.kd = float(kd)
        self.hold_angles: np.ndarray | None = None

    def capture(self, q) -> None:
        """Hold at the winch angles q (8,) [rad]."""
        self.hold_angles = np.array(q, dtype=np.float64)

    def torque(self, q, q_dot, tension) -> np.ndarray:
        """Return the holding law's motor torque [N m] (8,).

        From angles [rad], rates [rad/s] and measured tensions [N].
        """
        if self.hold_angles is None:
            self.capture(q)
        gamma = (self.drum_radius * tension + self.kp * (self.hold_angles - q)
                 - self.kd * q_dot)
        return np.clip(gamma, -self.torque_limit, self.torque_limit)


class CommandSupervisor:
    """Admit or refuse torque commands, run the watchdog, choose each tick's torque."""

    def __init__(self, holding: HoldingLaw, watchdog_ticks: int, lockstep: bool):
        """watchdog_ticks: ticks without a valid command before the trip (>= 1)."""
        if watchdog_ticks < 1:
            raise ValueError(f'watchdog_ticks: expected >= 1, got {watchdog_ticks}')
        self.holding = holding
        self.watchdog_ticks = int(watchdog_ticks)
        self.lockstep = lockstep
        self.refused: Counter[str] = Counter()
        self.trips = 0
        self.hold_reason = ''
        self.reset()

    def reset(self) -> None:
        """Forget every command (on activate: a stale command is never acted on)."""
        self.state = SupervisorState.WAITING
        self.hold_reason = ''
        self._command: np.ndarray | None = None
        self._last_stamp_ns: int | None = None
        self._fresh = False
        self._ticks_without_command = 0
        self.holding.hold_angles = None

    @property
    def holding_position(self) -> bool:
        """Return True while the holding law, not the controller, drives the winches."""
        return self.state in HOLDING_STATES

    @property
    def last_command_stamp_ns(self) -> int | None:
        """Stamp of the newest admitted command."""
        return self._last_stamp_ns

    def refuse(self, reason: str) -> None:
        """Count a command refused before admission (e.g. a malformed message)."""
        self.refused[reason] += 1

    def admit(self, stamp_ns: int, torque: np.ndarray, current_stamp_ns: int) -> str | None:
        """Admit a parsed command answering ``stamp_ns``; return the refusal reason or None.

        ``current_stamp_ns`` is the stamp of the newest published measurement. Lockstep needs
        the answer to exactly that tick; real time takes any newer-than-last, not-future stamp.
        Commands are never applied while in safe hold (refused as 'safe_hold').
        """
        reason = self._refusal_reason(stamp_ns, torque, current_stamp_ns)
        if reason is not None:
            self.refused[reason] += 1
            return reason
        self._last_stamp_ns = stamp_ns
        if self.state in (SupervisorState.TRIPPED, SupervisorState.HOLD_REQUESTED):
            self.refused['safe_hold'] += 1
            return 'safe_hold'
        self._command = torque
        self._fresh = True
        if self.state is SupervisorState.WAITING:
            self.state = SupervisorState.RUNNING
            self.holding.hold_angles = None
        return None

    def _refusal_reason(self, stamp_ns, torque, current_stamp_ns) -> str | None:
        if torque.shape != (self.holding.drum_radius.size,):
            return 'wrong_length'
        # one reduction on the 1 kHz path; the element check only when the sum is not finite
        # (a NaN / inf, or finite values overflowing)
        if not math.isfinite(torque.sum()) and not np.all(np.isfinite(torque)):
            return 'non_finite'
        if self._last_stamp_ns is not None and stamp_ns <= self._last_stamp_ns:
            return 'out_of_order'
        if stamp_ns > current_stamp_ns:
            return 'future_stamp'
        if self.lockstep and stamp_ns != current_stamp_ns:
            return 'late'
        return None

    def torque_for_tick(self, q, q_dot, tension) -> np.ndarray:
        """Torque (8,) [N m] to apply for the coming tick, given the latest measurement."""
        if self.state is SupervisorState.RUNNING:
            if self._fresh:
                self._ticks_without_command = 0
            else:
                self._ticks_without_command += 1
                if self._ticks_without_command >= self.watchdog_ticks:
                    self._enter_hold(SupervisorState.TRIPPED,
                                     f'no valid torque command for {self.watchdog_ticks} ticks')
        self._fresh = False
        if self.holding_position:
            return self.holding.torque(q, q_dot, tension)
        return self._command

    def request_hold(self, reason: str) -> None:
        """Enter safe hold on request (idempotent; a trip already holding stays a trip)."""
        if self.state not in (SupervisorState.TRIPPED, SupervisorState.HOLD_REQUESTED):
            self._enter_hold(SupervisorState.HOLD_REQUESTED, reason)

    def resume(self) -> tuple[bool, str]:
        """Leave safe hold; the winches keep holding until the next valid command."""
        if self.state not in (SupervisorState.TRIPPED, SupervisorState.HOLD_REQUESTED):
            return False, f'not in safe hold (state {self.state.value})'
        previous = self.hold_reason
        self.state = SupervisorState.WAITING
        self.hold_reason = ''
        self._command = None
        self._fresh = False
        self._ticks_without_command = 0
        return True, f'resumed from safe hold ({previous}); holding until the next command'

    def _enter_hold(self, state: SupervisorState, reason: str) -> None:
        if state is SupervisorState.TRIPPED:
            self.trips += 1
        if self.state is SupervisorState.RUNNING:
            self.holding.hold_angles = None
        self.state = state
        self.hold_reason = reason
