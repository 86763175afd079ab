"""Where a package's data lives (config/, scenarios/, launch/) and named-file lookup.

``share_dir`` is the package's source folder (``<repo>/<package>``) when the package is imported
from its source tree (editable install, colcon ``--symlink-install``), else the ament index share
directory of a colcon install.
"""

import importlib.util
from pathlib import Path

#: kind -> (package, folder inside its share) of named YAML files
NAMED_KINDS = {
    'scenario': ('cdpr_bringup', 'scenarios'),
    'robot': ('cdpr_bringup', 'config'),
    'trajectory': ('cdpr_control', 'config'),
}


class PackageNotFoundError(LookupError):
    """Neither an importable source tree nor the ament index knows the package."""


def share_dir(package: str) -> Path:
    """Return the folder holding ``package``'s package.xml and data folders."""
    try:
        spec = importlib.util.find_spec(package)
    except (ImportError, ValueError):
        spec = None
    # A regular package lives in <source>/<package>/; run from the repo root, the source
    # folder itself is found first as a namespace package: accept both.
    locations = spec.submodule_search_locations if spec is not None else None
    for location in locations or ():
        folder = Path(location).resolve()
        if folder.name != package:
            continue
        for source in (folder.parent, folder):
            if (source / 'package.xml').is_file():
                return source
    from ament_index_python.packages import get_package_share_directory
    try:
        return Path(get_package_share_directory(package))
    except (LookupError, OSError, ValueError):
        raise PackageNotFoundError(
            f'package {package!r}: not importable from a source tree and not in the ament '
            f'index (source the workspace or install it)') from None


def _available(folder: Path) -> str:
    names = sorted(path.stem for path in folder.glob('*.yaml')) if folder.is_dir() else []
    return ', '.join(names) if names else 'none'


def config_file(package: str, name: str) -> Path:
    """Return ``<share>/config/<name>`` of ``package``; FileNotFoundError if absent."""
    folder = share_dir(package) / 'config'
    path = folder / name
    if not path.is_file():
        raise FileNotFoundError(f'{package}: no config file {name!r} in {folder} '
                                f'(available: {_available(folder)})')
    return path


def resolve_named(kind: str, name_or_path) -> Path:
    """Return the file of a named scenario / robot / trajectory, or the given path.

    A value with a '/' or a .yaml/.yml suffix, or an existing file, is a path; otherwise it
    is a name looked up in the kind's folder (``demo`` -> cdpr_bringup/scenarios/demo.yaml).
    """
    if kind not in NAMED_KINDS:
        raise ValueError(f'kind: expected one of {", ".join(NAMED_KINDS)}, got {kind!r}')
    text = str(name_or_path)
    if not text:
        raise ValueError(f'{kind}: expected a name or a path, got an empty string')
    candidate = Path(text).expanduser()
    if '/' in text or candidate.suffix in ('.yaml', '.yml') or candidate.is_file():
        if not candidate.is_file():
            raise FileNotFoundError(f'{kind}: no such file {text!r}')
        return candidate
    package, folder_name = NAMED_KINDS[kind]
    folder = share_dir(package) / folder_name
    path = folder / f'{text}.yaml'
    if not path.is_file():
        raise FileNotFoundError(f'{kind}: no {kind} named {text!r} in {folder} '
                                f'(available: {_available(folder)})')
    return path
