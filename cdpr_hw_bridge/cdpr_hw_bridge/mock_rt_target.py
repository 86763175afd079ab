"""mock_rt_target: the CraftSimulator behind the UDP protocol, standing in for a lab's RT target.

Lockstep: tick k+1 is computed when the TORQUE answering t_k arrives; a TORQUE answering an
older tick (a resend after a lost reply) gets the current measurement again without stepping.
Realtime: once a bridge is heard from, ticks on its own 1 kHz wall clock (zero-order hold on
the torque) and streams every measurement to the bridge it last heard from.
STATE_REQUEST -> the latest measurement.
Incoming lost / duplicated / reordered / malformed datagrams are counted and never applied.
Fault injection on outgoing datagrams (seeded): --drop, --duplicate, --reorder (hold one back
until after the next), --garbage (also send a corrupted copy). On exit (SIGINT / SIGTERM) the
counters are printed as one JSON line on stdout.
"""

from __future__ import annotations

import argparse
from collections import Counter
import json
import signal
import socket
import sys
import time

from cdpr_hw_bridge import udp_protocol as up
from cdpr_hw_bridge.backends import build_simulator
from cdpr_msgs_py.paths import config_file, resolve_named
import numpy as np

TICK_S = 1e-3
_IDLE_POLL_S = 0.05


class FaultInjector:
    """Seeded loss, duplication, reordering and corruption of outgoing datagrams."""

    def __init__(self, drop=0.0, duplicate=0.0, reorder=0.0, garbage=0.0, seed=0):
        """Each argument is a probability per datagram in [0, 1]."""
        for name, value in (('drop', drop), ('duplicate', duplicate), ('reorder', reorder),
                            ('garbage', garbage)):
            if not 0.0 <= value <= 1.0:
                raise ValueError(f'--{name}: expected a probability in [0, 1], got {value}')
        self.drop, self.duplicate, self.reorder, self.garbage = drop, duplicate, reorder, garbage
        self._rng = np.random.default_rng(seed)
        self._held: bytes | None = None
        self.counts: Counter[str] = Counter()

    def outgoing(self, datagram: bytes) -> list[bytes]:
        """Datagrams to put on the wire now, in order, in place of ``datagram``."""
        out = []
        if self.garbage and self._rng.random() < self.garbage:
            corrupted = bytearray(datagram)
            corrupted[self._rng.integers(len(corrupted))] ^= 0x5A
            out.append(bytes(corrupted))
            self.counts['injected_garbage'] += 1
        if self.drop and self._rng.random() < self.drop:
            self.counts['injected_drop'] += 1
        elif self._held is None and self.reorder and self._rng.random() < self.reorder:
            self._held = datagram
            self.counts['injected_reorder'] += 1
            return out
        else:
            out.append(datagram)
            if self.duplicate and self._rng.random() < self.duplicate:
                out.append(datagram)
                self.counts['injected_duplicate'] += 1
        if self._held is not None:
            out.append(self._held)
            self._held = None
        return out


