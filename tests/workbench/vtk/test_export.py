"""The print path: closed, manifold, outward meshes of library and bred surfaces, in mm."""

from __future__ import annotations

import math
import numpy as np
import pytest
import pyvista as pv

import dsr
from ga import compile_expr, library
from ga.breed import crossover, mutate
from workbench.cli import main
from workbench.vtk.export import MeshReport, export_mesh, mesh_report, printable_mesh, solid_mesh
from workbench.vtk.renderers import contour_mesh


def face_normals_and_centres(mesh):
    faces = np.asarray(mesh.faces).reshape(-1, 4)[:, 1:]
    p = np.asarray(mesh.points, float)
    a, b, c = p[faces[:, 0]], p[faces[:, 1]], p[faces[:, 2]]
    n = np.cross(b - a, c - a)
    return n / np.linalg.norm(n, axis=1, keepdims=True), (a + b + c) / 3.0


def bred_surfaces(count=14, grid=36):
    """Seeded offspring of library surfaces (crossovers and mutations), the ones with a solid."""
    names = list(library.LIBRARY)
    out = []
    seed = 0
    while len(out) < count:
        rng = np.random.default_rng(seed)
        a, b = rng.choice(len(names), 2, replace=False)
        first, second = library.get(names[a]), library.get(names[b])
        expr = crossover(first.expr, second.expr, rng)[0] if seed % 2 else mutate(first.expr, rng)
        vol = dsr.voxelise(compile_expr(expr), grid, first.domain or dsr.DEFAULT_DOMAIN)
        v = np.asarray(vol.values)
        if (v < 0).any() and (v > 0).any():
            out.append((seed, vol))
        seed += 1
    return out


def test_mesh_report_finds_holes_flips_and_non_manifold_edges():
    cube = pv.Cube().triangulate().clean()
    good = mesh_report(cube)
    assert good.watertight and good.open_edges == 0 and good.volume == pytest.approx(1.0)
    assert not mesh_report(cube.flip_faces()).watertight  # inward: negative volume
    assert mesh_report(cube.flip_faces()).volume == pytest.approx(-1.0)
    holed = cube.remove_cells([0])
    assert mesh_report(holed).open_edges == 3
    faces = np.asarray(cube.faces).reshape(-1, 4).copy()
    faces[0, 1:] = faces[0, [1, 3, 2]]  # one triangle turned over
    flipped = mesh_report(pv.PolyData(cube.points, faces=faces.ravel()))
    assert flipped.inconsistent_edges == 3 and not flipped.watertight
    twice = pv.PolyData(cube.points, faces=np.concatenate([cube.faces, faces[1]]))
    assert mesh_report(twice).non_manifold_edges == 3


@pytest.mark.parametrize("name", sorted(library.LIBRARY))
def test_every_library_surface_exports_watertight(name):
    surface = library.get(name)
    vol = dsr.voxelise(compile_expr(surface.expr), 40, surface.domain or dsr.DEFAULT_DOMAIN)
    mesh = printable_mesh(vol, surface.iso, size_mm=50.0)
    mesh.points = np.asarray(mesh.points, np.float32)  # what STL keeps
    report = mesh_report(mesh)
    assert report.watertight, report.text("mm")
    assert max(report.extent) == pytest.approx(50.0, rel=1e-6)
    assert np.asarray(mesh.points).min() >= 0.0


def test_bred_surfaces_cut_by_the_box_are_closed():
    surfaces = bred_surfaces()
    cut = 0
    for seed, vol in surfaces:
        naive = mesh_report(contour_mesh(vol, 0.0))
        cut += naive.open_edges > 0
        report = mesh_report(solid_mesh(vol, 0.0))
        assert report.watertight, f"seed {seed}: {report.text()}"
        # Volume: within a cell layer of the count of inside samples times a cell.
        inside = np.count_nonzero(np.asarray(vol.values) < 0) * np.prod(vol.spacing)
        box = np.prod([hi - lo for lo, hi in vol.bounds])
        assert 0 < report.volume <= box * 1.01
        assert abs(report.volume - inside) < 0.25 * box, seed
    assert cut >= 4  # the test covers surfaces the box really cuts


def test_torus_volume_and_outward_normals():
    torus = library.get("torus")
    vol = dsr.voxelise(compile_expr(torus.expr), 60, torus.domain or dsr.DEFAULT_DOMAIN)
    mesh = solid_mesh(vol, torus.iso)
    a, b = 12.0, 5.0  # the library torus: tube radius b about a circle of radius a
    assert mesh_report(mesh).volume == pytest.approx(2 * math.pi**2 * a * b * b, rel=0.02)
    normals, centres = face_normals_and_centres(mesh)
    # Outward: away from the tube's core circle.
    core = centres.copy()
    core[:, 2] = 0.0
    radial = np.linalg.norm(core[:, :2], axis=1, keepdims=True)
    core[:, :2] *= a / radial
    assert (np.einsum("ij,ij->i", normals, centres - core) > 0).mean() > 0.999


