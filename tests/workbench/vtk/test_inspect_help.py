"""The inspector's ``h`` help overlay: every key it has, shown over the mesh and the images."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.vtk.inspect import EXPORT_KEYS, HELP_KEYS, VIEW_KEY, Inspector, InspectState
from workbench.vtk.validate import resolve_source

pytestmark = pytest.mark.gui


def _press(plotter, key: str) -> None:
    iren = plotter.iren.interactor
    iren.SetKeySym(key)
    iren.SetKeyCode(key if len(key) == 1 else "\0")
    iren.KeyPressEvent()


def test_h_shows_and_hides_the_keys_over_every_view(tmp_path):
    state = InspectState(resolve_source("torus", grid=24), export_dir=tmp_path)
    inspector = Inspector(state, off_screen=True, window_size=(420, 360))
    pl = inspector.plotter
    try:
        pl.show(auto_close=False)
        plain = pl.screenshot(return_img=True).astype(int)
        assert not inspector.help_text.GetVisibility()
        _press(pl, "h")
        assert inspector.help_text.GetVisibility()
        text = inspector.help_text.GetInput()
        for key in [VIEW_KEY, "h", "q", *EXPORT_KEYS]:
            assert key in text, key
        helped = pl.screenshot(return_img=True).astype(int)
        assert np.abs(helped - plain).sum(axis=2).astype(bool).mean() > 0.05  # it shows
        assert state.view == "dsr"  # the inspector opens on the live DSR view
        _press(pl, VIEW_KEY)  # over the mesh too: the text is on the top layer
        assert state.view == "mesh" and inspector.help_text.GetVisibility()
        _press(pl, "h")
        assert not inspector.help_text.GetVisibility()
        assert [k for k, _ in HELP_KEYS].count("h") == 1
    finally:
        inspector.close()
