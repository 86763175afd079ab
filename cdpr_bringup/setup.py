"""ament_python package cdpr_bringup (shared setup in scripts/ament_python_setup.py)."""

from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'scripts'))
from ament_python_setup import ament_python_setup  # noqa: E402

ament_python_setup(
    __file__, 'cdpr_bringup',
    description='Cell runner, recording, replay, analysis, rerun views and figures.',
    console_scripts=[
        'cdpr = cdpr_bringup.cli:main',
        'cell = cdpr_bringup.cell:main',
        'recorder = cdpr_bringup.recorder_node:main',
        'replay = cdpr_bringup.replay_node:main',
        'rerun_bridge = cdpr_bringup.rerun_bridge_node:main',
    ],
)
