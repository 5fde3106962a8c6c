"""Ray casting against a triangle surface: the one ray engine of pfdea, with two back ends.

Used by :func:`pfdea.contact.solve` (the ray method's penetration depth) and by
:func:`pfdea.thickness.first_ray_hit` (cartilage thickness along the normal).

``engine="embree"`` (:class:`EmbreeIndex`, the default when Open3D's ``RaycastingScene`` imports)
    Intel Embree, through ``open3d.t.geometry.RaycastingScene``: a BVH built once per surface, rays
    cast in single precision.  Embree gives the first hit of each ray; the hit distance is then
    recomputed in double precision on the hit triangle (ray-plane intersection), so depths equal
    the exact engine's to about 1e-9 mm.  Rays whose first hit is not wanted (a back-facing
    triangle under a facing rule, or a hit just behind the origin in double precision) get all
    their hits listed (``list_intersections``) and the nearest wanted one is kept.  Where a ray
    passes within about 1e-5 mm of a triangle edge, single precision may name the neighbouring
    triangle (the depth agrees; the partner differs).
``engine="exact"`` (:class:`RayIndex`, the float64 reference and the fallback)
    The triangles' centroids are held in KD-trees, grouped by triangle size (typical triangles, up
    to twice the median centroid-to-vertex radius, and the few larger ones), so that a few large
    rim triangles do not widen every search.  Each ray is cut into pieces of about three typical
    radii; a triangle of group g that a piece crosses has its centroid within ``s/2 + R_g`` of the
    piece's midpoint, so a dual-tree range query per group gives a complete candidate list, and
    every candidate is tested exactly (Möller-Trumbore, two-sided).  Pieces are visited a few at a
    time from the origins outward; a ray leaves the march once its nearest hit lies in the part
    already walked.  The answer is exact: the same as testing every triangle.

Both answer the same query, :meth:`first_hits`: the nearest hit of each ray within ``max_t``,
optionally among the triangles facing a given vector only (the others are passed through).
"""
from __future__ import annotations

import functools
import itertools
import weakref
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from pfdea import _checks
from pfdea.errors import InputError

__all__ = ["RayIndex", "EmbreeIndex", "first_hits", "moller_trumbore", "build_index", "embree_available",
           "default_engine", "check_engine", "ENGINES", "closest_point_on_surface", "first_ray_hit"]

#: Ray engines: Intel Embree through Open3D, and the exact float64 marcher.
ENGINES = ("embree", "exact")

_BARY_EPS = 1e-9
_PIECE_RADII = 3.0       # piece length in units of the typical triangle radius
_PIECES_PER_STEP = 4     # pieces tested per step of the march


@dataclass(frozen=True)
class RayIndex:
    """Search structure of a triangle set (build once per surface, reuse for every query).

    Attributes
    ----------
    triangles : (n, 3, 3) array
    normals : (n, 3) array of unit face normals (right-hand rule)
    groups : list of (cKDTree of centroids, face indices, largest centroid-to-vertex radius)
    lo, hi : (3,) arrays, the centroids' bounding box grown by the largest radius
    """

    triangles: np.ndarray
    normals: np.ndarray
    groups: tuple
    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def build(cls, triangles) -> "RayIndex":
        """Index of ``triangles`` (n, 3, 3).

        Examples
        --------
        >>> import trimesh
        >>> box = trimesh.creation.box()
        >>> RayIndex.build(box.triangles).normals.shape
        (12, 3)
        """
        tri = np.ascontiguousarray(triangles, dtype=np.float64)
        centers = tri.mean(axis=1)
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(cross, axis=1)
        normals = cross / np.where(length > 0, length, 1.0)[:, None]
        radii = np.linalg.norm(tri - centers[:, None, :], axis=2).max(axis=1)
        small = radii <= 2.0 * np.median(radii)
        groups = tuple((cKDTree(centers[members]), members, float(radii[members].max()))
                       for members in (np.flatnonzero(small), np.flatnonzero(~small)) if len(members))
        grown = max(g[2] for g in groups)
        return cls(tri, normals, groups, centers.min(axis=0) - grown, centers.max(axis=0) + grown)

    engine = "exact"

    def first_hits(self, origins, directions, max_t, facing_normals=None):
        """Nearest hit of each ray within ``max_t``: :func:`first_hits` on this index."""
        return first_hits(self, origins, directions, max_t, facing_normals)


