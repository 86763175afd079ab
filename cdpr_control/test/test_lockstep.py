"""Tests of the management pairing by stamp."""

from cdpr_control.lockstep import ManagementPairing
from cdpr_msgs_py.management import ManagementCommand
import numpy as np

MS = 1_000_000


def _command(stamp_ns, tau=100.0):
    return ManagementCommand(stamp_ns, np.zeros(8), np.ones(8), np.full(8, tau))


def test_no_arbiter_never_waits():
    pairing = ManagementPairing(2, MS, np.full(8, 100.0))
    for k in range(5):
        command = pairing.ready(k * MS)
        assert command is not None and command.is_nominal(100.0)


def test_waits_once_arbiter_heard_and_pairs_by_stamp():
    pairing = ManagementPairing(2, MS, np.full(8, 100.0))
    assert pairing.ready(0).is_nominal(100.0)
    pairing.add(_command(0, tau=50.0))
    assert pairing.ready(1 * MS).is_nominal(100.0)      # needs t = -1 ms: before the start
    assert pairing.ready(2 * MS).tau_max[0] == 50.0      # needs t = 0
    assert pairing.ready(3 * MS) is None                 # needs t = 1 ms: not there yet
    pairing.add(_command(1 * MS, tau=40.0))
    assert pairing.ready(3 * MS).tau_max[0] == 40.0
    assert pairing.ready(4 * MS) is None
    assert pairing.held(4 * MS).tau_max[0] == 40.0       # timeout: latest before held
