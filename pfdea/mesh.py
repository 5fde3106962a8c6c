"""Surface meshes: load, clean, remesh, fit a sphere, split cartilage into articular / subchondral.

Implements the mesh preparation of the dissertation (seed section 4.1.1.2 and Appendix B.1.1):

* :func:`load` reads STL / PLY / OBJ into a :class:`trimesh.Trimesh` in millimetres (from mm, cm,
  in or m), merges duplicate vertices exactly as the seed's ``patchslim`` does
  (``unique(v, 'rows')``), removes zero-area faces and duplicated faces (counted, see
  :class:`LoadReport`; duplicated faces also warn) and refuses files that are empty, unreadable,
  not a single triangle mesh, non-finite, or whose size is implausible for the human knee body the
  file name says it holds (naming the unit that would fit: cm, in, m).
* :func:`diagnose` says what a surface is and what is wrong with it (a closed solid, a closed solid
  with holes, an open sheet; duplicated faces, non-manifold edges) and which fix applies;
  :func:`fill_holes` and :func:`remove_duplicate_faces` are those fixes.
* :func:`check_cartilage_size` refuses a surface too small to be a knee cartilage.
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

import re
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from pfdea import _checks
from pfdea.errors import InputError, PfdeaWarning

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
    "check_mesh",
    "MeshDiagnosis",
    "MeshWarning",
    "diagnose",
    "boundary_loops",
    "duplicate_faces",
    "remove_duplicate_faces",
    "fill_holes",
    "check_cartilage_size",
    "check_plausible_size",
    "orientation_advice",
    "guess_anatomy",
    "SUPPORTED_SUFFIXES",
    "UNIT_SCALE",
    "PLAUSIBLE_EXTENT_MM",
    "MIN_CARTILAGE_AREA_MM2",
    "MIN_CARTILAGE_FACES",
]

#: File types :func:`load` reads.
SUPPORTED_SUFFIXES = (".stl", ".ply", ".obj")
#: Millimetres per unit accepted by :func:`load`.
UNIT_SCALE = {"mm": 1.0, "cm": 10.0, "in": 25.4, "m": 1000.0}
#: Plausible largest bounding-box extent (mm) of each human knee body, adult, from MR or CT
#: (a segment of a long bone or the whole bone). A file whose size falls outside is refused by
#: :func:`load` with the unit that would fit. Phantom and Lenhart 2015 sizes: patella 43-45,
#: patellar cartilage 42-44, femoral cartilage 69-71, femur 126-138, tibia 110 mm.
PLAUSIBLE_EXTENT_MM = {
    "patella": (25.0, 80.0),
    "patella_cartilage": (15.0, 70.0),
    "femur": (40.0, 600.0),
    "femur_cartilage": (30.0, 160.0),
    "tibia": (40.0, 550.0),
    "tibia_cartilage": (15.0, 110.0),
    "knee": (5.0, 1000.0),  # any knee body (the name says none)
}
#: A face is degenerate when its area is below this fraction of the squared bounding-box diagonal.
DEGENERATE_AREA_REL = 1e-12
#: Largest bounding-box extent (mm) below which a file said to be in mm is taken to be in metres.
MM_MIN_EXTENT = 1.0
#: Largest bounding-box extent (in metres, as read) above which a file said to be in m is in mm.
M_MAX_EXTENT = 2.0
#: Default smallest cartilage surface (:func:`check_cartilage_size`): 100 mm^2 is a 10 x 10 mm patch,
#: about a tenth of a human patellar articular surface (Lenhart 2015: 1418 mm^2).
MIN_CARTILAGE_AREA_MM2 = 100.0
#: Default fewest faces of a cartilage surface (:func:`check_cartilage_size`).
MIN_CARTILAGE_FACES = 50
#: A face is "two-sided" when a ray along +/- its normal meets another face of the same surface within
#: this distance (mm): true of a closed cartilage solid (its other side lies a thickness away),
#: false of an open articular sheet. Cartilage is at most ~7 mm thick.
TWO_SIDED_MAX_MM = 10.0


class MeshWarning(PfdeaWarning):
    """A mesh was changed or may give wrong numbers (for example duplicated faces were removed)."""


@dataclass(frozen=True)
class LoadReport:
    """What :func:`load` did to a file (also stored as ``mesh.metadata["pfdea_load"]``).

    Attributes
    ----------
    path : str
        The file read.
    units : str
        Units the file was declared to be in (``"mm"``, ``"cm"``, ``"in"`` or ``"m"``).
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
    n_duplicate_faces_removed : int
        Faces that repeated the three vertices of an earlier face (either winding), removed (a
        :class:`MeshWarning` says so): they would count twice in area and contact force.
    duplicate_faces : numpy.ndarray
        Their indices, in the file's face order.
    anatomy : str
        The body the size was checked against (:data:`PLAUSIBLE_EXTENT_MM`), "" when not checked.
    largest_extent_mm : float
        Largest bounding-box extent of the result, mm.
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
    n_duplicate_faces_removed: int = 0
    duplicate_faces: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64), repr=False)
    anatomy: str = ""
    largest_extent_mm: float = float("nan")

    def as_dict(self) -> dict:
        """Plain-``dict`` form (JSON-friendly; the face indices become lists)."""
        d = asdict(self)
        d["degenerate_faces"] = [int(i) for i in self.degenerate_faces]
        d["duplicate_faces"] = [int(i) for i in self.duplicate_faces]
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
    """Merge bit-identical vertices (MATLAB ``unique(v,'rows')``), keeping first-seen order.

    Rows are equal when their coordinates compare equal (so ``-0.0`` and ``0.0`` merge, as in
    MATLAB); each merged vertex keeps its first row.  One stable sort of the rows (a third of the
    time of ``numpy.unique(axis=0)``, which gives the same result).
    """
    order = np.lexsort(vertices.T[::-1])                 # rows by x, then y, then z; ties in file order
    ordered = vertices[order]
    starts = np.r_[True, (ordered[1:] != ordered[:-1]).any(axis=1)]
    group = np.cumsum(starts) - 1                        # sorted row -> its group of equal rows
    first = order[starts]                                # each group's first row in the file
    rank = np.empty(len(first), dtype=np.int64)          # group -> rank by first appearance
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    vertex = np.empty(len(vertices), dtype=np.int64)     # file row -> merged vertex
    vertex[order] = rank[group]
    return vertices[np.sort(first)], vertex[faces]


