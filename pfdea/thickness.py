"""Per-face cartilage thickness (seed section 4.1.1.2 "Cartilage thickness computation", App. B.1.2).

The dissertation gives every articular face a thickness: the Euclidean distance from the face
centre to the underlying bone (MATLAB ``nearestNeighbor``, which returns the nearest bone *vertex*).
Here the distance is measured to the exact closest point on the bone *surface* (``method="nearest"``),
or along the inward normal of the face to the first bone triangle it meets (``method="ray"``, as the
real-knee notes in ``../shared/data/knee-geometry`` do).  Both run on a KD-tree of triangle centres
followed by exact, vectorised point-triangle / ray-triangle tests, with a bound that makes the
candidate search provably complete (no approximation beyond floating point).

Thickness is clamped to ``[min_mm, max_mm]`` (defaults 0.5 and 10.0 mm; the Lenhart notes use 1-10)
and the clamped faces are reported by :class:`ThicknessReport`.

The two geometric engines are public because the contact code needs the same queries:
:func:`closest_point_on_surface` and :func:`first_ray_hit`.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from pfdea.errors import InputError
from pfdea.mesh import check_mesh
from pfdea.raycast import RayIndex, first_hits

__all__ = [
    "ThicknessReport",
    "cartilage_thickness",
    "closest_point_on_surface",
    "first_ray_hit",
    "DEFAULT_MIN_MM",
    "DEFAULT_MAX_MM",
]

#: Default lower clamp (mm): thinner values are segmentation slivers that would blow up p = K d / h.
DEFAULT_MIN_MM = 0.5
#: Default upper clamp (mm): no patellofemoral cartilage is thicker; equals contact's max_depth_mm.
DEFAULT_MAX_MM = 10.0


@dataclass(frozen=True)
class ThicknessReport:
    """How :func:`cartilage_thickness` got its numbers.

    Attributes
    ----------
    thickness : numpy.ndarray
        Clamped per-face thickness (mm), aligned with ``articular.faces``.
    raw_mm : numpy.ndarray
        The same before clamping (``method="ray"``: ray distance, or nearest distance where the
        ray found nothing).
    method : str
        ``"nearest"`` or ``"ray"``.
    min_mm, max_mm : float
        The clamp.
    clamped_low, clamped_high : numpy.ndarray
        Indices of faces raised to ``min_mm`` / lowered to ``max_mm``.
    ray_fallback : numpy.ndarray
        ``method="ray"``: faces whose inward ray met no bone within ``ray_max_mm``; they got the
        ``ray_miss`` fallback (nearest distance, or ``min_mm``).  Empty for ``"nearest"``.
    ray_max_mm : float
        How far the rays were traced (``nan`` for ``"nearest"``).
    fraction_normals_toward_bone : float
        Share of faces whose normal points toward the bone (should be about 0).
    seconds : float
        Wall time of the computation.
    """

    thickness: np.ndarray = field(repr=False)
    raw_mm: np.ndarray = field(repr=False)
    method: str
    min_mm: float
    max_mm: float
    clamped_low: np.ndarray = field(repr=False)
    clamped_high: np.ndarray = field(repr=False)
    ray_fallback: np.ndarray = field(repr=False)
    ray_max_mm: float
    fraction_normals_toward_bone: float
    seconds: float

    @property
    def n_clamped_low(self) -> int:
        """Number of faces raised to ``min_mm``."""
        return int(len(self.clamped_low))

    @property
    def n_clamped_high(self) -> int:
        """Number of faces lowered to ``max_mm``."""
        return int(len(self.clamped_high))

    @property
    def n_fallback(self) -> int:
        """Number of faces whose ray missed and that used the nearest distance."""
        return int(len(self.ray_fallback))

    def summary(self) -> dict:
        """Scalar summary (mean/SD/min/max thickness and the counts), JSON-friendly."""
        t = self.thickness
        return {
            "method": self.method, "n_faces": int(len(t)), "mean_mm": float(t.mean()), "sd_mm": float(t.std(ddof=1)) if len(t) > 1 else 0.0,
            "min_mm": float(t.min()), "max_mm": float(t.max()), "clamp_mm": [self.min_mm, self.max_mm],
            "n_clamped_low": self.n_clamped_low, "n_clamped_high": self.n_clamped_high, "n_fallback": self.n_fallback,
            "fraction_normals_toward_bone": self.fraction_normals_toward_bone, "seconds": self.seconds,
        }


def _check_points(points, name: str) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"{name}: expected an (n, 3) array, got shape {p.shape}")
    if not np.isfinite(p).all():
        raise InputError(f"{name}: contains NaN or infinite values")
    return p


def _triangle_index(mesh: trimesh.Trimesh):
    """Per-triangle data for the exact queries, cached on the mesh (dropped when it changes).

    Returns a dict with ``soa`` (12, n) rows a_xyz, ab_xyz, ac_xyz, |ab|^2, ab.ac, |ac|^2;
    ``centroid`` (n, 3); ``radius`` (n,) centroid-to-farthest-vertex; ``radius_max``; ``tree``.
    """
    key = "pfdea_triangle_index"
    hit = mesh._cache[key]  # trimesh's cache: verified against the mesh's data hash on every access
    if hit is not None:
        return hit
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
    mesh._cache[key] = index
    return index


def _ball_pairs(tree: cKDTree, centres: np.ndarray, radii) -> tuple[np.ndarray, np.ndarray]:
    """All (query, triangle) pairs whose centroid lies within ``radii`` of the query centre."""
    balls = tree.query_ball_point(centres, radii, return_sorted=False)
    counts = np.fromiter((len(x) for x in balls), dtype=np.int64, count=len(centres))
    cand = np.fromiter((i for x in balls for i in x), dtype=np.int64, count=int(counts.sum()))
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
    """Index (into ``owner``/``value``) of the smallest value per owner; -1 where an owner has none."""
    pick = np.full(n, -1, dtype=np.int64)
    if len(owner) == 0:
        return pick
    order = np.lexsort((value, owner))
    first = order[np.r_[True, owner[order][1:] != owner[order][:-1]]]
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
    >>> from pfdea.thickness import closest_point_on_surface
    >>> plane = trimesh.creation.box(extents=(10.0, 10.0, 1.0))
    >>> _, d, _ = closest_point_on_surface(plane, [[0.0, 0.0, 3.0]])
    >>> round(float(d[0]), 6)
    2.5
    """
    mesh = check_mesh(mesh, "mesh")
    points = _check_points(points, "points")
    ix = _triangle_index(mesh)
    soa, tree = ix["soa"], ix["tree"]
    n_pts = len(points)
    pts = np.ascontiguousarray(points.T)
    kk = max(1, min(int(k), len(ix["radius"])))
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


