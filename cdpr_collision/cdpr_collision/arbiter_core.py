"""Collision management core (no rclpy): Strategy 1 / 2 state machine per managed cable.

Per managed cable three values move along ramps s(t) (`ramps.smoothstep_quintic`):
the tension ceiling tau_max,c [N], the joint-feedback factor on Gamma_c [0..1] and the
desired-angle shift delta_q_c [rad].
- Strategy 1 (paper V-A): from the identification tick the ceiling starts at the cable's
  desired tension at the collision time (v_col) and falls to the floor (tau_min, or the least
  feasible tension + margin, see below) over `management_time_s`; the factor goes to
  `strategy1_feedback_factor`. With the position loop kept on (factor 1, the default) the
  lowered desired tension pays out the cable's stretch through the IGEM at once; with the
  paper's factor 0 the drive is left to slip, which a push that follows the cable drags out.
- Strategy 2 (paper V-B, eq. 19): Strategy 1 plus a pay-out of cable through delta_q_c =
  -l_c / r_d; the factor goes to `strategy2_feedback_factor` (default 1: the position loop
  must stay active for the q_d shift to act on the motor). `strategy2_payout`:
  - `fixed` (the paper): l_c = alpha tau_m,c l_u,c / ES with tau_m,c and l_u,c taken when
    Strategy 2 starts, ramped on s(t) over `management_time_s`.
  - `tracking` (default): the pay-out relieves and then stops. l_c grows at the rate
    alpha (tau_f,c - tau_goal)+ l_u,c / (ES T), T = `strategy2_tracking_time_s` (faded in over
    T), on the filtered measured tension tau_f,c above the goal tau_goal = tau_d,c + min(
    `relief_excess_n`, v_col - tau_d,c) (tau_d,c: the cable's managed desired tension; the
    goal never above the tension at the collision time). The standing excess keeps a hand
    that is still there in the cable's dtau. The pay-out stops as soon as paying out no
    longer lowers the tension (the hand follows the cable): over each `payout_check_m` of
    cable the drum let out (encoder) the excess must fall by `payout_stop_ratio` of what a
    held cable would give (its stiffness in series with the platform, from the pose); it
    resumes once the excess grows again by `probe_drop_n`; it stops at
    `strategy2_max_payout_m`. When the excess of a relieved cable falls by `probe_drop_n`
    below its recent peak (the hand let go?), the pay-out is wound back in, at
    `probe_slack_rate_m_s` while the cable is loose (below 2 N, or more than `probe_guard_n`
    below its desired tension) and `probe_rate_m_s` once it is taut,
    and the wind-in stops as soon as the excess rises `probe_guard_n` above the goal's (the
    hand is still there: it is relieved again). At no pay-out the monitor tells from the
    cable's dtau whether the hand has gone.
- Recovery (paper VI): once the monitor reports the end, every value ramps back to nominal
  over `recovery_time_s`, then the cable is idle (`recovered`).
Beyond the paper: release feasibility (LP, the other cables kept `uncollided_margin_n` above
tau_min) limits the ceiling to the least feasible tension + margin and is re-checked along the
trajectory; in `auto`, escalation to Strategy 2 when Strategy 1 leaves the measured tension
more than `escalation_excess_n` above the cable's desired tension for `escalation_hold_s`
after its ramp, once the monitor has classified the collision; a severe (re)classification
switches to Strategy 2. A collision the monitor renames to the diagonal partner before it is
classified (a name it was not sure of) is the same management: it moves to the partner
(`management_transferred`) and the first cable recovers. Until then Strategy 1 on either cable
lowers the pair's internal force, which relieves both without paying out either.
Modes: auto (minor -> 1, severe -> 2) | off | strategy1 | strategy2.
"""

from dataclasses import dataclass
import math