def guess_anatomy(name) -> str:
    """The knee body a file name points to: a key of :data:`PLAUSIBLE_EXTENT_MM`.

    ``patella``/``patellar``, ``femur``/``femoral``, ``tibia``/``tibial`` in the name (any case),
    with ``_cartilage`` added when it says ``cartilage``; ``"knee"`` when it names none.

    Examples
    --------
    >>> guess_anatomy("femur_cartilage.stl"), guess_anatomy("lenhart2015-R-patella-bone.stl"), guess_anatomy("a.ply")
    ('femur_cartilage', 'patella', 'knee')
    """
    words = re.split(r"[^a-z]+", Path(str(name)).name.lower())
    cartilage = "_cartilage" if any(w.startswith("cartilag") for w in words) else ""
    for body, keys in (("patella", ("patella", "patellar")), ("femur", ("femur", "femoral")),
                       ("tibia", ("tibia", "tibial"))):
        if any(w in keys for w in words):
            return body + cartilage
    return "knee"


def _unit_hint(extent_mm: float, declared: str, lo: float, hi: float) -> str:
    """Which other unit would bring a largest extent into [lo, hi] mm, in words."""
    raw = extent_mm / UNIT_SCALE[declared]
    fits = [u for u in UNIT_SCALE if u != declared and lo <= raw * UNIT_SCALE[u] <= hi]
    words = {"mm": "millimetres", "cm": "centimetres", "in": "inches", "m": "metres"}
    if not fits:
        return "no unit pfdea knows (mm, cm, in, m) makes it plausible: check the file's scale"
    options = " or ".join(f"{words[u]} ({raw * UNIT_SCALE[u]:.4g} mm: units={u!r})" for u in fits)
    return f"this looks like a file in {options}"


def check_plausible_size(mesh, anatomy: str = "knee", name: str = "mesh", units: str = "mm") -> float:
    """Refuse a mesh whose largest extent is implausible for the human knee body it should be.

    Parameters
    ----------
    mesh : trimesh.Trimesh or float
        The mesh in mm (or its largest bounding-box extent, mm).
    anatomy : str
        A key of :data:`PLAUSIBLE_EXTENT_MM` (``"patella"``, ``"femur_cartilage"``, ... or ``"knee"``).
    name : str
        What to call it in the message (the file).
    units : str
        The units the file was read in (named in the message).

    Returns
    -------
    float
        The largest extent (mm).

    Raises
    ------
    InputError
        Outside the range; the message names the unit that would fit (cm, in, m, mm).

    Examples
    --------
    >>> import trimesh
    >>> check_plausible_size(trimesh.creation.box(extents=(40, 35, 20)), "patella")
    40.0
    >>> try:
    ...     check_plausible_size(trimesh.creation.box(extents=(4.0, 3.5, 2.0)), "patella", "p.stl")
    ... except ValueError as err:
    ...     print(err)                                   # doctest: +ELLIPSIS
    p.stl: largest extent 4 mm (read as mm) is implausible for a human patella (25-80 mm); this looks like a file in centimetres (40 mm: units='cm')...
    """
    if anatomy not in PLAUSIBLE_EXTENT_MM:
        raise InputError(f"anatomy={anatomy!r}: use one of {sorted(PLAUSIBLE_EXTENT_MM)}")
    if units not in UNIT_SCALE:
        raise InputError(f"units={units!r}: use one of {sorted(UNIT_SCALE)}")
    extent = float(np.ptp(check_mesh(mesh, name).vertices, axis=0).max()) if isinstance(mesh, trimesh.Trimesh) \
        else float(mesh)
    lo, hi = PLAUSIBLE_EXTENT_MM[anatomy]
    if not lo <= extent <= hi:
        body = "knee body" if anatomy == "knee" else anatomy.replace("_", " ")
        raise InputError(
            f"{name}: largest extent {extent:.4g} mm (read as {units}) is implausible for a human {body} "
            f"({lo:g}-{hi:g} mm); {_unit_hint(extent, units, lo, hi)}. If the size is right, pass "
            f"anatomy=None to pfdea.mesh.load"
        )
    return extent


