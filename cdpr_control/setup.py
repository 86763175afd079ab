"""ament_python package cdpr_control (shared setup in scripts/ament_python_setup.py)."""

from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'scripts'))
from ament_python_setup import ament_python_setup  # noqa: E402

ament_python_setup(
    __file__, 'cdpr_control',
    description='CDPR model, trajectory, tension distribution and the controller node.',
    console_scripts=[
        'controller = cdpr_control.controller_node:main',
    ],
)
