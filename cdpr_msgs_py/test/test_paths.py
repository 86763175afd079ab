"""Share folders and named-file lookup."""

from pathlib import Path

from cdpr_msgs_py import paths
import pytest


def test_share_dir_of_source_packages_holds_package_xml():
    for package in ('cdpr_msgs_py', 'cdpr_bringup', 'cdpr_control'):
        share = paths.share_dir(package)
        assert (share / 'package.xml').is_file() and share.name == package


def test_unknown_package(monkeypatch):
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    with pytest.raises(paths.PackageNotFoundError, match="package 'no_such_pkg'"):
        paths.share_dir('no_such_pkg')


def test_named_and_path_lookup(tmp_path):
    scenarios = paths.share_dir('cdpr_bringup') / 'scenarios'
    names = sorted(p.stem for p in scenarios.glob('*.yaml'))
    if names:
        assert paths.resolve_named('scenario', names[0]) == scenarios / f'{names[0]}.yaml'
    own = tmp_path / 'mine.yaml'
    own.write_text('duration: 1\n')
    assert paths.resolve_named('scenario', str(own)) == own
    assert paths.resolve_named('robot', own) == own
    with pytest.raises(FileNotFoundError, match="no scenario named 'no_such' in .*available"):
        paths.resolve_named('scenario', 'no_such')
    with pytest.raises(FileNotFoundError, match='no such file'):
        paths.resolve_named('scenario', str(tmp_path / 'missing.yaml'))
    with pytest.raises(ValueError, match='kind'):
        paths.resolve_named('bag', 'x')
    with pytest.raises(ValueError, match='empty'):
        paths.resolve_named('robot', '')


def test_config_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no config file 'absent.yaml'"):
        paths.config_file('cdpr_msgs_py', 'absent.yaml')
    assert isinstance(paths.NAMED_KINDS['trajectory'][0], str)
    assert Path(paths.share_dir('cdpr_bringup')).is_dir()
