"""The cell's cores chained in one process in lockstep (no rclpy): benchmarks, tuning, suites.

Tick k (stamp k * dt) follows ARCHITECTURE section 3: the simulator's measurement k goes to the
controller, which computes with the management command answering tick k - 2
(`MANAGEMENT_DELAY_TICKS`); the monitor / arbiter chain (or a scripted management callable)
answers tick k from measurement k and the controller output k; the simulator then applies the
torque of tick k for one tick. Results are per-tick arrays (see `run_cell_inprocess`).
"""


from cdpr_msgs_py.management import ManagementCommand
import numpy as np

MANAGEMENT_DELAY_TICKS = 2


class ScriptedStrategy:
    """Management by script (tuning without the collision cores): the paper's Strategy 1 or 2.

    From `t_start` [s] (None: from the first tick where the cable's measured tension exceeds
    its desired one by more than `trigger_n` [N], the paper's T_h) on cable `cable` (1..8),
    with `progress` ramping 0 -> 1 over `ramp_s`: tau_max ramps linearly from the desired
    tension at `t_start` down to tau_min (both strategies); Strategy 1 also fades the joint
    feedback factor from 1 to 0. Strategy 2 keeps
    the position loop on (factor 1) -- with Gamma_c faded to 0 a q_d shift would do nothing --
    and shifts q_d so that the winch target lies `progress * alpha tau_m,c l_u / ES` (eq. (19))
    of cable beyond the *current* measured winch angle, re-evaluated every tick from the
    filtered measured tension above tau_min: a pay-out fixed at detection time cannot relieve
    a hand that keeps pushing deeper, this one pays out until the excess tension is gone (the
    shift is never positive: it does not wind cable in). Management callables have the signature
    `(t, measurement, controller_output) -> ManagementCommand` (stamp = the tick answered).
    """

    def __init__(self, robot, cable: int, t_start, strategy: int, ramp_s: float = 5.0,
                 alpha: float = 1.5, tension_filter_s: float = 0.02, trigger_n: float = 5.0):
        """`robot`: nominal RobotParams (tau bounds, ES, drum radius)."""
        if not 1 <= cable <= robot.num_cables:
            raise ValueError(f'cable: expected 1..8, got {cable}')
        if strategy not in (1, 2):
            raise ValueError(f'strategy: expected 1 or 2, got {strategy}')
        if not ramp_s > 0.0:
            raise ValueError(f'ramp_s: must be > 0 s, got {ramp_s}')
        self.robot = robot
        self.index = cable - 1
        self.t_start = None if t_start is None else float(t_start)
        self.trigger_n = float(trigger_n)
        self.strategy = strategy
        self.ramp_s = float(ramp_s)
        self.alpha = float(alpha)
        self.tension_filter_s = float(tension_filter_s)
        self._tau_start = None
        self._tension = None
        self._shifts = [0.0] * MANAGEMENT_DELAY_TICKS   # delta_q_c of the last ticks

    def __call__(self, t, measurement, output) -> ManagementCommand:
        """Return the management command answering the tick at `t` [s]."""
        robot, c = self.robot, self.index
        if self.t_start is None and (measurement.tension_measured[c] - output.tau_d[c]
                                     > self.trigger_n):
            self.t_start = float(t)
        if self.t_start is None or t < self.t_start:
            self._shifts.append(0.0)
            return ManagementCommand.nominal(measurement.stamp_ns, robot.tension_max)
        if self._tau_start is None:
            self._tau_start = float(output.tau_d[c])
            self._tension = float(measurement.tension_measured[c])
        progress = min((t - self.t_start) / self.ramp_s, 1.0)
        tau_max = np.array(robot.tension_max)
        tau_min = float(robot.tension_min[c])
        tau_max[c] = max(tau_min + (1.0 - progress) * (self._tau_start - tau_min), tau_min)
        factor = np.ones(robot.num_cables)
        delta_q = np.zeros(robot.num_cables)
        if self.strategy == 1:
            factor[c] = 1.0 - progress
        else:
            delta_q[c] = self._strategy2_shift(measurement, output, progress)
        self._shifts.append(float(delta_q[c]))
        return ManagementCommand(measurement.stamp_ns, delta_q, factor, tau_max)

    def _strategy2_shift(self, measurement, output, progress) -> float:
        """delta_q_c [rad] putting the winch target eq. (19)'s pay-out beyond its angle now."""
        robot, c = self.robot, self.index
        dt = 1e-3
        self._tension += min(dt / self.tension_filter_s, 1.0) * (
            float(measurement.tension_measured[c]) - self._tension)
        excess = max(self._tension - float(robot.tension_min[c]), 0.0)
        payout = progress * self.alpha * excess * measurement.cable_lengths[c] / robot.es[c]
        applied = self._shifts[-MANAGEMENT_DELAY_TICKS]
        base = output.q_d[c] - applied                  # q_d without the shift
        target = measurement.q[c] - payout / robot.drum_radius[c]
        return min(target - base, 0.0)


def _pose_errors(p, R, p_d, R_d):
    """Return position error norms [m] and rotation error angles [rad] (n,) of poses.

    Between true and desired poses: positions (n, 3), rotations (n, 3, 3).
    """
    cos_angle = 0.5 * (np.einsum('nij,nij->n', R_d, R) - 1.0)     # trace(R_d^T R)
    return np.linalg.norm(p - p_d, axis=1), np.arccos(np.clip(cos_angle, -1.0, 1.0))


