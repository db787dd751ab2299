"""Suite-wide settings: off-screen VTK, deterministic Hypothesis profiles."""

from __future__ import annotations

import os

# Off-screen before anything imports PyVista; multisampling off so that software (llvmpipe) and
# hardware OpenGL give the same pixels.
os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")

from hypothesis import HealthCheck, settings  # noqa: E402

settings.register_profile(
    "ci",
    deadline=None,
    derandomize=True,  # the same examples on every run: a red CI is reproducible
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    print_blob=True,
)
settings.register_profile("dev", deadline=None, max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


def pytest_configure(config):
    try:
        import pyvista as pv
    except ImportError:  # pragma: no cover - pyvista is a runtime dependency
        return
    pv.OFF_SCREEN = True
    pv.global_theme.multi_samples = 0
    pv.global_theme.anti_aliasing = None
