"""The README's Python example runs as printed, and its Quick start holds exactly two commands."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README.read_text(encoding="utf-8"), re.S)


def test_python_example_runs_and_renders_the_torus():
    (code,) = _blocks("python")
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
