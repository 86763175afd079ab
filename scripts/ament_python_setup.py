"""The one setup() every cdpr_* ament_python package uses.

Each package's setup.py calls :func:`ament_python_setup` with its name, description and console
scripts; this module adds what ament_python needs: the ament index marker, package.xml and the
package's data folders (config/, launch/, scenarios/) under ``share/<pkg>``. Console scripts are
installed to ``lib/<pkg>`` by each package's setup.cfg, which is where ``ros2 run`` looks.
"""

from pathlib import Path

from setuptools import find_packages, setup

DATA_FOLDERS = ('config', 'launch', 'scenarios')


def _data_files(package_dir: Path, name: str) -> list[tuple[str, list[str]]]:
    files = [
        ('share/ament_index/resource_index/packages', [f'resource/{name}']),
        (f'share/{name}', ['package.xml']),
    ]
    for folder in DATA_FOLDERS:
        root = package_dir / folder
        if not root.is_dir():
            continue
        by_dir: dict[str, list[str]] = {}
        for path in sorted(p for p in root.rglob('*') if p.is_file()):
            rel = path.relative_to(package_dir)
            by_dir.setdefault(f'share/{name}/{rel.parent}', []).append(str(rel))
        files.extend(by_dir.items())
    return files


def ament_python_setup(setup_py: str, name: str, description: str,
                       console_scripts: list[str] = ()) -> None:
    """Run setuptools.setup for the package whose setup.py is ``setup_py``."""
    package_dir = Path(setup_py).resolve().parent
    setup(
        name=name,
        version='0.1.0',
        packages=find_packages(where=str(package_dir), exclude=['test', 'test.*']),
        data_files=_data_files(package_dir, name),
        install_requires=['setuptools'],
        zip_safe=True,
        maintainer='CDPR collision cell developers',
        maintainer_email='dev@cdpr-cell.invalid',
        description=description,
        license='Apache-2.0',
        entry_points={'console_scripts': list(console_scripts)},
    )
