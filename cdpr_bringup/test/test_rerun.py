"""Rerun: bag conversion, the live view core and the bridge node write .rrd files that verify."""

import argparse
from pathlib import Path
import subprocess
import sys
import time

from cdpr_bringup import bench_analysis, rerun_bridge_node, rerun_view
from cdpr_control.kinematics import cable_geometry
from cdpr_control.robot import load_robot
import numpy as np
import pytest
import rerun as rr

RERUN = Path(sys.executable).parent / 'rerun'


def verify(rrd: Path) -> None:
    assert rrd.stat().st_size > 1000
    result = subprocess.run([str(RERUN), 'rrd', 'verify', str(rrd)], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0, result.stderr + result.stdout


@pytest.fixture(scope='module')
def robot():
    return load_robot(rerun_view.analyze.default_robot_file())


def view_args(bag, save):
    return argparse.Namespace(bag=str(bag) if bag else None, save=str(save),
                              robot=str(rerun_view.analyze.default_robot_file()), namespace='cdpr',
                              duration=None)


def test_bag_converts_headless_and_verifies(tmp_path):
    bag = tmp_path / 'bag'
    bench_analysis.synthesize_bag(bag, 4.0, bench_analysis.Push(cable=8, start_s=1.0),
                                  noise_n=0.02, extras=True)
    rrd = tmp_path / 'run.rrd'
    assert rerun_view.run(view_args(bag, rrd)) == 0
    verify(rrd)


def test_view_refuses_bad_save_name_and_empty_bag(tmp_path, empty_bag, capsys):
    assert rerun_view.run(view_args(tmp_path, tmp_path / 'x.txt')) == 2
    assert rerun_view.run(view_args(empty_bag, tmp_path / 'x.rrd')) == 1
    assert 'empty' in capsys.readouterr().err


def test_blueprint_has_3d_and_time_series_views():
    root = rerun_view.blueprint().root_container
    scene, *columns = root.contents
    assert type(scene).__name__ == 'Spatial3DView' and scene.origin == '/world'
    origins = {view.origin for column in columns for view in column.contents}
    assert {'/plots/dtau', '/plots/g', '/plots/f_eq', '/plots/tension',
            '/plots/management/tau_max', '/plots/management/factor',
            '/plots/management/delta_q'} <= origins


def test_live_view_core_logs_a_collision(tmp_path, robot):
    rrd = tmp_path / 'live.rrd'
    recording = rr.RecordingStream(rerun_view.APPLICATION_ID)
    recording.save(str(rrd), default_blueprint=rerun_view.blueprint())
    view = rerun_bridge_node.LiveView(recording, robot, plot_every=2)
    p, rotation = robot.initial_position, np.eye(3)
    unit = cable_geometry(robot, p, rotation).unit
    for k in range(200):
        stamp = k * 1_000_000
        handled = 50 <= k < 150
        dtau = np.zeros(8)
        dtau[7] = 8.0 if handled else 0.0
        view.tensions('measured', 30.0 + dtau)
        view.tensions('desired', np.full(8, 30.0))
        view.contact([0.0, 8.0 if handled else 0.0, 0.0], point=p + [0.0, 0.0, 1.0])
        view.residuals(stamp, dtau, np.zeros(8), unit @ dtau, 2 if handled else 0,
                       8 if handled else 0)
        view.management(stamp, np.zeros(8), np.ones(8), np.full(8, 100.0))
        view.pose(stamp, p, rotation)
        if k == 50:
            assert view.collided == 7
    assert view.collided == -1
    view.event(0, 'start')
    recording.flush()
    recording.disconnect()
    verify(rrd)
    with pytest.raises(ValueError, match='plot_every'):
        rerun_bridge_node.LiveView(recording, robot, plot_every=0)


@pytest.mark.timeout(60)
def test_bridge_node_forwards_residuals(tmp_path, robot, monkeypatch):
    from cdpr_msgs_py.isolation import isolate_ros_environment
    from cdpr_msgs_py.qos import qos_for
    from cdpr_msgs_py.residuals import Residuals
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray

    env = {}
    isolate_ros_environment(env)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    rrd = tmp_path / 'bridge.rrd'
    recording = rr.RecordingStream(rerun_view.APPLICATION_ID)
    recording.save(str(rrd))
    view = rerun_bridge_node.LiveView(recording, robot, plot_every=1)
    got = []
    original = view.residuals
    view.residuals = lambda *a: (got.append(a[0]), original(*a))
    context = Context()
    rclpy.init(context=context)
    try:
        node = rerun_bridge_node.RerunBridgeNode(view, namespace='cdpr', context=context)
        talker = rclpy.create_node('talker', namespace='cdpr', context=context)
        pub = talker.create_publisher(Float64MultiArray, 'collision/residuals',
                                      qos_for('collision/residuals'))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 20
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        for k in range(20):
            pub.publish(Residuals(k * 1_000_000, np.zeros(8), np.zeros(8),
                                  np.zeros(3)).to_msg())
        while len(got) < 20 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        node.destroy_node()
        talker.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    recording.flush()
    recording.disconnect()
    assert got == [k * 1_000_000 for k in range(20)]
    verify(rrd)
