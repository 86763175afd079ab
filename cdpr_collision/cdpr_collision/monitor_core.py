"""Collision monitor core (no rclpy): detect, identify, classify and detect the end.

Identification (default `wrench`, `identification.identify_wrench`) runs on the mean dtau from
`identification_lead_s` before the detection tick to `identification_window_s` after it, minus
a collision-free baseline (median dtau of a window ending `baseline_gap_s` before detection),
both from a per-tick history of dtau. Why the lead: a hand's push builds up over tens to
hundreds of ms before its residual crosses T_h, and it is mostly crossed where the tensions
overshoot as the platform reacts to the end of that rise; the ticks of the build-up carry the
same tension pattern, free of that transient, and tell a cable from its diagonal partner
(1-5, 2-6, 3-7, 4-8) better. On the seeded 200-contact physics suite the lead of 0.1 s took
the wrench rule from 0.96 to 0.99 (seed 0; 0.95 to 0.985 on seed 1, 0.935 to 0.96 on seed 2).

One `step` per 1 kHz tick. Each collision has its own record, so a sequence (cable 8, then 4,
then 7) and overlapping collisions on two cables are followed separately. A record lives
through the phases `detected` (until classified), `managing` (classified, contact ongoing),
`ended` (the tick the end is detected) and `recovering` (for `recovery_time_s`, while the
arbiter ramps back; its cable stays excluded from new detections), then it is retired.
The reported state follows the record that changed last (`focus`), which is what the arbiter
acts on through the verdict.

Second collisions (beyond the paper): a contact on one cable moves the residuals of the others
too, often above T_h (paper Fig. 5). Each record therefore learns its pattern: the running
maximum of max(delta_tau, 0) over the first `secondary_holdoff_s` after its identification (no
new detection in that time). While collisions are active the rule runs on delta_tau minus the
largest active pattern, each scaled by max(1, delta_tau_c / pattern_c) of its own cable c (a
deepening push scales its pattern). A second collision is detected once a cable's residual
exceeds that by T_h. No second detection starts, while a collision is on record (active or
recovering), when an unmanaged cable hangs slack (`slack_guard_n`): the platform has then left
the pose the patterns belong to.

Sensor faults (beyond the paper, `sensor_health.SensorHealth`, run first in every step): a
cable whose dynamometer is flagged faulty carries no information, so its delta_tau is set to 0
(no detection on it, no share in g(x) or f_eq, hence none in classification and end detection)
and its row is left out of the wrench fit; it reports `sensor_fault` / `sensor_recovered`,
never a collision.
"""

from dataclasses import dataclass, field
import math

from cdpr_collision.classification import equivalent_force
from cdpr_collision.detection import Detector
from cdpr_collision.identification import (
    g_values, g_values_and_sum, identify, identify_wrench, pair_partner, pose_from_unit_vectors,
    RANKINGS, WRENCH_CONFIDENCE_RATIOS, wrench_residuals
)
from cdpr_collision.sensor_health import SensorHealth, SensorHealthParams
from cdpr_msgs_py.events import make_event
import numpy as np

NUM_CABLES = 8
TIME_EPS_S = 1e-9    # ticks are float seconds: windows end at the tick within this
NOMINAL_TICK_S = 1e-3   # sizes the residual history (faster ticks shorten the baseline)
END_FILTER_S = 0.02     # [s] low-pass time constant of the collided cable's dtau for its end
SLACK_GUARD_HOLD_S = 0.2    # [s] no second detection this long after a cable was seen slack
PAIR_CHECK_WINDOW_S = 0.1   # [s] the pair check fits the mean dtau of this last span
IDENTIFICATION_METHODS = ('wrench', 'composite')
# The paper's rule as printed: composite criterion on the detection tick, no baseline.
PAPER_IDENTIFICATION = {'identification_method': 'composite', 'identification_window_s': 0.0,
                        'identification_lead_s': 0.0, 'baseline_window_s': 0.0}