class MockTarget:
    """Protocol logic of the target around one simulator."""

    def __init__(self, simulator, sock: socket.socket, lockstep: bool, faults: FaultInjector):
        self.simulator = simulator
        self.sock = sock
        self.lockstep = lockstep
        self.faults = faults
        self.counts: Counter[str] = Counter()
        self._tracker = up.SequenceTracker()
        self._peer = None
        self._seq = 0
        self._torque = np.zeros(up.N_CABLES)
        self.current = simulator.reset()

    def handle(self, datagram: bytes, sender) -> None:
        """Process one incoming datagram."""
        try:
            header, payload = up.decode(datagram)
        except up.ProtocolError as error:
            self.counts[f'refused_{error.reason}'] += 1
            return
        if self._tracker.accept(header.seq) != 'new':
            return
        self._peer = sender
        if header.msg_type is up.MessageType.STATE_REQUEST:
            self.send_current()
        elif header.msg_type is up.MessageType.TORQUE:
            self._on_torque(payload)
        else:
            self.counts['refused_unexpected_type'] += 1

    def _on_torque(self, command: up.Torque) -> None:
        if command.stamp_ns > self.current.stamp_ns:
            self.counts['refused_future_stamp'] += 1
        elif not self.lockstep:
            self._torque = command.torque
            self.counts['torques_applied'] += 1
        elif command.stamp_ns == self.current.stamp_ns:
            self.counts['torques_applied'] += 1
            self.step(command.torque)
        else:
            self.counts['resent'] += 1
            self.send_current()

    def step(self, torque) -> None:
        """Advance the simulator one tick and send the new measurement."""
        self.current = self.simulator.step(torque)
        self.send_current()

    @property
    def connected(self) -> bool:
        """Return True once a bridge has been heard from (real-time ticking starts then)."""
        return self._peer is not None

    def step_held(self) -> None:
        """Real-time tick under the held torque."""
        self.step(self._torque)

    def send_current(self) -> None:
        """Send the current measurement to the last peer heard from (faults applied)."""
        if self._peer is None:
            return
        self._seq += 1
        for datagram in self.faults.outgoing(up.encode_measurement(self._seq, self.current)):
            self.sock.sendto(datagram, self._peer)
        self.counts['sent'] += 1

    def summary(self) -> dict:
        """Every counter of this run."""
        return {**self.counts, **self.faults.counts,
                **{f'seq_{k}': v for k, v in self._tracker.counts.items()},
                'stamp_ns': int(self.current.stamp_ns)}


def serve(target: MockTarget, stop: list) -> None:
    """Run until ``stop`` is non-empty (set by the signal handler)."""
    next_tick = time.monotonic()
    while not stop:
        if target.lockstep or not target.connected:
            target.sock.settimeout(_IDLE_POLL_S)
            next_tick = time.monotonic()
        else:
            if time.monotonic() >= next_tick:
                target.step_held()
                next_tick += TICK_S
            target.sock.settimeout(max(next_tick - time.monotonic(), 1e-5))
        try:
            datagram, sender = target.sock.recvfrom(2048)
        except socket.timeout:
            continue
        except InterruptedError:
            continue
        target.handle(datagram, sender)


def build_parser() -> argparse.ArgumentParser:
    """Command-line interface."""
    parser = argparse.ArgumentParser(prog='mock_rt_target', description=__doc__.split('\n')[0])
    parser.add_argument('--host', default='127.0.0.1',
                        help='address to bind (default %(default)s)')
    parser.add_argument('--port', type=int, default=0, help='UDP port, 0 = any free one')
    parser.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    parser.add_argument('--scenario', default='nominal', help='scenario name or YAML path')
    parser.add_argument('--robot', default=None, help='robot YAML (default: craft.yaml)')
    parser.add_argument('--hardware', default=None,
                        help='mock-hardware YAML (default: cdpr_hw_bridge config)')
    parser.add_argument('--seed', type=int, default=-1, help='-1 = the scenario seed')
    for fault in ('drop', 'duplicate', 'reorder', 'garbage'):
        parser.add_argument(f'--{fault}', type=float, default=0.0,
                            help=f'probability of {fault} per outgoing datagram')
    parser.add_argument('--fault-seed', type=int, default=0, help='seed of the fault injector')
    return parser


def main(argv: list[str] | None = None) -> int:
    """Console entry point ``mock_rt_target``; prints 'listening on HOST:PORT' once bound."""
    args = build_parser().parse_args(argv)
    try:
        faults = FaultInjector(args.drop, args.duplicate, args.reorder, args.garbage,
                               args.fault_seed)
        simulator, _ = build_simulator(
            args.robot or str(config_file('cdpr_bringup', 'craft.yaml')),
            args.hardware or str(config_file('cdpr_hw_bridge', 'mock_hardware.yaml')),
            str(resolve_named('scenario', args.scenario)), args.seed)
    except (ValueError, OSError) as error:
        print(f'mock_rt_target: {error}', file=sys.stderr)
        return 2
    stop: list = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(True))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((args.host, args.port))
        host, port = sock.getsockname()
        print(f'mock_rt_target listening on {host}:{port} ({args.mode})', flush=True)
        target = MockTarget(simulator, sock, args.mode == 'lockstep', faults)
        serve(target, stop)
        print(json.dumps(target.summary()), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
