"""Two hosts: the hardware bridge in one network namespace, the rest of the cell in another.

The namespaces are joined by a veth pair (10.200.7.0/30, addresses only inside the namespaces). DDS
runs over UDP only (no shared memory, which would bypass the network), discovery on the subnet plus
the peer as a static unicast peer. The cell must detect, identify and manage a collision.

Skipped when namespaces cannot be created (not root, no `ip`). The namespaces and the veth
pair are removed in a finally block; nothing is routed out of them.
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys

from cdpr_msgs_py.events import read_events
from fault_utils import cell_specs, CellUnderTest, node_argv
import pytest

pytestmark = [pytest.mark.graph, pytest.mark.timeout(180)]
TAG = f'{os.getpid() % 100000}'
HOSTS = {'bridge': (f'cdpr_hw_{TAG}', f'cdprA{TAG}', '10.200.7.1'),
         'cell': (f'cdpr_cell_{TAG}', f'cdprB{TAG}', '10.200.7.2')}
PREFIX = 30


def _ip(*args: str, netns: str | None = None) -> subprocess.CompletedProcess:
    argv = ['ip', *(('netns', 'exec', netns, 'ip') if netns else ()), *args]
    return subprocess.run(argv, capture_output=True, text=True, timeout=10, check=True)


def _create_hosts() -> None:
    (ns_a, veth_a, _), (ns_b, veth_b, _) = HOSTS['bridge'], HOSTS['cell']
    _ip('netns', 'add', ns_a)
    _ip('netns', 'add', ns_b)
    _ip('link', 'add', veth_a, 'netns', ns_a, 'type', 'veth', 'peer', 'name', veth_b,
        'netns', ns_b)
    for ns, veth, addr in (HOSTS['bridge'], HOSTS['cell']):
        _ip('link', 'set', 'lo', 'up', netns=ns)
        _ip('addr', 'add', f'{addr}/{PREFIX}', 'dev', veth, netns=ns)
        _ip('link', 'set', veth, 'up', 'multicast', 'on', netns=ns)
        _ip('route', 'add', '224.0.0.0/4', 'dev', veth, netns=ns)   # DDS discovery multicast


def _remove_hosts() -> None:
    for ns, _veth, _addr in HOSTS.values():     # deleting a namespace deletes its veth end
        subprocess.run(['ip', 'netns', 'delete', ns], capture_output=True, timeout=10)


def _namespaces_available() -> str | None:
    if shutil.which('ip') is None:
        return 'the `ip` command is not installed'
    if os.geteuid() != 0:
        return 'creating network namespaces needs root'
    probe = f'cdpr_probe_{TAG}'
    result = subprocess.run(['ip', 'netns', 'add', probe], capture_output=True, text=True)
    if result.returncode != 0:
        return f'cannot create a network namespace: {result.stderr.strip()}'
    subprocess.run(['ip', 'netns', 'delete', probe], capture_output=True)
    return None


def _env(peer: str) -> dict[str, str]:
    env = dict(os.environ)
    env.update({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_STATIC_PEERS': peer,
                'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4',
                'PYTHONPATH': os.pathsep.join(
                    filter(None, [str(Path(__file__).parent), env.get('PYTHONPATH')]))})
    return env


def _rx_bytes(host: str) -> int:
    ns, veth, _addr = HOSTS[host]
    result = subprocess.run(['ip', 'netns', 'exec', ns, 'cat',
                             f'/sys/class/net/{veth}/statistics/rx_bytes'],
                            capture_output=True, text=True, timeout=10, check=True)
    return int(result.stdout)


def test_bridge_on_another_host_collision_detected_and_managed(tmp_path):
    reason = _namespaces_available()
    if reason is not None:
        pytest.skip(reason)
    specs = cell_specs('two_hosts', tmp_path)
    cell_ns = HOSTS['cell'][0]
    addr_bridge, addr_cell = HOSTS['bridge'][2], HOSTS['cell'][2]
    cells = {'bridge': CellUnderTest(specs, tmp_path / 'bridge_host', _env(addr_cell)),
             'cell': CellUnderTest(specs, tmp_path / 'cell_host', _env(addr_bridge))}
    try:
        _create_hosts()
        for host, cell in cells.items():
            ns = HOSTS[host][0]
            for name, spec in cell.specs.items():
                if (name == 'hw_bridge') == (host == 'bridge'):
                    cell.group.start(name, ['ip', 'netns', 'exec', ns,
                                            *node_argv(spec, cell.params)])
        driver = subprocess.run(
            ['ip', 'netns', 'exec', cell_ns, sys.executable, '-c',
             'import fault_utils; fault_utils.drive(timeout=90.0)'],
            capture_output=True, text=True, timeout=150, env=_env(addr_bridge))
        logs = {h: {n: c.tail() for n, c in cell.group.children.items()}
                for h, cell in cells.items()}
        assert driver.returncode == 0, f'{driver.stderr[-3000:]}\n{logs}'
        for cell in cells.values():
            cell.group.check_alive()
        assert _rx_bytes('bridge') > 1_000_000 and _rx_bytes('cell') > 1_000_000, \
            'the cell did not talk over the veth link'
    finally:
        for cell in cells.values():
            cell.close()
        _remove_hosts()
    events = read_events(tmp_path / 'events.jsonl')
    kinds = [e['event'] for e in events]
    assert 'collision_detected' in kinds, kinds
    identified = [e for e in events if e['event'] == 'cable_identified']
    assert identified and identified[0]['cable'] == 8, events
    started = [e for e in events if e['event'] == 'management_started']
    assert started and started[0]['cable'] == 8 and started[0]['strategy'] == 1, events
    assert 1.5 < started[0]['t'] < 3.0
