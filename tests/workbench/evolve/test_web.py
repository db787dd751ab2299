"""The web page (``workbench serve``, :class:`workbench.evolve.web.WebApp`) over a Session.

The state tests drive the app without a browser; the browser test runs the real command and a
real headless Chromium (Debian's, installed by ``.ci/system-deps``) through Playwright.
"""

from __future__ import annotations

import base64
import io
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from PIL import Image

from workbench.evolve.session import SESSION_FILE, Session, SessionParams
from workbench.evolve.web import WebApp, tile_png_uri

_CHROMIUM = "/usr/bin/chromium"
_PARAMS = SessionParams(population=6, grid=24, tile=96)


def _session(directory=None) -> Session:
    return Session.from_library(["sphere", "torus", "heart", "ellipsoid", "hyperboloid", "goursat"],
                                params=_PARAMS, seed=3, directory=directory)


def _decode(uri: str) -> np.ndarray:
    assert uri.startswith("data:image/png;base64,")
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(uri.split(",", 1)[1]))))


def test_tile_png_uri_round_trips_the_composited_image():
    rgba = np.zeros((5, 7, 4), np.uint8)
    rgba[2, 3] = (200, 100, 50, 255)
    image = _decode(tile_png_uri(rgba))
    assert image.shape == (5, 7, 3)
    assert tuple(image[2, 3]) == (200, 100, 50)
    assert tuple(image[0, 0]) != (0, 0, 0)  # transparent pixels show the grid's background


def test_clicks_rank_one_based_on_the_page_and_breed_autosaves(tmp_path):
    app = WebApp(_session(tmp_path / "s"))
    tiles = app.state.tiles
    assert [t["index"] for t in tiles] == list(range(6))
    assert all(t["rank"] == 0 for t in tiles)
    first_images = [t["src"] for t in tiles]
    assert len(set(first_images)) == 6  # six different surfaces, six different pictures
    for index in (4, 1, 2):
        app.choose(index)
    assert [app.state.tiles[i]["rank"] for i in (4, 1, 2)] == [1, 2, 3]  # badges: 1-based
    assert app.state.chosen == "5, 2, 3"  # tile numbers: 1-based
    saved = json.loads((tmp_path / "s" / SESSION_FILE).read_text())
    assert saved["generations"][0]["ranking"] == [4, 1, 2]  # the file and the API: 0-based
    app.choose(1)  # a second click unchooses
    assert app.selection.ranking == [4, 2]
    app.choose(1)
    child = app.breed()
    assert child is app.session.current and child.parent == 0
    assert app.state.title == "generation 1 (bred from 0)"
    assert app.state.can_back and not app.state.can_forward
    assert all(t["rank"] == 0 for t in app.state.tiles)
    saved = json.loads((tmp_path / "s" / SESSION_FILE).read_text())
    assert len(saved["generations"]) == 2 and saved["current"] == 1
    app.back()
    assert app.session.current_id == 0 and [t["src"] for t in app.state.tiles] == first_images
    assert [app.state.tiles[i]["rank"] for i in (4, 2, 1)] == [1, 2, 3]
    app.forward()
    assert app.session.current_id == 1


def test_breed_without_a_choice_says_why_and_breeds_nothing(tmp_path):
    app = WebApp(_session(tmp_path / "s"))
    assert app.breed() is None
    assert "choose at least one" in app.state.status
    assert len(app.session.generations) == 1


def test_open_3d_shows_the_first_chosen_surface_mesh():
    app = WebApp(_session())
    assert app.open_3d() is None and "choose a surface" in app.state.status
    app.choose(1)  # the torus
    mesh = app.open_3d()
    assert mesh.n_points > 0 and app.state.show3d
    assert app.state.label3d == "generation 0, surface 2"
    xmin, xmax, ymin, ymax, zmin, zmax = mesh.bounds
    assert 15 < xmax < 19 and -19 < xmin < -15 and 4 < zmax < 6  # the paper's torus, ±17 × ±5
    image = app._view_plotter().screenshot(return_img=True)  # noqa: SLF001 - the view's pixels
    assert (np.abs(image.astype(int) - image[0, 0]).sum(axis=2) > 30).mean() > 0.05


