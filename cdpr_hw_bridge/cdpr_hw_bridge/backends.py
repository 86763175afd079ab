"""Bridge backends (no rclpy): where measurements come from and torques go to.

A backend yields measurements: objects with the fields of
:class:`cdpr_hw_bridge.udp_protocol.Measurement` (stamp_ns, q, q_dot, applied_torque,
cable_lengths, tension_measured, p, R, twist, contact_cable, contact_force, contact_point).
The bridge answers the measurement stamped t_k with one :meth:`submit` of a torque (8,) [N m];
the backend then produces the measurement of t_{k+1} (:meth:`poll` returns None until it has).

- :class:`SimBackend`: the CraftSimulator in-process; ``submit`` steps it synchronously. Test
  fault injection: a share of its ticks lose their cable readings on the way (the bridge then
  does not publish ``cables/measured`` for them; the other streams, so the loop, go on).
- :class:`cdpr_hw_bridge.udp_backend.UdpBackend`: a real-time target over UDP.
"""

from __future__ import annotations

from typing import Protocol

from cdpr_control.robot import load_robot
from cdpr_hw_bridge.mock_hardware import load_hardware
from cdpr_hw_bridge.physics import CraftSimulator
from cdpr_msgs_py.scenario import load_scenario
import numpy as np


class Backend(Protocol):
    """What the bridge node needs from a backend."""

    #: True when measurements are simulated (the bridge then also publishes /clock and truth)
    simulated: bool
    #: the value of the bridge's ``backend`` parameter that selects it
    name: str

    def start(self) -> None:
        """Open resources; the first measurement (t_0) becomes available through poll()."""

    def request_state(self) -> None:
        """Ask for the latest measurement again (start-up with a remote target)."""

    def submit(self, torque: np.ndarray, answering_stamp_ns: int) -> None:
        """Apply torque (8,) [N m] in answer to the measurement stamped answering_stamp_ns."""

    def poll(self):
        """Return the next measurement not yet returned, or None."""

    def cables_lost(self, stamp_ns: int) -> bool:
        """Return True when the cable readings of the latest measurement were lost on the way.

        The measurement is stamped ``stamp_ns``; lost readings are not published.
        """

    def counters(self) -> dict[str, int]:
        """Transport counters for /diagnostics (empty for an in-process backend)."""

    def close(self) -> None:
        """Release resources (idempotent)."""


class SimBackend:
    """The mock hardware: a CraftSimulator stepped in the bridge's process (1 ms per tick)."""

    simulated = True
    name = 'sim'

    def __init__(self, simulator, cables_loss_ratio: float = 0.0, loss_seed: int = 0):
        """Wrap a simulator, with a seeded loss of cable readings.

        simulator: a cdpr_hw_bridge.physics.CraftSimulator (reset() / step(torque));
        cables_loss_ratio: share (0..1) of ticks whose cable readings are lost, drawn per tick
        from a Generator seeded with loss_seed.
        """
        if not 0.0 <= cables_loss_ratio < 1.0:
            raise ValueError(f'cables_loss_ratio: expected 0..1, got {cables_loss_ratio}')
        self.simulator = simulator
        self.cables_loss_ratio = cables_loss_ratio
        self._loss_rng = np.random.default_rng(loss_seed)
        self._pending = None
        self._latest = None
        self._lost_stamp_ns: int | None = None

    def start(self) -> None:
        """Reset the simulator to tick 0 (platform at rest at the trajectory start)."""
        self._produced(self.simulator.reset())

    def request_state(self) -> None:
        """Make the latest measurement available again."""
        self._pending = self._latest

    def submit(self, torque: np.ndarray, answering_stamp_ns: int) -> None:
        """Step the simulator 1 ms under ``torque`` if it answers the latest measurement."""
        if self._latest is None or answering_stamp_ns != self._latest.stamp_ns:
            raise ValueError(f'answering_stamp_ns: {answering_stamp_ns} does not answer the '
                             f'latest measurement')
        self._produced(self.simulator.step(torque))

    def _produced(self, sample) -> None:
        """Make ``sample`` the latest measurement and draw whether its cable readings are lost."""
        self._latest = self._pending = sample
        lost = self.cables_loss_ratio and self._loss_rng.random() < self.cables_loss_ratio
        self._lost_stamp_ns = sample.stamp_ns if lost else None

    def poll(self):
        """Return the measurement produced by the last start/submit, once."""
        sample, self._pending = self._pending, None
        return sample

    def cables_lost(self, stamp_ns: int) -> bool:
        """Return True when the cable readings of the latest measurement were drawn lost."""
        return stamp_ns == self._lost_stamp_ns

    def counters(self) -> dict[str, int]:
        """No transport: nothing to count."""
        return {}

    def close(self) -> None:
        """Nothing to release."""
        self._pending = None


def build_simulator(robot_file: str, hardware_file: str, scenario_file: str, seed: int):
    """Load robot, mock hardware and scenario; return (CraftSimulator, Scenario).

    Mock hardware '' = the package's default.

    seed < 0 takes the scenario's seed.
    """
    scenario = load_scenario(scenario_file)
    simulator = CraftSimulator(load_robot(robot_file), load_hardware(hardware_file), scenario,
                               seed=scenario.seed if seed < 0 else seed)
    return simulator, scenario
