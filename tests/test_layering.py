"""The house is layered (issue 11, part 2): a layer never imports the layers above it.

    cli -> evolve, studies -> vtk -> render -> imaging -> errors;  ga, dsr below all of workbench

``ga`` and ``dsr`` import neither each other nor VTK, PyVista or ``workbench``; ``evolve`` and
``studies`` are siblings and do not import each other.  Three checks:

- each layer, imported in a fresh interpreter, has pulled nothing from a higher layer into
  ``sys.modules`` (what an import really costs and drags in);
- every import statement of every module, also those inside functions, names only the module's
  own layer or lower ones (what ``sys.modules`` cannot see: imports that run later);
- no import cycles, by the logic of the project's checker (``import_cycles.py`` of the shared
  tools, copied here so that the test runs on any machine): every import statement counts.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("ga", "dsr", "workbench")

#: Layer of each part of the house, lowest first: a module may import its own part and the parts
#: of lower layers.  ``render`` sits above ``imaging`` because it encodes PNGs and draws text and
#: sheets with it; ``evolve`` and ``studies`` share a layer, so neither may import the other.
LAYERS = {
    "workbench.errors": 1,
    "workbench.imaging": 2,
    "workbench.render": 3,
    "workbench.vtk": 4,
    "workbench.evolve": 5,
    "workbench.studies": 5,
    "workbench.cli": 6,
}
#: What nothing in ``ga`` or ``dsr`` may pull in.
FOREIGN = ("vtk", "vtkmodules", "pyvista", "workbench")


def _modules(package: str) -> list[str]:
    """Every module of ``package`` (a dotted name), from the source tree."""
    base = ROOT.joinpath(*package.split("."))
    if base.with_suffix(".py").is_file():
        return [package]
    out = []
    for path in sorted(base.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        name = ".".join(rel.parts).removesuffix(".__init__")
        if name.endswith("__main__"):
            continue  # runs the command line when imported
        out.append(name)
    return out


def _part(module: str) -> str | None:
    """The layer key of a ``workbench`` module (``workbench.vtk.bridge`` → ``workbench.vtk``)."""
    parts = module.split(".")
    if parts[0] != "workbench" or len(parts) < 2:
        return None
    key = ".".join(parts[:2])
    return key if key in LAYERS else None


def _may_import(importer: str, imported: str) -> bool:
    return importer == imported or LAYERS[imported] < LAYERS[importer]


def _imported_in_fresh_interpreter(modules: list[str]) -> list[str]:
    code = (
        "import importlib, json, sys\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module(m)\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         cwd=ROOT, timeout=300, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


# -- 1. sys.modules after importing each layer -------------------------------------------------------
@pytest.mark.parametrize("layer", sorted(LAYERS, key=LAYERS.get))
def test_a_layer_pulls_in_nothing_from_the_layers_above_it(layer):
    loaded = _imported_in_fresh_interpreter(_modules(layer))
    assert set(_modules(layer)) <= set(loaded)
    above = sorted({m for m in loaded if _part(m) and not _may_import(layer, _part(m))})
    assert above == [], f"importing {layer} pulled in {above}"


@pytest.mark.parametrize("package, other", [("ga", "dsr"), ("dsr", "ga")])
def test_ga_and_dsr_pull_in_no_vtk_pyvista_workbench_or_each_other(package, other):
    loaded = _imported_in_fresh_interpreter(_modules(package))
    foreign = sorted(m for m in loaded if m.split(".")[0] in FOREIGN + (other,))
    assert foreign == [], f"importing {package} pulled in {foreign}"


def test_import_dsr_stays_free_of_numba():
    # numba costs ~0.5 s to import: the kernels load it on first use, not `import dsr`.
    loaded = _imported_in_fresh_interpreter(["dsr", "ga"])
    assert "dsr.rendering" in loaded and not [m for m in loaded if m.split(".")[0] == "numba"]


# -- 2. every import statement, also inside functions -----------------------------------------------
def _import_targets(module: str, path: Path):
    """``(line, target)`` of every import in the file; a relative import is made absolute."""
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            yield node.lineno, target
            for alias in node.names:
                yield node.lineno, f"{target}.{alias.name}"


def _path_of(module: str) -> Path:
    base = ROOT.joinpath(*module.split("."))
    return base / "__init__.py" if base.is_dir() else base.with_suffix(".py")


def _static_violations(part: str) -> list[str]:
    found = set()
    for module in _modules(part):
        path = _path_of(module)
        for line, target in _import_targets(module, path):
            if part in ("ga", "dsr"):
                other = "dsr" if part == "ga" else "ga"
                if target.split(".")[0] in FOREIGN + (other,):
                    found.add(f"{path.relative_to(ROOT)}:{line} imports {target}")
                continue
            imported = _part(target)
            if imported is not None and not _may_import(part, imported):
                found.add(f"{path.relative_to(ROOT)}:{line} imports {imported}")
    return sorted(found)


@pytest.mark.parametrize("part", [
    "ga", "dsr",
    *sorted(LAYERS, key=LAYERS.get),
])
def test_no_import_statement_reaches_a_higher_layer(part):
    assert _static_violations(part) == []


def test_the_static_check_sees_imports_inside_functions(tmp_path, monkeypatch):
    # The check must catch what sys.modules cannot: a lazy import of a higher layer.
    fake = tmp_path / "workbench" / "imaging"
    fake.mkdir(parents=True)
    (tmp_path / "workbench" / "__init__.py").write_text("")
    (fake / "__init__.py").write_text("")
    (fake / "lazy.py").write_text("def f():\n    from workbench.vtk import bridge\n    from ..cli import main\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert _static_violations("workbench.imaging") == [
        "workbench/imaging/lazy.py:2 imports workbench.vtk",
        "workbench/imaging/lazy.py:3 imports workbench.cli",
    ]


# -- 3. no import cycles ----------------------------------------------------------------------------
def import_cycles(packages=PACKAGES, root: Path | None = None) -> list[list[str]]:
    """The strongly connected components (size > 1) of the module import graph of ``packages``.

    The logic of ``/work/shared/tools/import_cycles.py``: every import statement counts, also
    inside functions; package ``__init__`` files are left out (re-exports are not cycles of ideas).
    Iterative Tarjan, so that no recursion limit applies.
    """
    root = ROOT if root is None else root
    files = {}
    for package in packages:
        for path in sorted((root / package).rglob("*.py")):
            name = ".".join(path.relative_to(root).with_suffix("").parts).removesuffix(".__init__")
            files[name] = path
    graph = {}
    for module, path in files.items():
        if path.name == "__init__.py":
            continue
        deps = set()
        for _line, target in _import_targets(module, path):
            while target and target not in files:
                target = target.rpartition(".")[0]
            if target and target != module and files[target].name != "__init__.py":
                deps.add(target)
        graph[module] = sorted(deps)
    index, low, on_stack, stack, cycles = {}, {}, set(), [], []
    for start in graph:
        if start in index:
            continue
        work = [(start, 0)]
        while work:
            v, i = work.pop()
            if i == 0:
                index[v] = low[v] = len(index)
                stack.append(v)
                on_stack.add(v)
            edges = graph.get(v, [])
            if i < len(edges):
                work.append((v, i + 1))
                w = edges[i]
                if w not in index:
                    work.append((w, 0))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            if low[v] == index[v]:
                component = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    component.append(w)
                    if w == v:
                        break
                if len(component) > 1:
                    cycles.append(sorted(component))
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[v])
    return sorted(cycles)


def _cycles_touching(prefix: str) -> list[list[str]]:
    return [c for c in import_cycles() if any(m == prefix or m.startswith(prefix + ".") for m in c)]


@pytest.mark.parametrize("part", [
    "ga", "dsr",
    *sorted(LAYERS, key=LAYERS.get),
])
def test_no_import_cycles(part):
    assert _cycles_touching(part) == []


def test_the_cycle_checker_finds_cycles_also_through_function_level_imports(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from .a import f\n")  # a re-export: no cycle
    (pkg / "a.py").write_text("from . import b\ndef f():\n    return b\n")
    (pkg / "b.py").write_text("def g():\n    from .c import h\n    return h\n")
    (pkg / "c.py").write_text("def h():\n    import pkg.a\n")
    (pkg / "d.py").write_text("import pkg.a\n")
    assert import_cycles(["pkg"], root=tmp_path) == [["pkg.a", "pkg.b", "pkg.c"]]
