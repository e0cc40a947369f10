"""One writer per output folder: ``with out_lock(out, "train"): ...`` holds ``<out>/.ptc-env.lock``.

Two commands writing into one folder would interleave their files (a config.yaml of one run next to the
model of another, a summary table over half of each). The lock file is created atomically
(``O_CREAT | O_EXCL``) and holds the writer's pid, host, command and start time, so a refusal can say who
holds the folder. A lock left by a process that died (same host, pid gone) is taken over with a warning;
a lock of another host cannot be checked and is refused. The lock is removed when the block ends, also
on an exception, so it never stays among the results; readers that list a folder skip it via
:func:`is_lock_file`.

Within one process the lock is re-entrant for the thread that holds it (the command line locks the
folder, and the library writer it calls locks it again: :func:`out_lock_if`); another thread is refused
like another process. Layer 0: importable by ``baselines.rl`` and ``baselines.harness``.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import threading
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = ["LOCK_NAME", "OutFolderLocked", "out_lock", "out_lock_if", "is_lock_file", "read_lock"]

LOCK_NAME = ".ptc-env.lock"
_GUARD_NAME = ".ptc-env.lock.takeover"
_HELD: dict[Path, list[int]] = {}  # folder -> [thread ident, depth], for re-entry in this process
_HELD_MUTEX = threading.Lock()
#: How long a lock file that is not a complete record (being written, or left empty by a crash right after
#: it was created) is waited for before it is taken over.
INCOMPLETE_S = 1.0


class OutFolderLocked(ValueError):
    """Another writer holds the folder; ``holder`` is what its lock file says."""

    def __init__(self, message: str, holder: dict[str, Any]) -> None:
        super().__init__(message)
        self.holder = holder


def is_lock_file(path: str | Path) -> bool:
    """Whether ``path`` is a lock file of this module (skipped by "is the folder empty" checks)."""
    return Path(path).name in (LOCK_NAME, _GUARD_NAME)


def read_lock(out: str | Path) -> dict[str, Any] | None:
    """What ``<out>/.ptc-env.lock`` says (pid, host, command, started), or None when there is none; ``{}``
    for a file that is not (yet) a complete record."""
    try:
        text = (Path(out) / LOCK_NAME).read_text()
    except FileNotFoundError:
        return None
    try:
        doc = json.loads(text)
    except ValueError:
        return {}
    return doc if isinstance(doc, dict) else {}


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    return True


def _describe(holder: dict[str, Any]) -> str:
    started = holder.get("started")
    when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(started)) if isinstance(started, (int, float)) else "?"
    return f"pid {holder.get('pid', '?')} on {holder.get('host', '?')} ({holder.get('command', '?')}, started {when})"


def _is_stale(holder: dict[str, Any]) -> bool:
    """A lock whose process is gone: same host and a pid that no longer runs."""
    pid = holder.get("pid")
    return holder.get("host") == socket.gethostname() and isinstance(pid, int) and not _pid_alive(pid)


def _create(lock: Path, record: dict[str, Any]) -> bool:
    """Create the lock file with ``record``; False if it exists."""
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        return False
    with os.fdopen(fd, "w") as fh:
        fh.write(json.dumps(record))
        fh.flush()
        os.fsync(fh.fileno())
    return True


def _take_over(out: Path, seen: dict[str, Any]) -> bool:
    """Remove a stale lock, unless another process is taking it over or it changed since it was read
    (the guard file makes the check and the removal one step)."""
    guard = out / _GUARD_NAME
    try:
        fd = os.open(guard, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        return False
    try:
        os.close(fd)
        if read_lock(out) != seen:
            return False
        (out / LOCK_NAME).unlink(missing_ok=True)
        warnings.warn(f"{out}: took over the lock of a writer that is gone, {_describe(seen)}", UserWarning, 3)
        return True
    finally:
        guard.unlink(missing_ok=True)


def _acquire(out: Path, command: str) -> None:
    lock = out / LOCK_NAME
    record = {"pid": os.getpid(), "host": socket.gethostname(), "command": command, "started": time.time()}
    incomplete_since: float | None = None
    while not _create(lock, record):
        holder = read_lock(out)
        if holder is None:  # released between the two calls
            continue
        if not holder:  # being written right now, or left empty by a crash just after creating it
            incomplete_since = incomplete_since or time.monotonic()
            if time.monotonic() - incomplete_since < INCOMPLETE_S:
                time.sleep(0.02)
                continue
        if holder and not _is_stale(holder):
            raise OutFolderLocked(
                f"--out {out} is being written by another command, {_describe(holder)}; wait for it to finish or "
                f"use another --out (if that process is gone, remove {lock})",
                holder,
            )
        if not _take_over(out, holder):
            time.sleep(0.02)


@contextlib.contextmanager
def out_lock(out: str | Path, command: str = "ptc-env") -> Iterator[Path]:
    """Hold ``<out>/.ptc-env.lock`` for the block (``out`` is created if missing); raises
    :class:`OutFolderLocked` naming the holder if another live writer has it."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    key = out.resolve()
    me = threading.get_ident()
    with _HELD_MUTEX:
        held = _HELD.get(key)
        if held is not None and held[0] == me:
            held[1] += 1
            reentered = True
        else:
            reentered = False
    if reentered:
        try:
            yield out
        finally:
            with _HELD_MUTEX:
                _HELD[key][1] -= 1
        return
    _acquire(out, command)
    with _HELD_MUTEX:
        _HELD[key] = [me, 1]
    try:
        yield out
    finally:
        with _HELD_MUTEX:
            _HELD.pop(key, None)
        with contextlib.suppress(FileNotFoundError):
            if (read_lock(out) or {}).get("pid") == os.getpid():
                (out / LOCK_NAME).unlink()


def out_lock_if(out: str | Path | None, command: str) -> contextlib.AbstractContextManager[Path | None]:
    """:func:`out_lock` of ``out``, or nothing when ``out`` is None: the library writers (compare, evaluate,
    reproduce, run_benchmark) hold their folder with it while they run and write, so that two processes
    writing one folder through the Python API are refused as two commands are."""
    return contextlib.nullcontext() if out is None else out_lock(out, command)
