"""Surface meshes: load, clean, remesh, fit a sphere, split cartilage into articular / subchondral.

Implements the mesh preparation of the dissertation (seed section 4.1.1.2 and Appendix B.1.1):

* :func:`load` reads STL / PLY / OBJ into a :class:`trimesh.Trimesh` in millimetres, merges
  duplicate vertices exactly as the seed's ``patchslim`` does (``unique(v, 'rows')``), removes
  zero-area faces (counted, see :class:`LoadReport`) and refuses files that are empty, unreadable,
  not a single triangle mesh, non-finite, or whose size says the units are wrong.
* :func:`remesh` turns a surface into near-uniform triangles of a target edge length (the seed used
  Hypermesh at 1 mm) and reports the achieved edge statistics (:class:`RemeshStats`).
* :func:`fit_sphere`, :func:`split_femoral_cartilage` (sphere rule of B.1.1) and
  :func:`split_patellar_cartilage` (normal rule of B.1.1) separate a closed cartilage solid into
  the articular surface (normals out of the cartilage, toward the opposing body) and the
  subchondral surface.  An open articular sheet passes through as the articular surface.
* :func:`orient_away_from` flips a surface so that its normals point away from a body (bone).

Files on disk are only ever read.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from pfdea.errors import InputError

__all__ = [
    "LoadReport",
    "RemeshStats",
    "load",
    "remesh",
    "edge_stats",
    "fit_sphere",
    "split_femoral_cartilage",
    "split_patellar_cartilage",
    "orient_away_from",
    "SUPPORTED_SUFFIXES",
    "UNIT_SCALE",
]

#: File types :func:`load` reads.
SUPPORTED_SUFFIXES = (".stl", ".ply", ".obj")
#: Millimetres per unit accepted by :func:`load`.
UNIT_SCALE = {"mm": 1.0, "m": 1000.0}
#: A face is degenerate when its area is below this fraction of the squared bounding-box diagonal.
DEGENERATE_AREA_REL = 1e-12
#: Largest bounding-box extent (mm) below which a file said to be in mm is taken to be in metres.
MM_MIN_EXTENT = 1.0
#: Largest bounding-box extent (in metres, as read) above which a file said to be in m is in mm.
M_MAX_EXTENT = 2.0


@dataclass(frozen=True)
class LoadReport:
    """What :func:`load` did to a file (also stored as ``mesh.metadata["pfdea_load"]``).

    Attributes
    ----------
    path : str
        The file read.
    units : str
        Units the file was declared to be in (``"mm"`` or ``"m"``).
    scale : float
        Factor applied to the coordinates to get millimetres.
    n_vertices_read, n_faces_read : int
        Sizes as stored in the file (an STL stores 3 vertices per face).
    n_duplicate_vertices_merged : int
        Vertices removed by exact duplicate merging (the seed's ``patchslim``).
    n_degenerate_faces_removed : int
        Zero-area faces (area < ``DEGENERATE_AREA_REL`` x bbox diagonal squared, or a repeated
        vertex) removed; their indices refer to the faces as read.
    degenerate_faces : numpy.ndarray
        Indices (in the file's face order) of the removed faces.
    is_watertight, is_winding_consistent : bool
        Properties of the cleaned mesh.
    """

    path: str
    units: str
    scale: float
    n_vertices_read: int
    n_faces_read: int
    n_duplicate_vertices_merged: int
    n_degenerate_faces_removed: int
    degenerate_faces: np.ndarray = field(repr=False)
    is_watertight: bool = False
    is_winding_consistent: bool = False

    def as_dict(self) -> dict:
        """Plain-``dict`` form (JSON-friendly; the face indices become a list)."""
        d = asdict(self)
        d["degenerate_faces"] = [int(i) for i in self.degenerate_faces]
        return d


def _read_single_mesh(path: Path) -> trimesh.Trimesh:
    """Read ``path`` with trimesh (no processing) and return its one triangle mesh."""
    try:
        loaded = trimesh.load(str(path), file_type=path.suffix.lower().lstrip("."), process=False)
    except Exception as err:  # trimesh raises many types for corrupt files
        raise InputError(f"{path}: could not be read as {path.suffix.lower()} ({type(err).__name__}: {err})") from err
    if isinstance(loaded, trimesh.Scene):
        meshes = [g for g in loaded.geometry.values() if isinstance(g, trimesh.Trimesh)]
        if len(loaded.geometry) == 0:
            raise InputError(f"{path}: file holds no geometry (empty or unreadable)")
        if len(meshes) != 1 or len(loaded.geometry) != 1:
            raise InputError(
                f"{path}: file holds a scene with {len(loaded.geometry)} geometries "
                f"({len(meshes)} triangle meshes); pfdea needs exactly one triangle mesh per file"
            )
        loaded = meshes[0]
    if not isinstance(loaded, trimesh.Trimesh):
        raise InputError(f"{path}: not a triangle mesh (trimesh read a {type(loaded).__name__})")
    return loaded


def _merge_exact(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge bit-identical vertices (MATLAB ``unique(v,'rows')``), keeping first-seen order."""
    _, first, inverse = np.unique(vertices, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(first, kind="stable")  # unique rows sorted by first occurrence
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return vertices[first[order]], rank[inverse][faces]


def load(path, units: str = "mm", degenerate: str = "remove", return_report: bool = False):
    """Load an STL, PLY or OBJ surface as a :class:`trimesh.Trimesh` in millimetres.

    Duplicate vertices are merged exactly (the seed's ``patchslim``), zero-area faces are removed
    (or refused, ``degenerate="error"``) and the result is checked for the usual mistakes.  The file
    is never modified.  Face order follows the file, less the removed faces; vertex order follows
    first occurrence.

    Parameters
    ----------
    path : str or pathlib.Path
        The file to read (``.stl``, ``.ply`` or ``.obj``).
    units : {"mm", "m"}
        Units the file's coordinates are in; ``"m"`` multiplies them by 1000.
    degenerate : {"remove", "error"}
        What to do with zero-area faces: drop them (count in the report) or raise.
    return_report : bool
        Also return a :class:`LoadReport`.

    Returns
    -------
    mesh : trimesh.Trimesh
        In mm, with ``mesh.metadata["pfdea_load"]`` holding the report as a dict.
    report : LoadReport
        Only when ``return_report`` is true.

    Raises
    ------
    InputError
        Missing, empty or unreadable file; unsupported suffix; not a single triangle mesh; no faces;
        NaN / inf coordinates; degenerate faces with ``degenerate="error"``; all faces degenerate;
        a file declared in mm whose largest extent is below 1 mm (it is in metres) or declared in m
        whose largest extent is above 2 m (it is in mm); unknown ``units``.

    Examples
    --------
    >>> import tempfile, os, trimesh
    >>> from pfdea.mesh import load
    >>> path = os.path.join(tempfile.mkdtemp(), "ball.stl")
    >>> _ = trimesh.creation.icosphere(radius=0.02).export(path)   # a 20 mm ball written in metres
    >>> mesh, report = load(path, units="m", return_report=True)
    >>> round(float(mesh.extents.max()), 3), report.n_degenerate_faces_removed
    (40.0, 0)
    """
    path = Path(path)
    if units not in UNIT_SCALE:
        raise InputError(f"{path}: unknown units {units!r}; use one of {sorted(UNIT_SCALE)}")
    if degenerate not in ("remove", "error"):
        raise InputError(f"degenerate={degenerate!r}: use 'remove' or 'error'")
    if not path.exists():
        raise InputError(f"{path}: file not found")
    if not path.is_file():
        raise InputError(f"{path}: not a file")
    if path.suffix.lower() not in SUPPORTED_SUFFIXES:
        raise InputError(f"{path}: unsupported file type {path.suffix!r}; use one of {SUPPORTED_SUFFIXES}")
    if path.stat().st_size == 0:
        raise InputError(f"{path}: file is empty")

    raw = _read_single_mesh(path)
    vertices = np.asarray(raw.vertices, dtype=np.float64)
    faces = np.asarray(raw.faces, dtype=np.int64)
    if len(faces) == 0 or len(vertices) == 0:
        raise InputError(f"{path}: file holds no triangles (empty or not a surface mesh)")
    if not np.isfinite(vertices).all():
        bad = int((~np.isfinite(vertices)).any(axis=1).sum())
        raise InputError(f"{path}: {bad} vertices have NaN or infinite coordinates")

    scale = UNIT_SCALE[units]
    extent = float(np.ptp(vertices, axis=0).max())
    if units == "mm" and extent < MM_MIN_EXTENT:
        raise InputError(
            f"{path}: largest bounding-box extent is {extent:.4g} but units='mm'; "
            f"this looks like a file in metres: load it with units='m'"
        )
    if units == "m" and extent > M_MAX_EXTENT:
        raise InputError(
            f"{path}: largest bounding-box extent is {extent:.4g} m with units='m'; "
            f"this looks like a file in millimetres: load it with units='mm'"
        )
    vertices = vertices * scale

    n_vertices_read = len(vertices)
    vertices, faces = _merge_exact(vertices, faces)
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    diag = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    is_degenerate = repeated | (area <= DEGENERATE_AREA_REL * diag**2)
    degenerate_idx = np.flatnonzero(is_degenerate)
    if len(degenerate_idx) and degenerate == "error":
        raise InputError(
            f"{path}: {len(degenerate_idx)} degenerate (zero-area) faces, first ones {degenerate_idx[:5].tolist()}; "
            f"pass degenerate='remove' to drop them"
        )
    if len(degenerate_idx) == len(faces):
        raise InputError(f"{path}: all {len(faces)} faces are degenerate (zero area)")
    keep = ~is_degenerate
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces[keep], process=False)
    mesh.remove_unreferenced_vertices()

    report = LoadReport(
        path=str(path),
        units=units,
        scale=scale,
        n_vertices_read=n_vertices_read,
        n_faces_read=len(faces),
        n_duplicate_vertices_merged=n_vertices_read - len(vertices),
        n_degenerate_faces_removed=len(degenerate_idx),
        degenerate_faces=degenerate_idx,
        is_watertight=bool(mesh.is_watertight),
        is_winding_consistent=bool(mesh.is_winding_consistent),
    )
    mesh.metadata["pfdea_load"] = report.as_dict()
    mesh.metadata["file_name"] = path.name
    return (mesh, report) if return_report else mesh


# --------------------------------------------------------------------------------------------
# remeshing


@dataclass(frozen=True)
class RemeshStats:
    """Achieved quality of :func:`remesh`.

    Attributes
    ----------
    target_mm : float
        Requested edge length.
    mean_mm, sd_mm, min_mm, max_mm : float
        Statistics of the unique edge lengths of the result.
    n_faces_in, n_faces_out : int
        Face counts before / after.
    hausdorff_mm : float
        Symmetric Hausdorff distance between the two surfaces, measured from every vertex of each
        to the other surface (exact point-surface distances).
    seconds : float
        Wall time of the remeshing (the distance check excluded).
    """

    target_mm: float
    mean_mm: float
    sd_mm: float
    min_mm: float
    max_mm: float
    n_faces_in: int
    n_faces_out: int
    hausdorff_mm: float
    seconds: float


def edge_stats(mesh: trimesh.Trimesh) -> dict:
    """Mean, SD, min and max of the unique edge lengths of a mesh (mm).

    Examples
    --------
    >>> import trimesh
    >>> from pfdea.mesh import edge_stats
    >>> s = edge_stats(trimesh.creation.box(extents=(1.0, 1.0, 1.0)))
    >>> round(s["min_mm"], 3), round(s["max_mm"], 3)
    (1.0, 1.414)
    """
    lengths = check_mesh(mesh, "mesh").edges_unique_length
    return {"mean_mm": float(lengths.mean()), "sd_mm": float(lengths.std()),
            "min_mm": float(lengths.min()), "max_mm": float(lengths.max())}


def _is_real(value) -> bool:
    """A plain real number (not a string, bool or array)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def check_mesh(mesh, name: str = "mesh") -> trimesh.Trimesh:
    """Return ``mesh`` if it is a usable Trimesh (faces, finite vertices); else raise InputError naming ``name``.

    Examples
    --------
    >>> import trimesh
    >>> check_mesh(trimesh.creation.box()).is_watertight
    True
    """
    if not isinstance(mesh, trimesh.Trimesh):
        raise InputError(f"{name}: expected a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0:
        raise InputError(f"{name}: mesh has no faces")
    if not np.isfinite(mesh.vertices).all():
        raise InputError(f"{name}: mesh has NaN or infinite vertex coordinates")
    return mesh


def remesh(mesh: trimesh.Trimesh, edge_mm: float, iterations: int = 10, return_stats: bool = False):
    """Remesh a surface to near-uniform triangles with a target edge length.

    Isotropic remeshing of Botsch & Kobbelt (2004) as implemented in gpytoolbox
    (``remesh_botsch``: edge splits, collapses, valence-improving flips and tangential smoothing,
    every vertex projected back onto the input surface).  Open sheets and closed solids both work;
    on an open sheet the boundary vertices are kept fixed (gpytoolbox's rule), so boundary edges
    longer than the target are split first (``trimesh.remesh.subdivide_to_size``).  Coarsening a
    sheet far below its original resolution therefore leaves denser triangles along the rim.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Input surface, mm.  Must be edge-manifold.
    edge_mm : float
        Target edge length (mm), > 0.
    iterations : int
        Remeshing iterations (10 is plenty for a near-uniform result).
    return_stats : bool
        Also return :class:`RemeshStats` (achieved edge statistics and Hausdorff distance).

    Returns
    -------
    remeshed : trimesh.Trimesh
    stats : RemeshStats
        Only when ``return_stats`` is true.

    Raises
    ------
    InputError
        Not a mesh, empty, non-finite, non-manifold, or a bad ``edge_mm`` / ``iterations``.

    Examples
    --------
    >>> import trimesh
    >>> from pfdea.mesh import remesh
    >>> ball = trimesh.creation.icosphere(subdivisions=3, radius=10.0)
    >>> fine, stats = remesh(ball, 1.0, return_stats=True)
    >>> bool(abs(stats.mean_mm - 1.0) < 0.1 and fine.is_watertight)
    True
    """
    import time

    mesh = check_mesh(mesh, "mesh")
    if not _is_real(edge_mm) or not np.isfinite(edge_mm) or edge_mm <= 0:
        raise InputError(f"edge_mm={edge_mm!r}: must be a positive finite number (mm)")
    if int(iterations) < 1:
        raise InputError(f"iterations={iterations!r}: must be >= 1")
    if edge_mm < 1e-4 * mesh.scale:
        raise InputError(f"edge_mm={edge_mm!r}: far too small for a mesh of size {mesh.scale:.3g} mm")
    try:
        import warnings

        with warnings.catch_warnings():  # gpytoolbox's package import emits numpy/scipy deprecation noise
            warnings.simplefilter("ignore", DeprecationWarning)
            from gpytoolbox import remesh_botsch
    except ImportError as err:  # pragma: no cover - dependency missing
        raise ImportError("pfdea.mesh.remesh needs gpytoolbox (pip install gpytoolbox)") from err

    t0 = time.perf_counter()
    work = mesh
    boundary = trimesh.grouping.group_rows(np.sort(mesh.edges, axis=1), require_count=1)
    if len(boundary):
        if mesh.edges_unique_length.max() > edge_mm:
            v, f = trimesh.remesh.subdivide_to_size(mesh.vertices, mesh.faces, max_edge=edge_mm)
            work = trimesh.Trimesh(v, f, process=True)
    try:
        v, f = remesh_botsch(np.array(work.vertices, dtype=np.float64), np.array(work.faces, dtype=np.int32),
                             int(iterations), float(edge_mm), True)
    except ValueError as err:
        raise InputError(f"mesh: cannot be remeshed ({err}); repair it first (non-manifold edges)") from err
    out = trimesh.Trimesh(vertices=v, faces=f, process=False)
    out.remove_unreferenced_vertices()
    seconds = time.perf_counter() - t0
    if not return_stats:
        return out
    from pfdea.thickness import closest_point_on_surface

    _, d_out, _ = closest_point_on_surface(mesh, out.vertices)
    _, d_in, _ = closest_point_on_surface(out, mesh.vertices)
    e = edge_stats(out)
    stats = RemeshStats(target_mm=float(edge_mm), n_faces_in=len(mesh.faces), n_faces_out=len(out.faces),
                        hausdorff_mm=float(max(d_out.max(), d_in.max())), seconds=seconds, **e)
    return out, stats


# --------------------------------------------------------------------------------------------
# sphere fit and the articular / subchondral split (seed App. B.1.1)


def fit_sphere(points) -> tuple[np.ndarray, float]:
    """Least-squares sphere through points (the seed's ``SphereFit``), linear algebraic fit.

    Solves ``|p|^2 = 2 c . p + (r^2 - |c|^2)`` for the centre ``c`` and radius ``r`` in the least-squares
    sense (exact for points on a sphere).

    Parameters
    ----------
    points : (n, 3) array_like
        At least 4 points, not all in one plane.

    Returns
    -------
    center : (3,) numpy.ndarray
    radius : float

    Raises
    ------
    InputError
        Fewer than 4 points, NaN/inf, or points (nearly) coplanar (no unique sphere).

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.mesh import fit_sphere
    >>> c, r = fit_sphere([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, -1]])
    >>> np.round(c, 9).tolist(), round(r, 9)
    ([0.0, 0.0, 0.0], 1.0)
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"points: expected an (n, 3) array, got shape {p.shape}")
    if len(p) < 4:
        raise InputError(f"points: a sphere needs at least 4 points, got {len(p)}")
    if not np.isfinite(p).all():
        raise InputError("points: contains NaN or infinite values")
    centred = p - p.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[0] == 0 or sv[2] <= 1e-9 * sv[0]:
        raise InputError("points: all points lie in one plane (or line); no unique sphere fits them")
    scale = sv[0] / np.sqrt(len(p))
    q = centred / scale  # conditioning: centred, unit spread
    A = np.column_stack([2.0 * q, np.ones(len(q))])
    x, *_ = np.linalg.lstsq(A, np.einsum("ij,ij->i", q, q), rcond=None)
    c = x[:3]
    r2 = x[3] + c @ c
    if r2 <= 0:
        raise InputError("points: the least-squares sphere is degenerate (negative squared radius)")
    return c * scale + p.mean(axis=0), float(np.sqrt(r2) * scale)


def _incenters(mesh: trimesh.Trimesh) -> np.ndarray:
    """Triangle incentres (MATLAB ``incenter``), weights = opposite edge lengths."""
    tri = mesh.triangles
    a = np.linalg.norm(tri[:, 1] - tri[:, 2], axis=1)
    b = np.linalg.norm(tri[:, 2] - tri[:, 0], axis=1)
    c = np.linalg.norm(tri[:, 0] - tri[:, 1], axis=1)
    w = np.column_stack([a, b, c])
    return np.einsum("ij,ijk->ik", w, tri) / w.sum(axis=1, keepdims=True)


def _face_subset(mesh: trimesh.Trimesh, faces: np.ndarray, role: str) -> trimesh.Trimesh:
    """New mesh of the given faces (order kept), with ``metadata['pfdea_parent_faces']``."""
    faces = np.asarray(faces, dtype=np.int64)
    used, inverse = np.unique(mesh.faces[faces], return_inverse=True)
    sub = trimesh.Trimesh(vertices=mesh.vertices[used], faces=inverse.reshape(-1, 3), process=False)
    sub.metadata.update({k: v for k, v in mesh.metadata.items() if k == "file_name"})
    sub.metadata["pfdea_parent_faces"] = faces
    sub.metadata["pfdea_role"] = role
    return sub


def _flipped(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """A new mesh with every face's winding reversed (``Trimesh.invert`` can keep stale cached normals)."""
    out = trimesh.Trimesh(vertices=mesh.vertices.copy(), faces=mesh.faces[:, ::-1].copy(), process=False)
    out.metadata.update(mesh.metadata)
    return out


def _rewound(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """A new mesh with consistent winding (``trimesh.repair.fix_winding`` on a fresh copy)."""
    out = trimesh.Trimesh(vertices=mesh.vertices.copy(), faces=mesh.faces.copy(), process=False)
    out.metadata.update(mesh.metadata)
    trimesh.repair.fix_winding(out)
    return trimesh.Trimesh(vertices=out.vertices, faces=out.faces, process=False, metadata=dict(out.metadata))


def _outward_solid(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Copy of a (nearly) closed solid with consistent winding and normals pointing outward."""
    out = _rewound(mesh)
    return _flipped(out) if out.volume < 0 else out


def _is_sheet(mesh: trimesh.Trimesh, sheet) -> bool:
    if sheet is None:
        return not mesh.is_watertight
    return bool(sheet)


def _orient_sheet(mesh: trimesh.Trimesh, outward_score: np.ndarray) -> trimesh.Trimesh:
    """Copy of an open sheet, consistently wound, flipped so the area-weighted score is positive.

    ``outward_score`` is computed for the sheet's current normals (per face); flipping negates it.
    """
    out = _rewound(mesh)
    turned = np.einsum("ij,ij->i", mesh.face_normals, out.face_normals) < 0  # faces fix_winding turned over
    score = np.where(turned, -outward_score, outward_score)
    return _flipped(out) if np.sum(out.area_faces * score) < 0 else out


def split_femoral_cartilage(mesh: trimesh.Trimesh, sheet: bool | None = None):
    """Split femoral cartilage into articular and subchondral surfaces by the sphere rule (B.1.1).

    A sphere is fitted to all vertices (:func:`fit_sphere`).  For each face, with ``u`` the unit
    vector from its incentre to the sphere centre, ``normal . u < 0`` (the normal points away from
    the centre, "anti-parallel") marks an articular face and ``>= 0`` a subchondral face, exactly
    as the seed's code (``Center_to_IC_dotval < 0``).  A closed solid is first given outward normals,
    so the articular faces' normals point out of the cartilage, toward the patella.

    An open sheet (``sheet=None`` and the mesh is not watertight, like the Lenhart femur) is taken
    to be the articular surface already: it is returned whole, consistently wound and flipped, if
    needed, so that (area-weighted) its normals point away from the fitted centre; the subchondral
    surface is then ``None``.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Femoral cartilage, mm.
    sheet : bool, optional
        Force the sheet (True) or solid (False) treatment; default: sheet unless watertight.

    Returns
    -------
    articular : trimesh.Trimesh
        ``metadata["pfdea_parent_faces"]`` gives the face indices in ``mesh``.
    subchondral : trimesh.Trimesh or None

    Examples
    --------
    >>> import trimesh
    >>> from pfdea.mesh import split_femoral_cartilage
    >>> outer = trimesh.creation.icosphere(subdivisions=3, radius=22.0)
    >>> inner = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    >>> _ = inner.invert()                     # the cavity's normals face the centre
    >>> solid = trimesh.util.concatenate([outer, inner])
    >>> art, sub = split_femoral_cartilage(solid, sheet=False)
    >>> len(art.faces) == len(outer.faces) and len(sub.faces) == len(inner.faces)
    True
    """
    mesh = check_mesh(mesh, "mesh")
    center, _ = fit_sphere(mesh.vertices)
    if _is_sheet(mesh, sheet):
        to_center = center - _incenters(mesh)
        score = -np.einsum("ij,ij->i", mesh.face_normals, to_center)  # > 0: points away from centre
        return _orient_sheet(mesh, score), None
    solid = _outward_solid(mesh)
    to_center = center - _incenters(solid)
    to_center /= np.linalg.norm(to_center, axis=1, keepdims=True)
    dot = np.einsum("ij,ij->i", solid.face_normals, to_center)
    articular = np.flatnonzero(dot < 0)
    subchondral = np.flatnonzero(dot >= 0)
    if len(articular) == 0 or len(subchondral) == 0:
        raise InputError(
            f"mesh: the sphere rule put {len(articular)} faces on the articular side and "
            f"{len(subchondral)} on the subchondral side; is this a femoral cartilage solid?"
        )
    return _face_subset(solid, articular, "articular"), _face_subset(solid, subchondral, "subchondral")


def _unit_axis(axis) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64)
    if a.shape != (3,) or not np.isfinite(a).all() or np.linalg.norm(a) == 0:
        raise InputError(f"axis={axis!r}: must be a finite, non-zero 3-vector")
    return a / np.linalg.norm(a)


def split_patellar_cartilage(mesh: trimesh.Trimesh, axis, threshold: float = -0.3, sheet: bool | None = None):
    """Split patellar cartilage into articular and subchondral surfaces by the normal rule (B.1.1).

    The seed (``SeparateFaces2``) keeps a face as articular when the component of its unit normal
    along the primary anterior-posterior axis is greater than ``threshold`` (-0.3) and as
    subchondral otherwise.  ``axis`` is that direction, pointing from the patella toward the femur
    (the way the articular surface faces; in the seed the MR frame's y-axis, in the Lenhart
    patella frame ``-x``).  A closed solid is first given outward normals, so the articular normals
    point out of the cartilage, toward the femur.

    An open sheet (``sheet=None`` and not watertight) is returned whole as the articular surface,
    consistently wound and flipped, if needed, so that its normals (area-weighted) point along
    ``axis``; the subchondral surface is ``None``.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Patellar cartilage, mm.
    axis : (3,) array_like
        Direction from the patella toward the femur (normalised here).
    threshold : float
        Cut on ``normal . axis`` (in (-1, 1)); default -0.3 as in the seed.
    sheet : bool, optional
        Force the sheet (True) or solid (False) treatment; default: sheet unless watertight.

    Returns
    -------
    articular : trimesh.Trimesh
    subchondral : trimesh.Trimesh or None

    Examples
    --------
    >>> import trimesh
    >>> from pfdea.mesh import split_patellar_cartilage
    >>> slab = trimesh.creation.box(extents=(30.0, 40.0, 3.0))   # femur along -z
    >>> art, sub = split_patellar_cartilage(slab, axis=[0, 0, -1])
    >>> len(art.faces), len(sub.faces)   # bottom + 4 sides vs top
    (10, 2)
    """
    mesh = check_mesh(mesh, "mesh")
    a = _unit_axis(axis)
    if not _is_real(threshold) or not np.isfinite(threshold) or not -1.0 < threshold < 1.0:
        raise InputError(f"threshold={threshold!r}: must be a number in (-1, 1)")
    if _is_sheet(mesh, sheet):
        return _orient_sheet(mesh, mesh.face_normals @ a), None
    solid = _outward_solid(mesh)
    component = solid.face_normals @ a
    articular = np.flatnonzero(component > threshold)
    subchondral = np.flatnonzero(component <= threshold)
    if len(articular) == 0 or len(subchondral) == 0:
        raise InputError(
            f"mesh: the normal rule put {len(articular)} faces on the articular side and "
            f"{len(subchondral)} on the subchondral side; check axis={a.round(3).tolist()}"
        )
    return _face_subset(solid, articular, "articular"), _face_subset(solid, subchondral, "subchondral")


def orient_away_from(mesh: trimesh.Trimesh, body) -> trimesh.Trimesh:
    """Copy of a surface, consistently wound and flipped so its normals point away from a body.

    For each face, ``s = normal . (centre - q)`` with ``q`` the closest point of ``body`` (exact
    closest point on its surface when ``body`` is a mesh, nearest point when it is a point set).
    The copy is flipped when the area-weighted sum of ``s`` is negative.  Use it to make an
    articular sheet's normals point out of the cartilage (away from its bone).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Surface to orient (for example an articular cartilage sheet).
    body : trimesh.Trimesh or (n, 3) array_like
        What the normals should point away from (the bone).

    Returns
    -------
    trimesh.Trimesh
        Oriented copy; the input is not modified.

    Examples
    --------
    >>> import trimesh
    >>> from pfdea.mesh import orient_away_from
    >>> bone = trimesh.creation.icosphere(radius=20.0)
    >>> sheet = trimesh.creation.icosphere(radius=22.0)
    >>> _ = sheet.invert()                               # normals now point at the bone
    >>> fixed = orient_away_from(sheet, bone)
    >>> bool((fixed.face_normals * fixed.triangles_center).sum(axis=1).min() > 0)
    True
    """
    mesh = check_mesh(mesh, "mesh")
    centres = mesh.triangles_center
    if isinstance(body, trimesh.Trimesh):
        from pfdea.thickness import closest_point_on_surface

        q, _, _ = closest_point_on_surface(check_mesh(body, "body"), centres)
    else:
        pts = np.asarray(body, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0 or not np.isfinite(pts).all():
            raise InputError(f"body: expected a mesh or a non-empty finite (n, 3) point array, got shape {pts.shape}")
        from scipy.spatial import cKDTree

        q = pts[cKDTree(pts).query(centres)[1]]
    score = np.einsum("ij,ij->i", mesh.face_normals, centres - q)
    return _orient_sheet(mesh, score)
