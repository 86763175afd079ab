"""ament_python package cdpr_collision (shared setup in scripts/ament_python_setup.py)."""

from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'scripts'))
from ament_python_setup import ament_python_setup  # noqa: E402

ament_python_setup(
    __file__, 'cdpr_collision',
    description='Collision detection, identification and management nodes.',
    console_scripts=[
        'monitor = cdpr_collision.monitor_node:main',
        'arbiter = cdpr_collision.arbiter_node:main',
    ],
)
