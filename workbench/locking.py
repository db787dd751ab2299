"""One writer per directory: a lock for the commands that write a session or an atlas.

Two ``workbench demo -o D`` at once would otherwise both succeed and leave one run's
``session.json`` beside the other's validation report.  :class:`DirectoryLock` holds an
``fcntl.flock`` on ``DIR/.workbench.lock`` for as long as the command runs; the kernel drops the
lock when the process ends, however it ends (SIGKILL, power loss of the process), so a stale
lock file is taken over without asking.  The file names its holder (pid, host, command, start
time) for the message a second writer gets.

Examples
--------
>>> import tempfile
>>> d = tempfile.mkdtemp()
>>> with DirectoryLock(d, "workbench demo"):
...     try:
...         DirectoryLock(d, "workbench atlas").acquire()
...     except WorkbenchError as exc:
...         print("in use by workbench demo (pid" in str(exc))
True
"""

from __future__ import annotations

import errno
import os
import socket
import time

from workbench.errors import WorkbenchError

__all__ = ["LOCK_FILE", "DirectoryLock"]

#: Name of the lock file inside the locked directory.
LOCK_FILE = ".workbench.lock"

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: a lock file without the kernel's help
    fcntl = None


class DirectoryLock:
    """An exclusive, non-blocking lock on a directory (created if missing).

    Parameters
    ----------
    directory : str or os.PathLike
        The directory one command writes (a session's, an atlas's, a demo's output).
    what : str
        The holder, for the message another writer gets (``"workbench demo"``).

    Raises
    ------
    workbench.errors.WorkbenchError
        From :meth:`acquire` (and ``with``) when another live process holds the lock: one line
        naming its pid, host, command and start time.
    """

    def __init__(self, directory, what: str = "workbench"):
        self.directory = os.fspath(directory)
        self.path = os.path.join(self.directory, LOCK_FILE)
        self.what = what
        self._fd: int | None = None

    def acquire(self) -> "DirectoryLock":
        if self._fd is not None:
            return self
        os.makedirs(self.directory, exist_ok=True)
        for _ in range(10):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                if fcntl is not None:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = _read(fd)
                os.close(fd)
                if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                    raise
                raise WorkbenchError(f"{self.directory} is in use by {holder or 'another workbench process'}; "
                                     "wait for it to finish or choose another output directory") from None
            # The holder may have removed the file between our open and our lock: then we hold
            # a lock on a name nobody else sees; try again on the current file.
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.path))
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            self._fd = fd
            try:
                os.ftruncate(fd, 0)
                started = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime())
                os.write(fd, f"{self.what} (pid {os.getpid()} on {socket.gethostname()}, since {started})\n".encode())
            except BaseException:
                self.release()  # a full disk: no lock file left behind
                raise
            return self
        raise WorkbenchError(f"{self.directory}: could not take its lock {self.path} (it keeps changing)")

    def release(self) -> None:
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        # Unlink first, while still holding the lock, so that nobody locks a file about to vanish.
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass
        os.close(fd)

    def __enter__(self) -> "DirectoryLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def _read(fd: int) -> str:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        return os.read(fd, 400).decode("utf-8", "replace").strip()
    except OSError:
        return ""
