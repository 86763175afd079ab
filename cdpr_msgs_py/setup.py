"""ament_python package cdpr_msgs_py (shared setup in scripts/ament_python_setup.py)."""

from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / 'scripts'))
from ament_python_setup import ament_python_setup  # noqa: E402

ament_python_setup(
    __file__, 'cdpr_msgs_py',
    description='Names, QoS, converters and formats of the CDPR collision cell.',
    console_scripts=[
    ],
)