def moller_trumbore(origins, directions, triangles):
    """Row-wise two-sided ray-triangle distance ``t`` (``inf`` on a miss or for ``t < 0``).

    Examples
    --------
    >>> tri = np.array([[[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]])
    >>> float(moller_trumbore(np.array([[0.2, 0.2, 2.0]]), np.array([[0.0, 0, -1]]), tri)[0])
    2.0
    """
    v0 = triangles[:, 0]
    e1 = triangles[:, 1] - v0
    e2 = triangles[:, 2] - v0
    p = np.cross(directions, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-14 * np.einsum("ij,ij->i", e1, e1)
    inv = 1.0 / np.where(ok, det, 1.0)
    s = origins - v0
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = np.einsum("ij,ij->i", directions, q) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= -_BARY_EPS) & (v >= -_BARY_EPS) & (u + v <= 1.0 + _BARY_EPS) & (t >= 0.0)
    return np.where(hit, t, np.inf)


def first_hits(index: RayIndex, origins, directions, max_t, facing_normals=None):
    """Nearest triangle hit of each ray within ``max_t`` (exact).

    Parameters
    ----------
    index : RayIndex
    origins, directions : (n, 3) arrays (directions of unit length)
    max_t : float or (n,) array
        Farthest distance searched along each ray.
    facing_normals : (n, 3) array, optional
        When given, only triangles facing this vector are hits (``facing . n_tri < 0``).

    Returns
    -------
    t : (n,) array, ``inf`` where nothing is hit
    face : (n,) int array, ``-1`` where nothing is hit; ties (shared edges) go to the lowest index

    Examples
    --------
    >>> import trimesh
    >>> ix = RayIndex.build(trimesh.creation.box(extents=(10.0, 10.0, 1.0)).triangles)
    >>> t, f = first_hits(ix, np.array([[0.0, 0, 3]]), np.array([[0.0, 0, -1]]), 10.0)
    >>> float(t[0])
    2.5
    """
    n = len(origins)
    best_t = np.full(n, np.inf)
    best_f = np.full(n, -1, dtype=np.int64)
    if n == 0:
        return best_t, best_f
    max_t = np.broadcast_to(np.asarray(max_t, dtype=np.float64), (n,))
    step = max(_PIECE_RADII * index.groups[0][2], 1e-9)
    longest = float(max_t.max())
    m = max(int(np.ceil(longest / step)), 1)
    step = longest / m
    # each ray's segment clipped to the bounding box (slab test): pieces outside meet no triangle
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (index.lo - origins) / directions
        t2 = (index.hi - origins) / directions
    parallel = np.abs(directions) < 1e-15
    inside = (origins >= index.lo) & (origins <= index.hi)
    t_enter = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2)).max(axis=1)
    t_exit = np.minimum(np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2)).min(axis=1),
                        max_t)
    k = np.arange(m)
    keep = ((k[None, :] + 1) * step >= t_enter[:, None]) & (k[None, :] * step <= t_exit[:, None])
    active = np.ones(n, dtype=bool)
    for k0 in range(0, m, _PIECES_PER_STEP):
        k1 = min(k0 + _PIECES_PER_STEP, m)
        ray_of, piece = np.nonzero(keep[:, k0:k1] & active[:, None])
        if len(ray_of):
            piece = piece + k0
            mids = origins[ray_of] + directions[ray_of] * ((piece + 0.5) * step)[:, None]
            pieces = cKDTree(mids, balanced_tree=False, compact_nodes=False)
            rays, cand = [], []
            for tree, members, radius in index.groups:
                pairs = pieces.sparse_distance_matrix(tree, step / 2.0 + radius, output_type="ndarray")
                rays.append(ray_of[pairs["i"]])
                cand.append(members[pairs["j"]])
            rays = np.concatenate(rays).astype(np.int64)
            cand = np.concatenate(cand).astype(np.int64)
            if facing_normals is not None:
                facing = np.einsum("ij,ij->i", facing_normals[rays], index.normals[cand]) < 0.0
                rays, cand = rays[facing], cand[facing]
            t = moller_trumbore(origins[rays], directions[rays], index.triangles[cand])
            ok = t <= max_t[rays]
            rays, cand, t = rays[ok], cand[ok], t[ok]
            if len(rays):
                order = np.lexsort((cand, t, rays))   # nearest hit per ray; ties by face index
                rays, cand, t = rays[order], cand[order], t[order]
                first = np.r_[True, rays[1:] != rays[:-1]]
                rays, cand, t = rays[first], cand[first], t[first]
                better = (t < best_t[rays]) | ((t == best_t[rays]) & (cand < best_f[rays]))
                best_t[rays[better]] = t[better]
                best_f[rays[better]] = cand[better]
        # every hit with t <= k1 * step has been seen: those rays are final
        active &= ~(best_t <= k1 * step) & (k1 * step < max_t)
        if not active.any():
            break
    return best_t, best_f


