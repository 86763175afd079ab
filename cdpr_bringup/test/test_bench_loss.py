"""Detection with lost measured/desired messages holds at the rate the README claims (5 %).

cdpr_collision/README.md, "Lost sensor messages".
"""

from cdpr_bringup import bench_loss
import pytest

CLAIMED_LOSS = 0.05


@pytest.mark.timeout(120)
def test_detection_and_identification_survive_the_claimed_loss_rate():
    figures = bench_loss.study(contacts=8, rates=(0.0, CLAIMED_LOSS))   # one per cable
    bench_loss.print_table(figures, (0.0, CLAIMED_LOSS))
    assert figures['loss_5pct_detection_rate'] == 1.0
    assert figures['loss_5pct_identification_rate'] == 1.0


def test_lost_ticks_are_never_stepped():
    run = bench_loss.recorded_contact(0)
    assert bench_loss.outcome(run, 1.0) == (False, False)      # nothing paired: nothing seen
    assert bench_loss.outcome(run, 0.0)[0]
