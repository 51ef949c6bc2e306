"""Writing files so that a reader never sees a partial one.

Every file ptmc writes (results, event logs, plots, emitted code, cache entries) goes to a
temporary file in the destination's own folder, is flushed to disk and then renamed over
the destination (``os.replace``, atomic on POSIX). A run that is killed or fails part way
(disk full, file-size limit, SIGTERM) leaves either the previous file or the complete new
one, never a truncated file; the temporary file is removed on failure.

Files that are not regular files (``/dev/stdout``, a named pipe) cannot be replaced and
are written in place.
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import signal
import stat
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ..core.errors import OutputError

TEMPORARY_SUFFIX = ".tmp"  # temporary files: .NAME.<random>.tmp<suffix of NAME>
_TEMPORARY_ATTEMPTS = 100


def reason(err: OSError) -> str:
    """The reason of an OSError without its file name (``File too large``)."""
    return err.strerror or str(err)


def _target(path: str | Path) -> Path:
    """The file a write to ``path`` replaces: a symbolic link's destination."""
    path = Path(path)
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def _is_special(path: Path) -> bool:
    """Whether ``path`` exists and is not a regular file or folder (a device, a pipe)."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def _create_temporary(target: Path, made: list[Path]) -> Path:
    """A new empty file ``.NAME.<random>.tmp<suffix>`` beside ``target``, with the
    permissions of the file it will replace, or those of any new file (0o666 less the
    umask, as ``open`` gives). Its name is in ``made`` before the file exists, so that an
    interruption at any point can remove it."""
    for _ in range(_TEMPORARY_ATTEMPTS):
        name = f".{target.name}.{secrets.token_hex(4)}{TEMPORARY_SUFFIX}{target.suffix}"
        tmp = target.parent / name
        made.append(tmp)
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:  # someone else's
            made.remove(tmp)
            continue
        try:
            with contextlib.suppress(FileNotFoundError):
                os.fchmod(fd, stat.S_IMODE(target.stat().st_mode))
        finally:
            os.close(fd)
        return tmp
    raise FileExistsError(errno.EEXIST, "no free temporary file name", str(target))


@contextlib.contextmanager
def _temporary(target: Path) -> Iterator[Path]:
    """A new temporary file beside ``target`` (see :func:`_create_temporary`), removed if
    the block fails or SIGTERM arrives (the process then dies of the signal as it would
    have)."""
    made: list[Path] = []
    try:
        with _terminate_as_exception():
            yield _create_temporary(target, made)
    except BaseException as err:
        for path in made:
            path.unlink(missing_ok=True)
        if isinstance(err, Terminated):
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGTERM)
        raise


def _refuse_read_only(path: Path) -> None:
    """Replacing a file bypasses its own permissions: refuse, as writing it would."""
    if path.exists() and not path.is_dir() and not os.access(path, os.W_OK):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same folder, ending in the same suffix) to write;
    renamed over ``path`` when the block ends without an exception, removed otherwise."""
    target = _target(path)
    if _is_special(target):
        yield target
        return
    _refuse_read_only(target)
    with _temporary(target) as tmp:
        yield tmp
        _sync(tmp)
        os.replace(tmp, target)


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **options) -> Iterator[IO]:
    """``open(path, mode)`` through :func:`atomic_path`: the file appears, complete, when
    the block ends; ``mode`` is ``"w"`` or ``"wb"``; ``options`` go to :func:`open`."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open writes a new file: mode 'w' or 'wb', not {mode!r}")
    with atomic_path(path) as tmp, open(tmp, mode, **options) as fh:
        yield fh


def write_atomic(path: str | Path, data: str | bytes) -> None:
    """Write ``data`` (text as UTF-8, or bytes) to ``path`` through a temporary file."""
    if isinstance(data, bytes):
        with atomic_open(path, "wb") as fh:
            fh.write(data)
    else:
        with atomic_open(path, "w", encoding="utf-8") as fh:
            fh.write(data)


def check_writable(path: str | Path) -> None:
    """Raise :class:`OutputError` unless a file can be written at ``path`` (its folder
    exists and takes new files; an existing file is writable and not a folder), without
    changing anything: for checking outputs before a long run."""
    target = _target(path)
    try:
        if target.is_dir():
            raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(target))
        if _is_special(target):
            if not os.access(target, os.W_OK):
                raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(target))
            return
        _refuse_read_only(target)
        folder = target.parent
        if folder.exists() and not folder.is_dir():
            raise NotADirectoryError(errno.ENOTDIR, f"{folder} is not a folder", str(target))
        if not folder.exists():
            raise FileNotFoundError(errno.ENOENT, f"the folder {folder} does not exist",
                                    str(target))
        with _temporary(target) as probe:
            probe.unlink()
    except OSError as err:
        raise OutputError(path, reason(err)) from None


def _sync(path: Path) -> None:
    """Flush a written file to disk, so the rename never exposes unwritten blocks."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class Terminated(BaseException):
    """SIGTERM while a file was being written (the temporary file is removed first)."""


@contextlib.contextmanager
def _terminate_as_exception() -> Iterator[None]:
    """Within the block, SIGTERM (when it would kill the process) raises
    :class:`Terminated` instead, so that :func:`_temporary` can remove its file before it
    sends the signal again. Only in the main thread (where Python runs handlers)."""
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL):
        yield
        return

    def handler(signum, frame):
        raise Terminated()

    signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)