def duplicate_faces(mesh) -> np.ndarray:
    """Indices of the faces that repeat the three vertices of an earlier face (either winding).

    A duplicated face counts twice in a surface's area and in a contact's area and force.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> box = trimesh.creation.box()
    >>> twice = trimesh.Trimesh(box.vertices, np.vstack([box.faces, box.faces[:3, ::-1]]), process=False)
    >>> duplicate_faces(twice).tolist()
    [12, 13, 14]
    """
    faces = np.asarray(mesh.faces if isinstance(mesh, trimesh.Trimesh) else mesh, dtype=np.int64)
    if len(faces) == 0:
        return np.zeros(0, dtype=np.int64)
    _, first, inverse = np.unique(np.sort(faces, axis=1), axis=0, return_index=True, return_inverse=True)
    return np.flatnonzero(first[inverse.reshape(-1)] != np.arange(len(faces)))


def load(path, units: str = "mm", degenerate: str = "remove", return_report: bool = False,
         anatomy: str | None = "auto", duplicates: str = "remove"):
    """Load an STL, PLY or OBJ surface as a :class:`trimesh.Trimesh` in millimetres.

    Duplicate vertices are merged exactly (the seed's ``patchslim``), zero-area faces are removed
    (or refused, ``degenerate="error"``), duplicated faces are removed with a :class:`MeshWarning`
    (or refused, ``duplicates="error"``), and the result is checked for the usual mistakes, its size
    among them: a human patella, femur or tibia (the body is guessed from the file name, see
    :func:`guess_anatomy`) has a known range of sizes (:data:`PLAUSIBLE_EXTENT_MM`), and a file
    outside it is refused with the unit that would fit (a patella in centimetres reads 4 mm long).
    The file is never modified. Face order follows the file, less the removed faces; vertex order
    follows first occurrence.

    Parameters
    ----------
    path : str or pathlib.Path
        The file to read (``.stl``, ``.ply`` ASCII or binary, or ``.obj``).
    units : {"mm", "cm", "in", "m"}
        Units the file's coordinates are in; they are multiplied by :data:`UNIT_SCALE` (10, 25.4, 1000).
    degenerate : {"remove", "error"}
        What to do with zero-area faces: drop them (count in the report) or raise.
    return_report : bool
        Also return a :class:`LoadReport`.
    anatomy : str or None
        The body to check the size against (a key of :data:`PLAUSIBLE_EXTENT_MM`); ``"auto"``
        (default) guesses it from the file name (``"knee"``, 5-1000 mm, when the name says none);
        None skips the check.
    duplicates : {"remove", "error"}
        What to do with duplicated faces (the same three vertices as an earlier face): drop them
        with a :class:`MeshWarning` (counted in the report) or raise.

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
        NaN / inf coordinates; degenerate or duplicated faces when told to raise; all faces
        degenerate; a file declared in mm whose largest extent is below 1 mm (it is in metres) or
        declared in m whose largest extent is above 2 m (it is in mm); a size implausible for the
        body (the message names the unit that fits); unknown ``units`` or ``anatomy``.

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
    if duplicates not in ("remove", "error"):
        raise InputError(f"duplicates={duplicates!r}: use 'remove' or 'error'")
    body = guess_anatomy(path) if anatomy == "auto" else anatomy
    if body is not None and body not in PLAUSIBLE_EXTENT_MM:
        raise InputError(f"anatomy={anatomy!r}: use 'auto', None or one of {sorted(PLAUSIBLE_EXTENT_MM)}")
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
    kept = np.flatnonzero(~is_degenerate)
    if body is not None:
        used = vertices[np.unique(faces[kept])]
        check_plausible_size(float(np.ptp(used, axis=0).max()), body, str(path), units)
    duplicate_idx = kept[duplicate_faces(faces[kept])]
    if len(duplicate_idx):
        message = (f"{path}: {len(duplicate_idx)} duplicated faces (the same three vertices as an earlier "
                   f"face), first ones {duplicate_idx[:5].tolist()}; they would count twice in area, "
                   f"contact area and force")
        if duplicates == "error":
            raise InputError(message + "; pass duplicates='remove' to drop them")
        warnings.warn(message + ": removed", MeshWarning, stacklevel=2)
        kept = np.setdiff1d(kept, duplicate_idx)
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces[kept], process=False)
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
        n_duplicate_faces_removed=len(duplicate_idx),
        duplicate_faces=duplicate_idx,
        anatomy=body or "",
        largest_extent_mm=float(np.ptp(mesh.vertices, axis=0).max()),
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
    return _checks.mesh(mesh, name)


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
    from pfdea.raycast import closest_point_on_surface

    _, d_out, _ = closest_point_on_surface(mesh, out.vertices)
    _, d_in, _ = closest_point_on_surface(out, mesh.vertices)
    e = edge_stats(out)
    stats = RemeshStats(target_mm=float(edge_mm), n_faces_in=len(mesh.faces), n_faces_out=len(out.faces),
                        hausdorff_mm=float(max(d_out.max(), d_in.max())), seconds=seconds, **e)
    return out, stats


# --------------------------------------------------------------------------------------------
# diagnosis and repair


@dataclass(frozen=True)
class MeshDiagnosis:
    """What a surface is and what is wrong with it (:func:`diagnose`).

    Attributes
    ----------
    shape : str
        ``"closed"`` (watertight once duplicated faces are set aside), ``"closed_with_holes"`` (a
        solid, both sides of the cartilage present, with a few boundary loops) or ``"open_sheet"``
        (one-sided, such as the Lenhart articular sheets).
    n_faces : int
    area_mm2 : float
        Area of the surface, duplicated faces counted once.
    n_duplicate_faces : int
        Faces that repeat an earlier face's three vertices (either winding).
    n_nonmanifold_edges : int
        Edges shared by more than two faces (duplicates set aside).
    holes : tuple of dict
        One per boundary loop, largest first: ``n_edges``, ``length_mm`` (perimeter) and
        ``area_mm2`` (area of the fan that :func:`fill_holes` would put in it).
    two_sided_fraction : float
        Fraction of the sampled faces whose normal ray, one way or the other, meets another face of
        the surface within ``TWO_SIDED_MAX_MM`` (about 1 for a cartilage solid, about 0 for a
        sheet); 1.0 for a closed surface (not measured).
    is_winding_consistent : bool
    problems : tuple of str
        What is wrong, in words (empty when nothing is).
    advice : str
        The fix that applies, naming the function.
    """

    shape: str
    n_faces: int
    area_mm2: float
    n_duplicate_faces: int
    n_nonmanifold_edges: int
    holes: tuple
    two_sided_fraction: float
    is_winding_consistent: bool
    problems: tuple
    advice: str

    @property
    def is_sheet(self) -> bool:
        """An open, one-sided surface with nothing else wrong: usable whole as an articular surface."""
        return self.shape == "open_sheet" and not self.problems


def _edge_counts(faces: np.ndarray):
    """Directed edges of ``faces`` and, for each, how many faces share its undirected edge."""
    edges = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    _, inverse, counts = np.unique(np.sort(edges, axis=1), axis=0, return_inverse=True, return_counts=True)
    return edges, counts[inverse.reshape(-1)]


def boundary_loops(mesh) -> list:
    """The boundary loops (holes or rims) of a surface, largest first.

    Returns
    -------
    list of dict
        ``vertices`` (vertex indices of the loop), ``edges`` (the directed boundary edges, as they
        run in their faces), ``n_edges``, ``length_mm`` and ``area_mm2`` (area of the triangle fan
        from the loop's centroid).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> ball = trimesh.creation.icosphere(subdivisions=2, radius=20.0)
    >>> holed = trimesh.Trimesh(ball.vertices, np.delete(ball.faces, [0, 100], axis=0), process=False)
    >>> [loop["n_edges"] for loop in boundary_loops(holed)]
    [3, 3]
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    mesh = check_mesh(mesh, "mesh")
    faces = np.asarray(mesh.faces, dtype=np.int64)
    edges, counts = _edge_counts(faces)
    boundary = edges[counts == 1]
    if len(boundary) == 0:
        return []
    n = len(mesh.vertices)
    graph = coo_matrix((np.ones(len(boundary)), (boundary[:, 0], boundary[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    edge_label = label[boundary[:, 0]]
    v = np.asarray(mesh.vertices)
    loops = []
    for lab in np.unique(edge_label):
        e = boundary[edge_label == lab]
        verts = np.unique(e)
        c = v[verts].mean(axis=0)
        a, b = v[e[:, 0]] - c, v[e[:, 1]] - c
        loops.append({"vertices": verts, "edges": e, "n_edges": len(e),
                      "length_mm": float(np.linalg.norm(v[e[:, 1]] - v[e[:, 0]], axis=1).sum()),
                      "area_mm2": float(0.5 * np.linalg.norm(np.cross(a, b), axis=1).sum())})
    loops.sort(key=lambda d: (-d["n_edges"], -d["length_mm"]))
    return loops


def _two_sided_fraction(mesh: trimesh.Trimesh, max_mm: float = TWO_SIDED_MAX_MM, n_sample: int = 2000) -> float:
    """Fraction of (sampled) faces whose +n or -n ray meets a non-adjacent face within ``max_mm``."""
    from pfdea.raycast import first_ray_hit

    n = len(mesh.faces)
    idx = np.arange(n) if n <= n_sample else np.sort(np.random.default_rng(0).choice(n, n_sample, replace=False))
    centres = mesh.triangles_center[idx]
    normals = mesh.face_normals[idx]
    ok = np.linalg.norm(normals, axis=1) > 0.5
    idx, centres, normals = idx[ok], centres[ok], normals[ok]
    if len(idx) == 0:
        return 0.0
    eps = 1e-6 * max(1.0, float(mesh.scale))
    faces = np.asarray(mesh.faces)
    hit = np.zeros(len(idx), dtype=bool)
    for sign in (1.0, -1.0):
        d = sign * normals
        t, tri = first_ray_hit(mesh, centres + eps * d, d, max_distance=float(max_mm))
        found = np.isfinite(t) & (tri >= 0)
        shares = (faces[np.where(found, tri, 0)][:, :, None] == faces[idx][:, None, :]).any(axis=(1, 2))
        hit |= found & ~shares
    return float(hit.mean())


def diagnose(mesh, name: str = "mesh") -> MeshDiagnosis:
    """Say what a cartilage (or bone) surface is and what, if anything, is wrong with it.

    A surface that is not watertight is either an **open sheet** (one-sided: an articular surface
    on its own, like the Lenhart 2015 files) or a **closed solid with holes** (both sides of the
    cartilage are there, a few faces are missing). They need different fixes, so they are told
    apart by geometry: from a face of a solid, a ray along the normal one way or the other meets the
    cartilage's other side within a few mm; from a sheet it meets nothing (see
    :attr:`MeshDiagnosis.two_sided_fraction`). Duplicated faces (which also break watertightness)
    and non-manifold edges are counted first.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Surface in mm.
    name : str
        What to call it in :attr:`MeshDiagnosis.problems` and ``advice``.

    Returns
    -------
    MeshDiagnosis

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.mesh import diagnose
    >>> outer = trimesh.creation.icosphere(subdivisions=3, radius=22.0)
    >>> inner = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    >>> solid = trimesh.util.concatenate([outer, inner])          # a 2 mm cartilage shell
    >>> holed = trimesh.Trimesh(solid.vertices, np.delete(solid.faces, [5, 900], axis=0), process=False)
    >>> d = diagnose(holed, "femur_cartilage")
    >>> d.shape, [h["n_edges"] for h in d.holes]
    ('closed_with_holes', [3, 3])
    >>> print(d.advice)      # doctest: +ELLIPSIS
    femur_cartilage: fill the 2 holes with pfdea.mesh.fill_holes(mesh) ...
    """
    mesh = check_mesh(mesh, name)
    dup = duplicate_faces(mesh)
    clean = mesh if len(dup) == 0 else trimesh.Trimesh(
        mesh.vertices, np.delete(np.asarray(mesh.faces), dup, axis=0), process=False)
    edges, counts = _edge_counts(np.asarray(clean.faces, dtype=np.int64))
    n_nonmanifold = len(np.unique(np.sort(edges[counts > 2], axis=1), axis=0)) if (counts > 2).any() else 0
    loops = boundary_loops(clean) if (counts == 1).any() else []
    holes = tuple({k: loop[k] for k in ("n_edges", "length_mm", "area_mm2")} for loop in loops)
    if not holes and n_nonmanifold == 0:
        shape, two_sided = "closed", 1.0
    else:
        two_sided = _two_sided_fraction(clean)
        shape = "closed_with_holes" if two_sided >= 0.5 else "open_sheet"
        if shape == "open_sheet" and not holes:
            shape = "closed"  # non-manifold but without a free edge: a (damaged) closed surface
    problems, fixes = [], []
    if len(dup):
        problems.append(f"{len(dup)} duplicated faces (the same three vertices as an earlier face; "
                        f"they count twice in area and contact force)")
        fixes.append(f"remove the {len(dup)} duplicated faces with pfdea.mesh.remove_duplicate_faces(mesh) "
                     f"(pfdea.mesh.load removes them from files)")
    if n_nonmanifold:
        problems.append(f"{n_nonmanifold} non-manifold edges (shared by more than two faces)")
        fixes.append("repair the non-manifold edges in a mesh editor (MeshLab: 'Repair non manifold "
                     "edges') and export it again")
    if shape == "closed_with_holes":
        sizes = ", ".join(str(h["n_edges"]) for h in holes[:8]) + (", ..." if len(holes) > 8 else "")
        total = sum(h["area_mm2"] for h in holes)
        problems.append(f"a closed cartilage solid (both sides present, {100 * two_sided:.0f}% of faces "
                        f"face another within {TWO_SIDED_MAX_MM:g} mm) with {len(holes)} "
                        f"hole{'s' if len(holes) != 1 else ''} (boundary loops of {sizes} edges, "
                        f"{total:.3g} mm^2 in all), not an open articular sheet")
        fixes.append(f"fill the {len(holes)} hole{'s' if len(holes) != 1 else ''} with "
                     f"pfdea.mesh.fill_holes(mesh) and split it as a solid (or pass sheet=False to split "
                     f"it with its holes); orienting it (orient_away_from) cannot help, it has two sides")
    if fixes:
        advice = f"{name}: " + "; then ".join(fixes)
    elif shape == "open_sheet":
        advice = (f"{name}: an open articular sheet ({len(holes)} boundary loop"
                  f"{'s' if len(holes) != 1 else ''}): use it whole as the articular surface; "
                  f"pfdea.mesh.orient_away_from(mesh, bone) points its normals out of the cartilage")
    else:
        advice = f"{name}: a closed surface; nothing to fix"
    return MeshDiagnosis(shape=shape, n_faces=len(mesh.faces), area_mm2=float(clean.area),
                         n_duplicate_faces=len(dup), n_nonmanifold_edges=n_nonmanifold,
                         holes=holes, two_sided_fraction=float(two_sided),
                         is_winding_consistent=bool(clean.is_winding_consistent),
                         problems=tuple(problems), advice=advice)


def orientation_advice(mesh, name: str = "articular", bone_name: str = "bone") -> str:
    """The fix for an articular surface whose normals point into the cartilage, by what it really is.

    Flipping (:func:`orient_away_from`) fixes an inside-out sheet, but not a closed cartilage solid
    (its two sides point opposite ways whichever way it is flipped), a solid with holes taken for a
    sheet, or a surface with duplicated faces; for those the advice names the fix that applies.

    Examples
    --------
    >>> import trimesh
    >>> sheet = trimesh.creation.icosphere(subdivisions=3, radius=22.0)   # one-sided, closed around a bone
    >>> orientation_advice(sheet)
    'the surface is inside out: fix it with pfdea.mesh.orient_away_from(articular, bone)'
    """
    mesh = check_mesh(mesh, name)
    d = diagnose(mesh, name)
    if d.problems:
        return "; ".join(d.problems) + f". Fix: {d.advice.split(': ', 1)[1]}"
    if d.shape == "closed" and _two_sided_fraction(mesh) >= 0.5:
        return (f"{name} is a closed cartilage solid (both of its sides), not an articular surface: split it "
                f"first with pfdea.mesh.split_femoral_cartilage or split_patellar_cartilage")
    return f"the surface is inside out: fix it with pfdea.mesh.orient_away_from({name}, {bone_name})"


def remove_duplicate_faces(mesh) -> trimesh.Trimesh:
    """Copy of a surface without its duplicated faces (the first of each set is kept).

    ``metadata["pfdea_parent_faces"]`` gives the kept faces' indices in ``mesh``.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> box = trimesh.creation.box()
    >>> twice = trimesh.Trimesh(box.vertices, np.vstack([box.faces, box.faces]), process=False)
    >>> fixed = remove_duplicate_faces(twice)
    >>> len(fixed.faces), fixed.is_watertight
    (12, True)
    """
    mesh = check_mesh(mesh, "mesh")
    keep = np.setdiff1d(np.arange(len(mesh.faces)), duplicate_faces(mesh))
    out = trimesh.Trimesh(vertices=mesh.vertices.copy(), faces=np.asarray(mesh.faces)[keep], process=False)
    out.metadata.update({k: v for k, v in mesh.metadata.items() if k == "file_name"})
    out.metadata["pfdea_parent_faces"] = keep
    return out


def _simple_cycles(edges: np.ndarray) -> list:
    """Split directed boundary edges (each running as in its face) into simple cycles.

    A hole whose rim touches itself at a vertex (three faces cut from around a fourth) is one
    boundary loop but two cycles; a fan per simple cycle keeps every edge manifold.
    """
    out: dict = {}
    for i, u in enumerate(edges[:, 0].tolist()):
        out.setdefault(u, []).append(i)
    used = np.zeros(len(edges), dtype=bool)
    cycles = []
    for start in range(len(edges)):
        if used[start]:
            continue
        used[start] = True
        path, pos, v = [start], {int(edges[start, 0]): 0}, int(edges[start, 1])
        while path:
            if v in pos:  # back on the path: cut off the cycle that starts at v
                k = pos[v]
                cycle = path[k:]
                cycles.append(edges[cycle])
                for e in cycle:
                    pos.pop(int(edges[e, 0]), None)
                path = path[:k]
                continue
            nxt = next((i for i in out.get(v, ()) if not used[i]), None)
            if nxt is None:
                break  # an open chain (winding could not be made consistent): left open
            used[nxt] = True
            pos[v] = len(path)
            path.append(nxt)
            v = int(edges[nxt, 1])
    return cycles


def fill_holes(mesh, max_edges: int | None = 200) -> trimesh.Trimesh:
    """Copy of a surface with its holes closed by triangle fans (a new vertex at each hole's centroid).

    Each new triangle runs against its boundary edge's direction in the neighbouring face, so a
    consistently wound solid stays consistently wound (an inconsistently wound one is made
    consistent first); a hole whose rim touches itself gets one fan per simple cycle. Meant for the few small holes of a closed
    cartilage solid (:func:`diagnose`); the rim of an open sheet is no hole, so loops of more than
    ``max_edges`` edges are left open.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    max_edges : int or None
        Largest loop filled (None: every loop).

    Returns
    -------
    trimesh.Trimesh
        ``metadata["pfdea_filled_holes"]`` is the number of loops filled; the original faces come
        first, in their order.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> ball = trimesh.creation.icosphere(subdivisions=2, radius=20.0)
    >>> holed = trimesh.Trimesh(ball.vertices, np.delete(ball.faces, [0, 1, 2, 100], axis=0), process=False)
    >>> fixed = fill_holes(holed)
    >>> fixed.is_watertight, fixed.metadata["pfdea_filled_holes"]
    (True, 2)
    """
    mesh = check_mesh(mesh, "mesh")
    if not mesh.is_winding_consistent:
        mesh = _rewound(mesh)
    vertices = [np.asarray(mesh.vertices, dtype=np.float64)]
    faces = [np.asarray(mesh.faces, dtype=np.int64)]
    n_vertices = len(vertices[0])
    filled = 0
    for loop in boundary_loops(mesh):
        if max_edges is not None and loop["n_edges"] > max_edges:
            continue
        cycles = _simple_cycles(loop["edges"])
        for e in cycles:
            vertices.append(vertices[0][np.unique(e)].mean(axis=0)[None])
            faces.append(np.column_stack([e[:, 1], e[:, 0], np.full(len(e), n_vertices)]))
            n_vertices += 1
        filled += bool(cycles)
    out = trimesh.Trimesh(vertices=np.vstack(vertices), faces=np.vstack(faces), process=False)
    out.metadata.update({k: v for k, v in mesh.metadata.items() if k == "file_name"})
    out.metadata["pfdea_filled_holes"] = filled
    return out


def check_cartilage_size(surface, name: str = "cartilage", min_area_mm2: float = MIN_CARTILAGE_AREA_MM2,
                         min_faces: int = MIN_CARTILAGE_FACES) -> trimesh.Trimesh:
    """Refuse a surface too small to be a knee cartilage, or one with duplicated faces.

    A contact on a 3-face "cartilage" gives a plausible-looking 0.6 mm^2 without comment; a human
    patellar articular surface is about 1000-1500 mm^2 (Lenhart 2015: 1418 mm^2), a femoral one
    several thousand. Duplicated faces would count twice in the contact area and force.

    Parameters
    ----------
    surface : trimesh.Trimesh
        Articular surface, mm.
    name : str
        What to call it in the message (``"patella"``, a file name).
    min_area_mm2 : float
        Smallest area accepted (default 100 mm^2, a 10 x 10 mm patch); 0 turns the check off
        (small analytic test surfaces).
    min_faces : int
        Fewest faces accepted (default 50); 0 turns the check off.

    Returns
    -------
    trimesh.Trimesh
        ``surface``, unchanged.

    Raises
    ------
    InputError
        Not a usable mesh, duplicated faces, fewer faces or less area than the minimum.

    Examples
    --------
    >>> import trimesh
    >>> sheet = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    >>> len(check_cartilage_size(sheet, "patella").faces)
    1280
    >>> tiny = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    >>> try:
    ...     check_cartilage_size(tiny, "patella")
    ... except ValueError as err:
    ...     print(err)                                   # doctest: +ELLIPSIS
    patella: 1 faces and 0.5 mm^2 is too small for a knee cartilage (at least 50 faces and 100 mm^2 expected...
    >>> len(check_cartilage_size(tiny, "patella", min_area_mm2=0, min_faces=0).faces)
    1
    """
    surface = check_mesh(surface, name)
    for label, value in (("min_area_mm2", min_area_mm2), ("min_faces", min_faces)):
        if not _is_real(value) or not np.isfinite(value) or value < 0:
            raise InputError(f"{label}={value!r}: must be a number >= 0")
    dup = duplicate_faces(surface)
    if len(dup):
        raise InputError(f"{name}: {len(dup)} duplicated faces (the same three vertices as an earlier face, "
                         f"first ones {dup[:5].tolist()}) would count twice in contact area and force; "
                         f"remove them with pfdea.mesh.remove_duplicate_faces")
    n, area = len(surface.faces), float(surface.area)
    if n < min_faces or area < min_area_mm2:
        raise InputError(f"{name}: {n} faces and {area:.3g} mm^2 is too small for a knee cartilage "
                         f"(at least {min_faces} faces and {min_area_mm2:g} mm^2 expected; a human patellar "
                         f"articular surface is about 1000-1500 mm^2). Check the file and its units; "
                         f"for a small test surface pass min_area_mm2=0, min_faces=0")
    return surface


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
    >>> (np.round(c, 9) + 0.0).tolist(), round(r, 9)     # + 0.0: a -0.0 is round-off too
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


def _is_sheet(mesh: trimesh.Trimesh, sheet, who: str) -> bool:
    """Sheet or solid treatment; refuses, with the diagnosis and its fix, what is neither."""
    if sheet is not None:
        dup = duplicate_faces(mesh)
        if len(dup):
            raise InputError(f"{who}: {len(dup)} duplicated faces (they count twice in area and contact "
                             f"force); remove them with pfdea.mesh.remove_duplicate_faces(mesh)")
        return bool(sheet)
    if mesh.is_watertight:
        return False
    d = diagnose(mesh, who)
    if d.is_sheet:
        return True
    if not d.problems:
        return False  # closed, e.g. only its winding is inconsistent (fixed by the split)
    raise InputError(f"{who}: " + "; ".join(d.problems) + f". Fix: {d.advice.split(': ', 1)[1]}")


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

    An open sheet (``sheet=None``, not watertight and one-sided by :func:`diagnose`, like the
    Lenhart femur) is taken to be the articular surface already: it is returned whole, consistently
    wound and flipped, if needed, so that (area-weighted) its normals point away from the fitted
    centre; the subchondral surface is then ``None``.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Femoral cartilage, mm.
    sheet : bool, optional
        Force the sheet (True) or solid (False) treatment. Default: a watertight mesh is a solid, a
        one-sided open mesh a sheet, and anything else (a solid with holes, duplicated faces,
        non-manifold edges) is refused with what is wrong and the fix (:func:`diagnose`).

    Returns
    -------
    articular : trimesh.Trimesh
        ``metadata["pfdea_parent_faces"]`` gives the face indices in ``mesh``.
    subchondral : trimesh.Trimesh or None

    Raises
    ------
    InputError
        Not a usable mesh; duplicated faces; with ``sheet=None`` a closed solid with holes or
        non-manifold edges (the message gives the diagnosis and the fix, e.g. :func:`fill_holes`);
        the rule leaves one side empty.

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
    if _is_sheet(mesh, sheet, "split_femoral_cartilage(mesh)"):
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

    An open sheet (``sheet=None``, not watertight and one-sided by :func:`diagnose`) is returned
    whole as the articular surface,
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
        Force the sheet (True) or solid (False) treatment. Default: a watertight mesh is a solid, a
        one-sided open mesh a sheet, and anything else (a solid with holes, duplicated faces,
        non-manifold edges) is refused with what is wrong and the fix (:func:`diagnose`).

    Returns
    -------
    articular : trimesh.Trimesh
    subchondral : trimesh.Trimesh or None

    Raises
    ------
    InputError
        As :func:`split_femoral_cartilage`, and a bad ``axis`` or ``threshold``.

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
    if _is_sheet(mesh, sheet, "split_patellar_cartilage(mesh)"):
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

    Raises
    ------
    InputError
        A surface that flipping cannot orient: a closed cartilage solid (with or without holes;
        split it first) or one with duplicated faces (see :func:`diagnose`).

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
        from pfdea.raycast import closest_point_on_surface

        q, _, _ = closest_point_on_surface(check_mesh(body, "body"), centres)
    else:
        pts = np.asarray(body, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0 or not np.isfinite(pts).all():
            raise InputError(f"body: expected a mesh or a non-empty finite (n, 3) point array, got shape {pts.shape}")
        from scipy.spatial import cKDTree

        q = pts[cKDTree(pts).query(centres)[1]]
    d = diagnose(mesh, "orient_away_from(mesh)")
    two_sided = _two_sided_fraction(mesh) if d.shape == "closed" else d.two_sided_fraction
    if d.n_duplicate_faces or two_sided >= 0.5:
        what = "; ".join(d.problems) or "a closed cartilage solid (both sides of the cartilage present)"
        fix = d.advice.split(": ", 1)[1] if d.problems else \
            "split it first with pfdea.mesh.split_femoral_cartilage or split_patellar_cartilage"
        raise InputError(f"orient_away_from(mesh): {what}; flipping its normals cannot orient it. Fix: {fix}")
    score = np.einsum("ij,ij->i", mesh.face_normals, centres - q)
    return _orient_sheet(mesh, score)
