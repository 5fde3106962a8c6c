"""Discrete element analysis (DEA) of patellofemoral cartilage contact (seed 4.1.1.3, App. B.1.5-B.1.6).

Two rigid articular surfaces, each lined with compression-only springs, are posed in one frame by
the measured kinematics (displacement control).  Their apparent overlap is the spring deformation
``d``; the spring law turns it into contact stress (Eq. 4.10)::

    linear:  p = K d / h            log:  p = -K ln(1 - d / h)
    K = (1 - nu) E / ((1 + nu)(1 - 2 nu)),   h = patellar + femoral thickness at the pair

Springs live on the patellar faces.  Two ways of finding the spring of a patellar face:

``method="ray"`` (default)
    Exact depth, as OpenSim JAM computes it: from the patellar face centre a ray is cast along
    ``-n_patella`` (into the patella: where the bodies overlap, the femoral surface lies on the
    patella's inner side of its articular surface) and intersected exactly with the femoral
    triangles (Möller-Trumbore).  The nearest hit within ``max_depth_mm`` on a femoral face whose
    normal faces the patellar one (``n_p . n_f < 0``) gives ``d`` and the partner.  It converges
    with mesh refinement (see the analytic tests).
``method="seed"``
    The dissertation's algorithm (App. B.1.5), vectorised.  See :func:`solve` for each step and
    every interpretation made of the seed text.

Depth at or beyond the total thickness (``d >= h``) is reported (``over_thickness``), never turned
into inf or NaN: the linear law is simply evaluated; the log law, singular at ``d = h``, follows
``-K ln(1 - d/h)`` up to ``d = 0.99 h`` (:data:`LOG_LAW_LIMIT`) and its tangent line beyond, so
stress stays finite, continuous and increasing.

Computation happens in the *unposed* frame of the femur so that its KD-trees are built once per
surface, not once per pose; results are reported in the common (posed) frame.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from pfdea.errors import InputError
from pfdea.raycast import RayIndex, first_hits

__all__ = [
    "Cartilage",
    "Material",
    "ContactResult",
    "solve",
    "LOG_LAW_LIMIT",
    "SEED_SEARCH_RADIUS_MM",
    "SEED_CONE_DOT",
    "SEED_THRESHOLD",
    "SEED_REFINE_PASSES",
]

#: Log law: above ``d / h = LOG_LAW_LIMIT`` the stress follows the tangent line of the log law.
LOG_LAW_LIMIT = 0.99
#: Seed B.1.5: ``rangesearch(fcart_Mdl, IC, 6.0)`` radius (mm).
SEED_SEARCH_RADIUS_MM = 6.0
#: Seed B.1.5: candidates kept when ``n_p . unit(c_f - c_p) < -0.99`` (the cone along -normal).
SEED_CONE_DOT = -0.99
#: Seed B.1.5: ``threshold = threshold_norms = -0.7`` for the penetration tests.
SEED_THRESHOLD = -0.7
#: Seed B.1.5: ``refineOverlap(..., 3)``, read here as three hole-filling passes.
SEED_REFINE_PASSES = 3
_LAWS = ("linear", "log")
_METHODS = ("ray", "seed")


def _check_rigid(T, name):
    """Rigid-transform check: pfdea.frames.check_rigid when present, else a local equivalent."""
    try:
        from pfdea.frames import check_rigid
    except ImportError:  # pragma: no cover - frames is part of the package
        check_rigid = None
    if check_rigid is not None:
        return check_rigid(T, name=name)
    arr = np.asarray(T, dtype=float)  # pragma: no cover
    if arr.shape != (4, 4) or not np.isfinite(arr).all():  # pragma: no cover
        raise InputError(f"{name}: expected a finite 4x4 array")
    R = arr[:3, :3]  # pragma: no cover
    if (np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0
            or np.abs(arr[3] - [0, 0, 0, 1]).max() > 1e-6):  # pragma: no cover
        raise InputError(f"{name}: not a rigid transform")
    return arr  # pragma: no cover


class Cartilage:
    """An articular cartilage surface and its per-face thickness, posed in some frame.

    Parameters
    ----------
    surface : trimesh.Trimesh
        Articular surface (mm).  Face normals must point out of the cartilage, toward the
        opposing body.  Faces of zero area are refused (they have no normal).
    thickness : (n_faces,) array_like
        Cartilage thickness (mm) of each face, aligned with ``surface.faces``; finite and > 0.
    name : str
        Used in error messages.

    Attributes
    ----------
    centers, normals, areas : numpy.ndarray
        Face centroids (n, 3), unit face normals (n, 3) and face areas (n,) in the posed frame.
    thickness : numpy.ndarray
        Per-face thickness (mm), read-only.
    T_pose : numpy.ndarray
        4x4 transform from the frame the surface was given in to the current (posed) frame.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.contact import Cartilage
    >>> sheet = trimesh.creation.box(extents=(10, 10, 1))
    >>> layer = Cartilage(sheet, np.full(len(sheet.faces), 2.0))
    >>> T = np.eye(4); T[:3, 3] = [0, 0, 5]
    >>> round(float(layer.transformed(T).centers[:, 2].mean() - layer.centers[:, 2].mean()), 9)
    5.0
    """

    def __init__(self, surface, thickness, name: str = "cartilage"):
        if not isinstance(surface, trimesh.Trimesh):
            raise InputError(f"{name}: surface must be a trimesh.Trimesh, got {type(surface).__name__}")
        vertices = np.asarray(surface.vertices, dtype=np.float64)
        faces = np.asarray(surface.faces, dtype=np.int64)
        if len(faces) == 0:
            raise InputError(f"{name}: surface has no faces")
        if not np.isfinite(vertices).all():
            raise InputError(f"{name}: surface has NaN or infinite vertex coordinates")
        thickness = np.asarray(thickness, dtype=np.float64) if np.ndim(thickness) else np.array([thickness], float)
        if thickness.shape != (len(faces),):
            raise InputError(
                f"{name}: thickness has shape {thickness.shape}, expected ({len(faces)},) (one value per face)")
        if not np.isfinite(thickness).all():
            raise InputError(f"{name}: thickness has {int((~np.isfinite(thickness)).sum())} NaN/inf values")
        if (thickness <= 0).any():
            raise InputError(f"{name}: thickness must be > 0 mm; {int((thickness <= 0).sum())} faces are not")
        tri = vertices[faces]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        double_area = np.linalg.norm(cross, axis=1)
        scale = max(float(np.ptp(vertices, axis=0).max()), 1e-300)
        bad = double_area <= 1e-12 * scale * scale
        if bad.any():
            raise InputError(f"{name}: {int(bad.sum())} faces have zero area (no normal); clean the mesh first "
                             f"(pfdea.mesh.load removes them)")
        thickness = thickness.copy()
        thickness.setflags(write=False)
        self.name = name
        self.thickness = thickness
        self._root = self
        self._surface = surface
        self.T_pose = np.eye(4)
        self._root_vertices = vertices
        self._faces = faces
        self._root_triangles = tri
        self._root_normals = cross / double_area[:, None]
        self._root_centers = tri.mean(axis=1)
        self.areas = 0.5 * double_area
        self.centers = self._root_centers
        self.normals = self._root_normals

    # -- posing -------------------------------------------------------------------------------
    def transformed(self, T) -> "Cartilage":
        """A copy posed by the rigid transform ``T`` (applied after the current pose).

        Parameters
        ----------
        T : (4, 4) array_like
            Rigid transform, column vectors (``p_new = T @ p``); checked to be rigid.

        Returns
        -------
        Cartilage
            Shares thickness, topology and cached search trees with ``self``.

        Raises
        ------
        InputError
            ``T`` is not a rigid 4x4 transform.

        Examples
        --------
        >>> import numpy as np, trimesh
        >>> from pfdea.contact import Cartilage
        >>> s = trimesh.creation.icosphere(subdivisions=1)
        >>> c = Cartilage(s, np.ones(len(s.faces)))
        >>> R = np.diag([-1.0, -1.0, 1.0, 1.0])   # 180 degrees about z
        >>> bool(np.allclose(c.transformed(R).normals, -c.normals * [1, 1, -1]))
        True
        """
        T = _check_rigid(T, f"{self.name}: T")
        posed = object.__new__(Cartilage)
        root = self._root
        posed.__dict__.update({k: root.__dict__[k] for k in (
            "name", "thickness", "_root_vertices", "_faces", "_root_triangles", "_root_normals",
            "_root_centers", "areas")})
        posed._root = root
        posed._surface = None
        posed.T_pose = T @ self.T_pose
        R, t = posed.T_pose[:3, :3], posed.T_pose[:3, 3]
        posed.centers = root._root_centers @ R.T + t
        posed.normals = root._root_normals @ R.T
        return posed

    @property
    def surface(self) -> trimesh.Trimesh:
        """The posed surface as a Trimesh (built on first access for posed copies)."""
        if self._surface is None:
            R, t = self.T_pose[:3, :3], self.T_pose[:3, 3]
            self._surface = trimesh.Trimesh(self._root_vertices @ R.T + t, self._faces, process=False)
        return self._surface

    @property
    def n_faces(self) -> int:
        """Number of faces."""
        return len(self._faces)

    # -- cached geometry of the unposed (root) surface, shared by every pose ------------------
    @cached_property
    def _incenters(self) -> np.ndarray:
        """Root-frame triangle incentres (MATLAB ``incenter``, used by the seed method)."""
        tri = self._root_triangles
        a = np.linalg.norm(tri[:, 1] - tri[:, 2], axis=1)
        b = np.linalg.norm(tri[:, 2] - tri[:, 0], axis=1)
        c = np.linalg.norm(tri[:, 0] - tri[:, 1], axis=1)
        w = np.stack([a, b, c], axis=1)
        return np.einsum("ij,ijk->ik", w, tri) / w.sum(axis=1, keepdims=True)

    def _root_cache(self, key, build):
        root = self._root
        cache = root.__dict__.setdefault("_cache", {})
        if key not in cache:
            cache[key] = build(root)
        return cache[key]

    def _ray_index(self):
        """:class:`pfdea.raycast.RayIndex` of the root surface (built once, shared by every pose)."""
        return self._root_cache("ray_index", lambda root: RayIndex.build(root._root_triangles))

    def _incenter_tree(self):
        return self._root_cache("incenter_tree", lambda root: cKDTree(root._incenters))

    def _vertex_tree(self):
        return self._root_cache("vertex_tree", lambda root: cKDTree(root._root_vertices))

    def _vertex_faces(self):
        """(n_vertices, max_valence) face indices per vertex, padded with -1."""
        def build(root):
            faces = root._faces
            n_v = len(root._root_vertices)
            vert = faces.ravel()
            face = np.repeat(np.arange(len(faces)), 3)
            order = np.argsort(vert, kind="stable")
            vert, face = vert[order], face[order]
            counts = np.bincount(vert, minlength=n_v)
            start = np.concatenate([[0], np.cumsum(counts)[:-1]])
            slot = np.arange(len(vert)) - start[vert]
            table = np.full((n_v, max(int(counts.max()), 1)), -1, dtype=np.int64)
            table[vert, slot] = face
            return table
        return self._root_cache("vertex_faces", build)

    def _edge_topology(self):
        """(face-adjacency pairs (m, 2), bool mask of faces with a vertex on the free boundary)."""
        def build(root):
            faces = root._faces
            edges = np.sort(np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1), axis=2)
            edges = edges.reshape(-1, 2)
            edge_face = np.repeat(np.arange(len(faces)), 3)
            _, inverse, counts = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
            inverse = inverse.ravel()
            free_vertices = np.unique(edges[counts[inverse] == 1])
            on_boundary = np.isin(faces, free_vertices).any(axis=1)
            order = np.argsort(inverse, kind="stable")
            inv_sorted, face_sorted = inverse[order], edge_face[order]
            same = inv_sorted[1:] == inv_sorted[:-1]
            pairs = np.stack([face_sorted[:-1][same], face_sorted[1:][same]], axis=1)
            return pairs, on_boundary
        return self._root_cache("edge_topology", build)


@dataclass(frozen=True)
class Material:
    """Spring material of the elastic foundation (seed Eq. 4.10, App. B.1.6).

    Parameters
    ----------
    E : float
        Elastic modulus (MPa), > 0.  Seed: 1 MPa.
    nu : float
        Poisson's ratio, 0 < nu < 0.5.  Seed: 0.42.
    law : {"linear", "log"}
        ``p = K d / h`` or ``p = -K ln(1 - d / h)``.

    Examples
    --------
    >>> from pfdea.contact import Material
    >>> round(Material().K, 4)
    2.5528
    >>> Material(law="log").stress([0.5], [2.0]).round(4).tolist()
    [0.7344]
    """

    E: float = 1.0
    nu: float = 0.42
    law: str = "linear"

    def __post_init__(self):
        for name in ("E", "nu"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise InputError(f"Material: {name}={value!r} must be a number")
            if not np.isfinite(value):
                raise InputError(f"Material: {name}={value!r} must be finite")
        if not self.E > 0:
            raise InputError(f"Material: E={self.E!r} MPa must be > 0")
        if not 0 < self.nu < 0.5:
            raise InputError(f"Material: nu={self.nu!r} must satisfy 0 < nu < 0.5")
        if self.law not in _LAWS:
            raise InputError(f"Material: law={self.law!r}; use one of {_LAWS}")

    @property
    def K(self) -> float:
        """Aggregate modulus ``(1 - nu) E / ((1 + nu)(1 - 2 nu))`` (MPa)."""
        return (1.0 - self.nu) * self.E / ((1.0 + self.nu) * (1.0 - 2.0 * self.nu))

    def stress(self, depth, h) -> np.ndarray:
        """Contact stress (MPa) of springs of deformation ``depth`` and total thickness ``h`` (mm).

        ``depth <= 0`` gives 0.  With the log law, ``d / h`` above :data:`LOG_LAW_LIMIT` follows the
        tangent line at that point (finite, continuous, increasing; such springs are over-compressed
        and :func:`solve` flags those with ``d >= h``).

        Examples
        --------
        >>> from pfdea.contact import Material
        >>> m = Material(E=1.0, nu=0.42)
        >>> m.stress([1.0, 0.0], [4.0, 4.0]).round(4).tolist()
        [0.6382, 0.0]
        """
        d = np.clip(np.asarray(depth, dtype=np.float64), 0.0, None)
        h = np.asarray(h, dtype=np.float64)
        safe_h = np.where(h > 0, h, 1.0)
        ratio = np.where(h > 0, d / safe_h, 0.0)
        if self.law == "linear":
            return self.K * ratio
        lim = LOG_LAW_LIMIT
        below = -self.K * np.log1p(-np.minimum(ratio, lim))
        slope = self.K / (1.0 - lim)  # d p / d (d/h) at the limit
        return np.where(ratio <= lim, below, -self.K * np.log1p(-lim) + slope * (ratio - lim))


@dataclass
class ContactResult:
    """Per-patellar-face springs and totals of one pose (arrays aligned with the patellar faces).

    Attributes
    ----------
    depth : (n,) ndarray
        Spring deformation d (mm); 0 off contact.
    stress : (n,) ndarray
        Contact stress (MPa); 0 off contact.
    in_contact : (n,) bool ndarray
        Faces carrying a spring.
    partner : (n,) int ndarray
        Femoral face paired with each patellar face, -1 if none.
    h : (n,) ndarray
        Total thickness at the pair (patellar + femoral, mm); 0 where ``partner == -1``.
    over_thickness : (n,) bool ndarray
        ``depth >= h`` (over-compressed springs), with ``n_over_thickness`` their count.
    areas, centers, normals : ndarray
        Patellar face areas (mm^2), centroids and unit normals in the common frame.
    area_mm2, force_n : float
        Contact area (sum of contacting face areas) and force (sum of stress x area).
    force_vector : (3,) ndarray
        Force on the patella from the femur (N, common frame): ``-sum(p A n_patella)``.
    method, law : str
        How it was computed.
    """

    depth: np.ndarray
    stress: np.ndarray
    in_contact: np.ndarray
    partner: np.ndarray
    h: np.ndarray
    over_thickness: np.ndarray
    areas: np.ndarray
    centers: np.ndarray
    normals: np.ndarray
    method: str
    law: str
    area_mm2: float = field(init=False)
    force_n: float = field(init=False)
    force_vector: np.ndarray = field(init=False)
    n_over_thickness: int = field(init=False)

    def __post_init__(self):
        self.area_mm2 = float(self.areas[self.in_contact].sum())
        pa = self.stress * self.areas
        self.force_n = float(pa.sum())
        self.force_vector = -(pa[:, None] * self.normals).sum(axis=0)
        self.n_over_thickness = int(self.over_thickness.sum())

    @property
    def faces_over_thickness(self) -> np.ndarray:
        """Indices of the patellar faces with ``depth >= h``."""
        return np.flatnonzero(self.over_thickness)

    @property
    def peak_mpa(self) -> float:
        """Largest stress (MPa), 0 without contact."""
        return float(self.stress.max(initial=0.0))


# ------------------------------------------------------------------------------------------------
# geometric kernels
def _ball_candidates(tree: cKDTree, points: np.ndarray, radius, k0: int = 16):
    """All (row, index) pairs with ``|tree.data[index] - points[row]| <= radius`` (complete).

    Dense k-nearest queries with an upper bound, growing ``k`` for the rows where it saturates.
    """
    n_data = tree.n
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), (len(points),))
    rows_out, idx_out = [], []
    todo = np.arange(len(points))
    k = min(k0, n_data)
    while len(todo):
        # one query per distinct radius keeps the bound exact; radii here are few (per-call scalars)
        _, idx = tree.query(points[todo], k=k, distance_upper_bound=float(radius[todo].max()))
        idx = idx.reshape(len(todo), k)
        full = (idx[:, -1] < n_data) & (k < n_data)
        keep = ~full
        r, c = np.nonzero(idx[keep] < n_data)
        rows_out.append(todo[keep][r])
        idx_out.append(idx[keep][r, c])
        todo = todo[full]
        k = min(4 * k, n_data)
    return np.concatenate(rows_out), np.concatenate(idx_out)


def _in_root_frame(points, vectors, body: Cartilage):
    """Express common-frame points and vectors in ``body``'s unposed (root) frame."""
    R, t = body.T_pose[:3, :3], body.T_pose[:3, 3]
    return (points - t) @ R, vectors @ R


