"""Exact, vectorised ray casting against a triangle surface: the one ray engine of pfdea.

Used by :func:`pfdea.contact.solve` (the ray method's penetration depth) and by
:func:`pfdea.thickness.first_ray_hit` (cartilage thickness along the normal).

How it works: the triangles' centroids are held in KD-trees, grouped by triangle size (typical
triangles, up to twice the median centroid-to-vertex radius, and the few larger ones), so that a
few large rim triangles do not widen every search. Each ray is cut into pieces of about three
typical radii; a triangle of group g that a piece crosses has its centroid within ``s/2 + R_g`` of
the piece's midpoint, so a dual-tree range query per group gives a complete candidate list, and
every candidate is tested exactly (Möller-Trumbore, two-sided). Pieces are visited a few at a time
from the origins outward; a ray leaves the march once its nearest hit lies in the part already
walked. The answer is exact: the same as testing every triangle.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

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
