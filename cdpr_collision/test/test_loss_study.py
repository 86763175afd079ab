"""Detection with lost measured/desired messages holds at the rate the README claims (5 %)."""

import pytest

from cdpr_collision import loss_study

CLAIMED_LOSS = 0.05


@pytest.mark.timeout(120)
def test_detection_and_identification_survive_the_claimed_loss_rate():
    figures = loss_study.study(contacts=8, rates=(0.0, CLAIMED_LOSS))   # one per cable
    loss_study.print_table(figures, (0.0, CLAIMED_LOSS))
    assert figures['loss_5pct_detection_rate'] == 1.0
    assert figures['loss_5pct_identification_rate'] == 1.0


def test_lost_ticks_are_never_stepped():
    run = loss_study.recorded_contact(0)
    assert loss_study.outcome(run, 1.0) == (False, False)      # nothing paired: nothing seen
    assert loss_study.outcome(run, 0.0)[0]