def _ray_springs(patella: Cartilage, femur: Cartilage, max_depth: float, max_normal_dot: float):
    origins, dirs = _in_root_frame(patella.centers, -patella.normals, femur)
    t, partner = first_hits(femur._ray_index(), origins, dirs, max_depth, facing_normals=-dirs)
    in_contact = np.isfinite(t) & (t > 0.0)
    # n_p . n_f at the hit (n_p = -dirs in the femur's root frame): grazing hits are no springs.
    normal_dot = -np.einsum("ij,ij->i", dirs, femur._root_normals[np.maximum(partner, 0)])
    in_contact &= normal_dot < max_normal_dot
    depth = np.where(in_contact, t, 0.0)
    partner = np.where(in_contact, partner, -1)
    return depth, in_contact, partner


def _nearest_vertex_fallback(points, femur: Cartilage, max_depth: float):
    """Seed fallback: nearest femoral vertex, then the nearest incentre among its attached faces.

    Vertices farther than ``max_depth`` + the longest femoral edge are not searched (-1): any
    spring from them is at least ``max_depth`` long and fails the seed's distance test anyway.
    """
    tri = femur._root_triangles
    longest = float(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max())
    n_v = len(femur._root_vertices)
    _, vid = femur._vertex_tree().query(points, k=1, distance_upper_bound=max_depth + longest)
    found = vid < n_v
    faces = np.where(found[:, None], femur._vertex_faces()[np.where(found, vid, 0)], -1)
    ic = femur._root._incenters
    d = np.linalg.norm(ic[np.maximum(faces, 0)] - points[:, None, :], axis=2)
    d = np.where(faces >= 0, d, np.inf)
    return np.where(found, faces[np.arange(len(points)), np.argmin(d, axis=1)], -1)


