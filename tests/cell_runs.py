"""Run shipped scenarios through the real cell once per test session; read back what they wrote.

``cdpr sim``: separate processes over DDS, lockstep. What they wrote is read back as arrays.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import signal
import subprocess
import sys

from cdpr_bringup.bag_io import joint_arrays, open_bag, pose_arrays
from cdpr_msgs_py.events import read_events
from cdpr_msgs_py.names import (
    CABLES_DESIRED, CABLES_MEASURED, DESIRED_POSE, MANAGEMENT_COMMAND, PLATFORM_POSE
)
import numpy as np

CDPR = str(Path(sys.executable).parent / 'cdpr')
NS = '/cdpr/'
#: wall s a runner needs to stop its nodes (processes.ProcessGroup.stop: 10 + 3 + 3 s at most)
RUNNER_STOP_S = 20.0


@dataclass
class CellRun:
    """What one cell run left in its output directory."""

    out: Path
    events: list[dict]
    t: np.ndarray            # (N,) s, ticks of cables/measured
    tau_m: np.ndarray        # (N, 8) N
    tau_d: np.ndarray        # (N, 8) N, on the same ticks
    pose_error_mm: np.ndarray  # (N,) |p - p_d| in mm, on the same ticks
    tau_max: np.ndarray      # (N, 8) N, management ceiling on the same ticks
    delta_q: np.ndarray      # (N, 8) rad, management shift of q_d (< 0 pays out)
    log: str

    def of(self, kind: str) -> list[dict]:
        """Events of one kind, in time order."""
        return [e for e in self.events if e['event'] == kind]

    def window(self, t0: float, t1: float) -> np.ndarray:
        """Boolean mask of ticks with t0 <= t < t1."""
        return (self.t >= t0) & (self.t < t1)


def run_cell(scenario: str, out: Path, *extra: str, timeout: float = 600) -> CellRun:
    """Run ``cdpr sim --scenario scenario --out out``; raise with the log when it fails.

    Interrupted (Ctrl-C reaches the runner too: same process group) or past ``timeout`` [s],
    the runner is given the time to stop its nodes (they run in sessions of their own, so
    killing the runner would leave them behind).
    """
    with subprocess.Popen([CDPR, 'sim', '--scenario', scenario, '--out', str(out), *extra],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as runner:
        try:
            _, log = runner.communicate(timeout=timeout)
        except KeyboardInterrupt:
            _stop_runner(runner, signalled=True)
            raise
        except subprocess.TimeoutExpired:
            _, log = _stop_runner(runner, signalled=False)
            raise AssertionError(f'cdpr sim {scenario} still running after {timeout:.0f} s, '
                                 f'stopped:\n{log[-4000:]}') from None
    if runner.returncode != 0:
        raise AssertionError(f'cdpr sim {scenario} exited {runner.returncode}:\n'
                             f'{log[-4000:]}')
    return load_run(out, log)


def _stop_runner(runner: subprocess.Popen, signalled: bool) -> tuple[str, str]:
    """Let ``runner`` stop its nodes (SIGINT unless ``signalled``).

    Kill it only when it is still there after RUNNER_STOP_S twice. Returns its (stdout, stderr).
    """
    if not signalled:
        runner.send_signal(signal.SIGINT)
    for last in (False, True):
        try:
            return runner.communicate(timeout=RUNNER_STOP_S)
        except subprocess.TimeoutExpired:
            if last:
                runner.kill()
                return runner.communicate()
            runner.send_signal(signal.SIGINT)   # the interrupt was for this process alone


def _by_stamp(stamps: np.ndarray, values: np.ndarray, wanted: np.ndarray) -> np.ndarray:
    index = {int(s): i for i, s in enumerate(stamps)}
    rows = [index[int(s)] for s in wanted]
    return values[rows]


def load_run(out: Path, log: str = '') -> CellRun:
    """Read events.jsonl and the bag of a run directory."""
    reader = open_bag(out / 'bag')
    raw: dict[str, list[bytes]] = {}
    wanted = [NS + name for name in (CABLES_MEASURED, CABLES_DESIRED, DESIRED_POSE,
                                     PLATFORM_POSE, MANAGEMENT_COMMAND)]
    for topic, _type, _stamp, data in reader.raw_messages(wanted):
        raw.setdefault(topic, []).append(bytes(data))
    measured = joint_arrays(raw[NS + CABLES_MEASURED])
    desired = joint_arrays(raw[NS + CABLES_DESIRED])
    common = np.intersect1d(measured.stamps_ns, desired.stamps_ns)
    pose = pose_arrays(raw[NS + PLATFORM_POSE])
    pose_d = pose_arrays(raw[NS + DESIRED_POSE])
    common = np.intersect1d(np.intersect1d(common, pose.stamps_ns), pose_d.stamps_ns)
    mgmt = joint_arrays(raw[NS + MANAGEMENT_COMMAND])
    mgmt_ok = np.isin(common, mgmt.stamps_ns)
    common = common[mgmt_ok]
    error = (_by_stamp(pose.stamps_ns, pose.position, common)
             - _by_stamp(pose_d.stamps_ns, pose_d.position, common))
    return CellRun(
        out=out,
        events=read_events(out / 'events.jsonl') if (out / 'events.jsonl').exists() else [],
        t=common * 1e-9,
        tau_m=_by_stamp(measured.stamps_ns, measured.effort, common),
        tau_d=_by_stamp(desired.stamps_ns, desired.effort, common),
        pose_error_mm=np.linalg.norm(error, axis=1) * 1e3,
        tau_max=_by_stamp(mgmt.stamps_ns, mgmt.effort, common),
        delta_q=_by_stamp(mgmt.stamps_ns, mgmt.position, common),
        log=log)
