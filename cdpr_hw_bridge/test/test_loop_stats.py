"""LoopStats: freshness, latency pairing by stamp and tick lateness on the timer's schedule."""

import json

from cdpr_hw_bridge.loop_stats import LoopStats, PUBLISHED_SLOTS
import pytest

MS = 1_000_000


def test_latency_pairs_a_command_with_the_measurement_of_its_stamp_once():
    stats = LoopStats(MS)
    stats.measurement_published(5 * MS, 1000 * MS)
    stats.measurement_published(6 * MS, 1001 * MS)
    stats.command_received(5 * MS, 1000 * MS + 300_000)      # 0.3 ms
    stats.command_received(5 * MS, 1002 * MS)                # a duplicate: not timed again
    stats.command_received(6 * MS, 1001 * MS + 1_500_000)    # 1.5 ms
    stats.command_received(9 * MS, 1003 * MS)                # never published: not timed
    figures = stats.summary()
    assert figures['commands_timed'] == 2
    assert figures['loop_latency_ms_max'] == pytest.approx(1.5)
    assert figures['loop_latency_ms_p50'] == pytest.approx(0.9)


def test_a_command_for_a_measurement_overwritten_in_the_ring_is_not_timed():
    stats = LoopStats(MS)
    stats.measurement_published(0, 0)
    stats.measurement_published(PUBLISHED_SLOTS * MS, 1)
    stats.command_received(0, 10)
    assert stats.summary()['commands_timed'] == 0


def test_fresh_ratio_counts_ticks_holding_the_answer_to_the_latest_measurement():
    stats = LoopStats(MS)
    stats.tick(0, None, 0)            # nothing held yet
    stats.tick(MS, 0, 0)              # fresh
    stats.tick(2 * MS, 0, MS)         # stale: the command answers the older measurement
    stats.tick(3 * MS, 2 * MS, 2 * MS)
    figures = stats.summary()
    assert (figures['ticks'], figures['fresh_ticks']) == (4, 2)
    assert figures['fresh_command_ratio'] == pytest.approx(0.5)


def test_lateness_follows_the_timer_schedule_and_counts_skipped_slots():
    stats = LoopStats(MS)
    stats.timer_started(0)
    stats.tick(MS + 100_000, 0, 0)          # due at 1 ms: 0.1 ms late
    stats.tick(2 * MS + 50_000, 0, 0)       # due at 2 ms: 0.05 ms late
    stats.tick(5 * MS + 200_000, 0, 0)      # due at 3 ms: 2.2 ms late; slots 4 and 5 skipped
    stats.tick(6 * MS, 0, 0)                # due at 6 ms: on time
    figures = stats.summary()
    assert figures['tick_lateness_ms_max'] == pytest.approx(2.2)
    assert figures['skipped_ticks'] == 2
    assert figures['tick_lateness_ms_p50'] == pytest.approx(0.075)


def test_window_covers_the_samples_since_the_previous_call():
    stats = LoopStats(MS)
    stats.tick(0, 0, 0)
    assert stats.window()['fresh_command_ratio'] == 1.0
    stats.tick(MS, 0, MS)
    window = stats.window()
    assert (window['ticks'], window['fresh_command_ratio']) == (1, 0.0)
    empty = stats.window()
    assert empty['ticks'] == 0
    assert empty['fresh_command_ratio'] == -1.0 and empty['loop_latency_ms_p99'] == -1.0
    assert stats.summary()['ticks'] == 2


def test_write_is_strict_json_with_the_extra_fields(tmp_path):
    stats = LoopStats(MS)
    path = tmp_path / 'stats.json'
    stats.write(str(path), time_mode='realtime')
    content = json.loads(path.read_text())
    assert content['time_mode'] == 'realtime'
    assert content['ticks'] == 0 and content['loop_latency_ms_p50'] == -1.0


def test_a_non_positive_period_is_refused():
    with pytest.raises(ValueError, match='period_ns'):
        LoopStats(0)


def test_answered_wall_ms_per_tick_spans_the_first_to_the_last_answer():
    stats = LoopStats(MS)
    assert stats.summary()['answered_wall_ms_per_tick'] == -1.0
    for tick, answer_wall in enumerate((50 * MS, 52 * MS, 53 * MS, 56 * MS)):
        stats.measurement_published(tick * MS, answer_wall - 100_000)
        stats.command_received(tick * MS, answer_wall)
    stats.command_received(3 * MS, 90 * MS)             # a duplicate answer does not count
    assert stats.summary()['answered_wall_ms_per_tick'] == pytest.approx(2.0)
