"""One process per job of a sweep: the lock that ``continue_sweep`` holds on a job's run directory while it
unpacks, trains and exports the run, so that two chains over the same sweep folder share its jobs instead of
training one run twice (RESULTS.md, "Code": two chains use both cores of a small machine).

The lock is an exclusive ``flock`` on a file beside the run directory, ``<sweep dir>/.<name>.lock``, which also
names its holder (host, process id, start time) for the messages. The training process inherits the locked
descriptor, so the lock lasts while either it or its chain runs, and the kernel drops it when both are gone
(killed with SIGKILL or SIGTERM included): no stale lock to clean up. A run started by hand with
``python -m torchrl_decimsap.train`` takes no lock.
"""

from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from pathlib import Path

_held: dict[Path, int] = {}
"""This process's locks: lock file -> its locked descriptor."""


def lock_path(run_dir: str | Path) -> Path:
    run_dir = Path(run_dir).absolute()
    return run_dir.parent / f".{run_dir.name}.lock"


def _describe(path: Path) -> str:
    try:
        data = json.loads(path.read_text())
        return f"process {data['pid']} on {data['host']} since {data['since']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "another process"  # its holder is writing its name this instant


def holder(run_dir: str | Path) -> str | None:
    """Who holds ``run_dir``'s lock when another process does (``"process <pid> on <host> since <time>"``),
    else ``None``."""
    path = lock_path(run_dir)
    if path in _held:
        return None
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return _describe(path)
    finally:
        os.close(fd)  # also drops the shared lock taken to look
    return None


def acquire(run_dir: str | Path) -> bool:
    """Take ``run_dir``'s lock for this process; ``False`` when another process holds it."""
    path = lock_path(run_dir)
    if path in _held:
        return True
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            return False
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)  # its holder removed the file meanwhile (released): lock the one now at the path
    os.ftruncate(fd, 0)
    os.write(fd, json.dumps({"host": socket.gethostname(), "pid": os.getpid(),
                             "since": time.strftime("%Y-%m-%dT%H:%M:%S")}).encode())
    _held[path] = fd
    return True


def descriptor(run_dir: str | Path) -> int:
    """The locked descriptor, for a child process to inherit (``subprocess.Popen(..., pass_fds=[...])``)."""
    return _held[lock_path(run_dir)]


def release(run_dir: str | Path) -> None:
    """Drop this process's lock on ``run_dir`` and remove its file (a child that inherited it has ended)."""
    path = lock_path(run_dir)
    fd = _held.pop(path, None)
    if fd is not None:
        path.unlink(missing_ok=True)  # before unlocking: a waiter that opened it sees another inode and retries
        os.close(fd)
