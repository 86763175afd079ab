"""Every package.xml declares what its package imports; our packages depend on no cycle.

Imports as rosdep keys; the packages depend on each other without a cycle: what `colcon build` and
`rosdep install` on a ROS machine rely on.
"""

import ast
from pathlib import Path
import sys
import xml.etree.ElementTree as ElementTree

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ('cdpr_msgs_py', 'cdpr_control', 'cdpr_collision', 'cdpr_hw_bridge', 'cdpr_bringup')

#: top-level Python module -> rosdep key, for what is not a ROS package of the same name
ROSDEP_KEYS = {
    'numpy': 'python3-numpy',
    'scipy': 'python3-scipy',
    'yaml': 'python3-yaml',
    'matplotlib': 'python3-matplotlib',
    'zstandard': 'python3-zstandard',
    'osqp': 'python3-osqp-pip',
    'rosbags': 'python3-rosbags-pip',
    'rerun': 'rerun-sdk-pip',
    'pytest': 'python3-pytest',
    'hypothesis': 'python3-hypothesis',
}
EXEC_TAGS = ('depend', 'exec_depend')
TEST_TAGS = EXEC_TAGS + ('test_depend',)


def imported_modules(folder: Path) -> dict[str, str]:
    """Return the top-level modules imported by the .py files under ``folder``.

    Imported anywhere, function bodies too; not the standard library's: module -> one file that
    imports it.
    """
    modules = {}
    for path in sorted(folder.rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split('.')[0]
                if top not in sys.stdlib_module_names:
                    modules.setdefault(top, str(path.relative_to(REPO)))
    return modules


def declared(package: str, tags: tuple[str, ...]) -> set[str]:
    root = ElementTree.parse(REPO / package / 'package.xml').getroot()
    return {element.text.strip() for tag in tags for element in root.iter(tag)}


def missing(package: str, folders: tuple[str, ...], tags: tuple[str, ...]) -> list[str]:
    keys = declared(package, tags)
    problems = []
    for folder in folders:
        for module, where in imported_modules(REPO / package / folder).items():
            key = ROSDEP_KEYS.get(module, module)
            if module != package and key not in keys:
                problems.append(f'{package}/package.xml lacks <{tags[-1]}>{key}</{tags[-1]}> '
                                f'({where} imports {module})')
    return problems


@pytest.mark.parametrize('package', PACKAGES)
def test_every_import_of_the_installed_code_is_an_exec_dependency(package):
    assert missing(package, (package, 'launch'), EXEC_TAGS) == []


@pytest.mark.parametrize('package', PACKAGES)
def test_every_import_of_the_tests_is_a_dependency(package):
    assert missing(package, ('test',), TEST_TAGS) == []


def test_our_packages_depend_on_each_other_without_a_cycle():
    depends = {package: declared(package, EXEC_TAGS) & set(PACKAGES) for package in PACKAGES}
    done, visiting = set(), []

    def visit(package):
        assert package not in visiting, ' -> '.join(visiting + [package])
        if package in done:
            return
        visiting.append(package)
        for dependency in sorted(depends[package]):
            visit(dependency)
        visiting.pop()
        done.add(package)

    for package in PACKAGES:
        visit(package)