# ------------------------------------------------------------------------------------------------
# Intel Embree (Open3D RaycastingScene)
@functools.lru_cache(maxsize=1)
def import_open3d():
    """Import Open3D without its banner ("Jupyter environment detected. Enabling Open3D
    WebVisualizer." and the WebRTC INFO lines, printed from Python and C++ when a notebook imports
    it): stdout, Python's and the process's file descriptor 1, goes to /dev/null for the import only.
    Returns the ``open3d`` module; ImportError as ``import open3d`` raises it."""
    import contextlib
    import io
    import os
    import sys

    saved = None
    try:
        sys.stdout.flush()
        saved = os.dup(1)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 1)
        os.close(devnull)
    except (OSError, ValueError, AttributeError):   # no real fd 1 (embedded interpreters)
        saved = None
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import open3d
    finally:
        if saved is not None:
            os.dup2(saved, 1)
            os.close(saved)
    return open3d


@functools.lru_cache(maxsize=1)
def _open3d():
    """``(open3d.core, open3d.t.geometry)`` or ``None`` when Open3D's raycasting does not import (asked once)."""
    try:
        import_open3d()
        import open3d.core as o3c
        import open3d.t.geometry as o3g
        o3g.RaycastingScene  # noqa: B018 - older builds lack it
    except Exception:  # pragma: no cover - depends on the installation
        return None
    return o3c, o3g


def embree_available() -> bool:
    """Whether the Embree engine can be used (Open3D's ``RaycastingScene`` imports).

    Examples
    --------
    >>> isinstance(embree_available(), bool)
    True
    """
    return _open3d() is not None


def default_engine() -> str:
    """``"embree"`` when :func:`embree_available`, else ``"exact"``.

    Examples
    --------
    >>> default_engine() in ENGINES
    True
    """
    return "embree" if embree_available() else "exact"


def check_engine(engine) -> str:
    """The engine to use for ``engine`` (``None``: :func:`default_engine`); clear errors otherwise.

    Raises
    ------
    InputError
        Unknown engine, or ``"embree"`` asked for while Open3D's raycasting is not importable.

    Examples
    --------
    >>> check_engine("exact")
    'exact'
    """
    if engine is None:
        return default_engine()
    if engine not in ENGINES:
        raise InputError(f"engine={engine!r}: use one of {ENGINES} (or None for the default)")
    if engine == "embree" and not embree_available():
        raise InputError("engine='embree': open3d.t.geometry.RaycastingScene does not import here; "
                         "install open3d >= 0.17 or use engine='exact'")
    return engine


