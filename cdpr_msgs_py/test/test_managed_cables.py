import math

from cdpr_msgs_py import managed_cables
from cdpr_msgs_py.collision_state import Phase, Severity
from cdpr_msgs_py.convert import MessageError
from cdpr_msgs_py.managed_cables import ManagedCable
from diagnostic_msgs.msg import KeyValue
import pytest

ITEMS = (ManagedCable(4, 2, 'recovering', 'severe', 3.25, 7.125),
         ManagedCable(8, 1, Phase.MANAGING, 'minor', 0.1 + 0.2))


def test_round_trip_is_exact_and_empty_means_nothing_managed():
    stamp, items = managed_cables.from_msg(managed_cables.to_msg(123_456_789, ITEMS))
    assert stamp == 123_456_789 and items == ITEMS
    assert items[1].phase is Phase.MANAGING and items[0].severity is Severity.SEVERE
    assert managed_cables.from_msg(managed_cables.to_msg(5, ())) == (5, ())
    msg = managed_cables.to_msg(0, ITEMS)
    assert [s.name for s in msg.status] == ['cdpr/managed/cable_4', 'cdpr/managed/cable_8']


@pytest.mark.parametrize('kwargs, field', [
    ({'cable': 9}, 'cable'), ({'strategy': 0}, 'strategy'), ({'phase': 'idle'}, 'phase'),
    ({'t_started': math.nan}, 't_started'), ({'t_ended': 2.0}, 't_ended'),
    ({'severity': 'bad'}, 'severity')])
def test_bad_items_name_the_field(kwargs, field):
    fields = {'cable': 8, 'strategy': 1, 'phase': 'managing', 'severity': 'minor',
              't_started': 1.0, **kwargs}
    with pytest.raises(ValueError, match=field):
        ManagedCable(**fields)


def _tamper(key, value):
    msg = managed_cables.to_msg(0, ITEMS)
    values = msg.status[1].values
    if value is None:
        msg.status[1].values = [kv for kv in values if kv.key != key]
    else:
        msg.status[1].values = [kv if kv.key != key else KeyValue(key=key, value=value)
                                for kv in values]
    return msg


@pytest.mark.parametrize('key, value, text', [
    ('cable', '3', r'status\[1\]\.name'), ('cable', 'eight', r'status\[1\]\.values'),
    ('t_started', 'nan', r'status\[1\]\.t_started'), ('phase', None, 'missing key'),
    ('strategy', '5', r'status\[1\]\.strategy')])
def test_malformed_messages_raise_naming_the_status(key, value, text):
    with pytest.raises(MessageError, match=text):
        managed_cables.from_msg(_tamper(key, value))


def test_a_cable_listed_twice_is_refused():
    msg = managed_cables.to_msg(0, ITEMS[1:] * 2)
    with pytest.raises(MessageError, match='twice'):
        managed_cables.from_msg(msg)