def _seed_springs(patella: Cartilage, femur: Cartilage, max_depth: float, max_normal_dot: float):
    """App. B.1.5 vectorised (see :func:`solve` for the steps and interpretations)."""
    ic_p, n_p = _in_root_frame(patella._root._incenters @ patella.T_pose[:3, :3].T + patella.T_pose[:3, 3],
                               patella.normals, femur)
    ic_f = femur._root._incenters
    n_f = femur._root_normals
    n = len(ic_p)
    _, on_boundary = patella._edge_topology()

    # 1) cone search: femoral incentres within 6 mm with n_p . unit(c_f - c_p) < -0.99, nearest wins.
    partner = np.full(n, -1, dtype=np.int64)
    interior = np.flatnonzero(~on_boundary)
    tan_cone = np.sqrt(1.0 - SEED_CONE_DOT ** 2) / -SEED_CONE_DOT
    best = np.full(len(interior), np.inf)
    tree = femur._incenter_tree()
    edges = np.linspace(0.0, SEED_SEARCH_RADIUS_MM, 7)    # cover the cone by 6 balls on its axis
    for a0, a1 in zip(edges[:-1], edges[1:]):
        centre = ic_p[interior] - n_p[interior] * (0.5 * (a0 + a1))
        r = np.hypot(0.5 * (a1 - a0), a1 * tan_cone)
        rows, cand = _ball_candidates(tree, centre, r)
        v = ic_f[cand] - ic_p[interior[rows]]
        dist = np.linalg.norm(v, axis=1)
        cosang = np.einsum("ij,ij->i", v, n_p[interior[rows]]) / np.where(dist > 0, dist, 1.0)
        ok = (dist <= SEED_SEARCH_RADIUS_MM) & (cosang < SEED_CONE_DOT) & (dist > 0)
        rows, cand, dist = rows[ok], cand[ok], dist[ok]
        order = np.lexsort((dist, rows))
        rows, cand, dist = rows[order], cand[order], dist[order]
        first = np.r_[True, rows[1:] != rows[:-1]] if len(rows) else np.zeros(0, bool)
        rows, cand, dist = rows[first], cand[first], dist[first]
        better = dist < best[rows]
        best[rows[better]] = dist[better]
        partner[interior[rows[better]]] = cand[better]

    # 2) free-boundary faces, and faces with no candidate in the cone: nearest-vertex fallback.
    fallback = np.flatnonzero(partner < 0)
    if len(fallback):
        partner[fallback] = _nearest_vertex_fallback(ic_p[fallback], femur, max_depth)

    # 3) penetration tests (threshold -0.7 on both dots, distance below the depth limit).
    paired = partner >= 0
    spring = ic_f[np.maximum(partner, 0)] - ic_p
    length = np.linalg.norm(spring, axis=1)
    unit_dot = np.einsum("ij,ij->i", n_p, spring) / np.where(length > 0, length, 1.0)
    normal_dot = np.einsum("ij,ij->i", n_p, n_f[np.maximum(partner, 0)])
    overlap = paired & (unit_dot < SEED_THRESHOLD) & (normal_dot < max_normal_dot) & (length < max_depth)

    # 4) refineOverlap: fill holes / notches of the patch (faces with >= 2 of 3 edge neighbours in it).
    pairs, _ = patella._edge_topology()
    for _ in range(SEED_REFINE_PASSES):
        inside = overlap[pairs]
        count = np.bincount(pairs[inside[:, 1], 0], minlength=n) + np.bincount(pairs[inside[:, 0], 1], minlength=n)
        grown = overlap | (count >= 2)
        if (grown == overlap).all():
            break
        overlap = grown

    # 5) Eq. 4.9: springs projected on the patellar normal, d = -S . n_p (>= 0).
    overlap &= paired  # a filled face needs a partner
    depth = np.where(overlap, np.clip(-np.einsum("ij,ij->i", spring, n_p), 0.0, None), 0.0)
    return depth, overlap, np.where(overlap, partner, -1)


