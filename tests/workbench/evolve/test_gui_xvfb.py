"""``workbench evolve`` in a real X window (Xvfb), clicked through with xdotool."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from ga import X, Y, Z, const
from workbench.evolve.session import SESSION_FILE, Session, SessionParams

pytestmark = [pytest.mark.gui, pytest.mark.xdist_group("gui")]

_TOOLS = ("Xvfb", "xdotool")


def _need_tools():
    missing = [t for t in _TOOLS if shutil.which(t) is None]
    if missing:
        # Not a skip: `.ci/system-deps` (run by `make test`) installs them.
        pytest.fail(f"{', '.join(missing)} not installed; run `bash .ci/system-deps` as root")


@pytest.fixture
def xvfb():
    """A fresh X server on a free display number (Xvfb picks it: -displayfd)."""
    _need_tools()
    read, write = os.pipe()
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", "1024x768x24", "-nolisten", "tcp", "-noreset"],
        pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
    )
    os.close(write)
    number = b""
    deadline = time.monotonic() + 20
    while not number.endswith(b"\n") and time.monotonic() < deadline:
        chunk = os.read(read, 16)
        if not chunk:
            break
        number += chunk
    os.close(read)
    if not number.strip():
        proc.kill()
        pytest.fail(f"Xvfb did not start: {proc.stderr.read().decode(errors='replace')[-500:]}")
    display = f":{int(number)}"
    yield display
    proc.terminate()
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()


def _xdotool(display, *args, timeout=30):
    env = dict(os.environ, DISPLAY=display)
    out = subprocess.run(["xdotool", *args], env=env, capture_output=True, text=True, timeout=timeout)
    return out


def _evolve_in_window(display, directory, equations, *, seed, grid, window):
    """Save a session of ``equations`` and start ``workbench evolve`` on it in a real window.

    Returns ``(process, log file)``; the caller ends the process and closes the log.
    """
    Session.from_equations(equations, seed=seed, directory=directory,
                           params=SessionParams(population=len(equations), grid=grid)).save()
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYVISTA_OFF_SCREEN")}
    env.update(DISPLAY=display)
    log = open(directory / "evolve.log", "w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "workbench.cli", "evolve", "--session", str(directory), "--window", window],
        env=env, stdout=log, stderr=subprocess.STDOUT,
    )
    return proc, log


def _wait_for(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.2)
    pytest.fail(f"timed out waiting for {what}")


def test_evolve_in_a_real_window(xvfb, tmp_path):
    from PIL import Image

    equations = [X * X + const("a2", 1.0 + 0.4 * k) * Y * Y + Z * Z - const("a1", 80.0 + 30.0 * k) for k in range(6)]
    proc, log = _evolve_in_window(xvfb, tmp_path, equations, seed=9, grid=16, window="600x400")
    try:
        found = _xdotool(xvfb, "search", "--sync", "--onlyvisible", "--name", "workbench evolve", timeout=90)
        assert found.returncode == 0, open(tmp_path / "evolve.log").read()
        window = found.stdout.split()[0]
        geometry = _xdotool(xvfb, "getwindowgeometry", window).stdout
        assert "600x400" in geometry, geometry
        shots = tmp_path / "screenshots"

        def press(key):
            count = len(os.listdir(shots)) if shots.exists() else 0
            _xdotool(xvfb, "mousemove", "--window", window, "300", "390")
            _xdotool(xvfb, "key", key)
            return count

        # The event loop may start a moment after the window maps: retry the first key.
        def screenshot_taken():
            press("p")
            time.sleep(0.5)
            return shots.exists() and len(os.listdir(shots)) >= 1
        _wait_for(screenshot_taken, 60, "the first screenshot (key p)")
        for index in (4, 0, 2):  # 2 rows x 3 columns of 200 x 200 pixels, y from the top
            row, col = divmod(index, 3)
            _xdotool(xvfb, "mousemove", "--window", window, str(col * 200 + 100), str(row * 200 + 100),
                     "click", "1")
            time.sleep(0.3)
        _wait_for(lambda: json.loads((tmp_path / SESSION_FILE).read_text())["generations"][0]["ranking"]
                  == [4, 0, 2], 30, "the ranking to be autosaved")
        def shot(what):
            """Key p until a new screenshot lands (a key sent while the window re-renders or
            reconfigures can be dropped); the newest file's name (screenshots sort by time)."""
            n = len(os.listdir(shots))
            deadline = time.monotonic() + 45
            while time.monotonic() < deadline:
                press("p")
                try:
                    _wait_for(lambda: len(os.listdir(shots)) > n, 8, what)
                except pytest.fail.Exception:
                    continue
                time.sleep(0.5)  # a second key may still be in the queue: take the last file
                return sorted(os.listdir(shots))[-1]
            pytest.fail(f"timed out waiting for {what}")

        after_name = shot("the second screenshot")
        # Resizing the window re-renders the DSR images at the new subplot size (debounced).
        _xdotool(xvfb, "windowsize", window, "750", "500")
        _wait_for(lambda: "re-rendered the images at 250x250" in open(tmp_path / "evolve.log").read(), 30,
                  "the images to be re-rendered after the resize")
        resized_name = shot("the screenshot after the resize")
        # The wheel zooms every view in (linked cameras) and the DSR images follow.
        _xdotool(xvfb, "mousemove", "--window", window, "375", "125", "click", "4", "click", "4", "click", "4")
        time.sleep(1.5)
        zoomed_name = shot("the screenshot after zooming")
        press("q")
        proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()
        log.close()
    assert proc.returncode == 0, open(tmp_path / "evolve.log").read()

    files = sorted(os.listdir(shots))
    before = np.asarray(Image.open(shots / files[0]).convert("RGB")).astype(int)
    after = np.asarray(Image.open(shots / after_name).convert("RGB")).astype(int)
    resized = np.asarray(Image.open(shots / resized_name).convert("RGB")).astype(int)
    zoomed = np.asarray(Image.open(shots / zoomed_name).convert("RGB")).astype(int)
    assert resized.shape[:2] == zoomed.shape[:2] == (500, 750)
    lit = lambda image: (image[:480].max(axis=2) > 80).mean()  # noqa: E731 - surface pixels
    assert lit(zoomed) > 1.5 * lit(resized)
    assert before.shape == after.shape == (400, 600, 3)
    # Badges sit in the top-right corner of the chosen subplots: those pixels changed, and
    # turned orange (the badge colour); the unchosen subplots' corners did not change.
    for index in range(6):
        row, col = divmod(index, 3)
        box = (slice(row * 200 + 3, row * 200 + 30), slice(col * 200 + 160, col * 200 + 197))
        diff = np.abs(after[box] - before[box]).sum(axis=2) > 60
        orange = (after[box][..., 0] > 180) & (after[box][..., 1] > 110) & (after[box][..., 2] < 80)
        if index in (4, 0, 2):
            assert diff.mean() > 0.15 and orange.mean() > 0.1, index
        else:
            assert diff.mean() == 0, index
    resumed = Session.load(tmp_path)
    assert resumed.current.ranking == [4, 0, 2]


