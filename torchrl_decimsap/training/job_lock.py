"""One process per job of a sweep: the lock that ``continue_sweep`` holds on a job's run directory while it
unpacks, trains and exports the run, so that two chains over the same sweep folder share its jobs instead of
training one run twice (RESULTS.md, "Code": two chains use both cores of a small machine).

The lock is a file beside the run directory, ``<sweep dir>/.<name>.lock``, created atomically (``O_EXCL``) and
holding the owner's host, process id, start time and, once the training has started, the training process's id.
It is live while either process is: a chain killed without cleaning up (SIGKILL, SIGTERM) leaves a lock that the
next chain takes over, unless its training child still runs on. A lock from another host cannot be checked and
counts as live (remove the file by hand if that machine is gone). A run started by hand with
``python -m torchrl_decimsap.train`` does not take the lock.
"""

from __future__ import annotations

import json
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path


def lock_path(run_dir: str | Path) -> Path:
    run_dir = Path(run_dir)
    return run_dir.parent / f".{run_dir.name}.lock"


@dataclass
class Holder:
    host: str
    pids: list[int]
    since: str

    def __str__(self) -> str:
        return f"process {', '.join(map(str, self.pids))} on {self.host} since {self.since}"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return True


def _read(path: Path) -> Holder | None:
    try:
        data = json.loads(path.read_text())
        return Holder(data["host"], [int(p) for p in data["pids"]], data["since"])
    except FileNotFoundError:
        return None
    except (ValueError, KeyError, TypeError):  # being written this instant, or damaged: its writer is checked
        return Holder("?", [], "?")


def holder(run_dir: str | Path) -> Holder | None:
    """The live holder of ``run_dir``'s lock when it is another process, else ``None`` (no lock, a stale lock,
    or this process's own)."""
    found = _read(lock_path(run_dir))
    if found is None or (found.host == socket.gethostname() and os.getpid() in found.pids):
        return None
    if found.host == socket.gethostname() and not any(_alive(p) for p in found.pids):
        return None
    if found.host == "?":  # a lock file that does not parse: live while it is younger than a minute
        try:
            return found if time.time() - lock_path(run_dir).stat().st_mtime < 60 else None
        except FileNotFoundError:
            return None
    return found


def _write(path: Path, pids: list[int], since: str) -> None:
    path.write_text(json.dumps({"host": socket.gethostname(), "pids": pids, "since": since}))


def acquire(run_dir: str | Path) -> bool:
    """Take ``run_dir``'s lock for this process; ``False`` when another live process holds it. A stale lock
    (its processes gone) is replaced."""
    path = lock_path(run_dir)
    path.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            if holder(run_dir) is not None:
                return False
            path.unlink(missing_ok=True)  # stale: its owner is gone
            continue
        os.close(fd)
        _write(path, [os.getpid()], time.strftime("%Y-%m-%dT%H:%M:%S"))
        return True
    return False


def add_child(run_dir: str | Path, pid: int) -> None:
    """Record the training process, so that the lock stays live while it runs even if this process dies."""
    path = lock_path(run_dir)
    found = _read(path)
    if found is not None and os.getpid() in found.pids:
        _write(path, [*found.pids, pid], found.since)


def release(run_dir: str | Path) -> None:
    """Remove the lock if this process holds it."""
    path = lock_path(run_dir)
    found = _read(path)
    if found is not None and found.host == socket.gethostname() and os.getpid() in found.pids:
        path.unlink(missing_ok=True)