from cdpr_collision.feasibility import held_stiffness, least_feasible_tension
from cdpr_collision.identification import pair_partner
from cdpr_collision.ramps import Ramp, smoothstep_quintic
from cdpr_control.dynamics import InverseDynamics
from cdpr_control.kinematics import cable_geometry
from cdpr_msgs_py.collision_state import Phase, Severity
from cdpr_msgs_py.events import make_event
from cdpr_msgs_py.managed_cables import ManagedCable
from cdpr_msgs_py.management import ManagementCommand
import numpy as np

MODES = ('auto', 'off', 'strategy1', 'strategy2')
PAYOUTS = ('tracking', 'fixed')
ACTIVE_PHASES = ('detected', 'managing')
# `idle` while cables are managed means the monitor lost its records (restart, reset): recover
END_PHASES = ('ended', 'recovering', 'idle')
PEAK_DECAY_N_S = 10.0   # [N/s] the recent peak of a relieved cable's excess forgets this fast
SLACK_N = 2.0           # [N] a cable below this is slack: its pay-out is wound in fast


@dataclass(frozen=True)
class ArbiterParams:
    """Arbiter parameters; durations [s], tensions [N], lengths [m]."""

    mode: str = 'auto'
    management_time_s: float = 0.3
    recovery_time_s: float = 2.0
    alpha: float = 1.5
    strategy1_feedback_factor: float = 1.0
    strategy2_feedback_factor: float = 1.0
    release_margin_n: float = 1.0
    uncollided_margin_n: float = 2.0
    feasibility_period_s: float = 0.1
    escalation_excess_n: float = 8.0
    escalation_hold_s: float = 0.1
    strategy2_payout: str = 'tracking'
    strategy2_tracking_time_s: float = 0.1
    strategy2_max_payout_m: float = 0.03
    relief_excess_n: float = 6.0
    payout_check_m: float = 1.5e-3
    payout_stop_ratio: float = 0.3
    probe_drop_n: float = 4.0
    probe_guard_n: float = 2.0
    probe_rate_m_s: float = 0.01
    probe_slack_rate_m_s: float = 0.05
    tension_filter_s: float = 0.02

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f'mode: expected one of {MODES}, got {self.mode!r}')
        if self.strategy2_payout not in PAYOUTS:
            raise ValueError(f'strategy2_payout: expected one of {PAYOUTS}, '
                             f'got {self.strategy2_payout!r}')
        for name in ('strategy2_tracking_time_s', 'tension_filter_s', 'payout_check_m',
                     'probe_rate_m_s', 'probe_slack_rate_m_s'):
            if not getattr(self, name) > 0.0:
                raise ValueError(f'{name}: expected > 0, got {getattr(self, name)}')
        for name in ('management_time_s', 'recovery_time_s', 'alpha', 'release_margin_n',
                     'uncollided_margin_n', 'feasibility_period_s', 'strategy2_max_payout_m',
                     'escalation_hold_s', 'relief_excess_n', 'payout_stop_ratio',
                     'probe_drop_n', 'probe_guard_n'):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f'{name}: expected >= 0, got {getattr(self, name)}')
        for name in ('strategy1_feedback_factor', 'strategy2_feedback_factor'):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f'{name}: expected in [0, 1], got {getattr(self, name)}')


@dataclass
class _Managed:
    """State of one managed cable (0-based)."""

    cable: int
    strategy: int
    phase: str              # managing | recovering
    t_start: float
    tau_m_start: float
    l_u_start: float
    ceiling: Ramp
    feedback: Ramp
    delta_q: Ramp
    floor: float            # [N] the ceiling is never commanded below this
    v_col: float = 0.0      # [N] desired tension of the cable at the collision time
    limited: bool = False
    t_checked: float = -np.inf
    stiffness: float = 0.0  # [N/m] the cable held in series with the platform, at the pose
    excess_since: float | None = None   # [s] since when S1 leaves the excess above threshold
    tracking: bool = False      # Strategy 2 pay-out tracks the measured tension
    t_tracking: float = 0.0     # [s] start of the tracking pay-out
    payout_m: float = 0.0       # [m] tracked pay-out so far
    tension_f: float = 0.0      # [N] filtered measured tension of the cable
    t_last: float | None = None     # [s] last tick seen
    check_length_m: float | None = None     # [m] l_u at the start of the effectiveness check
    check_excess_n: float = 0.0     # [N] filtered excess then
    stopped_excess_n: float | None = None   # [N] excess when the pay-out stopped (None: on)
    excess_peak: float = 0.0    # [N] recent peak of the excess (decays at PEAK_DECAY_N_S)
    probing: bool = False       # winding the pay-out back in to see whether the hand is gone
    severity: str = 'none'      # the monitor's verdict for the cable (none until classified)
    t_ended: float | None = None    # [s] the end heard (recovering)


