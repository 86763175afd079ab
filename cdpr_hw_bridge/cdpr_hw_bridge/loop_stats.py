"""Real-time figures of the bridge's control loop (no rclpy).

Three figures, all on the monotonic wall clock [ns] (``CLOCK_MONOTONIC``, the clock of the
bridge's steady timers):

- **fresh command ratio**: share of real-time ticks at which the held command answers the
  latest published measurement (its stamp equals that measurement's stamp);
- **loop latency**: wall time from publishing the measurement stamped t_k to receiving the
  first command stamped t_k (controller + DDS, both ways);
- **tick lateness**: how late each 1 ms timer callback fires against the timer's schedule
  (the schedule rcl keeps: ``next += period``, slots already past are skipped and counted);
- **answered wall ms per tick**: from the first timed command to the last, per timed command
  after the first (lockstep: the cell's pace with start-up and shutdown excluded).

:class:`LoopStats` stores every sample (an ``array('q')`` append per tick: no object per tick
beyond the int) so a run's percentiles are exact; :meth:`LoopStats.window` gives the figures
since its previous call (for 1 Hz diagnostics), :meth:`LoopStats.summary` those of the run.
"""

from __future__ import annotations

import array

from cdpr_msgs_py.events import write_json_atomic
import numpy as np

#: measurements remembered for the latency pairing (commands answer recent stamps)
PUBLISHED_SLOTS = 256


class LoopStats:
    """Collect freshness, latency and lateness samples of one activation of the bridge."""

    def __init__(self, period_ns: int):
        """period_ns: tick period [ns] of the stamps and of the real-time timer (> 0)."""
        if period_ns <= 0:
            raise ValueError(f'period_ns: expected > 0, got {period_ns}')
        self.period_ns = int(period_ns)
        self._published_stamp = [-1] * PUBLISHED_SLOTS
        self._published_wall = [0] * PUBLISHED_SLOTS
        self._latency_ns = array.array('q')
        self._lateness_ns = array.array('q')
        self._fresh = array.array('b')
        self._next_tick_ns: int | None = None
        self.skipped_ticks = 0
        self._window_start = (0, 0, 0)
        self._first_answer_ns: int | None = None
        self._last_answer_ns: int | None = None

    # ------------------------------------------------------------------ samples
    def timer_started(self, wall_ns: int) -> None:
        """Record that the periodic timer was created at ``wall_ns``.

        Its first call is due a period later.
        """
        self._next_tick_ns = wall_ns + self.period_ns

    def measurement_published(self, stamp_ns: int, wall_ns: int) -> None:
        """Record that the measurement stamped ``stamp_ns`` went out at ``wall_ns``."""
        slot = (stamp_ns // self.period_ns) % PUBLISHED_SLOTS
        self._published_stamp[slot] = stamp_ns
        self._published_wall[slot] = wall_ns

    def command_received(self, stamp_ns: int, wall_ns: int) -> None:
        """Record that a command answering ``stamp_ns`` arrived at ``wall_ns``.

        Only the first one counts.
        """
        slot = (stamp_ns // self.period_ns) % PUBLISHED_SLOTS
        if self._published_stamp[slot] != stamp_ns:
            return
        self._published_stamp[slot] = -1
        self._latency_ns.append(wall_ns - self._published_wall[slot])
        if self._first_answer_ns is None:
            self._first_answer_ns = wall_ns
        self._last_answer_ns = wall_ns

    def tick(self, wall_ns: int, held_stamp_ns: int | None, latest_stamp_ns: int | None) -> None:
        """Record a real-time tick fired at ``wall_ns``.

        It holds the command answering ``held_stamp_ns``; ``latest_stamp_ns`` is the stamp of the
        newest published measurement.
        """
        self._fresh.append(held_stamp_ns is not None and held_stamp_ns == latest_stamp_ns)
        due = self._next_tick_ns
        if due is None:
            return
        self._lateness_ns.append(max(0, wall_ns - due))
        due += self.period_ns
        if due < wall_ns:
            missed = (wall_ns - due - 1) // self.period_ns + 1
            self.skipped_ticks += missed
            due += missed * self.period_ns
        self._next_tick_ns = due

    # ------------------------------------------------------------------ figures
    def window(self) -> dict[str, float | int]:
        """Figures of the samples since the previous call (the first call: since the start)."""
        start = self._window_start
        self._window_start = (len(self._fresh), len(self._latency_ns), len(self._lateness_ns))
        return _figures(self._fresh[start[0]:], self._latency_ns[start[1]:],
                        self._lateness_ns[start[2]:])

    def summary(self) -> dict[str, float | int]:
        """Return the figures of every sample so far, with ``skipped_ticks`` and the answer rate.

        ``answered_wall_ms_per_tick`` is the wall ms from the first answered measurement's
        command to the last one's, per answered measurement after the first (start-up excluded;
        -1 with fewer than two).
        """
        figures = _figures(self._fresh, self._latency_ns, self._lateness_ns)
        figures['skipped_ticks'] = self.skipped_ticks
        answered = len(self._latency_ns)
        figures['answered_wall_ms_per_tick'] = (
            (self._last_answer_ns - self._first_answer_ns) * 1e-6 / (answered - 1)
            if answered > 1 else -1.0)
        return figures

    def write(self, path: str, **extra) -> None:
        """Write :meth:`summary` (and ``extra`` fields) as JSON to ``path`` atomically."""
        write_json_atomic(path, {**self.summary(), **extra})


def _figures(fresh, latency_ns, lateness_ns) -> dict[str, float | int]:
    """Return counts, ratio and percentiles [ms].

    A figure without samples is -1 (JSON has no NaN).
    """
    figures: dict[str, float | int] = {
        'ticks': len(fresh), 'fresh_ticks': int(sum(fresh)),
        'fresh_command_ratio': sum(fresh) / len(fresh) if len(fresh) else -1.0,
        'commands_timed': len(latency_ns)}
    for name, samples in (('loop_latency', latency_ns), ('tick_lateness', lateness_ns)):
        values = np.frombuffer(samples, dtype=np.int64) * 1e-6 if len(samples) else None
        for label, q in (('p50', 50), ('p99', 99)):
            figures[f'{name}_ms_{label}'] = (
                -1.0 if values is None else float(np.percentile(values, q)))
        figures[f'{name}_ms_max'] = -1.0 if values is None else float(values.max())
    return figures