def first_ray_hit(mesh: trimesh.Trimesh, origins, directions, max_distance: float, t_start=None):
    """Distance from each ray origin to the first triangle the ray meets, within ``max_distance``.

    Exact and vectorised (:func:`pfdea.raycast.first_hits`, the engine the contact solve uses too);
    triangles are two-sided.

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

    Returns
    -------
    t : (n,) numpy.ndarray
        Hit distance, ``inf`` where the ray meets nothing within ``max_distance``.
    triangle : (n,) numpy.ndarray of int
        Index of the triangle hit, ``-1`` on a miss.

    Examples
    --------
    >>> import trimesh
    >>> from pfdea.thickness import first_ray_hit
    >>> box = trimesh.creation.box(extents=(10.0, 10.0, 1.0))
    >>> t, _ = first_ray_hit(box, [[0.0, 0.0, 3.0]], [[0.0, 0.0, -1.0]], max_distance=10.0)
    >>> round(float(t[0]), 6)
    2.5
    """
    mesh = check_mesh(mesh, "mesh")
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
    index = mesh._cache["pfdea_ray_index"]  # trimesh's cache: dropped when the mesh changes
    if index is None:
        index = RayIndex.build(mesh.triangles)
        mesh._cache["pfdea_ray_index"] = index
    best_t = np.full(n, np.inf)
    best_tri = np.full(n, -1, dtype=np.int64)
    todo = np.flatnonzero(start <= max_distance)
    # march from the known lower bound: no triangle lies between the origin and it
    t, tri = first_hits(index, origins[todo] + directions[todo] * start[todo, None], directions[todo],
                        max_distance - start[todo])
    best_t[todo] = t + start[todo]
    best_tri[todo] = tri
    return best_t, best_tri


