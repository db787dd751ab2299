"""The README's Python example runs as printed, and its Quick start holds exactly two commands."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README.read_text(encoding="utf-8"), re.S)


def test_python_example_runs_and_renders_the_torus():
    code = _blocks("python")[0]
    namespace: dict = {}
    exec(compile(code, str(README), "exec"), namespace)
    result = namespace["result"]
    assert result.rgba.shape == (500, 500, 4)
    assert result.counters["hits"] > 10_000  # the torus fills a good part of the frame
    assert np.isfinite(result.depth[result.hit_mask]).all()


def test_quick_start_is_exactly_make_demo_and_make_test():
    text = README.read_text(encoding="utf-8")
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = re.findall(r"```\n(.*?)```", section, re.S)[0].split()
    assert " ".join(commands) == "make demo make test"


def test_pyvista_example_is_python_and_uses_the_front_door():
    # It needs workbench.vtk.plotting.add_dsr (the PyVista front door) and a window to show.
    (code,) = [block for block in _blocks("python") if "import pyvista" in block]
    compile(code, str(README), "exec")
    assert "from workbench.vtk.plotting import add_dsr" in code and "add_dsr(plotter, " in code


def _table(title: str) -> str:
    text = README.read_text(encoding="utf-8")
    return text.split(f"| {title} | |", 1)[1].split("\n\n", 1)[0]


def test_every_command_is_in_the_workflow_table():
    import pkgutil

    from workbench.cli import commands

    text = README.read_text(encoding="utf-8")
    table = text.split("## The workflow", 1)[1].split("\n\n", 1)[1].split("\n\n", 1)[0]
    listed = set(re.findall(r"^\| `workbench (\w+)", table, re.M))
    assert listed == {m.name for m in pkgutil.iter_modules(commands.__path__) if not m.name.startswith("_")}


def test_readme_keys_are_the_windows_keys():
    from workbench.evolve.gui import KEYS
    from workbench.vtk.inspect import EXPORT_KEYS, HELP_KEYS, VIEW_KEY

    names = {"Return": "Enter", "BackSpace": "Backspace", "question": "`?`"}
    evolve = _table("`workbench evolve`")
    for key in KEYS:
        assert (names.get(key) or f"`{key}`") in evolve, key
    documented = set(re.findall(r"`([^`]+)`", evolve))
    assert documented - {"workbench inspect", ".ply", ".vti", ".txt"} <= set(KEYS) | {"?"}
    inspect = _table("`workbench inspect`")
    for key in [VIEW_KEY, *EXPORT_KEYS, *(k for k, _ in HELP_KEYS if len(k) == 1)]:
        assert f"`{key}`" in inspect, key