def _arbiter_command(arbiter, t, measurement, tau_m, output, monitor_output):
    """Adapter to the arbiter core: (its management command answering this tick, events)."""
    verdict = monitor_output.state if monitor_output is not None else None
    return arbiter.step(t, verdict, tau_m, measurement.cable_lengths, output.p_d, output.R_d,
                        stamp_ns=measurement.stamp_ns, tau_d=output.tau_d)


def run_cell_inprocess(scenario, robot, hardware, management=None, monitor=None, arbiter=None,
                       record=None, duration=None, seed=None, controller=None):
    """Run the simulated cell for `duration` [s] (default `scenario.duration`) in lockstep.

    `scenario`: a `cdpr_msgs_py.scenario.Scenario`; `robot`: nominal RobotParams; `hardware`:
    a `cdpr_hw_bridge.mock_hardware.HardwareConfig`. `management`: None (nominal commands) or a
    callable `(t, measurement, output) -> ManagementCommand` such as `ScriptedStrategy`;
    `monitor` (`CollisionMonitor`) and `arbiter` (`Arbiter`) cores, when given, produce the
    management (the arbiter wins over `management`). `record(k, measurement, output,
    command)` is called every tick. `controller`: a ready `ControllerCore` (default: built
    from the scenario's trajectory with default gains).

    The chain sees the tension readings as the bridge publishes them: a non-finite reading is
    held (`cdpr_hw_bridge.tension_guard.TensionGuard`) and the monitor told so.

    Returns a dict of per-tick arrays: t (n,) [s], tau_m (as published), tau_d, tension_true
    (n, 8) [N],
    torque (n, 8) [N m], position_error [m], rotation_error [rad] (n,), contact_cable (n,)
    int, contact_force (n, 3) [N], hand_force (n, 8) [N] (the hand's force on each cable),
    delta_q (n, 8) [rad], feedback_factor (n, 8), tau_max (n, 8) [N] (the command applied at
    that tick), q, q_d (n, 8) [rad], plus `monitor` (list of MonitorOutput) when a monitor
    runs and `events` (the monitor's and the arbiter's, in tick order).
    """
    from cdpr_control.controller_core import ControllerCore
    from cdpr_control.trajectory import Trajectory
    from cdpr_hw_bridge.physics import CraftSimulator
    from cdpr_hw_bridge.tension_guard import TensionGuard

    if arbiter is not None and monitor is None:
        raise ValueError('arbiter: needs a monitor (its verdict is the arbiter input)')
    if controller is None:
        trajectory = Trajectory.load(scenario.trajectory, robot)
        controller = ControllerCore(robot, trajectory)
    else:
        trajectory = controller.trajectory
    start = trajectory.sample(0.0)
    sim = CraftSimulator(robot, hardware, scenario, seed=seed,
                         start_pose=(start.position, start.rotation))
    dt = sim.dt
    n = int(round((scenario.duration if duration is None else duration) / dt))
    names8 = ('tau_m', 'tau_d', 'tension_true', 'torque', 'delta_q', 'feedback_factor',
              'tau_max', 'q', 'q_d', 'hand_force')
    out = {name: np.empty((n, robot.num_cables)) for name in names8}
    out['t'] = np.arange(n) * dt
    poses = {name: np.empty((n, 3)) for name in ('p', 'p_d')}
    poses.update({name: np.empty((n, 3, 3)) for name in ('R', 'R_d')})
    out['contact_cable'] = np.zeros(n, dtype=int)
    out['contact_force'] = np.empty((n, 3))
    monitor_outputs = []
    events = []
    pending = []
    nominal = ManagementCommand.nominal(0, robot.tension_max)   # restamped, one set of arrays
    guard = TensionGuard(robot.num_cables)      # as the bridge: non-finite readings held
    measurement = sim.reset()
    for k in range(n):
        t = k * dt
        applied = pending[k - MANAGEMENT_DELAY_TICKS] if k >= MANAGEMENT_DELAY_TICKS else nominal
        output = controller.step(t, measurement.q, measurement.q_dot, applied)
        monitor_output = None
        tau_m, _ = guard.clean(measurement.tension_measured)
        if monitor is not None:
            monitor_output = monitor.step(t, tau_m, output.tau_d, output.unit_d,
                                          guard.held if guard.held.any() else None)
            monitor_outputs.append(monitor_output)
            events.extend(monitor_output.events)
        if arbiter is not None:
            command, arbiter_events = _arbiter_command(arbiter, t, measurement, tau_m, output,
                                                       monitor_output)
            events.extend(arbiter_events)
        elif management is not None:
            command = management(t, measurement, output)
        else:
            command = nominal.with_stamp(measurement.stamp_ns)
        pending.append(command)
        if record is not None:
            record(k, measurement, output, command)
        out['tau_m'][k] = tau_m
        out['tau_d'][k] = output.tau_d
        out['tension_true'][k] = measurement.tension_true
        out['torque'][k] = output.torque
        out['delta_q'][k] = applied.delta_q
        out['feedback_factor'][k] = applied.feedback_factor
        out['tau_max'][k] = applied.tau_max
        out['q'][k] = measurement.q
        out['q_d'][k] = output.q_d
        poses['p'][k], poses['R'][k] = measurement.p, measurement.R
        poses['p_d'][k], poses['R_d'][k] = output.p_d, output.R_d
        out['contact_cable'][k] = measurement.contact_cable
        out['contact_force'][k] = measurement.contact_force
        out['hand_force'][k] = measurement.hand_force
        measurement = sim.step(output.torque)
    out['position_error'], out['rotation_error'] = _pose_errors(
        poses['p'], poses['R'], poses['p_d'], poses['R_d'])
    if monitor is not None:
        out['monitor'] = monitor_outputs
        out['events'] = events
    return out