def solve(patella: Cartilage, femur: Cartilage, material: Material, method: str = "ray",
          max_depth_mm: float = 10.0, max_normal_dot: float = SEED_THRESHOLD) -> ContactResult:
    """Contact springs, stress and totals of one pose (seed 4.1.1.3, App. B.1.5-B.1.6).

    Parameters
    ----------
    patella, femur : Cartilage
        Both posed in one frame (use :meth:`Cartilage.transformed`).  Springs live on the
        patellar faces.
    material : Material
        Spring law and constants.
    method : {"ray", "seed"}
        ``"ray"``: exact depth along ``-n_patella`` to the femoral surface (module docstring).
        ``"seed"``: the dissertation's B.1.5, vectorised, with these readings of its text:

        1. Patellar and femoral faces are represented by their incentres (MATLAB ``incenter``).
        2. Faces with a vertex on the patella's free boundary (``freeBoundary``) pair with the
           femoral face, among those attached to the nearest femoral vertex, whose incentre is
           nearest (``nearestNeighbor`` + ``vertexAttachments``).
        3. Other faces: femoral incentres within 6 mm (``rangesearch``) with
           ``n_p . unit(c_f - c_p) < -0.99`` are candidates, the nearest wins; with none, the
           fallback of 2. is used (as the seed does).
        4. A pair overlaps when ``n_p . unit(S) < -0.7``, ``n_p . n_f < -0.7`` and
           ``|S| < max_depth_mm`` (the seed's 10 mm), S the spring ``c_f - c_p``.  The seed's
           second clause, on one component of unit(S) along a global "primary direction" axis,
           is left out: the axis is not defined in the text and depends on the lab frame (so the
           result would not be invariant under a rigid motion of both bodies).
        5. ``refineOverlap(mesh, overlap, 3)`` (not listed in the seed) is read as 3 passes of
           hole filling: a face joins the patch when at least 2 of its 3 edge neighbours are in
           it (fills 1-3 face holes and notches of the rim).
        6. Eq. 4.9: ``d = |S . n_p|`` for overlapping springs, ``max(-S . n_p, 0)`` for filled
           faces (a filled face that is not behind the femur carries no load).
    max_depth_mm : float
        Deepest spring considered (mm): rays are cast this far; seed springs must be shorter.
    max_normal_dot : float
        A spring needs the two surfaces to face each other: ``n_p . n_f < max_normal_dot``
        (default the seed's -0.7, B.1.5, about 46 degrees from anti-parallel), for both methods.
        It keeps a ray that grazes a steep femoral wall or exits through the far side of the
        femoral cartilage (rim faces of a split cartilage solid) from becoming a deep false
        spring. Pass ``0.0`` to keep every facing hit.

    Returns
    -------
    ContactResult
        No overlap gives a valid result with zero contact.

    Raises
    ------
    InputError
        Wrong types, unknown ``method``, non-positive or non-finite ``max_depth_mm``.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.contact import Cartilage, Material, solve
    >>> square = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    >>> femur = trimesh.Trimesh(10 * square, [[0, 1, 2], [0, 2, 3]])               # z = 0, normal +z
    >>> patella = trimesh.Trimesh(5 * square - [0, 0, 0.5], [[0, 2, 1], [0, 3, 2]])  # 0.5 mm below, normal -z
    >>> res = solve(Cartilage(patella, [2.0, 2.0]), Cartilage(femur, [2.0, 2.0]), Material())
    >>> res.depth.tolist(), res.stress.round(4).tolist(), res.area_mm2, round(res.force_n, 3)
    ([0.5, 0.5], [0.3191, 0.3191], 100.0, 31.91)
    """
    if not isinstance(patella, Cartilage):
        raise InputError(f"patella: expected a pfdea.contact.Cartilage, got {type(patella).__name__}")
    if not isinstance(femur, Cartilage):
        raise InputError(f"femur: expected a pfdea.contact.Cartilage, got {type(femur).__name__}")
    if not isinstance(material, Material):
        raise InputError(f"material: expected a pfdea.contact.Material, got {type(material).__name__}")
    if method not in _METHODS:
        raise InputError(f"method={method!r}: use one of {_METHODS}")
    if isinstance(max_depth_mm, bool) or not isinstance(max_depth_mm, (int, float, np.floating, np.integer)) \
            or not np.isfinite(max_depth_mm) or max_depth_mm <= 0:
        raise InputError(f"max_depth_mm={max_depth_mm!r}: must be a positive finite number of mm")
    if isinstance(max_normal_dot, bool) or not isinstance(max_normal_dot, (int, float, np.floating, np.integer)) \
            or not -1.0 <= max_normal_dot <= 0.0:
        raise InputError(f"max_normal_dot={max_normal_dot!r}: must be a number in [-1, 0]")
    springs = _ray_springs if method == "ray" else _seed_springs
    depth, in_contact, partner = springs(patella, femur, float(max_depth_mm), float(max_normal_dot))
    h = np.where(partner >= 0, patella.thickness + femur.thickness[np.maximum(partner, 0)], 0.0)
    stress = np.where(in_contact, material.stress(depth, h), 0.0)
    over = in_contact & (depth >= h)
    return ContactResult(depth=depth, stress=stress, in_contact=in_contact, partner=partner, h=h,
                         over_thickness=over, areas=patella.areas, centers=patella.centers,
                         normals=patella.normals, method=method, law=material.law)
