"""ament_python package cdpr_hw_bridge (shared setup in scripts/ament_python_setup.py)."""

from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'scripts'))
from ament_python_setup import ament_python_setup  # noqa: E402

ament_python_setup(
    __file__, 'cdpr_hw_bridge',
    description='Hardware bridge node: mock-hardware physics and real-time-target backends.',
    console_scripts=[
        'hw_bridge = cdpr_hw_bridge.bridge_node:main',
        'mock_rt_target = cdpr_hw_bridge.mock_rt_target:main',
    ],
)
