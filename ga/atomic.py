"""Atomic file writes: a reader sees the old file or the new one, never half of either.

The one recipe (POSIX), for every file the project writes: create a temporary file *in the same
directory* (``os.replace`` is atomic only within one file system), write it, ``fsync`` it so its
bytes are on disk before its name is, ``os.replace`` it over the target, then ``fsync`` the
directory so the rename itself survives a power cut.  On any failure – ``KeyboardInterrupt``
included – the temporary file is removed and the previous file is left exactly as it was.

Permissions are those ``open(path, "w")`` would give: a new file gets ``0o666`` less the umask
(0644 under the usual umask 022), because the temporary file is created by ``os.open(…, 0o666)``
and the kernel applies the umask; the process-wide umask is never read or changed (changing it
would race with other threads creating files).  An existing target keeps its permission bits.

Writers that produce bytes call :func:`atomic_write_bytes` / :func:`atomic_write_text`; writers
that insist on a file name (VTK writers, PyVista's ``save``, Pillow's ``Image.save``) write to the
name :func:`atomic_path` yields, which ends with the target's own name, so that format detection by
extension (``.vti``, ``.ply``, ``.nii.gz``, ``.png``) sees the target's.

It lives in ``ga``, the lowest layer, so that ``ga``'s own file writers and everything in
``workbench`` share one tested recipe.

Examples
--------
>>> import os, tempfile
>>> from ga.atomic import atomic_path, atomic_write_text
>>> d = tempfile.mkdtemp()
>>> atomic_write_text(os.path.join(d, "a.txt"), "hello\\n")
>>> open(os.path.join(d, "a.txt")).read()
'hello\\n'
>>> with atomic_path(os.path.join(d, "b.txt")) as tmp:  # e.g. image.save(tmp)
...     with open(tmp, "w") as handle:
...         _ = handle.write("by name")
>>> sorted(os.listdir(d)), open(os.path.join(d, "b.txt")).read()
(['a.txt', 'b.txt'], 'by name')
"""

from __future__ import annotations

import contextlib
import os
from typing import Iterator

__all__ = ["atomic_path", "atomic_write_bytes", "atomic_write_text"]

# O_CLOEXEC: a child process started meanwhile must not inherit (and keep open) the half-written
# file; O_NOFOLLOW: a symlink planted at the temporary name is not followed.
_CREATE = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOFOLLOW", 0)
_ATTEMPTS = 100


def _fsync_directory(directory: str) -> None:
    # Windows cannot open a directory; there the rename is as durable as it gets.
    if os.name != "posix":  # pragma: no cover
        return
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _prepare(path) -> tuple[str, str, int | None]:
    """``(path, directory, mode of the existing target or None)``, refusing a directory."""
    path = os.fspath(path)
    if os.path.isdir(path):
        raise IsADirectoryError(f"{path} is a directory")
    directory = os.path.dirname(os.path.abspath(path))
    try:
        mode = os.stat(path).st_mode & 0o7777
    except FileNotFoundError:
        mode = None
    return path, directory, mode


def _create_temporary(path: str, directory: str) -> tuple[int, str]:
    """Create and open a fresh file beside ``path``: ``(fd, name)``; mode 0o666 less the umask.

    The name is ``.<random>.tmp-<basename>``: hidden, unique, and ending in the target's own name.
    """
    base = os.path.basename(path)
    for _ in range(_ATTEMPTS):
        tmp = os.path.join(directory, f".{os.urandom(6).hex()}.tmp-{base}")
        try:
            return os.open(tmp, _CREATE, 0o666), tmp
        except FileExistsError:
            continue
        except OSError as exc:
            # The error would name the temporary file, which the user never asked for: name the target.
            if not os.path.isdir(directory):
                reason = f"cannot write: directory {directory} does not exist"
            else:
                reason = f"cannot create a file in {directory} ({exc.strerror})"
            raise type(exc)(exc.errno, reason, path) from None
    raise FileExistsError(f"{path}: no free temporary name in {directory} after {_ATTEMPTS} attempts")


def _discard(tmp: str) -> None:
    try:
        os.unlink(tmp)
    except FileNotFoundError:
        pass


def _commit(tmp: str, path: str, mode: int | None) -> None:
    """Give ``tmp`` the target's old mode (if any) and rename it over ``path``."""
    if mode is not None:
        os.chmod(tmp, mode)
    os.replace(tmp, path)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically.

    Parameters
    ----------
    path : str or path-like
        Target file.  Its directory must exist.  An existing file is replaced; its permission
        bits are kept.  A new file gets ``0o666`` less the umask, like ``open(path, "wb")``.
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
    path, directory, mode = _prepare(path)
    fd, tmp = _create_temporary(path, directory)
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        _commit(tmp, path, mode)
    except BaseException:
        _discard(tmp)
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


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[str]:
    """A temporary file name beside ``path`` to write to; on success it replaces ``path`` atomically.

    For writers that need a file name rather than bytes: VTK writers, ``pyvista.DataSet.save``,
    ``PIL.Image.Image.save``.  The name ends with ``path``'s base name (same extension, so writers
    that choose the format by extension choose the same one).  The file already exists, empty,
    with the mode a new file gets (``0o666`` less the umask); the writer may truncate or replace it.

    Parameters
    ----------
    path : str or path-like
        Target file.  Its directory must exist.  An existing file is replaced; its permission
        bits are kept.

    Yields
    ------
    str
        The temporary file's name.

    Raises
    ------
    OSError
        Whatever the file system reports, or ``FileNotFoundError`` if the writer removed the
        temporary file.  On any exception – the writer's included, which propagates – the
        temporary file is removed and the previous file (if any) is left intact.

    Examples
    --------
    >>> import os, tempfile
    >>> from ga.atomic import atomic_path
    >>> target = os.path.join(tempfile.mkdtemp(), "volume.vti")
    >>> with atomic_path(target) as tmp:
    ...     tmp.endswith("volume.vti")
    True
    """
    path, directory, mode = _prepare(path)
    fd, tmp = _create_temporary(path, directory)
    os.close(fd)
    try:
        yield tmp
        # The writer closed its file; its bytes reach the disk before the name does.
        fd = os.open(tmp, os.O_RDONLY | getattr(os, "O_CLOEXEC", 0))
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        _commit(tmp, path, mode)
    except BaseException:
        _discard(tmp)
        raise
    _fsync_directory(directory)