def test_caps_close_the_cut_flat_and_face_outward():
    # A sphere larger than its box: the solid is the box with its corners rounded off.
    vol = dsr.voxelise(lambda x, y, z: x * x + y * y + z * z - 1.3**2, 30, ((-1, 1),) * 3)
    mesh = solid_mesh(vol, 0.0)
    report = mesh_report(mesh)
    assert report.watertight
    naive = mesh_report(contour_mesh(vol, 0.0))
    assert naive.open_edges > 0
    normals, centres = face_normals_and_centres(mesh)
    on_cap = np.abs(centres).max(axis=1) > 1.0  # beyond the box face: a cap triangle
    assert on_cap.sum() > 100
    axis = np.argmax(np.abs(centres[on_cap]), axis=1)
    outward = np.sign(centres[on_cap][np.arange(on_cap.sum()), axis])
    # Caps and their rims (cap vertex to the face's own vertices, 1e-3 of a cell apart in depth).
    assert (normals[on_cap][np.arange(on_cap.sum()), axis] * outward > 0.99).all()
    # Flat: every vertex beyond the box lies 1e-3 of a cell beyond it.
    p = np.abs(np.asarray(mesh.points))
    beyond = p[p > 1.0 + 1e-9]
    np.testing.assert_allclose(beyond, 1.0 + 1e-3 * vol.spacing[0], rtol=1e-6)  # float32 points


def test_nan_and_inf_samples_and_ties_stay_printable():
    x, y, z = np.meshgrid(*(np.linspace(-1, 1, 24),) * 3, indexing="ij")
    f = x * x + y * y + z * z - 0.6
    f[3:6, 3:9, 10:14] = np.nan
    f[12, 12, 12] = -np.inf
    f[0, :, :] = np.inf
    f[np.abs(f) < 0.05] = 0.0  # many samples exactly on the iso value
    vol = dsr.Volume(f, origin=(-1, -1, -1), spacing=(2 / 23,) * 3)
    mesh = printable_mesh(vol, 0.0, size_mm=30.0)
    mesh.points = np.asarray(mesh.points, np.float32)
    assert mesh_report(mesh).watertight


def test_inside_above_exports_the_complement():
    vol = dsr.voxelise(lambda x, y, z: x * x + y * y + z * z - 0.5, 20, ((-1, 1),) * 3)
    below = mesh_report(solid_mesh(vol, 0.0)).volume
    above = mesh_report(solid_mesh(vol, 0.0, inside="above")).volume
    assert below + above == pytest.approx(8.0, rel=0.01)
    assert below == pytest.approx(4 / 3 * math.pi * 0.5**1.5, rel=0.03)


def _read_back(path) -> pv.PolyData:
    if path.suffix == ".3mf":  # VTK reads no 3MF: trimesh, the writer's library, reads it back
        import trimesh

        solid = trimesh.load(path, force="mesh")
        faces = np.column_stack([np.full(len(solid.faces), 3), solid.faces]).ravel()
        return pv.PolyData(np.asarray(solid.vertices), faces)
    return pv.read(path)


@pytest.mark.parametrize("ext", ["stl", "ply", "obj", "3mf"])
def test_written_files_read_back_watertight_in_mm(tmp_path, ext):
    path, report = export_mesh("torus", tmp_path / f"torus.{ext}", size_mm=40.0, grid=32)
    assert isinstance(report, MeshReport) and report.watertight
    back = _read_back(path)
    again = mesh_report(back)
    assert again.watertight, again.text()
    assert max(again.extent) == pytest.approx(40.0, rel=1e-5)
    assert again.triangles == report.triangles


def test_refusals(tmp_path, monkeypatch):
    import workbench.vtk.export as export

    with pytest.raises(ValueError, match="no solid"):
        export_mesh("sphere", tmp_path / "a.stl", iso=-1e9)
    vol = dsr.voxelise(lambda x, y, z: x, 30)
    monkeypatch.setattr(export, "MAX_EXPORT_SAMPLES", 31**3)  # 32³ padded samples: one too many
    with pytest.raises(ValueError, match="too large"):
        solid_mesh(vol, 0.0)
    with pytest.raises(ValueError, match="size_mm"):
        printable_mesh(dsr.voxelise(lambda x, y, z: x, 8), 0.0, size_mm=-1)


def test_cli_export(tmp_path, capsys):
    out = tmp_path / "heart.stl"
    assert main(["export", "heart", "--grid", "30", "--size-mm", "25", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "watertight" in text and "0 open" in text and "mm" in text
    assert mesh_report(pv.read(out)).watertight
    assert main(["export", "heart", "--grid", "30", "-o", str(tmp_path / "heart.3mf")]) == 0
    assert _read_back(tmp_path / "heart.3mf").n_cells > 0 and "watertight" in capsys.readouterr().out
    assert main(["export", "heart", "-o", str(tmp_path / "heart.xyz")]) == 2
    assert "unknown mesh format" in capsys.readouterr().err
    assert main(["export", "sphere", "--iso", "-1e9", "-o", str(tmp_path / "none.stl")]) == 2
    assert "no solid" in capsys.readouterr().err
    assert not (tmp_path / "none.stl").exists()