@dataclass(frozen=True)
class MonitorParams:
    """Monitor parameters; thresholds [N], durations [s]."""

    detection_threshold_n: float = 5.0
    detection_samples: int = 1
    identification_window_s: float = 0.04
    identification_lead_s: float = 0.1
    severe_threshold_n: float = 10.0
    classification_window_s: float = 0.2
    end_threshold_n: float = 5.0
    end_hold_s: float = 0.5
    end_cable_threshold_n: float = 3.0
    recovery_time_s: float = 2.0
    secondary_holdoff_s: float = 0.3
    g_ranking: str = 'signed'
    severe_hold_s: float = 0.05
    identification_method: str = 'wrench'
    baseline_window_s: float = 0.2
    baseline_gap_s: float = 0.2
    secondary_fit_ratio: float = 1.5
    desired_fall_share: float = 0.5
    slack_guard_n: float = 2.0
    pair_check_s: float = 0.3

    def __post_init__(self):
        for name in ('identification_window_s', 'identification_lead_s',
                     'classification_window_s', 'end_hold_s', 'end_cable_threshold_n',
                     'recovery_time_s', 'secondary_holdoff_s', 'severe_hold_s',
                     'baseline_window_s', 'baseline_gap_s', 'secondary_fit_ratio',
                     'desired_fall_share', 'slack_guard_n', 'pair_check_s'):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f'{name}: expected >= 0, got {getattr(self, name)}')
        if self.identification_method not in IDENTIFICATION_METHODS:
            raise ValueError(f'identification_method: expected one of '
                             f'{IDENTIFICATION_METHODS}, got {self.identification_method!r}')
        if self.g_ranking not in RANKINGS:
            raise ValueError(f'g_ranking: expected one of {RANKINGS}, got {self.g_ranking!r}')
        if not self.severe_threshold_n > 0.0:
            raise ValueError(f'severe_threshold_n: expected > 0, got {self.severe_threshold_n}')

    @property
    def history_span_s(self) -> float:
        """Return how far back [s] the residual history reaches from a detection at t.

        It covers the baseline window [t - gap - window, t - gap] and the identification lead
        [t - lead, t].
        """
        return max(self.baseline_gap_s + self.baseline_window_s, self.identification_lead_s)


@dataclass(frozen=True)
class MonitorState:
    """Collision state of the focus record; cables 1..8 (0 = none), times [s] (None = unset)."""

    phase: str = 'idle'                 # idle | detected | managing | ended | recovering
    cable: int = 0
    cable_max_dtau: int = 0
    severity: str = 'none'              # none (not classified yet) | minor | severe
    confidence: str = ''
    t_detected: float | None = None
    t_ended: float | None = None


IDLE = MonitorState()


@dataclass
class MonitorOutput:
    """One tick: residuals dtau (8,), g (8,), f_eq (3,) [N], state, events (dicts)."""

    dtau: np.ndarray
    g: np.ndarray
    f_eq: np.ndarray
    state: MonitorState
    events: list = field(default_factory=list)


@dataclass
class _Collision:
    """Bookkeeping of one collision; cable 0-based (-1 until identified)."""

    t_detected: float
    cable_max_dtau: int
    cable: int = -1
    confidence: str = ''
    phase: str = 'detected'
    severity: str = 'none'
    t_identified: float = 0.0
    t_ended: float | None = None
    f_eq_peak: float = 0.0
    t_changed: float = 0.0
    t_above: float | None = None    # [s] since when abs(f_eq) is above the severe threshold
    severe_seen: bool = False       # abs(f_eq) held above it for severe_hold_s in the window
    pattern: np.ndarray = field(default_factory=lambda: np.zeros(NUM_CABLES))
    baseline: np.ndarray = field(default_factory=lambda: np.zeros(NUM_CABLES))
    dtau_max: float = 0.0           # [N] dtau of cable_max_dtau at detection
    quiet_since: float | None = None    # [s] since when the end conditions hold
    dtau_f: float | None = None     # [N] low-passed dtau of the cable (end detection)
    total_f: np.ndarray | None = None   # [N] low-passed U_d dtau (end detection)

    def state(self) -> MonitorState:
        return MonitorState(self.phase, self.cable + 1, self.cable_max_dtau + 1, self.severity,
                            self.confidence, self.t_detected, self.t_ended)