def test_every_subplot_of_a_10x10_grid_in_a_real_window(xvfb, tmp_path):
    # Real X clicks near the corners of all 100 subplots, in a random order: the ranking must
    # come back in exactly that order.
    equations = [X * X + Y * Y + Z * Z - const("a1", 50.0 + 5.0 * k) for k in range(100)]
    proc, log = _evolve_in_window(xvfb, tmp_path, equations, seed=1, grid=8, window="500x400")
    order = [int(i) for i in np.random.default_rng(3).permutation(100)]
    try:
        found = _xdotool(xvfb, "search", "--sync", "--onlyvisible", "--name", "workbench evolve", timeout=90)
        assert found.returncode == 0, open(tmp_path / "evolve.log").read()
        window = found.stdout.split()[0]

        def first_click_lands():  # the event loop may start a moment after the window maps
            _xdotool(xvfb, "mousemove", "--window", window, "3", "3", "click", "1")
            time.sleep(0.5)
            return json.loads((tmp_path / SESSION_FILE).read_text())["generations"][0]["ranking"] == [0]
        _wait_for(first_click_lands, 60, "the first click to be autosaved")
        _xdotool(xvfb, "mousemove", "--window", window, "3", "3", "click", "1")  # unchoose it again
        chain = []
        for k, i in enumerate(order):
            row, col = divmod(i, 10)
            # 50 x 40 pixel subplots; alternate between the four corners, 3 pixels inside.
            x = col * 50 + (3 if k % 2 == 0 else 46)
            y = row * 40 + (3 if (k // 2) % 2 == 0 else 36)
            chain += ["mousemove", "--window", window, str(x), str(y), "click", "1", "sleep", "0.03"]
        _xdotool(xvfb, *chain, timeout=120)
        _wait_for(lambda: json.loads((tmp_path / SESSION_FILE).read_text())["generations"][0]["ranking"]
                  == order, 30, "all 100 clicks to be autosaved in order")
        _xdotool(xvfb, "key", "q")
        proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.kill()
        log.close()
    assert proc.returncode == 0, open(tmp_path / "evolve.log").read()
    assert Session.load(tmp_path).current.ranking == order


def test_has_display_opens_the_display(xvfb, monkeypatch):
    from workbench.evolve.demo import has_display

    monkeypatch.setenv("DISPLAY", xvfb)
    assert has_display()
    monkeypatch.setenv("DISPLAY", ":987654")
    assert not has_display()