# -- the real thing: the command, a real browser -------------------------------------------------
@pytest.fixture
def served(tmp_path):
    """``workbench serve`` on 127.0.0.1 and a free port; it stops by itself after 180 s."""
    directory = tmp_path / "session"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.getcwd(), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen(
        [sys.executable, "-m", "workbench.cli", "serve", "--port", "0", "--session", str(directory),
         "--population", "6", "--grid", "24", "--tile", "120", "--seed", "5", "--exit-after", "180"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    url = proc.stdout.readline().strip()
    if not url.startswith("http://127.0.0.1:"):
        proc.kill()
        pytest.fail(f"serve did not start: {url!r} {proc.stderr.read()[-2000:]}")
    yield url, directory
    proc.terminate()
    try:
        proc.wait(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()


def _orange(image: np.ndarray) -> int:
    """Pixels of the chosen tiles' border and badge colour (#f29e14) below the toolbar."""
    rgb = image[80:, :, :3].astype(int)
    return int((np.abs(rgb - (0xF2, 0x9E, 0x14)).sum(axis=2) < 40).sum())


@pytest.mark.gui
@pytest.mark.xdist_group("browser")
def test_browser_click_three_tiles_breed_and_open_in_3d(served, tmp_path):
    if not os.path.exists(_CHROMIUM):
        # Not a skip: `.ci/system-deps` (run by `make test`) installs Debian's chromium.
        pytest.fail(f"{_CHROMIUM} not installed; run `bash .ci/system-deps` as root")
    from playwright.sync_api import sync_playwright

    url, directory = served
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=_CHROMIUM, headless=True, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1000, "height": 760})
            page.goto(url)
            page.wait_for_selector(".wb-tile img", timeout=60_000)
            tiles = page.locator(".wb-tile")
            assert tiles.count() == 6
            assert page.inner_text("#wb-title").startswith("generation 0")
            page.click("#wb-help")
            assert "order of the clicks is the ranking" in page.locator("#wb-helptext").inner_text()
            page.keyboard.press("Escape")
            page.locator("#wb-helptext").wait_for(state="hidden")
            before = np.asarray(Image.open(io.BytesIO(page.screenshot())))
            assert _orange(before) < 100  # nothing chosen: no border, no badge
            for index in (3, 0, 5):
                tiles.nth(index).click()
            page.wait_for_function("document.querySelectorAll('.wb-badge').length == 3")
            badges = {int(tiles.nth(i).locator(".wb-badge").inner_text()) : i for i in (3, 0, 5)}
            assert badges == {1: 3, 2: 0, 3: 5}
            assert page.locator(".wb-chosen").count() == 3
            assert "4, 1, 6" in page.inner_text("#wb-status")
            chosen = page.screenshot(path=str(tmp_path / "chosen.png"))
            assert _orange(np.asarray(Image.open(io.BytesIO(chosen)))) > _orange(before) + 1500  # borders
            ranking = json.loads((directory / SESSION_FILE).read_text())["generations"][0]["ranking"]
            assert ranking == [3, 0, 5]
            gen0 = [tiles.nth(i).locator("img").get_attribute("src") for i in range(6)]
            page.click("#wb-breed")
            page.wait_for_function("document.querySelector('#wb-title').innerText.startsWith('generation 1')",
                                   timeout=60_000)
            assert page.inner_text("#wb-title") == "generation 1 (bred from 0)"
            assert page.locator(".wb-badge").count() == 0
            gen1 = [tiles.nth(i).locator("img").get_attribute("src") for i in range(6)]
            assert gen1 != gen0
            page.screenshot(path=str(tmp_path / "bred.png"))
            saved = json.loads((directory / SESSION_FILE).read_text())
            assert len(saved["generations"]) == 2 and saved["current"] == 1
            assert saved["generations"][1]["parent"] == 0
            # The 3-D view of a chosen surface of the new generation, rendered on the server.
            tiles.nth(0).click()
            page.click("#wb-3d")
            view = page.locator("#wb-view3d img")
            view.wait_for(timeout=60_000)
            page.wait_for_function(
                "(() => { const i = document.querySelector('#wb-view3d img');"
                " return i && i.complete && i.naturalWidth > 100; })()", timeout=60_000)
            shot = np.asarray(Image.open(io.BytesIO(view.screenshot())))[..., :3].astype(int)
            assert (np.abs(shot - shot[2, 2]).sum(axis=2) > 30).mean() > 0.02  # a surface, not a blank
            page.screenshot(path=str(tmp_path / "view3d.png"))
            page.click("#wb-close3d")
            page.locator("#wb-view3d").wait_for(state="hidden")
            page.click("#wb-back")
            page.wait_for_function("document.querySelector('#wb-title').innerText.startsWith('generation 0')")
            assert page.locator(".wb-badge").count() == 3
        finally:
            browser.close()
    print("screenshots:", tmp_path)


def test_old_generations_keep_their_pictures_not_their_volumes(monkeypatch):
    import workbench.evolve.web as web

    monkeypatch.setattr(web, "_CACHED_VOLUMES", 2)
    app = WebApp(_session())
    for _ in range(3):
        app.choose(1)
        app.breed()
    assert len(app._images) == 4 and len(app._tiles) == 2  # noqa: SLF001 - the caches
    while app.session.back():
        pass
    app._show_current()  # noqa: SLF001
    assert app.session.current_id == 0 and len(app.state.tiles) == 6
    assert app.selection.ranking == [1]  # its ranking came back with it
    mesh = app.open_3d()  # voxelised again for the 3-D view
    assert mesh.n_points > 0