class CollisionMonitor:
    """Eq. (8)-(17) and the end rule over a stream of ticks.

    `robot` is kept for the API shared with the arbiter; the monitor only needs the desired
    unit vectors, given per tick.
    """

    def __init__(self, robot=None, params: MonitorParams | None = None,
                 sensor_params: SensorHealthParams | None = None):
        self.robot = robot
        self.sensor_health = SensorHealth(sensor_params)
        self.set_params(params or MonitorParams())
        self.reset()

    def set_params(self, params: MonitorParams) -> None:
        """Apply new parameters (at run time too); collisions are kept, the end wait restarts."""
        self.params = params
        self._detector = Detector(params.detection_threshold_n, params.detection_samples)
        ticks = math.ceil((params.history_span_s + params.identification_window_s)
                          / NOMINAL_TICK_S) + 1
        self._history_dtau = np.zeros((ticks, NUM_CABLES))
        self._history_tau_d = np.zeros((ticks, NUM_CABLES))
        self._history_t = np.full(ticks, -np.inf)
        self._history_next = 0

    def reset(self) -> None:
        """Forget every collision and the residual history."""
        self._history_t.fill(-np.inf)
        self._records: list[_Collision] = []
        self._pending: _Collision | None = None
        self._detector.reset()
        self._state = IDLE
        self._holdoff_until = -np.inf
        self._slack_until = -np.inf
        self.sensor_health.reset()
        self._faulty = None

    # --- restart pickup (kept apart from detection: only records are rebuilt) ---
    def restore(self, t: float, managed) -> None:
        """Rebuild the records of the cables a live arbiter manages (a restarted monitor).

        t [s]: the first tick the monitor processes. ``managed``: items with `cable` (1..8),
        `phase` (managing | recovering), `severity` (none | minor | severe, label or
        Severity), `t_started` and `t_ended` [s] (`cdpr_msgs_py.managed_cables`). Those cables
        are excluded from detection as before the restart; a managing one keeps its end
        detection (restarted at t) and learns its residual pattern over `secondary_holdoff_s`
        from t; a recovering one retires `recovery_time_s` after its end. No event.
        """
        self.reset()
        for item in managed:
            severity = getattr(item.severity, 'label', item.severity)
            phase = getattr(item.phase, 'label', item.phase)
            if phase == 'managing' and severity == 'none':
                phase = 'detected'      # not classified yet: classified after the window
            record = _Collision(t_detected=item.t_started, cable_max_dtau=item.cable - 1,
                                cable=item.cable - 1, phase=phase, severity=severity,
                                t_identified=t, t_ended=item.t_ended, t_changed=t)
            self._records.append(record)
        if self._records:
            self._holdoff_until = t + self.params.secondary_holdoff_s
            self._state = max(self._records, key=lambda r: r.t_changed).state()

    @property
    def state(self) -> MonitorState:
        """Return the current collision state."""
        return self._state

    @property
    def detection_pending(self) -> bool:
        """Return whether a detection is waiting for its identification.

        While collisions are on record it reports `collision_detected` only once identified.
        """
        return self._pending is not None

    def _mask(self, phases: tuple) -> np.ndarray:
        mask = np.zeros(NUM_CABLES, dtype=bool)
        for record in self._records:
            if record.phase in phases:
                mask[record.cable] = True
        return mask

    def step(self, t: float, tau_m: np.ndarray, tau_d: np.ndarray,
             unit_d: np.ndarray, held: np.ndarray | None = None) -> MonitorOutput:
        """Step one tick.

        t [s], tau_m, tau_d (8,) [N], unit_d (3, 8) desired unit vectors (world), held (8,) bool:
        readings the source marks as held in place of a non-finite one.
        """
        if np.shape(tau_m) != (NUM_CABLES,) or np.shape(tau_d) != (NUM_CABLES,):
            raise ValueError(f'tau_m/tau_d: expected 8 numbers each, got shapes '
                             f'{np.shape(tau_m)} and {np.shape(tau_d)}')
        if np.shape(unit_d) != (3, NUM_CABLES):
            raise ValueError(f'unit_d: expected shape (3, 8), got {np.shape(unit_d)}')
        # --- sensor health: a faulty cable's residual carries no information -------------
        managed = self._mask(('detected', 'managing', 'ended', 'recovering')) \
            if self._records else None
        self._faulty, sensor_events = self.sensor_health.update(t, tau_m, tau_d, held, managed)
        dtau = np.subtract(tau_m, tau_d)
        if self._faulty is not None:
            dtau[self._faulty] = 0.0
        # ----------------------------------------------------------------------------------
        g, total = g_values_and_sum(unit_d, dtau)
        if not math.isfinite(g.sum()):     # NaN / inf in tau_d or unit_d reach g
            field = 'unit_d' if math.isfinite(dtau.sum()) else 'tau_m/tau_d'
            raise ValueError(f'{field}: expected finite numbers')
        slot = self._history_next
        self._history_dtau[slot] = dtau
        self._history_tau_d[slot] = tau_d
        self._history_t[slot] = t
        self._history_next = (slot + 1) % len(self._history_t)
        if (not self._records and self._pending is None
                and dtau.max() <= self.params.detection_threshold_n):
            self._detector.reset()      # fast path: nothing on record, nothing above T_h
            self._state = IDLE
            return MonitorOutput(dtau, g, total, IDLE, list(sensor_events))   # f_eq = U_d dtau
        events: list = list(sensor_events)
        self._retire(t)
        self._detect_and_identify(t, tau_m, dtau, unit_d, events)
        f_eq = equivalent_force(unit_d, dtau, self._mask(('detected', 'managing')))
        f_eq_norm = math.sqrt(f_eq @ f_eq)
        self._classify(t, f_eq_norm, unit_d, events)
        self._detect_end(t, dtau, total, events)
        if self._records:
            self._state = max(self._records, key=lambda r: r.t_changed).state()
        elif self._pending is not None:
            self._state = MonitorState('detected', 0, self._pending.cable_max_dtau + 1,
                                       'none', '', self._pending.t_detected)
        else:
            self._state = IDLE
        return MonitorOutput(dtau, g, f_eq, self._state, events)

    def _retire(self, t: float) -> None:
        for record in self._records:
            if record.phase == 'ended':
                record.phase = 'recovering'
        self._records = [r for r in self._records if r.phase != 'recovering'
                         or t < r.t_ended + self.params.recovery_time_s - TIME_EPS_S]

    def _baseline(self, t_detected: float, history=None) -> np.ndarray:
        """Return the median (8,) [N] of `history` (default dtau) over the baseline window.

        The window ends baseline_gap_s before t [s].
        """
        params = self.params
        if params.baseline_window_s <= 0.0:
            return np.zeros(NUM_CABLES)
        end = t_detected - params.baseline_gap_s
        inside = ((self._history_t > end - params.baseline_window_s - TIME_EPS_S)
                  & (self._history_t <= end + TIME_EPS_S))
        if not inside.any():
            return np.zeros(NUM_CABLES)
        history = self._history_dtau if history is None else history
        return np.median(history[inside], axis=0)

    def _identification_mean(self, pending, history=None, baseline=None) -> np.ndarray:
        """Return the mean (8,) [N] of `history` (default dtau) since the identification lead.

        The mean runs from identification_lead_s before the detection to now, minus `baseline`
        (default the pending record's; the history holds every tick of that span).
        """
        start = pending.t_detected - self.params.identification_lead_s - TIME_EPS_S
        inside = self._history_t > start
        history = self._history_dtau if history is None else history
        baseline = pending.baseline if baseline is None else baseline
        return history[inside].mean(axis=0) - baseline

    def _healthy_rows(self) -> np.ndarray | None:
        """Cables (8,) bool whose reading the wrench fit may use (None: all)."""
        return None if self._faulty is None else ~self._faulty

    def _identify(self, dtau, unit_d, excluded):
        if self.params.identification_method == 'wrench':
            if self.robot is None:
                raise ValueError("identification_method: 'wrench' needs the robot model")
            _, rotation, geometry = pose_from_unit_vectors(self.robot, unit_d)
            return identify_wrench(dtau, geometry.wrench, rotation @ self.robot.anchors.T,
                                   excluded, self._healthy_rows())
        return identify(dtau, g_values(unit_d, dtau), excluded, self.params.g_ranking)

    def _detect_and_identify(self, t, tau_m, dtau, unit_d, events) -> None:
        excluded = self._mask(('detected', 'managing', 'ended', 'recovering'))
        active = [r for r in self._records if r.phase in ('detected', 'managing')]
        # Every record on file is a cable under management (recovery included); its own
        # tension change moves the other cables' dtau about as a hand on it would.
        managed = list(self._records)
        if active and t < self._holdoff_until - TIME_EPS_S:
            np.maximum(active[-1].pattern, dtau, out=active[-1].pattern)
            return
        if managed and self._slack_elsewhere(t, tau_m, dtau, excluded):
            self._detector.reset()
            return
        if self._pending is None:
            residual = dtau
            for record in active:
                scale = max(1.0, dtau[record.cable] / max(record.pattern[record.cable], 1e-9))
                residual = np.minimum(residual, dtau - scale * record.pattern)
            cable = self._detector.update(residual, excluded)
            if cable is None:
                return
            self._pending = _Collision(t_detected=t, cable_max_dtau=cable, t_changed=t,
                                       baseline=self._baseline(t), dtau_max=float(dtau[cable]))
            if not managed:
                events.append(self._detected_event(self._pending))
        pending = self._pending
        if t - pending.t_detected < self.params.identification_window_s - TIME_EPS_S:
            return
        mean_dtau = self._identification_mean(pending)
        mean_g = g_values(unit_d, mean_dtau)
        if managed:
            if (self._management_lag(pending, mean_dtau, dtau)
                    or self._released(mean_dtau, managed)
                    or self._explained_by_active(mean_dtau, unit_d, managed, dtau)):
                self._pending = None
                self._holdoff_until = t + self.params.secondary_holdoff_s
                return
            events.append(self._detected_event(pending))
        result = self._identify(mean_dtau, unit_d, excluded)
        pending.cable = result.cable
        pending.cable_max_dtau = result.cable_max_dtau
        pending.confidence = result.confidence
        pending.t_identified = pending.t_changed = t
        self._records.append(pending)
        self._pending = None
        self._holdoff_until = t + self.params.secondary_holdoff_s
        np.maximum(pending.pattern, dtau, out=pending.pattern)
        events.append(make_event('cable_identified', t, cable=result.cable + 1,
                                 cable_max_dtau=result.cable_max_dtau + 1,
                                 confidence=result.confidence, g=np.round(mean_g, 4).tolist(),
                                 dtau=np.round(mean_dtau, 4).tolist()))

    def _slack_elsewhere(self, t, tau_m, dtau, excluded) -> bool:
        """Return whether an unmanaged cable has gone slack while a collision is on record.

        Slack within the last SLACK_GUARD_HOLD_S, on a cable under no management; the collision
        active or recovering.

        A strong push that a managed cable's hand keeps up pulls the platform off its pose
        until cables of the other internal-force mode go slack (a hand pushing one cable of
        1-5 with 20 N slackens 3 and 7 on CRAFT); the platform then rocks on the cables left
        and their residuals follow no contact pattern, which the detector would take for a
        second push. While a healthy, unmanaged cable reads below `slack_guard_n` [N] with
        a desired tension above it (dtau below -slack_guard_n), no new detection starts.
        The price: a second push that begins while a cable hangs slack stands in every
        baseline after it, so it is detected only once the records have retired. The batch
        driver steps every tick that reads slack (`slack_ticks`), so it stays exact.
        """
        guard = self.params.slack_guard_n
        if guard <= 0.0:
            return False
        # a faulty sensor's dtau is 0 here: it never reads slack
        slack = (tau_m < guard) & (dtau < -guard) & ~excluded
        if slack.any():
            self._slack_until = t + SLACK_GUARD_HOLD_S
        return t < self._slack_until - TIME_EPS_S

    @staticmethod
    def _detected_event(pending) -> dict:
        return make_event('collision_detected', pending.t_detected,
                          cable_max_dtau=pending.cable_max_dtau + 1,
                          dtau_max=round(pending.dtau_max, 4))

    def _management_lag(self, pending, mean_dtau, dtau) -> bool:
        """Return whether the detected cable's residual is the lag of its tension, not a contact.

        The lag of its measured tension behind the desired one (checked only while cables are
        managed).

        Under management the tension distribution moves load between cables as ceilings
        ramp down and back up; a cable whose tau_d falls faster than its tension follows shows
        a positive dtau without any contact, while a hand's push raises the measured tension.
        True when the residual of `cable_max_dtau` already stood above T_h in the baseline
        window and the current dtau (8,) [N] is less than T_h above it (the detector met it
        again after a hold-off), or when its tau_d fell, from the baseline window to the
        identification mean, by at least `desired_fall_share` of its mean dtau rise.
        """
        share = self.params.desired_fall_share
        if share <= 0.0:
            return False
        cable = pending.cable_max_dtau
        threshold = self.params.detection_threshold_n
        if (pending.baseline[cable] > threshold
                and dtau[cable] - pending.baseline[cable] < threshold):
            return True
        fall = -self._identification_mean(
            pending, self._history_tau_d, self._baseline(pending.t_detected,
                                                         self._history_tau_d))[cable]
        return mean_dtau[cable] > 0.0 and fall >= share * mean_dtau[cable]

    def _released(self, mean_dtau, managed) -> bool:
        """Return whether the change since the baseline is a managed contact letting go.

        Checked only while cables are managed.

        While a hand holds a managed cable aside, the tension distribution's desired internal
        forces and the ones the hand imposes disagree, and the other cables' residuals carry
        that; when the hand lets go they all move at once and one of them may cross T_h. A
        hand letting go makes its own cable's residual fall; a second push elsewhere does
        not (or not by as much): True when a managed cable's mean dtau (8,) [N] over the
        identification span is more than T_h below the pending detection's baseline. The
        price: a second push whose own pattern lowers a managed cable that much (on CRAFT a
        push on 2 or 6 lowers 4 and 8) is not detected while the first is managed.
        """
        threshold = self.params.detection_threshold_n
        return any(mean_dtau[record.cable] < -threshold for record in managed)

    def _explained_by_active(self, mean_dtau, unit_d, active, dtau) -> bool:
        """Return whether the change since the baseline is a managed cable evolving.

        Wrench rule only. Its collision, or its own tension while it is relieved or recovers.

        True when a managed cable's fit (either sign: under a Strategy 2 pay-out it eases)
        leaves less than `secondary_fit_ratio` times the residual of the best new candidate;
        then its pattern is raised to the current dtau and no record is made (a second
        collision's `collision_detected` waits for this check). A push on an active cable's
        diagonal partner fits both about equally, so it is taken for the first one evolving.
        """
        ratio = self.params.secondary_fit_ratio
        if self.params.identification_method != 'wrench' or ratio <= 0.0:
            return False
        _, rotation, geometry = pose_from_unit_vectors(self.robot, unit_d)
        arms = rotation @ self.robot.anchors.T
        rows = self._healthy_rows()
        eased = wrench_residuals(geometry.wrench, arms, mean_dtau, positive=False, rows=rows)
        new = wrench_residuals(geometry.wrench, arms, mean_dtau, rows=rows)
        candidates = (~self._mask(('detected', 'managing', 'ended', 'recovering'))
                      & (mean_dtau > 0.0))
        record = min(active, key=lambda r: eased[r.cable])
        if eased[record.cable] >= ratio * new[candidates].min(initial=np.inf):
            return False
        np.maximum(record.pattern, dtau, out=record.pattern)
        return True

    def _held_above(self, record, t, f_eq_norm) -> bool:
        """Return True once abs(f_eq) [N] has stayed above the severe threshold for a while.

        For severe_hold_s.
        """
        if f_eq_norm <= self.params.severe_threshold_n:
            record.t_above = None
            return False
        if record.t_above is None:
            record.t_above = t
        return t - record.t_above >= self.params.severe_hold_s - TIME_EPS_S

    def _classify(self, t, f_eq_norm, unit_d, events) -> None:
        for record in self._records:
            if record.phase == 'detected':
                record.f_eq_peak = max(record.f_eq_peak, f_eq_norm)
                record.severe_seen |= self._held_above(record, t, f_eq_norm)
                since = t - record.t_identified + TIME_EPS_S
                if not (record.severe_seen or since >= self.params.classification_window_s):
                    continue
                if self._pair_unsure(record):
                    if since < self.params.pair_check_s:
                        continue
                    self._check_pair(t, record, unit_d, events)
                record.severity = 'severe' if record.severe_seen else 'minor'
                record.phase = 'managing'
                record.t_changed = t
                record.t_above = None
                events.append(make_event('classified', t, cable=record.cable + 1,
                                         severity=record.severity,
                                         f_eq=round(record.f_eq_peak, 4)))
            elif (record.phase == 'managing' and record.severity == 'minor'
                  and self._held_above(record, t, f_eq_norm)):
                record.severity = 'severe'
                record.t_changed = t
                events.append(make_event('classified', t, cable=record.cable + 1,
                                         severity='severe', f_eq=round(f_eq_norm, 4),
                                         reclassified=True))

    def _pair_unsure(self, record) -> bool:
        """Return whether the record's name is to be checked against its diagonal partner.

        The check comes before it is classified (wrench identification, confidence low; a restored
        record has none).

        Medium is not checked: on the whole-chain suite its names were right more often than
        the check, and the check delays its classification (and a severe one's Strategy 2).
        """
        return (self.params.pair_check_s > 0.0 and record.confidence == 'low'
                and self.params.identification_method == 'wrench' and self.robot is not None)

    def _check_pair(self, t, record, unit_d, events) -> None:
        """Name the record's cable or its diagonal partner, on the evidence of now.

        A slow push identified on a small residual (a rise spread over seconds leaves little
        above the baseline) may name the partner of the pushed cable: the two share the
        internal-force mode, and only the moment rows of the wrench fit tell them apart. The
        record's management lowers that mode at once (both cables of the pair), while the
        hand keeps pushing its own cable: `pair_check_s` after the identification the mean
        dtau of the last PAIR_CHECK_WINDOW_S, minus the pre-contact baseline, is fit for
        both. The partner is named (`cable_renamed`) when it fits better by the medium
        confidence ratio and its dtau is positive; it is the same collision, still to be
        classified, so the arbiter moves the management to it.
        """
        c = record.cable
        _, rotation, geometry = pose_from_unit_vectors(self.robot, unit_d)
        partner = pair_partner(geometry.wrench, c)
        excluded = self._mask(('detected', 'managing', 'ended', 'recovering'))
        if excluded[partner] or (self._faulty is not None and self._faulty[partner]):
            return
        inside = self._history_t > t - PAIR_CHECK_WINDOW_S
        mean = self._history_dtau[inside].mean(axis=0) - record.baseline
        residuals = wrench_residuals(geometry.wrench, rotation @ self.robot.anchors.T, mean,
                                     rows=self._healthy_rows())
        if not (mean[partner] > 0.0
                and residuals[partner] * WRENCH_CONFIDENCE_RATIOS[1] < residuals[c]):
            return
        record.cable = partner
        record.dtau_f = record.quiet_since = None
        events.append(make_event('cable_renamed', t, cable=partner + 1, renamed_from=c + 1,
                                 dtau=np.round(mean, 4).tolist()))

    def _detect_end(self, t, dtau, total, events) -> None:
        """Detect the end of each active collision.

        The end: for end_hold_s, abs(U_d dtau) (eq. (17) over every cable: the platform sees
        straight cables, whatever the collided one carries) below end_threshold_n and the collided
        cable's dtau within end_cable_threshold_n of 0 (no hand adds to it, no pay-out is left that
        loosens it), both low-passed over END_FILTER_S (the sensor noise of eight cables alone
        lifts abs(U_d dtau) above 5 N on single ticks). A faulty sensor's cable is judged on U_d
        dtau alone.
        """
        params = self.params
        gain = min(NOMINAL_TICK_S / END_FILTER_S, 1.0)
        for record in self._records:
            if record.phase not in ('detected', 'managing'):
                continue
            c = record.cable
            if record.dtau_f is None:
                record.dtau_f, record.total_f = float(dtau[c]), np.array(total, dtype=float)
            record.dtau_f += gain * (float(dtau[c]) - record.dtau_f)
            record.total_f += gain * (total - record.total_f)
            healthy = self._faulty is None or not self._faulty[c]
            quiet = (math.sqrt(record.total_f @ record.total_f) < params.end_threshold_n
                     and (not healthy or abs(record.dtau_f) < params.end_cable_threshold_n))
            if not quiet or t < record.t_identified + TIME_EPS_S:
                record.quiet_since = None
                continue
            if record.quiet_since is None:
                record.quiet_since = t
            if t - record.quiet_since < params.end_hold_s - TIME_EPS_S:
                continue
            if record.phase == 'detected':
                record.severity = 'severe' if record.severe_seen else 'minor'
            record.phase = 'ended'
            record.t_ended = record.t_changed = t
            events.append(make_event('collision_ended', t, cable=c + 1))
