"""The print path: a closed, manifold, outward-oriented mesh of a surface, in millimetres.

A bred surface is usually cut by the sampling box, and its contour then has holes where the box
cuts it.  A printer needs a solid, so the mesh made here is the boundary of

    solid = {f < iso} ∩ box

(``inside="above"`` takes ``{f > iso}`` instead).  How:

1. The grid is padded with one layer of samples that are certainly outside the solid, so the
   contour of the padded grid is closed: where the solid reaches the box face, the contour
   crosses the edges into the pad layer.
2. Undefined samples (NaN) count as outside; infinite ones are clamped to finite values.
3. Samples within ``1e-3`` of their neighbourhood's variation of ``iso`` are moved just outside:
   a sample on the iso value puts the vertices of all its cut edges on one point, and the
   zero-area triangles there stop being manifold once a file format or slicer merges
   vertices by position.  The surface moves by at most ~10⁻³ of a cell there.
4. ``vtkFlyingEdges3D`` contours the padded grid: one vertex per cut edge, triangles from
   VTK's marching-cubes case table, which is crack-free – a closed 2-manifold.
5. The pad values are chosen per sample so that every vertex of a cap lies ``1e-3`` of a cell
   outside its box face: the caps are flat.  (Exactly on the face, the vertices a sample on a
   box edge gets from its two faces would be one point, and the triangles between them
   degenerate.)
6. The winding is made outward (a positive enclosed volume), the mesh translated to positive
   coordinates and scaled so that its largest extent is ``size_mm`` millimetres.

:func:`mesh_report` checks what a printer needs – no open edges, every edge shared by exactly
two triangles, each in opposite directions (consistent orientation), no zero-area triangles,
positive volume – and is run on every export.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pyvista as pv
import vtk

from dsr import Volume
from ga.atomic import atomic_path

__all__ = ["EXPORT_FORMATS", "MeshReport", "mesh_report", "solid_mesh", "printable_mesh",
           "write_mesh", "export_mesh", "MAX_EXPORT_SAMPLES"]

#: File formats :func:`write_mesh` writes, by extension.
EXPORT_FORMATS = ("stl", "ply", "obj", "3mf")
#: The padded grid (float64) and the contour are held in memory: larger grids are refused.
MAX_EXPORT_SAMPLES = 520 ** 3
_TIE = 1e-3
_CAP = 1e-3


@dataclass(frozen=True)
class MeshReport:
    """What :func:`mesh_report` found.

    Attributes
    ----------
    triangles, vertices : int
    open_edges : int
        Edges used by one triangle (holes).
    non_manifold_edges : int
        Edges used by more than two triangles.
    inconsistent_edges : int
        Edges whose two triangles run along them in the same direction (orientation flips).
    degenerate_triangles : int
        Triangles of zero area (or with a repeated vertex).
    volume : float
        Enclosed (signed) volume in the mesh's units cubed; > 0 when the winding is outward.
    extent : (3,) float
        Size of the bounding box.
    """

    triangles: int
    vertices: int
    open_edges: int
    non_manifold_edges: int
    inconsistent_edges: int
    degenerate_triangles: int
    volume: float
    extent: tuple[float, float, float]

    @property
    def watertight(self) -> bool:
        """Closed, manifold, consistently and outward oriented, no degenerate triangles."""
        return (self.triangles > 0 and self.open_edges == 0 and self.non_manifold_edges == 0
                and self.inconsistent_edges == 0 and self.degenerate_triangles == 0
                and self.volume > 0)

    def text(self, unit: str = "") -> str:
        u = f" {unit}" if unit else ""
        x, y, z = self.extent
        verdict = "watertight" if self.watertight else "NOT watertight"
        cubed = f"{u}³" if unit else ""
        return (f"{self.triangles} triangles, {verdict}: {self.open_edges} open, "
                f"{self.non_manifold_edges} non-manifold, {self.inconsistent_edges} flipped edges, "
                f"{self.degenerate_triangles} degenerate triangles; volume {self.volume:.6g}{cubed}, "
                f"size {x:.4g} × {y:.4g} × {z:.4g}{u}")

    def as_dict(self) -> dict:
        return asdict(self) | {"watertight": self.watertight}


def _triangles(mesh: pv.PolyData) -> np.ndarray:
    if mesh.n_cells == 0:
        return np.empty((0, 3), np.int64)
    if not mesh.is_all_triangles:
        mesh = mesh.triangulate()
    return np.asarray(mesh.faces, np.int64).reshape(-1, 4)[:, 1:]


def mesh_report(mesh: pv.PolyData, *, merge: bool = True) -> MeshReport:
    """Check a triangle mesh for printing.

    Parameters
    ----------
    mesh : pyvista.PolyData
        Triangles (other polygons are triangulated first).
    merge : bool, default: True
        Merge vertices at identical positions first, as STL readers and slicers do (STL
        stores every triangle's corners separately).

    Returns
    -------
    MeshReport
    """
    faces = _triangles(mesh)
    points = np.asarray(mesh.points, np.float64)
    if merge and len(points):
        # Exactly coincident vertices become one (no tolerance: that is what a reader does).
        points, inverse = np.unique(points, axis=0, return_inverse=True)
        faces = inverse.reshape(-1)[faces]
    n = faces.shape[0]
    if n == 0:
        return MeshReport(0, int(mesh.n_points), 0, 0, 0, 0, 0.0, (0.0, 0.0, 0.0))
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    m = np.int64(max(len(points), 1))  # an edge (i, j) as the integer i·m + j
    undirected = np.sort(directed, axis=1)
    _, uses = np.unique(undirected[:, 0] * m + undirected[:, 1], return_counts=True)
    _, directed_uses = np.unique(directed[:, 0] * m + directed[:, 1], return_counts=True)
    a, b, c = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    cross = np.cross(b - a, c - a)
    area2 = np.linalg.norm(cross, axis=1)
    scale = float(np.ptp(points, axis=0).max()) or 1.0
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    degenerate = int(np.count_nonzero(repeated | (area2 <= 1e-14 * scale * scale)))
    volume = float(np.einsum("ij,ij->", a, np.cross(b, c)) / 6.0)
    return MeshReport(
        triangles=int(n), vertices=int(len(np.unique(faces))),
        open_edges=int(np.count_nonzero(uses == 1)),
        non_manifold_edges=int(np.count_nonzero(uses > 2)),
        inconsistent_edges=int(np.count_nonzero(directed_uses > 1)),
        degenerate_triangles=degenerate, volume=volume,
        extent=tuple(float(v) for v in np.ptp(points, axis=0)),
    )


def _padded_field(volume: Volume, iso: float, inside: str) -> np.ndarray:
    """The samples as values ``g`` with the solid at ``g < 0``, ties moved outside, padded by
    one outside layer that puts every cap vertex ``_CAP`` of a cell beyond its box face
    (module notes, steps 1–3); float64, Fortran order."""
    values = np.asarray(volume.values, np.float64)
    g = values - iso if inside == "below" else iso - values
    finite = np.isfinite(g)
    big = float(np.abs(g[finite]).max()) if finite.any() else 1.0
    big = max(big, 1.0)
    g = np.where(np.isnan(g), big, np.clip(g, -big, big))  # NaN: outside; ±inf: clamped
    # Each sample's largest difference to a neighbour: the scale of "on the iso value" there.
    spread = np.zeros_like(g)
    for axis in range(3):
        d = np.abs(np.diff(g, axis=axis))
        lo = [slice(None)] * 3
        hi = [slice(None)] * 3
        lo[axis] = slice(0, -1)
        hi[axis] = slice(1, None)
        spread[tuple(lo)] = np.maximum(spread[tuple(lo)], d)
        spread[tuple(hi)] = np.maximum(spread[tuple(hi)], d)
    tie = np.abs(g) < _TIE * spread
    g[tie] = _TIE * spread[tie]
    g[g == 0.0] = big  # a flat field at the iso value: nothing to cut
    padded = np.full(tuple(n + 2 for n in g.shape), big, dtype=np.float64, order="F")
    padded[1:-1, 1:-1, 1:-1] = g
    # A pad sample faces exactly one boundary sample b across a grid edge.  For b inside
    # (g_b < 0) the contour crosses that edge at t = -g_b / (pad - g_b); pad = -g_b (1/t - 1)
    # puts every cap vertex at t = _CAP: flat caps just outside the box, and the two vertices
    # a sample on a box edge gets (one per face) stay _CAP·√2 of a cell apart.
    inner = [slice(1, -1)] * 3
    for axis in range(3):
        for pad_index, boundary in ((0, 0), (-1, -1)):
            face = np.take(g, boundary, axis=axis)
            where = list(inner)
            where[axis] = pad_index
            padded[tuple(where)] = np.where(face < 0.0, -face * (1.0 / _CAP - 1.0), big)
    return padded


def solid_mesh(volume: Volume, iso: float = 0.0, *, inside: str = "below") -> pv.PolyData:
    """The closed boundary of ``{f < iso} ∩ box`` (module notes), in the volume's world units.

    Parameters
    ----------
    volume : dsr.Volume or pyvista.ImageData
    iso : float, default: 0.0
    inside : {"below", "above"}, default: "below"
        Which side of the iso value is solid: ``f < iso`` (the library's surfaces) or ``f > iso``.

    Returns
    -------
    pyvista.PolyData
        Triangles, wound outward; empty when no sample is inside.

    Raises
    ------
    ValueError
        A grid larger than :data:`MAX_EXPORT_SAMPLES` (refused before allocating), a non-finite
        iso value, an unknown ``inside``.
    """
    from workbench.vtk.bridge import as_volume

    volume = as_volume(volume)
    iso = float(iso)
    if not np.isfinite(iso):
        raise ValueError(f"iso must be finite, got {iso}")
    if inside not in ("below", "above"):
        raise ValueError(f"inside must be 'below' or 'above', got {inside!r}")
    shape = tuple(s + 2 for s in volume.shape)
    if int(np.prod(shape, dtype=np.int64)) > MAX_EXPORT_SAMPLES:
        raise ValueError(f"grid {volume.shape} is too large to export (at most "
                         f"{round(MAX_EXPORT_SAMPLES ** (1 / 3))}³ samples); use a smaller grid")
    padded = _padded_field(volume, iso, inside)
    spacing = np.asarray(volume.spacing, np.float64)
    origin = np.asarray(volume.origin, np.float64)
    grid = pv.ImageData(dimensions=shape, spacing=tuple(spacing), origin=tuple(origin - spacing))
    grid.point_data["g"] = padded.ravel(order="F")
    mesh = grid.contour([0.0], scalars="g", method="flying_edges", compute_normals=False,
                        compute_scalars=False)
    if mesh.n_points == 0:
        return mesh
    if mesh_report(mesh, merge=False).volume < 0:
        mesh = mesh.flip_faces() if hasattr(mesh, "flip_faces") else _flipped(mesh)
    return mesh


def _flipped(mesh: pv.PolyData) -> pv.PolyData:
    faces = _triangles(mesh)[:, ::-1]
    return pv.PolyData(np.asarray(mesh.points), faces=np.column_stack([np.full(len(faces), 3), faces]))


def printable_mesh(volume, iso: float = 0.0, *, size_mm: float = 50.0, inside: str = "below") -> pv.PolyData:
    """:func:`solid_mesh` translated to positive coordinates and scaled to millimetres.

    Parameters
    ----------
    size_mm : float, default: 50.0
        Largest extent of the result, in millimetres (> 0).
    """
    size_mm = float(size_mm)
    if not (np.isfinite(size_mm) and size_mm > 0):
        raise ValueError(f"size_mm must be a positive number, got {size_mm}")
    mesh = solid_mesh(volume, iso, inside=inside)
    if mesh.n_points == 0:
        return mesh
    points = np.asarray(mesh.points, np.float64)
    lo = points.min(axis=0)
    extent = float(np.ptp(points, axis=0).max())
    mesh.points = (points - lo) * (size_mm / extent)
    return mesh


def write_mesh(mesh: pv.PolyData, path) -> Path:
    """Write ``mesh`` as STL (binary), PLY (binary), OBJ or 3MF by the extension, atomically.

    The writers write to a temporary name beside ``path`` that replaces it only once complete
    (:func:`ga.atomic.atomic_path`).  3MF (the 3-D printing consortium's format, unit millimetre)
    is written by ``trimesh``.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in EXPORT_FORMATS:
        raise ValueError(f"{path}: unknown mesh format {path.suffix!r}; expected one of "
                         f"{', '.join('.' + f for f in EXPORT_FORMATS)}")
    with atomic_path(path) as scratch:
        if fmt == "obj":
            writer = vtk.vtkOBJWriter()
            writer.SetInputData(mesh)
            writer.SetFileName(scratch)
            if not writer.Write():
                raise OSError(f"could not write {path}")
        elif fmt == "3mf":
            import trimesh  # only for this format

            faces = np.asarray(mesh.faces).reshape(-1, 4)[:, 1:]  # a printable mesh is all triangles
            solid = trimesh.Trimesh(np.asarray(mesh.points, dtype=np.float64), faces, process=False)
            with open(scratch, "wb") as fh:
                fh.write(trimesh.exchange.threemf.export_3MF(solid))
        else:
            mesh.save(scratch, binary=True)
    return path


def export_mesh(source, path, *, iso=None, size_mm: float = 50.0, grid=60, inside: str = "below"):
    """Write a printable mesh of ``source`` and check it.

    Parameters
    ----------
    source : dsr.Volume, pyvista.ImageData, ga.Expr or str
        As :func:`workbench.vtk.plotting.resolve_volume` (library name, file, postfix text).
    path : path
        ``.stl``, ``.ply`` or ``.obj``.
    iso, size_mm, grid, inside
        See :func:`printable_mesh` and :func:`solid_mesh`.

    Returns
    -------
    path : Path
    report : MeshReport
        Of the mesh as written (in millimetres, vertices merged by position).

    Raises
    ------
    ValueError
        No solid at this iso value, or a mesh that fails :func:`mesh_report` (a bug: it is not
        written).
    """
    from workbench.vtk.plotting import resolve_volume

    volume, iso, _ = resolve_volume(source, iso=iso, grid=grid)
    mesh = printable_mesh(volume, iso, size_mm=size_mm, inside=inside)
    if mesh.n_points == 0:
        raise ValueError(f"no solid: no sample is {inside} iso {iso:g}")
    # Check the coordinates the file will hold (STL and PLY store float32).
    check = mesh.copy()
    check.points = np.asarray(mesh.points, np.float32)
    report = mesh_report(check)
    if not report.watertight:
        raise ValueError(f"the mesh is not printable ({report.text('mm')}); not written")
    return write_mesh(mesh, path), report