def cartilage_thickness(
    articular: trimesh.Trimesh,
    bone: trimesh.Trimesh,
    method: str = "nearest",
    min_mm: float = DEFAULT_MIN_MM,
    max_mm: float = DEFAULT_MAX_MM,
    return_report: bool = False,
    ray_max_mm: float | None = None,
    ray_miss: str = "nearest",
    check_normals: bool = True,
):
    """Per-face cartilage thickness (mm) from each articular face centre to the bone surface.

    Parameters
    ----------
    articular : trimesh.Trimesh
        Articular cartilage surface, normals pointing out of the cartilage (away from the bone).
    bone : trimesh.Trimesh
        The surface the cartilage sits on: a bone mesh, a subchondral bone patch, or the
        subchondral side of a split cartilage solid.
    method : {"nearest", "ray"}
        ``"nearest"``: exact Euclidean distance from the face centre to the closest point of the
        bone surface (the seed's nearest-neighbour thickness, made exact).  ``"ray"``: distance along
        the inward normal (``-normal``) from the face centre to the first bone triangle; faces whose
        ray meets nothing within ``ray_max_mm`` get the ``ray_miss`` fallback (reported).
    min_mm, max_mm : float
        Clamp of the result (defaults 0.5 and 10.0 mm).
    return_report : bool
        Also return a :class:`ThicknessReport` (clamped / fallback faces, timing).
    ray_max_mm : float, optional
        How far rays are traced; default ``2 * max_mm`` (hits beyond ``max_mm`` are clamped).
    ray_miss : {"nearest", "min"}
        Thickness of a face whose ray misses the bone (it leaves through a free edge of an open
        bone patch, typically at the cartilage rim): ``"nearest"`` (default) the nearest distance,
        ``"min"`` the lower clamp ``min_mm`` (the rim of a cartilage sheet tapers to nothing; this
        is what gives the Lenhart femur's documented mean of about 2.0 mm, see the tests).
    check_normals : bool
        Raise when most articular normals point toward the bone (the surface is inside out).

    Returns
    -------
    thickness : (n_faces,) numpy.ndarray
        Clamped thickness per articular face, aligned with ``articular.faces``.
    report : ThicknessReport
        Only when ``return_report`` is true.

    Raises
    ------
    InputError
        Not meshes, empty, non-finite, unknown ``method``, a bad clamp, or (``check_normals``)
        articular normals pointing into the cartilage.

    Examples
    --------
    >>> import trimesh
    >>> from pfdea.thickness import cartilage_thickness
    >>> bone = trimesh.creation.icosphere(subdivisions=4, radius=20.0)
    >>> cartilage = trimesh.creation.icosphere(subdivisions=4, radius=22.5)
    >>> h = cartilage_thickness(cartilage, bone, method="ray")
    >>> bool(abs(h.mean() - 2.5) < 0.05)
    True
    """
    t0 = time.perf_counter()
    articular = check_mesh(articular, "articular")
    bone = check_mesh(bone, "bone")
    if method not in ("nearest", "ray"):
        raise InputError(f"method={method!r}: use 'nearest' or 'ray'")
    if ray_miss not in ("nearest", "min"):
        raise InputError(f"ray_miss={ray_miss!r}: use 'nearest' or 'min'")
    for name, value in (("min_mm", min_mm), ("max_mm", max_mm)):
        if not isinstance(value, (int, float, np.integer, np.floating)) or isinstance(value, bool) \
                or not np.isfinite(value) or value < 0:
            raise InputError(f"{name}={value!r}: must be a finite number >= 0")
    if not max_mm > min_mm:
        raise InputError(f"max_mm={max_mm!r} must be greater than min_mm={min_mm!r}")
    ray_max = 2.0 * float(max_mm) if ray_max_mm is None else float(ray_max_mm)
    if not np.isfinite(ray_max) or ray_max <= 0:
        raise InputError(f"ray_max_mm={ray_max_mm!r}: must be a positive finite number")

    centres = np.asarray(articular.triangles_center, dtype=np.float64)
    normals = np.asarray(articular.face_normals, dtype=np.float64)
    closest, d_near, _ = closest_point_on_surface(bone, centres)

    away = np.einsum("ij,ij->i", normals, centres - closest)
    measurable = d_near > 1e-9 * max(1.0, float(bone.scale))
    fraction_toward = float((away[measurable] < 0).mean()) if measurable.any() else 0.0
    if check_normals and fraction_toward > 0.5:
        raise InputError(
            f"articular: {100 * fraction_toward:.0f}% of the articular face normals point toward the bone "
            f"(into the cartilage); the surface is inside out: fix it with "
            f"pfdea.mesh.orient_away_from(articular, bone)"
        )

    fallback = np.zeros(0, dtype=np.int64)
    if method == "nearest":
        raw = d_near
    else:
        t_hit, _ = first_ray_hit(bone, centres, -normals, max_distance=ray_max, t_start=d_near * (1 - 1e-9))
        miss = ~np.isfinite(t_hit)
        fallback = np.flatnonzero(miss)
        raw = np.where(miss, d_near if ray_miss == "nearest" else float(min_mm), t_hit)

    thickness = np.clip(raw, min_mm, max_mm)
    if not return_report:
        return thickness
    report = ThicknessReport(
        thickness=thickness,
        raw_mm=raw,
        method=method,
        min_mm=float(min_mm),
        max_mm=float(max_mm),
        clamped_low=np.flatnonzero(raw < min_mm),
        clamped_high=np.flatnonzero(raw > max_mm),
        ray_fallback=fallback,
        ray_max_mm=ray_max if method == "ray" else float("nan"),
        fraction_normals_toward_bone=fraction_toward,
        seconds=time.perf_counter() - t0,
    )
    return thickness, report
