"""Atomic writes: a failure at any step leaves the previous file intact and no temporary file."""

from __future__ import annotations

import io
import os
import stat

import pytest

from ga import atomic
from ga.atomic import atomic_write_bytes, atomic_write_text


def _listing(directory):
    return sorted(os.listdir(directory))


def test_write_and_replace(tmp_path):
    target = tmp_path / "f.bin"
    atomic_write_bytes(target, b"one")
    assert target.read_bytes() == b"one"
    atomic_write_bytes(target, b"two, longer")
    assert target.read_bytes() == b"two, longer"
    assert _listing(tmp_path) == ["f.bin"]


def test_text_is_utf8_and_keeps_newlines(tmp_path):
    target = tmp_path / "t.txt"
    atomic_write_text(target, "a\nb\r\nü\n")
    assert target.read_bytes() == "a\nb\r\nü\n".encode()


def test_keeps_permission_bits(tmp_path):
    target = tmp_path / "p.txt"
    target.write_text("old")
    os.chmod(target, 0o640)
    atomic_write_text(target, "new")
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o640


def test_new_file_is_not_0600(tmp_path):
    # mkstemp makes 0600 files; a fresh file should follow the umask like open() would.
    umask = os.umask(0o022)
    try:
        atomic_write_text(tmp_path / "n.txt", "x")
    finally:
        os.umask(umask)
    assert stat.S_IMODE(os.stat(tmp_path / "n.txt").st_mode) == 0o644


def test_rejects_wrong_types_and_directories(tmp_path):
    with pytest.raises(TypeError):
        atomic_write_bytes(tmp_path / "x", "text")
    with pytest.raises(TypeError):
        atomic_write_text(tmp_path / "x", b"bytes")
    with pytest.raises(IsADirectoryError):
        atomic_write_bytes(tmp_path, b"x")
    with pytest.raises(FileNotFoundError):
        atomic_write_bytes(tmp_path / "missing" / "x", b"x")
    assert _listing(tmp_path) == []


class _Boom(OSError):
    pass


class _FailingFile(io.FileIO):
    """A real file whose ``write`` or ``flush`` fails after (partly) writing."""

    fail_on = ""

    def write(self, data):
        if self.fail_on == "write":
            super().write(bytes(data)[: len(data) // 2])  # a torn write
            raise _Boom("disk full")
        return super().write(data)

    def flush(self):
        if self.fail_on == "flush":
            raise _Boom("flush failed")
        return super().flush()


@pytest.mark.parametrize("step", ["open", "write", "flush", "fsync", "chmod", "replace"])
def test_failure_at_every_step_keeps_old_file(tmp_path, monkeypatch, step):
    target = tmp_path / "session.json"
    target.write_bytes(b"previous contents")
    real_fdopen = os.fdopen

    if step == "open":
        def mkstemp(*a, **k):
            raise _Boom("no space for inode")
        monkeypatch.setattr(atomic.tempfile, "mkstemp", mkstemp)
    elif step in ("write", "flush"):
        def fdopen(fd, mode="r", *a, **k):
            handle = _FailingFile(fd, "wb")
            handle.fail_on = step
            return handle
        monkeypatch.setattr(atomic.os, "fdopen", fdopen)
    elif step == "fsync":
        def fsync(fd):
            raise _Boom("fsync failed")
        monkeypatch.setattr(atomic.os, "fsync", fsync)
    elif step == "chmod":
        def chmod(*a, **k):
            raise _Boom("chmod failed")
        monkeypatch.setattr(atomic.os, "chmod", chmod)
    elif step == "replace":
        def replace(src, dst):
            raise _Boom("rename failed")
        monkeypatch.setattr(atomic.os, "replace", replace)

    with pytest.raises(_Boom):
        atomic_write_bytes(target, b"new contents that must not appear")
    monkeypatch.setattr(atomic.os, "fdopen", real_fdopen)
    assert target.read_bytes() == b"previous contents"
    assert _listing(tmp_path) == ["session.json"]


def test_interrupt_during_write_cleans_up(tmp_path, monkeypatch):
    # KeyboardInterrupt is not an Exception: the clean-up must still run.
    target = tmp_path / "s.json"
    target.write_bytes(b"old")

    def fsync(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(atomic.os, "fsync", fsync)
    with pytest.raises(KeyboardInterrupt):
        atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"old"
    assert _listing(tmp_path) == ["s.json"]


def test_directory_fsync_failure_after_rename_leaves_new_file(tmp_path, monkeypatch):
    target = tmp_path / "s.json"
    target.write_bytes(b"old")
    calls = []
    real_fsync = os.fsync

    def fsync(fd):
        calls.append(fd)
        if len(calls) == 2:  # the second fsync is the directory's
            raise _Boom("dir fsync failed")
        real_fsync(fd)

    monkeypatch.setattr(atomic.os, "fsync", fsync)
    with pytest.raises(_Boom):
        atomic_write_bytes(target, b"new")
    assert target.read_bytes() == b"new"
    assert _listing(tmp_path) == ["s.json"]


def test_workbench_re_exports_the_same_functions():
    import ga.atomic

    assert ga.atomic.atomic_write_bytes is atomic_write_bytes
    assert ga.atomic.atomic_write_text is atomic_write_text
