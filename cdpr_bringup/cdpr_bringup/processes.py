"""Start, watch and stop the cell's node processes (used by the cell runner and graph tests).

Every child runs in its own process group with stdout+stderr captured to a log file, so a dying
node can be named with its last log lines, and stopping the group leaves no orphan behind
(SIGINT, then SIGTERM, then SIGKILL to the whole process group).
"""

from __future__ import annotations

import collections
from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import subprocess
import sys
import time


class NodeDiedError(RuntimeError):
    """A child process exited while the cell needed it; carries its name and last log lines."""

    def __init__(self, name: str, returncode: int, tail: str):
        super().__init__(f'node {name!r} exited with code {returncode}; last log lines:\n{tail}')
        self.name = name
        self.returncode = returncode
        self.tail = tail


@dataclass
class Child:
    """One started process."""

    name: str
    argv: list[str]
    log_path: Path
    popen: subprocess.Popen
    log_file: object = field(repr=False)

    def tail(self, lines: int = 20) -> str:
        """Return the last ``lines`` lines of the child's log."""
        self.log_file.flush()
        try:
            with open(self.log_path, errors='replace') as handle:
                return ''.join(collections.deque(handle, maxlen=lines))
        except OSError:
            return ''


class ProcessGroup:
    """A set of named child processes that are stopped together."""

    def __init__(self, log_dir: Path, env: dict[str, str] | None = None):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = dict(os.environ if env is None else env)
        self.children: dict[str, Child] = {}

    def start(self, name: str, argv: list[str]) -> Child:
        """Start ``argv`` as child ``name`` (its own process group, log in log_dir/name.log)."""
        log_path = self.log_dir / f'{name}.log'
        log_file = open(log_path, 'w')  # closed in stop()
        popen = subprocess.Popen(argv, stdout=log_file, stderr=subprocess.STDOUT,
                                 stdin=subprocess.DEVNULL, env=self.env, start_new_session=True)
        child = Child(name, list(argv), log_path, popen, log_file)
        self.children[name] = child
        return child

    def check_alive(self, names: list[str] | None = None) -> None:
        """Raise NodeDiedError for the first child (of ``names``) that has exited."""
        for name in names or list(self.children):
            child = self.children[name]
            code = child.popen.poll()
            if code is not None:
                raise NodeDiedError(name, code, child.tail())

    def wait_exit(self, name: str, timeout: float) -> int | None:
        """Wait up to ``timeout`` s for child ``name`` to exit; return its code or None."""
        try:
            return self.children[name].popen.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, grace: float = 10.0, first: tuple[str, ...] = ()) -> dict[str, int]:
        """Stop every child: SIGINT, then SIGTERM, then SIGKILL; return exit codes by name.

        The children named in ``first`` are stopped (and waited for) before the others, e.g. a
        recorder that drains what its publishers still have queued for it: a publisher's
        queue is gone once its process has exited.
        """
        codes: dict[str, int] = {}
        early = [c for name, c in self.children.items() if name in first]
        rest = [c for name, c in self.children.items() if name not in first]
        for children in (early, rest):
            _stop_children(children, grace)
        for child in self.children.values():
            _signal_group(child.popen, signal.SIGKILL)  # grandchildren, if any were left
            codes[child.name] = child.popen.wait()
            child.log_file.close()
        return codes

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _stop_children(children, grace: float) -> None:
    """Send SIGINT, then SIGTERM, then SIGKILL to the process groups of ``children``.

    Until each has exited (``grace`` [s] after SIGINT, 3 s after each of the others).
    """
    for sig, wait in ((signal.SIGINT, grace), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
        running = [c for c in children if c.popen.poll() is None]
        if not running:
            break
        for child in running:
            _signal_group(child.popen, sig)
        deadline = time.monotonic() + wait
        for child in running:
            try:
                child.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass


def _signal_group(popen: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(popen.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def resolve_executable(package: str, executable: str) -> str:
    """Path of ``executable`` of ``package`` the way ``ros2 run`` finds it, else in this venv.

    With a colcon install on AMENT_PREFIX_PATH this is ``<prefix>/lib/<package>/<executable>``
    (the ament index names the prefix); in the project's virtualenv the console scripts sit next
    to the interpreter.
    """
    for prefix in filter(None, os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)):
        marker = Path(prefix, 'share', 'ament_index', 'resource_index', 'packages', package)
        candidate = Path(prefix, 'lib', package, executable)
        if marker.is_file() and os.access(candidate, os.X_OK):
            return str(candidate)
    candidate = Path(sys.executable).parent / executable
    if os.access(candidate, os.X_OK):
        return str(candidate)
    raise FileNotFoundError(f'executable {executable!r} of package {package!r} not found '
                            '(neither in the ament index nor in this virtualenv)')
