"""Pairing of control ticks with management commands by stamp (ARCHITECTURE section 3; no rclpy).

Tick k (stamp t_k) is computed with the management command stamped `t_{k-d}`, d =
`management_delay_ticks` (2 by default), so the monitor / arbiter chain runs in parallel with
the next control tick. Before any command has been heard (no arbiter in the graph) and for the
first d ticks the nominal command is used without waiting. Once an arbiter has been heard, a
tick whose command has not arrived waits (the node parks it) until it arrives or a timeout
passes; on timeout the latest command at or before `t_{k-d}` is held (counted as a miss).
"""

from collections import OrderedDict

from cdpr_msgs_py.management import ManagementCommand

_KEEP = 200   # commands buffered (200 ms at 1 kHz)


class ManagementPairing:
    """Buffer of management commands by stamp [ns] and the rule above."""

    def __init__(self, delay_ticks: int, period_ns: int, tau_max):
        """`tau_max` [N] (8,) of the robot, for the nominal command."""
        if delay_ticks < 0 or period_ns <= 0:
            raise ValueError('delay_ticks must be >= 0 and period_ns > 0')
        self.delay_ticks = int(delay_ticks)
        self.period_ns = int(period_ns)
        self._tau_max = tau_max
        self._commands = OrderedDict()
        self._first_tick_ns = None
        self._held = None
        self.arbiter_heard = False

    def add(self, command: ManagementCommand) -> None:
        """Store a command (an arbiter is now known to run)."""
        self.arbiter_heard = True
        self._commands[command.stamp_ns] = command
        while len(self._commands) > _KEEP:
            self._commands.popitem(last=False)

    def needed_stamp(self, tick_ns: int) -> int:
        """Stamp [ns] of the command tick `tick_ns` must use."""
        return tick_ns - self.delay_ticks * self.period_ns

    def ready(self, tick_ns: int):
        """Return the command for tick `tick_ns`, or None if the tick must wait for it."""
        if self._first_tick_ns is None:
            self._first_tick_ns = tick_ns
        needed = self.needed_stamp(tick_ns)
        if needed < self._first_tick_ns:
            return self._use(ManagementCommand.nominal(needed, self._tau_max))
        command = self._commands.get(needed)
        if command is not None:
            return self._use(command)
        if not self.arbiter_heard:
            return self._use(self._latest_before(needed))
        return None

    def held(self, tick_ns: int) -> ManagementCommand:
        """Return the command to use when tick `tick_ns` timed out waiting.

        That is the latest command at or before the tick.
        """
        return self._use(self._latest_before(self.needed_stamp(tick_ns)))

    def _latest_before(self, needed: int) -> ManagementCommand:
        best = None
        for stamp, command in self._commands.items():
            if stamp <= needed and (best is None or stamp > best.stamp_ns):
                best = command
        if best is not None:
            return best
        if self._held is not None:
            return self._held
        return ManagementCommand.nominal(needed, self._tau_max)

    def _use(self, command):
        self._held = command
        return command
