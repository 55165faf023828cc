"""One run directory, one writer: an exclusive ``flock`` on ``<run dir>/.fesrl.lock`` while a command works there.

The lock belongs to the open file, so the kernel drops it when the process ends in any way (``kill -9`` included):
there is no stale lock to clean up, and the file itself (holding the last holder's pid) may stay. ``fesrl`` takes
it before Hydra writes ``.hydra/`` or anything else (``fesrl.cli``); ``fesrl recover`` takes it to make sure no
live writer still appends to the files it replaces. On NFS, Linux maps ``flock`` to byte-range locks, which the
server arbitrates between nodes.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterable, Iterator
from pathlib import Path

LOCK_NAME = ".fesrl.lock"

_held: dict[Path, int] = {}
"""Directories this process has locked -> the lock file's descriptor (a second flock on another descriptor of the
same file would conflict with our own)."""


class RunDirectoryBusy(Exception):
    """Another live process holds the run directory's lock."""


def _key(run_dir: Path) -> Path:
    return Path(os.path.abspath(run_dir))


def _holder(path: Path) -> str:
    with contextlib.suppress(OSError, ValueError):
        return f" (pid {int(path.read_text().strip())})"
    return ""


def _acquire(run_dir: Path, *, create: bool) -> int | None:
    """Lock ``run_dir``; the descriptor, or ``None`` if ``create`` is false and there is no lock file."""
    lock_path = run_dir / LOCK_NAME
    if create:
        run_dir.mkdir(parents=True, exist_ok=True)
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    else:
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CLOEXEC)
        except FileNotFoundError:
            return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise RunDirectoryBusy(
            f"run directory {run_dir} is in use by another fesrl process{_holder(lock_path)}"
        ) from None
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    return fd


def lock_run_dir(run_dir: str | os.PathLike[str]) -> None:
    """Lock ``run_dir`` (created if missing) until this process ends; a no-op if this process holds it already.

    Raises:
        RunDirectoryBusy: another process holds it. Nothing in the directory was changed.
    """
    key = _key(Path(run_dir))
    if key not in _held:
        fd = _acquire(key, create=True)
        assert fd is not None
        _held[key] = fd


def holds(run_dir: str | os.PathLike[str]) -> bool:
    """Whether this process holds the lock of ``run_dir``."""
    return _key(Path(run_dir)) in _held


@contextlib.contextmanager
def holding(run_dirs: Iterable[str | os.PathLike[str]]) -> Iterator[None]:
    """Lock each of ``run_dirs`` (created if missing) while inside; those this process held before stay held."""
    taken: list[Path] = []
    try:
        for run_dir in run_dirs:
            key = _key(Path(run_dir))
            if key not in _held:
                fd = _acquire(key, create=True)
                assert fd is not None
                _held[key] = fd
                taken.append(key)
        yield
    finally:
        for key in taken:
            os.close(_held.pop(key))


@contextlib.contextmanager
def unused(path: str | os.PathLike[str]) -> Iterator[None]:
    """While inside, no fesrl process works in the run directory holding ``path`` (the nearest ancestor with a lock
    file); a directory without one was never locked, so nothing is taken.

    Raises:
        RunDirectoryBusy: a live process holds that run directory.
    """
    for directory in _key(Path(path)).parents:
        if directory in _held:
            yield
            return
        fd = _acquire(directory, create=False)
        if fd is not None:
            try:
                yield
            finally:
                os.close(fd)
            return
    yield