def _unchecked_command(stamp_ns: int, delta_q, feedback_factor, tau_max) -> ManagementCommand:
    """Build a ManagementCommand without re-running its array validation (~10 us, the hot path).

    Only for read-only arrays that are valid by construction: the validated nominal arrays,
    or ramp values between validated nominal and targets (factor in [0, 1], ceiling >=
    tau_min > 0, finite delta_q). Tests build the same commands through the checked
    constructor.
    """
    command = object.__new__(ManagementCommand)
    object.__setattr__(command, 'stamp_ns', int(stamp_ns))
    object.__setattr__(command, 'delta_q', delta_q)
    object.__setattr__(command, 'feedback_factor', feedback_factor)
    object.__setattr__(command, 'tau_max', tau_max)
    return command


class Arbiter:
    """Turns the monitor verdict into one management command per tick."""

    def __init__(self, robot, params: ArbiterParams | None = None):
        self.robot = robot
        self.params = params or ArbiterParams()    # may be replaced at run time
        self.tau_min = np.asarray(robot.tension_min, dtype=float)
        self.tau_max = np.asarray(robot.tension_max, dtype=float)
        self._dynamics = InverseDynamics(robot)
        self._zero_twist = np.zeros(6)
        self._nominal = ManagementCommand.nominal(0, self.tau_max)
        self.enabled = True
        self.reset()

    def reset(self) -> None:
        """Back to nominal; forget every managed cable."""
        self._managed: dict[int, _Managed] = {}

    def resume(self, t: float, cable: int, phase, strategy: int, tau_max: float,
               feedback_factor: float, delta_q: float, tau_m: float, l_u: float,
               severity='none', t_ended: float | None = None) -> None:
        """Pick up the management of ``cable`` (1..8) that a previous arbiter left (restart).

        ``phase`` (label or Phase) and ``strategy`` (1 or 2) as the collision state reports
        them; ``tau_max`` [N], ``feedback_factor``, ``delta_q`` [rad] the command last sent for
        the cable; ``tau_m`` [N], ``l_u`` [m] its measured tension and unstretched length now.
        Managing: the values continue from the command towards the Strategy's targets over a
        fresh `management_time_s` (the ceiling only goes down from where it was); a tracking
        pay-out continues from ``delta_q`` (a fixed one is held). Ended / recovering: ramps
        from the command back to nominal over `recovery_time_s`. Idle: nothing to resume.
        ``severity`` and ``t_ended`` [s] (default ``t`` when ended) are kept for
        `managed_cables`.
        """
        label = Phase.parse(phase).label
        if label == 'idle' or not self.enabled or self.params.mode == 'off':
            return
        c = cable - 1
        managing = label in ACTIVE_PHASES
        strategy = 2 if strategy == 2 else 1
        duration = self.params.management_time_s if managing else self.params.recovery_time_s
        ceiling_target = self.tau_min[c] if managing else self.tau_max[c]
        feedback_target = 1.0 if not managing else (
            self.params.strategy2_feedback_factor if strategy == 2
            else self.params.strategy1_feedback_factor)
        managed = _Managed(
            cable=c, strategy=strategy, phase='managing' if managing else 'recovering',
            t_start=t, tau_m_start=float(tau_m), l_u_start=float(l_u),
            ceiling=Ramp(tau_max, ceiling_target, t, duration),
            feedback=Ramp(feedback_factor, feedback_target, t, duration),
            delta_q=Ramp(delta_q, delta_q if managing else 0.0, t, 0.0 if managing else duration),
            floor=self.tau_min[c], v_col=float(tau_max),
            severity=Severity.parse(severity).label,
            t_ended=None if managing else (t if t_ended is None else float(t_ended)))
        if managing and strategy == 2 and self.params.strategy2_payout == 'tracking':
            managed.tracking, managed.t_tracking = True, t
            managed.payout_m = -delta_q * self.robot.drum_radius[c]
            managed.tension_f, managed.t_last = float(tau_m), t
        self._managed[c] = managed

    def set_enabled(self, enabled: bool) -> None:
        """Enable or disable management; disabling drops back to the nominal command."""
        self.enabled = bool(enabled)
        if not self.enabled:
            self.reset()

    @property
    def managed(self) -> dict:
        """Return the managed cables 1..8 -> (phase, strategy)."""
        return {c + 1: (m.phase, m.strategy) for c, m in self._managed.items()}

    def managed_cables(self) -> tuple:
        """Return the managed cables as `ManagedCable` items (cable order).

        They are what a restarted monitor rebuilds its records from.
        """
        return tuple(ManagedCable(c + 1, m.strategy, m.phase, m.severity, m.t_start, m.t_ended)
                     for c, m in sorted(self._managed.items()))

    def step(self, t: float, verdict, tau_m: np.ndarray, l_u: np.ndarray,
             position_d: np.ndarray, rotation_d: np.ndarray, stamp_ns: int | None = None,
             tau_d: np.ndarray | None = None) -> tuple:
        """One tick -> (ManagementCommand, events).

        t [s]; verdict: anything with `phase`, `cable` (1..8, 0 = none) and `severity`, as
        labels or `Phase` / `Severity` members (a `MonitorState` or a decoded `Residuals`);
        tau_m (8,) [N]; l_u (8,) [m] unstretched lengths; desired pose p_d (3,) [m], R_d (3, 3);
        stamp_ns: the tick answered (default round(t * 1e9)); tau_d (8,) [N]: the desired
        tensions of the tick (v_col and the pay-out goal; None: tau_m stands in).
        """
        events: list = []
        stamp_ns = round(t * 1e9) if stamp_ns is None else stamp_ns
        if not self._managed and verdict.cable == 0 or not self.enabled \
                or self.params.mode == 'off':
            return _unchecked_command(stamp_ns, self._nominal.delta_q,
                                      self._nominal.feedback_factor, self._nominal.tau_max), events
        for name, values in (('tau_m', tau_m), ('l_u', l_u)):
            if np.shape(values) != (8,) or not math.isfinite(np.sum(values)):
                raise ValueError(f'{name}: expected 8 finite numbers, got {values!r}')
        if tau_d is None:
            tau_d = tau_m
        elif np.shape(tau_d) != (8,) or not math.isfinite(np.sum(tau_d)):
            raise ValueError(f'tau_d: expected 8 finite numbers, got {tau_d!r}')
        phase = Phase.parse(verdict.phase).label
        if phase in ACTIVE_PHASES and verdict.cable > 0:
            self._on_collision(t, verdict.cable - 1, Severity.parse(verdict.severity).label,
                               tau_m, tau_d, l_u, position_d, rotation_d, events)
        elif phase in END_PHASES:
            self._on_end(t, events)
        for managed in list(self._managed.values()):
            self._advance(t, managed, tau_m, tau_d, l_u, position_d, rotation_d, events)
        return self._command(t, stamp_ns), events

    def _on_collision(self, t, cable, severity, tau_m, tau_d, l_u, position_d, rotation_d,
                      events):
        managed = self._managed.get(cable)
        wants_s2 = (self.params.mode == 'strategy2'
                    or (self.params.mode == 'auto' and severity == 'severe'))
        if managed is None or managed.phase == 'recovering':
            source = self._renamed_from(cable, position_d, rotation_d)
            if source is not None:
                self._recover(t, source)
            self._start(t, cable, 2 if wants_s2 else 1, tau_m, tau_d, l_u, position_d,
                        rotation_d, events, None if source is None else source.cable)
        elif wants_s2 and managed.strategy == 1:
            self._to_strategy2(t, managed, events, reason='severe')
        if severity != 'none':
            self._managed[cable].severity = severity

    def _renamed_from(self, cable, position_d, rotation_d):
        """Return the managed cable whose collision the monitor renamed to `cable`, or None.

        Both 0-based.

        The monitor checks a name of low confidence against its diagonal partner before
        it classifies the collision (`MonitorParams.pair_check_s`), and no second detection
        starts that soon after an identification: a verdict naming the partner of a cable
        under Strategy 1 and not classified yet is that collision, renamed.
        """
        sources = [m for m in self._managed.values()
                   if m.phase == 'managing' and m.strategy == 1 and m.severity == 'none']
        if not sources:
            return None
        wrench = cable_geometry(self.robot, position_d, rotation_d).wrench
        return next((m for m in sources if pair_partner(wrench, m.cable) == cable), None)

    def _start(self, t, cable, strategy, tau_m, tau_d, l_u, position_d, rotation_d, events,
               from_cable=None):
        """Manage `cable`: the ceiling from v_col (or lower, where a recovery has it) down.

        `from_cable` (0-based): the collision was renamed from that cable, whose management
        moves here (`management_transferred`, not `management_started`).
        """
        params = self.params
        current = self._managed.get(cable)
        v_col = float(tau_d[cable])
        ceiling = min(current.ceiling.value(t), v_col) if current else v_col
        feedback = current.feedback.value(t) if current else 1.0
        delta_q = current.delta_q.value(t) if current else 0.0
        duration = params.management_time_s
        managed = _Managed(
            cable=cable, strategy=1, phase='managing', t_start=t,
            tau_m_start=float(tau_m[cable]), l_u_start=float(l_u[cable]),
            ceiling=Ramp(ceiling, self.tau_min[cable], t, duration),
            feedback=Ramp(feedback, params.strategy1_feedback_factor, t, duration),
            delta_q=Ramp(delta_q, delta_q, t, 0.0), floor=self.tau_min[cable], v_col=v_col)
        self._managed[cable] = managed
        self._check_feasibility(t, managed, position_d, rotation_d, events)
        target = round(max(self.tau_min[cable], managed.floor), 4)
        if from_cable is None:
            events.append(make_event('management_started', t, cable=cable + 1,
                                     strategy=strategy, tau_max_target=target))
        else:
            events.append(make_event('management_transferred', t, cable=cable + 1,
                                     from_cable=from_cable + 1, strategy=strategy,
                                     tau_max_target=target))
        if strategy == 2:
            self._to_strategy2(t, managed, events, reason=None)

    def _to_strategy2(self, t, managed, events, reason, **fields):
        """Add the eq. (19) pay-out and move the factor to strategy2_feedback_factor.

        `reason` None: Strategy 2 from the start (no event); else an `escalated` event.
        """
        c = managed.cable
        duration = self.params.management_time_s
        from_strategy, managed.strategy = managed.strategy, 2
        if self.params.strategy2_payout == 'tracking':
            managed.tracking, managed.t_tracking = True, t
            managed.payout_m = -managed.delta_q.value(t) * self.robot.drum_radius[c]
            managed.check_length_m, managed.stopped_excess_n = None, None
            target = -self.params.strategy2_max_payout_m / self.robot.drum_radius[c]
        else:
            pay_out = (self.params.alpha * managed.tau_m_start * managed.l_u_start
                       / self.robot.es[c])
            target = -pay_out / self.robot.drum_radius[c]
            managed.delta_q = Ramp(managed.delta_q.value(t), target, t, duration)
        managed.feedback = Ramp(managed.feedback.value(t), self.params.strategy2_feedback_factor,
                                t, duration)
        if reason:
            events.append(make_event('escalated', t, cable=c + 1, from_strategy=from_strategy,
                                     to_strategy=2, reason=reason,
                                     delta_q_target=round(target, 6), **fields))

    def _on_end(self, t, events):
        for managed in self._managed.values():
            if managed.phase == 'managing':
                self._recover(t, managed)

    def _recover(self, t, managed):
        """Ramp the cable's values back to nominal over recovery_time_s (then `recovered`)."""
        duration = self.params.recovery_time_s
        managed.phase = 'recovering'
        managed.t_ended = t
        managed.tracking = False
        managed.ceiling = Ramp(max(managed.ceiling.value(t), managed.floor),
                               self.tau_max[managed.cable], t, duration)
        managed.feedback = Ramp(managed.feedback.value(t), 1.0, t, duration)
        managed.delta_q = Ramp(managed.delta_q.value(t), 0.0, t, duration)
        managed.floor = self.tau_min[managed.cable]

    def _advance(self, t, managed, tau_m, tau_d, l_u, position_d, rotation_d, events):
        c = managed.cable
        if managed.phase == 'recovering':
            if managed.ceiling.done(t) and managed.feedback.done(t) and managed.delta_q.done(t):
                del self._managed[c]
                events.append(make_event('recovered', t, cable=c + 1))
            return
        params = self.params
        if managed.t_last is None:
            dt, managed.tension_f = 0.0, float(tau_m[c])
        else:
            dt = max(t - managed.t_last, 0.0)
            managed.tension_f += min(dt / params.tension_filter_s, 1.0) * (
                float(tau_m[c]) - managed.tension_f)
        managed.t_last = t
        excess = managed.tension_f - float(tau_d[c])     # above the managed desired tension
        if managed.tracking:
            # relieved: at most relief_excess_n above the desired tension, and not above the
            # tension the cable had at the collision time
            allowance = min(params.relief_excess_n, max(managed.v_col - float(tau_d[c]), 0.0))
            self._track_payout(t, dt, managed, excess, allowance, float(l_u[c]), events)
        if t - managed.t_checked >= params.feasibility_period_s:
            self._check_feasibility(t, managed, position_d, rotation_d, events)
        if (managed.strategy == 1 and params.mode == 'auto' and managed.ceiling.done(t)
                and managed.severity != 'none'):      # classified: the name is settled
            if excess <= params.escalation_excess_n:
                managed.excess_since = None
            elif managed.excess_since is None:
                managed.excess_since = t
            elif t - managed.excess_since >= params.escalation_hold_s - 1e-9:
                self._to_strategy2(t, managed, events, reason='no_tension_drop',
                                   tension_drop_n=round(managed.tau_m_start
                                                        - managed.tension_f, 4))

    def _track_payout(self, t, dt, managed, excess, allowance, l_u, events):
        """Grow the Strategy 2 pay-out [m] while the filtered excess stays above the allowance.

        The excess is the filtered `excess` [N] over the cable's desired tension, the allowance
        `allowance` [N]; stop when paying out no longer lowers it; wind it back in when the excess
        falls by probe_drop_n (the hand let go?).

        The effect of the pay-out is judged on the cable the drum really let out (the encoder
        length `l_u` [m]), over each payout_check_m of it once the ceiling ramp is over (while
        it runs the lowered desired tension pays out the stretch, which leaves the excess as
        it is). The wind-in stops as soon as the excess rises probe_guard_n above the
        allowance (the hand is still there: relieved again); at 0 the cable is back at
        its length and the monitor sees whether its tension is the desired one.
        """
        params, c = self.params, managed.cable
        managed.excess_peak = max(excess, managed.excess_peak - PEAK_DECAY_N_S * dt)
        if managed.probing:
            if excess > allowance + params.probe_guard_n:
                managed.probing, managed.stopped_excess_n = False, None
                managed.excess_peak, managed.check_length_m = excess, None
            else:
                loose = managed.tension_f < SLACK_N or excess < -params.probe_guard_n
                rate = params.probe_slack_rate_m_s if loose else params.probe_rate_m_s
                managed.payout_m = max(managed.payout_m - rate * dt, 0.0)
                managed.probing = managed.payout_m > 0.0
                managed.delta_q = Ramp.hold(-managed.payout_m / self.robot.drum_radius[c])
                return
        if managed.stopped_excess_n is not None:
            if excess >= managed.stopped_excess_n + params.probe_drop_n:
                managed.stopped_excess_n = None        # pushed deeper: relieve again
                managed.check_length_m = None
        fade = smoothstep_quintic((t - managed.t_tracking) / params.strategy2_tracking_time_s)
        over = excess - allowance
        rate = 0.0 if managed.stopped_excess_n is not None else fade * params.alpha * max(
            over, 0.0) * l_u / (self.robot.es[c] * params.strategy2_tracking_time_s)
        if rate > 0.0:
            managed.excess_peak = excess
        elif (managed.payout_m > 0.0
              and managed.excess_peak - excess > params.probe_drop_n):
            managed.probing, managed.check_length_m = True, None
            return
        managed.payout_m = min(managed.payout_m + rate * dt, params.strategy2_max_payout_m)
        managed.delta_q = Ramp.hold(-managed.payout_m / self.robot.drum_radius[c])
        if not managed.ceiling.done(t) or rate <= 0.0:
            managed.check_length_m = None
            return
        if managed.check_length_m is None:
            managed.check_length_m, managed.check_excess_n = l_u, excess
            return
        paid = l_u - managed.check_length_m
        if paid < params.payout_check_m:
            return
        dropped = managed.check_excess_n - excess
        if dropped < params.payout_stop_ratio * managed.stiffness * paid:
            managed.stopped_excess_n = excess
            events.append(make_event('payout_stopped', t, cable=c + 1,
                                     payout_m=round(managed.payout_m, 6),
                                     excess_n=round(excess, 4)))
        managed.check_length_m, managed.check_excess_n = l_u, excess

    def _check_feasibility(self, t, managed, position_d, rotation_d, events):
        """Run the feasibility LP at the desired pose.

        Other managed cables are bounded by their current ceilings, the others kept
        uncollided_margin_n above tau_min; and the cable's stiffness is held in series with the
        platform (the pay-out's expected effect).

        Quasi-static: w_ext is eq. (4) at the desired pose with v_d = v_dot_d = 0 (the arbiter
        does not see the desired twist); the LP is re-run every feasibility_period_s.
        """
        c = managed.cable
        managed.t_checked = t
        upper = self.tau_max.copy()
        lower = self.tau_min + self.params.uncollided_margin_n
        for other in self._managed.values():
            upper[other.cable] = max(other.ceiling.value(t), other.floor)
            lower[other.cable] = self.tau_min[other.cable]
        lower[c] = self.tau_min[c]
        geometry = cable_geometry(self.robot, position_d, rotation_d)
        wrench = geometry.wrench
        w_ext = self._dynamics.required_wrench(rotation_d, self._zero_twist, self._zero_twist)
        least = least_feasible_tension(wrench, w_ext, c, lower, upper)
        limited = least is None or least > self.tau_min[c] + 1e-6
        if least is None:
            floor = max(managed.ceiling.value(t), managed.floor)
        elif limited:
            floor = least + self.params.release_margin_n
        else:
            floor = self.tau_min[c]
        if limited and not managed.limited:
            events.append(make_event('release_limited', t, cable=c + 1,
                                     tau_floor=round(floor, 4), feasible=least is not None,
                                     least_feasible_n=None if least is None else round(least, 4)))
        managed.floor = floor
        managed.limited = limited
        managed.stiffness = held_stiffness(self.robot.es, geometry.lengths, wrench, c)

    def _command(self, t, stamp_ns) -> ManagementCommand:
        tau_max = self.tau_max.copy()
        feedback = np.ones(8)
        delta_q = np.zeros(8)
        for c, managed in self._managed.items():
            tau_max[c] = max(managed.ceiling.value(t), managed.floor)
            feedback[c] = managed.feedback.value(t)
            delta_q[c] = managed.delta_q.value(t)
        for array in (delta_q, feedback, tau_max):
            array.setflags(write=False)
        return _unchecked_command(stamp_ns, delta_q, feedback, tau_max)