class EmbreeIndex:
    """An Embree scene of a triangle set (Open3D ``RaycastingScene``) plus its float64 planes.

    Build once per surface and reuse it for every query (the BVH build is the costly part).

    Parameters
    ----------
    vertices : (m, 3) array_like
    faces : (n, 3) array_like of int

    Attributes
    ----------
    triangles : (n, 3, 3) float64 array
    normals : (n, 3) float64 unit face normals (right-hand rule)
    offsets : (n,) float64, ``normals . v0`` (the plane of each triangle is ``normals . x = offsets``)
    scene : open3d.t.geometry.RaycastingScene

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box(extents=(10.0, 10.0, 1.0))
    >>> ix = EmbreeIndex(box.vertices, box.faces)
    >>> t, f = ix.first_hits(np.array([[0.0, 0, 3]]), np.array([[0.0, 0, -1]]), 10.0)
    >>> float(t[0])
    2.5
    """

    engine = "embree"

    def __init__(self, vertices, faces):
        mods = _open3d()
        if mods is None:
            raise InputError("EmbreeIndex: open3d.t.geometry.RaycastingScene does not import here")
        o3c, o3g = mods
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        tri = vertices[faces]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(cross, axis=1)
        self.triangles = tri
        self.normals = cross / np.where(length > 0, length, 1.0)[:, None]
        self.offsets = np.einsum("ij,ij->i", self.normals, tri[:, 0])
        self._normals_T = np.ascontiguousarray(self.normals.T)    # (3, n): one contiguous row per component
        self.n_faces = len(faces)
        #: Rays start this far behind their origin (mm), so that single-precision rounding of an
        #: origin lying on or just in front of a triangle cannot step past it; hits behind the
        #: true origin are then dropped in double precision.
        self.backoff = max(1e-4, 16 * float(np.spacing(np.float32(np.abs(vertices).max()))))
        self._o3c = o3c
        self._vertices, self._faces = vertices, faces
        self.scene = o3g.RaycastingScene()
        self.scene.add_triangles(o3c.Tensor(np.ascontiguousarray(vertices, dtype=np.float32)),
                                 o3c.Tensor(np.ascontiguousarray(faces, dtype=np.uint32)))

    def __reduce__(self):
        # the Embree scene does not pickle: rebuild it from the surface (e.g. on a Dask worker)
        return (EmbreeIndex, (self._vertices, self._faces))

    @classmethod
    def build(cls, triangles) -> "EmbreeIndex":
        """Index of a triangle soup ``triangles`` (n, 3, 3) (vertices are not shared)."""
        tri = np.asarray(triangles, dtype=np.float64)
        return cls(tri.reshape(-1, 3), np.arange(3 * len(tri)).reshape(-1, 3))

    # -- the bare cast ------------------------------------------------------------------------
    def cast(self, rays32: np.ndarray):
        """Embree's first hit of each float32 ray ``[ox, oy, oz, dx, dy, dz]`` (the floor of this engine).

        Returns
        -------
        t : (n,) float32 array (``inf`` on a miss), face : (n,) uint32 array (``2**32 - 1`` on a miss)
        """
        out = self.scene.cast_rays(self._o3c.Tensor.from_numpy(np.ascontiguousarray(rays32, np.float32)))
        return out["t_hit"].numpy(), out["primitive_ids"].numpy()

    def _refine(self, face, origins, directions):
        """Double-precision distance along each ray to the plane of its hit triangle."""
        n = self.normals.take(face, axis=0)
        nd = np.einsum("ij,ij->i", n, directions)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (self.offsets.take(face) - np.einsum("ij,ij->i", n, origins)) / nd
        return t, nd

    def hits(self, rays32, max_t, exact_rays, facing_normals=None, cut: bool = True, directions: bool = True):
        """Sparse nearest hits: rows of the rays that hit within ``max_t``, their distance and face.

        Parameters
        ----------
        rays32 : (n, 6) float32 array
            The rays for Embree (directions of unit length), origins moved back by
            :attr:`backoff` along the direction (``o - backoff * d``).
        max_t : float
            Farthest distance searched (double precision, after refinement).
        exact_rays : callable
            ``exact_rays(rows) -> (origins, directions)`` in float64 for those rows (the rays the
            refinement intersects; ``rays32`` is their single-precision counterpart, rounded or
            computed in float32, each origin well within :attr:`backoff` of the exact one).
        facing_normals : callable or "against_ray", optional
            ``facing_normals(rows, directions) -> (m, 3)``; when given, only triangles with
            ``facing . n_tri < 0`` are hits, the others are passed through.  ``"against_ray"``
            means ``facing = -direction`` (triangles the ray leaves through along their normal).
        cut : bool
            Drop the rays whose refined hit lies beyond ``max_t`` (default).  ``False`` keeps every
            ray whose single-precision hit lies within ``max_t``: ``t`` may then exceed ``max_t``,
            and is ``inf`` (``face`` -1) where no wanted hit remains; for callers that apply their
            own distance tests in the same pass (:func:`pfdea.contact.solve`).
        directions : bool
            Return the directions (default); ``False`` returns ``None`` in their place and saves
            gathering them.

        Returns
        -------
        rows, t, face, directions, n_dot : arrays of the rays that hit (sorted by row);
            ``directions`` are the float64 directions of those rays (from ``exact_rays``) and
            ``n_dot = n_tri . direction`` at the hit
        """
        against = isinstance(facing_normals, str)
        if against and facing_normals != "against_ray":
            raise InputError(f"facing_normals={facing_normals!r}: a callable or 'against_ray'")
        t32, prim = self.cast(rays32)
        rows = (t32 <= (max_t + self.backoff) * (1.0 + 1e-5) + 1e-4).nonzero()[0]
        # gathers by take(): the same values as fancy indexing, about five times faster on rows
        face = prim.take(rows).astype(np.int64)
        o, d = exact_rays(rows)
        # n . d and n . o component by component: elementwise products and sums, rounded alike on every
        # CPU and twice as fast as np.vecdot (one BLAS ddot call per row, FMA or not by the kernel)
        n0, n1, n2 = (component.take(face) for component in self._normals_T)
        nd = n0 * d[:, 0] + n1 * d[:, 1] + n2 * d[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (self.offsets.take(face) - (n0 * o[:, 0] + n1 * o[:, 1] + n2 * o[:, 2])) / nd
        ok = t >= 0.0
        if against:
            ok &= nd > 0.0
        elif facing_normals is not None:
            ok &= np.einsum("ij,ij->i", facing_normals(rows, d), self.normals.take(face, axis=0)) < 0.0
        if not ok.all():
            # all hits of these rays, nearest wanted one kept
            sub = np.flatnonzero(~ok)
            d_sub = d.take(sub, axis=0)
            facing = None if facing_normals is None else (-d_sub if against else facing_normals(rows[sub], d_sub))
            r2, t2, f2 = self._all_hits(rays32.take(rows.take(sub), axis=0), o.take(sub, axis=0), d_sub, facing)
            t[sub] = np.inf
            face[sub] = -1
            t[sub[r2]] = t2
            face[sub[r2]] = f2
            nd[sub[r2]] = np.einsum("ij,ij->i", self.normals.take(f2, axis=0), d_sub.take(r2, axis=0))
        if not directions:
            d = None
        if not cut:
            return rows, t, face, d, nd
        keep = t <= max_t
        if keep.all():
            return rows, t, face, d, nd
        return rows[keep], t[keep], face[keep], None if d is None else d[keep], nd[keep]

    def _all_hits(self, rays32, origins, directions, facing):
        """Nearest wanted hit among all intersections of a few rays (``list_intersections``)."""
        out = self.scene.list_intersections(self._o3c.Tensor.from_numpy(np.ascontiguousarray(rays32)))
        ray = out["ray_ids"].numpy().astype(np.int64)
        face = out["primitive_ids"].numpy().astype(np.int64)
        t, _ = self._refine(face, origins.take(ray, axis=0), directions.take(ray, axis=0))
        ok = t >= 0.0
        if facing is not None:
            ok &= np.einsum("ij,ij->i", facing.take(ray, axis=0), self.normals.take(face, axis=0)) < 0.0
        ray, face, t = ray[ok], face[ok], t[ok]
        order = np.lexsort((face, t, ray))
        ray, face, t = ray.take(order), face.take(order), t.take(order)
        first = np.flatnonzero(np.r_[True, ray[1:] != ray[:-1]]) if len(ray) else np.zeros(0, np.int64)
        return ray.take(first), t.take(first), face.take(first)

    def first_hits(self, origins, directions, max_t, facing_normals=None):
        """Nearest hit of each ray within ``max_t`` (same contract as :func:`first_hits`).

        ``max_t`` may be a scalar or one value per ray.
        """
        origins = np.asarray(origins, dtype=np.float64)
        directions = np.asarray(directions, dtype=np.float64)
        n = len(origins)
        best_t = np.full(n, np.inf)
        best_f = np.full(n, -1, dtype=np.int64)
        if n == 0:
            return best_t, best_f
        max_t = np.broadcast_to(np.asarray(max_t, dtype=np.float64), (n,))
        rays32 = np.empty((n, 6), dtype=np.float32)
        rays32[:, :3] = origins - self.backoff * directions
        rays32[:, 3:] = directions
        facing = None if facing_normals is None else (lambda rows, d: facing_normals[rows])
        rows, t, face, _, _ = self.hits(rays32, float(max_t.max()),
                                        lambda rows: (origins[rows], directions[rows]), facing)
        keep = t <= max_t[rows]
        best_t[rows[keep]] = t[keep]
        best_f[rows[keep]] = face[keep]
        return best_t, best_f


def build_index(engine: str | None = None, vertices=None, faces=None, triangles=None):
    """A ray index of a surface for ``engine`` (``None``: :func:`default_engine`).

    Give ``vertices`` and ``faces``, or ``triangles`` (n, 3, 3).

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box()
    >>> build_index("exact", box.vertices, box.faces).engine
    'exact'
    """
    engine = check_engine(engine)
    if triangles is None:
        triangles = np.asarray(vertices, dtype=np.float64)[np.asarray(faces, dtype=np.int64)]
    if engine == "exact":
        return RayIndex.build(triangles)
    if vertices is None:
        return EmbreeIndex.build(triangles)
    return EmbreeIndex(vertices, faces)


# ------------------------------------------------------------------ exact point and ray queries
# (public through pfdea.thickness too; here so that pfdea.mesh and pfdea.thickness share them without
# importing each other)
def _check_points(points, name: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"{name}: expected an (n, 3) array, got shape {p.shape}")
    if not np.isfinite(p).all():
        raise InputError(f"{name}: contains NaN or infinite values")
    return p


#: Search structures per mesh: id(mesh) -> (weak reference, hash(mesh) when built, {key: structure}).
_MESH_CACHE: dict = {}


def _mesh_cache(mesh: trimesh.Trimesh, key: str, build):
    """``build(mesh)``, cached per mesh object and dropped when the mesh's data change.

    Uses the mesh's public data hash (``hash(mesh)``, which trimesh keeps up to date), not
    trimesh's private cache; entries go with the mesh (weak reference).
    """
    ident = id(mesh)
    entry = _MESH_CACHE.get(ident)
    current = hash(mesh)
    if entry is None or entry[0]() is not mesh or entry[1] != current:
        entry = (weakref.ref(mesh, lambda _, ident=ident: _MESH_CACHE.pop(ident, None)), current, {})
        _MESH_CACHE[ident] = entry
    store = entry[2]
    if key not in store:
        store[key] = build(mesh)
    return store[key]


def _triangle_index(mesh: trimesh.Trimesh):
    """Per-triangle data for the exact queries, cached per mesh (dropped when it changes).

    Returns a dict with ``soa`` (12, n) rows a_xyz, ab_xyz, ac_xyz, |ab|^2, ab.ac, |ac|^2;
    ``centroid`` (n, 3); ``radius`` (n,) centroid-to-farthest-vertex; ``radius_max``; ``tree``.
    """
    return _mesh_cache(mesh, "triangle_index", _build_triangle_index)


def _build_triangle_index(mesh: trimesh.Trimesh):
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    centroid = tri.mean(axis=1)
    radius = np.linalg.norm(tri - centroid[:, None, :], axis=2).max(axis=1)
    ab = tri[:, 1] - tri[:, 0]
    ac = tri[:, 2] - tri[:, 0]
    soa = np.ascontiguousarray(np.vstack([
        tri[:, 0].T, ab.T, ac.T,
        np.einsum("ij,ij->i", ab, ab), np.einsum("ij,ij->i", ab, ac), np.einsum("ij,ij->i", ac, ac),
    ]))
    index = {"soa": soa, "centroid": centroid, "centroid_soa": np.ascontiguousarray(centroid.T),
             "radius": radius, "radius_max": float(radius.max()), "tree": cKDTree(centroid)}
    return index


def _ball_pairs(tree: cKDTree, centres: np.ndarray, radii) -> tuple[np.ndarray, np.ndarray]:
    """All (query, triangle) pairs whose centroid lies within ``radii`` of the query centre."""
    balls = tree.query_ball_point(centres, radii, return_sorted=False)
    counts = np.fromiter(map(len, balls), dtype=np.int64, count=len(centres))
    cand = np.fromiter(itertools.chain.from_iterable(balls), dtype=np.int64, count=int(counts.sum()))
    return np.repeat(np.arange(len(centres)), counts), cand


def _point_triangle_sq(p, t):
    """Squared distance and barycentrics (v, w) of the closest point, row-wise, branch-free.

    ``p`` is (3, m) points, ``t`` is (12, m) triangle data from :func:`_triangle_index`.  The
    closest point is ``a + v ab + w ac``; candidates are the plane projection (valid inside the
    triangle) and the clamped projections on the three edges (Ericson, Real-Time Collision
    Detection 5.1.5, written with dot products only).
    """
    apx, apy, apz = p[0] - t[0], p[1] - t[1], p[2] - t[2]
    d1 = apx * t[3] + apy * t[4] + apz * t[5]
    d2 = apx * t[6] + apy * t[7] + apz * t[8]
    aa, bc, cc = t[9], t[10], t[11]
    pp = apx * apx + apy * apy + apz * apz

    def sq(v, w):
        return pp - 2.0 * (v * d1 + w * d2) + v * v * aa + 2.0 * v * w * bc + w * w * cc

    den = aa * cc - bc * bc
    safe = np.where(den > 0, den, 1.0)
    v_in = (cc * d1 - bc * d2) / safe
    w_in = (aa * d2 - bc * d1) / safe
    inside = (den > 0) & (v_in >= 0) & (w_in >= 0) & (v_in + w_in <= 1)
    best = np.where(inside, sq(v_in, w_in), np.inf)
    v_best = np.where(inside, v_in, 0.0)
    w_best = np.where(inside, w_in, 0.0)
    t_ab = np.clip(d1 / np.where(aa > 0, aa, 1.0), 0.0, 1.0)
    t_ac = np.clip(d2 / np.where(cc > 0, cc, 1.0), 0.0, 1.0)
    bb = aa + cc - 2.0 * bc  # |c - b|^2
    t_bc = np.clip((d2 - d1 - bc + aa) / np.where(bb > 0, bb, 1.0), 0.0, 1.0)
    for v, w in ((t_ab, 0.0 * t_ab), (0.0 * t_ac, t_ac), (1.0 - t_bc, t_bc)):
        d = sq(v, w)
        closer = d < best
        best = np.where(closer, d, best)
        v_best = np.where(closer, v, v_best)
        w_best = np.where(closer, w, w_best)
    return np.maximum(best, 0.0), v_best, w_best


def _reduce_min(owner: np.ndarray, value: np.ndarray, n: int) -> np.ndarray:
    """Index (into ``owner``/``value``) of the smallest value per owner; -1 where an owner has none.

    ``owner`` is in non-decreasing order, as :func:`_ball_pairs` gives the candidate pairs (one pass
    of segment minima); ties go to the first index.
    """
    pick = np.full(n, -1, dtype=np.int64)
    if len(owner) == 0:
        return pick
    starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
    lowest = np.fmin.reduceat(value, starts)
    at_lowest = np.flatnonzero(value == np.repeat(lowest, np.diff(np.r_[starts, len(owner)])))
    group = owner[at_lowest]
    first = at_lowest[np.r_[True, group[1:] != group[:-1]]]
    pick[owner[first]] = first
    return pick


_CHUNK = 400_000  # pairs per vectorised block (bounds memory)


def closest_point_on_surface(mesh: trimesh.Trimesh, points, k: int = 4):
    """Exact closest point on a triangle surface for each query point.

    The ``k`` nearest triangle centroids (KD-tree) give an upper bound ``u`` of each distance;
    every triangle whose centroid lies within ``u + R_max`` (``R``: centroid-to-farthest-vertex
    radius) and whose own bound ``|p - c| - R`` is below ``u`` is then tested with an exact
    point-triangle distance, so no triangle that could be closer is skipped.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The surface (open or closed).
    points : (n, 3) array_like
        Query points.
    k : int
        Number of candidate triangles of the first (bounding) pass.

    Returns
    -------
    closest : (n, 3) numpy.ndarray
        Closest points on the surface.
    distance : (n,) numpy.ndarray
        Unsigned distances.
    triangle : (n,) numpy.ndarray of int
        Index of the triangle holding each closest point.

    Examples
    --------
    >>> import trimesh
    >>> from pfdea.raycast import closest_point_on_surface
    >>> plane = trimesh.creation.box(extents=(10.0, 10.0, 1.0))
    >>> _, d, _ = closest_point_on_surface(plane, [[0.0, 0.0, 3.0]])
    >>> round(float(d[0]), 6)
    2.5
    """
    mesh = _checks.mesh(mesh, "mesh")
    points = _check_points(points, "points")
    ix = _triangle_index(mesh)
    kk = max(1, min(int(k), len(ix["radius"])))
    closest = np.empty((len(points), 3))
    distance = np.empty(len(points))
    triangle = np.empty(len(points), dtype=np.int64)
    # blocks of points: each point's answer depends on its own candidates only, and a block's
    # candidate pairs stay in cache (0.25 mm phantom femur, 315k points x 29 pairs: 6.2 s at once, 2.7 s)
    for a in range(0, len(points), _POINTS_PER_BLOCK):
        b = slice(a, a + _POINTS_PER_BLOCK)
        closest[b], distance[b], triangle[b] = _closest_block(ix, points[b], kk)
    return closest, distance, triangle


#: Query points per block of :func:`closest_point_on_surface`.
_POINTS_PER_BLOCK = 1024


def _closest_block(ix, points, kk):
    """:func:`closest_point_on_surface` of one block of points (``ix``: :func:`_triangle_index`)."""
    soa, tree = ix["soa"], ix["tree"]
    n_pts = len(points)
    pts = np.ascontiguousarray(points.T)
    _, idx = tree.query(points, k=kk)
    idx = idx.reshape(n_pts, kk)
    owner0 = np.repeat(np.arange(n_pts), kk)
    d2, _, _ = _point_triangle_sq(pts[:, owner0], soa[:, idx.ravel()])
    upper = np.sqrt(d2.reshape(n_pts, kk).min(axis=1)) * (1 + 1e-12) + 1e-12
    owner, cand = _ball_pairs(tree, points, upper + ix["radius_max"])
    gap = np.linalg.norm(points[owner] - ix["centroid"][cand], axis=1) - ix["radius"][cand]
    keep = gap <= upper[owner]
    owner, cand = owner[keep], cand[keep]
    d2 = np.empty(len(owner))
    v = np.empty(len(owner))
    w = np.empty(len(owner))
    for s in range(0, len(owner), _CHUNK):
        sl = slice(s, s + _CHUNK)
        d2[sl], v[sl], w[sl] = _point_triangle_sq(pts[:, owner[sl]], soa[:, cand[sl]])
    pick = _reduce_min(owner, d2, n_pts)
    t = soa[:, cand[pick]]
    closest = (t[0:3] + v[pick] * t[3:6] + w[pick] * t[6:9]).T
    distance = np.linalg.norm(closest - points, axis=1)
    return closest, distance, cand[pick]


def first_ray_hit(mesh: trimesh.Trimesh, origins, directions, max_distance: float, t_start=None,
                  engine: str | None = None):
    """Distance from each ray origin to the first triangle the ray meets, within ``max_distance``.

    Vectorised, through the engine the contact solve uses too (:mod:`pfdea.raycast`); triangles
    are two-sided.  The engine's search structure is built once per mesh and cached (dropped when
    the mesh changes).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Target surface.
    origins, directions : (n, 3) array_like
        Ray origins and directions (normalised here).
    max_distance : float
        Rays are traced from ``t_start`` to this distance.
    t_start : (n,) array_like, optional
        A known lower bound of the hit distance per ray (for example the closest-point distance);
        the walk starts there.  Default 0.
    engine : {"embree", "exact"}, optional
        Intel Embree through Open3D, distances refined in double precision (default when it
        imports), or the exact float64 marcher.

    Returns
    -------
    t : (n,) numpy.ndarray
        Hit distance, ``inf`` where the ray meets nothing within ``max_distance``.
    triangle : (n,) numpy.ndarray of int
        Index of the triangle hit, ``-1`` on a miss.

    Examples
    --------
    >>> import trimesh
    >>> from pfdea.raycast import first_ray_hit
    >>> box = trimesh.creation.box(extents=(10.0, 10.0, 1.0))
    >>> t, _ = first_ray_hit(box, [[0.0, 0.0, 3.0]], [[0.0, 0.0, -1.0]], max_distance=10.0)
    >>> round(float(t[0]), 6)
    2.5
    >>> t, _ = first_ray_hit(box, [[0.0, 0.0, 3.0]], [[0.0, 0.0, -1.0]], max_distance=10.0, engine="exact")
    >>> round(float(t[0]), 6)
    2.5
    """
    mesh = _checks.mesh(mesh, "mesh")
    engine = check_engine(engine)
    origins = _check_points(origins, "origins")
    directions = _check_points(directions, "directions")
    if directions.shape != origins.shape:
        raise InputError(f"directions: shape {directions.shape} differs from origins {origins.shape}")
    norm = np.linalg.norm(directions, axis=1)
    if (norm <= 0).any():
        raise InputError(f"directions: {int((norm <= 0).sum())} zero-length direction vectors")
    directions = directions / norm[:, None]
    if not np.isfinite(max_distance) or max_distance <= 0:
        raise InputError(f"max_distance={max_distance!r}: must be a positive finite number")
    n = len(origins)
    start = np.zeros(n) if t_start is None else np.clip(np.asarray(t_start, dtype=np.float64).reshape(n), 0.0, None)
    index = _mesh_cache(mesh, f"ray_index:{engine}",
                        lambda m: build_index(engine, np.asarray(m.vertices, dtype=np.float64), m.faces))
    best_t = np.full(n, np.inf)
    best_tri = np.full(n, -1, dtype=np.int64)
    if index.engine == "embree":
        start = np.zeros(n)  # a BVH needs no head start (and origins stay clear of the surface)
    todo = np.flatnonzero(start <= max_distance)
    # march from the known lower bound: no triangle lies between the origin and it
    t, tri = index.first_hits(origins[todo] + directions[todo] * start[todo, None], directions[todo],
                              max_distance - start[todo])
    best_t[todo] = t + start[todo]
    best_tri[todo] = tri
    return best_t, best_tri
