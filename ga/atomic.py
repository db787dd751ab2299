"""Atomic file writes: a reader sees the old file or the new one, never half of either.

The recipe (POSIX): write a temporary file *in the same directory* (``os.replace`` is atomic only
within one file system), flush Python's buffer, ``fsync`` the file so its bytes are on disk before
its name is, ``os.replace`` it over the target, then ``fsync`` the directory so the rename itself
survives a power cut.  On any failure the temporary file is removed and the previous file is left
exactly as it was.

It lives in ``ga``, the lowest layer, so that ``ga``'s own file writers and everything in
``workbench`` (which re-exports it as :mod:`ga.atomic`) share one tested recipe.

Examples
--------
>>> import os, tempfile
>>> from ga.atomic import atomic_write_text
>>> d = tempfile.mkdtemp()
>>> atomic_write_text(os.path.join(d, "a.txt"), "hello\\n")
>>> open(os.path.join(d, "a.txt")).read()
'hello\\n'
"""

from __future__ import annotations

import os
import tempfile

__all__ = ["atomic_write_bytes", "atomic_write_text"]


def _fsync_directory(directory: str) -> None:
    # Windows cannot open a directory; there the rename is as durable as it gets.
    if os.name != "posix":  # pragma: no cover
        return
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically.

    Parameters
    ----------
    path : str or path-like
        Target file.  Its directory must exist.  An existing file is replaced; its permission
        bits are kept.
    data : bytes
        The complete new contents.

    Raises
    ------
    OSError
        Whatever the file system reports; the previous file (if any) is then intact and no
        temporary file is left behind.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise TypeError(f"data must be bytes, not {type(data).__name__}")
    path = os.fspath(path)
    directory = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise IsADirectoryError(f"{path} is a directory")
    try:
        mode = os.stat(path).st_mode & 0o7777
    except FileNotFoundError:
        mode = None
    try:
        fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=directory)
    except OSError as exc:
        # The error would name the temporary file, which the user never asked for: name the target.
        if not os.path.isdir(directory):
            reason = f"cannot write: directory {directory} does not exist"
        else:
            reason = f"cannot create a file in {directory} ({exc.strerror})"
        raise type(exc)(exc.errno, reason, path) from None
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        if mode is not None:
            os.chmod(tmp, mode)
        else:
            # mkstemp creates 0600; a fresh file should get the usual umask-derived bits.
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_directory(directory)


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_write_bytes`).

    Newlines are written as given (``"\\n"`` stays ``"\\n"`` on every platform), so the same text
    always gives the same bytes.
    """
    if not isinstance(text, str):
        raise TypeError(f"text must be str, not {type(text).__name__}")
    atomic_write_bytes(path, text.encode(encoding))
