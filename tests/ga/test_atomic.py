"""Atomic writes: a failure at any step leaves the previous file intact and no temporary file."""

from __future__ import annotations

import io
import os
import stat
import threading

import pytest

from ga import atomic
from ga.atomic import atomic_path, atomic_write_bytes, atomic_write_text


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
    # mkstemp makes 0600 files (inspect's old recipe did); a fresh file should follow the umask
    # like open() would.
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
        real_open = os.open

        def open_(name, flags, *a, **k):
            if flags & os.O_CREAT:
                raise _Boom("no space for inode")
            return real_open(name, flags, *a, **k)
        monkeypatch.setattr(atomic.os, "open", open_)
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


# -- permissions and the umask ---------------------------------------------------------------------
@pytest.fixture
def umask():
    """Set the process umask for one test and restore it after."""
    saved = os.umask(0o022)
    os.umask(saved)

    def set_(value):
        os.umask(value)

    yield set_
    os.umask(saved)


def _write_bytes(path):
    atomic_write_bytes(path, b"x")


def _write_by_name(path):
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as handle:
            handle.write(b"x")


@pytest.mark.parametrize("write", [_write_bytes, _write_by_name])
@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664), (0o000, 0o666)])
def test_new_files_get_0666_less_the_umask_like_open(tmp_path, umask, write, mask, mode):
    umask(mask)
    write(tmp_path / "n.txt")
    with open(tmp_path / "plain.txt", "w"):
        pass
    assert stat.S_IMODE(os.stat(tmp_path / "n.txt").st_mode) == mode
    assert stat.S_IMODE(os.stat(tmp_path / "plain.txt").st_mode) == mode


@pytest.mark.parametrize("write", [_write_bytes, _write_by_name])
def test_the_umask_is_never_read_or_changed(tmp_path, monkeypatch, write):
    # Reading the umask means setting it (os.umask returns the old value), which races with
    # other threads creating files: the recipe must not call it at all.
    def umask(*a):
        raise AssertionError("os.umask called")

    monkeypatch.setattr(atomic.os, "umask", umask)
    write(tmp_path / "new.txt")
    write(tmp_path / "new.txt")  # and replacing
    assert (tmp_path / "new.txt").read_bytes() == b"x"


def test_writer_threads_all_get_0644_under_umask_022(tmp_path, umask):
    umask(0o022)
    errors = []

    def worker(k):
        try:
            for i in range(25):
                (_write_bytes if (k + i) % 2 else _write_by_name)(tmp_path / f"t{k}-{i}.bin")
                with open(tmp_path / f"plain{k}-{i}", "w"):
                    pass  # a plain open() on another thread meanwhile must not be affected either
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    modes = {name: stat.S_IMODE(os.stat(tmp_path / name).st_mode) for name in os.listdir(tmp_path)}
    assert len(modes) == 8 * 25 * 2 and set(modes.values()) == {0o644}
    assert os.umask(0o022) == 0o022


# -- atomic_path -----------------------------------------------------------------------------------
def test_atomic_path_yields_a_fresh_name_beside_the_target_ending_in_its_name(tmp_path, umask):
    umask(0o022)
    target = tmp_path / "volume.nii.gz"
    target.write_bytes(b"old")
    with atomic_path(target) as tmp:
        assert os.path.dirname(tmp) == str(tmp_path) and tmp.endswith("volume.nii.gz")
        assert os.path.basename(tmp).startswith(".") and tmp != str(target)
        assert os.path.getsize(tmp) == 0 and stat.S_IMODE(os.stat(tmp).st_mode) == 0o644
        assert target.read_bytes() == b"old"  # nothing replaced yet
        with open(tmp, "wb") as handle:
            handle.write(b"new")
    assert target.read_bytes() == b"new"
    assert _listing(tmp_path) == ["volume.nii.gz"]


def test_atomic_path_keeps_permission_bits_of_an_existing_target(tmp_path):
    target = tmp_path / "p.png"
    target.write_bytes(b"old")
    os.chmod(target, 0o640)
    _write_by_name(target)
    assert stat.S_IMODE(os.stat(target).st_mode) == 0o640 and target.read_bytes() == b"x"


@pytest.mark.parametrize("exc", [_Boom("writer failed"), KeyboardInterrupt(), ValueError("bad data")])
def test_atomic_path_removes_the_temporary_file_when_the_writer_fails(tmp_path, exc):
    target = tmp_path / "mesh.ply"
    target.write_bytes(b"previous")
    with pytest.raises(type(exc)):
        with atomic_path(target) as tmp:
            with open(tmp, "wb") as handle:
                handle.write(b"half a mes")
            raise exc
    assert target.read_bytes() == b"previous"
    assert _listing(tmp_path) == ["mesh.ply"]


def test_atomic_path_when_the_writer_removes_the_file_or_fsync_fails(tmp_path, monkeypatch):
    target = tmp_path / "a.vti"
    target.write_bytes(b"previous")
    with pytest.raises(FileNotFoundError):
        with atomic_path(target) as tmp:
            os.unlink(tmp)
    assert target.read_bytes() == b"previous" and _listing(tmp_path) == ["a.vti"]

    def fsync(fd):
        raise _Boom("fsync failed")

    monkeypatch.setattr(atomic.os, "fsync", fsync)
    with pytest.raises(_Boom):
        _write_by_name(target)
    assert target.read_bytes() == b"previous" and _listing(tmp_path) == ["a.vti"]


def test_atomic_path_refuses_directories_and_names_a_missing_directory(tmp_path):
    with pytest.raises(IsADirectoryError):
        with atomic_path(tmp_path):
            pass
    with pytest.raises(FileNotFoundError, match="does not exist"):
        with atomic_path(tmp_path / "missing" / "x.png"):
            pass
    assert _listing(tmp_path) == []


def test_atomic_path_with_real_name_writers(tmp_path, umask):
    # Writers that choose the format from the extension: Pillow and VTK (through PyVista).
    import numpy as np
    import pyvista as pv
    from PIL import Image

    umask(0o022)
    png, vti = tmp_path / "img.png", tmp_path / "vol.vti"
    with atomic_path(png) as tmp:
        Image.fromarray(np.full((4, 6, 3), 200, np.uint8)).save(tmp)
    grid = pv.ImageData(dimensions=(3, 4, 5))
    grid.point_data["f"] = np.arange(60, dtype=np.float32)
    with atomic_path(vti) as tmp:
        grid.save(tmp)
    assert np.asarray(Image.open(png)).shape == (4, 6, 3)
    np.testing.assert_array_equal(pv.read(vti).point_data["f"], np.arange(60, dtype=np.float32))
    assert _listing(tmp_path) == ["img.png", "vol.vti"]
    assert {stat.S_IMODE(os.stat(p).st_mode) for p in (png, vti)} == {0o644}
