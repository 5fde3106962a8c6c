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
    normal faces the patellar one (``n_p . n_f < 0``) gives ``d`` and the partner
    (``hit_rule="facing"``, the default; JAM's own rule, the first hit whatever its facing, is
    ``hit_rule="first"``).  It converges with mesh refinement (see the analytic tests).
``method="seed"``
    The dissertation's algorithm (App. B.1.5), vectorised.  See :func:`solve` for each step and
    every interpretation made of the seed text.

Depth at or beyond the total thickness (``d >= h``) is reported (``over_thickness``), never turned
into inf or NaN: the linear law is simply evaluated; the log law, singular at ``d = h``, follows
``-K ln(1 - d/h)`` up to ``d = 0.99 h`` (:data:`LOG_LAW_LIMIT`) and its tangent line beyond, so
stress stays finite, continuous and increasing.

Exposed bone (lesion-aware contact, :mod:`pfdea.lesions`): a :class:`Cartilage` may carry faces
flagged ``exposed`` (bone showing through a full-thickness lesion) with thickness 0, so the spring
of a pair has ``h`` = the opposing thickness alone, and ``h = 0`` where bone meets bone.  With the
default :class:`Material` (the seed's cartilage-only model) a spring with ``h = 0`` carries no
stress (and :func:`solve` warns); ``Material(bone=BoneLayer())`` adds the stiff bone layer of
:func:`stiffened_stress`, which takes over wherever ``d > h``.

The rays are traced by :mod:`pfdea.raycast` (``engine="embree"``: Intel Embree through Open3D,
distances refined in double precision, the default when it imports; ``engine="exact"``: the float64
reference marcher).  Computation happens in the *unposed* frame of the femur so that its ray scene
and KD-trees are built once per surface, not once per pose; results are reported in the common
(posed) frame.  Springs the search depth cut off are reported, never dropped silently
(``ContactResult.beyond_search``).  :func:`solve_trajectory` solves a whole motion in one call.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from pfdea import _checks
from pfdea.errors import InputError, PfdeaWarning
from pfdea.raycast import EmbreeIndex, RayIndex, check_engine, first_hits

__all__ = [
    "Cartilage",
    "Material",
    "BoneLayer",
    "ContactResult",
    "solve",
    "stiffened_stress",
    "LOG_LAW_LIMIT",
    "SEED_SEARCH_RADIUS_MM",
    "SEED_CONE_DOT",
    "SEED_THRESHOLD",
    "SEED_REFINE_PASSES",
    "HIT_RULES",
    "BEYOND_SEARCH_FACTOR",
    "ContactWarning",
    "Trajectory",
    "solve_trajectory",
    "patella_rays",
]

#: Log law: above ``d / h = LOG_LAW_LIMIT`` the stress follows the tangent line of the log law.
LOG_LAW_LIMIT = 0.99

#: Largest elastic modulus :class:`Material` accepts (MPa): 1e6 MPa = 1000 GPa, about diamond's;
#: beyond it a modulus is a unit error (Pa given as MPa), and E near 1e308 overflows to inf force.
MAX_MODULUS_MPA = 1e6
#: Seed B.1.5: ``rangesearch(fcart_Mdl, IC, 6.0)`` radius (mm).
SEED_SEARCH_RADIUS_MM = 6.0
#: Seed B.1.5: candidates kept when ``dot(n_p, unit(c_f - c_p)) < -0.99`` (the cone along -normal).
SEED_CONE_DOT = -0.99
#: Seed B.1.5: ``threshold = threshold_norms = -0.7`` for the penetration tests.
SEED_THRESHOLD = -0.7
#: Seed B.1.5: ``refineOverlap(..., 3)``, read here as three hole-filling passes.
SEED_REFINE_PASSES = 3
_LAWS = ("linear", "log")
_METHODS = ("ray", "seed")
#: Springs deeper than ``max_depth_mm`` are looked for up to this multiple of it, and reported.
BEYOND_SEARCH_FACTOR = 2.0
#: Hit rules of the ray method (see :func:`solve`).
HIT_RULES = ("facing", "first")


class Cartilage:
    """An articular cartilage surface and its per-face thickness, posed in some frame.

    Parameters
    ----------
    surface : trimesh.Trimesh
        Articular surface (mm).  Face normals must point out of the cartilage, toward the
        opposing body.  Faces of zero area are refused (they have no normal).
    thickness : (n_faces,) array_like
        Cartilage thickness (mm) of each face, aligned with ``surface.faces``; finite and > 0
        (exactly 0 on ``exposed`` faces).
    name : str
        Used in error messages.
    min_area_mm2, min_faces : float, int, optional
        Smallest area and face count accepted as a cartilage (default
        :data:`pfdea.mesh.MIN_CARTILAGE_AREA_MM2`, :data:`pfdea.mesh.MIN_CARTILAGE_FACES`: a 10 x 10 mm
        patch of 50 faces); 0 turns the check off (small analytic test surfaces). Duplicated faces
        are always refused.
    exposed : (n_faces,) array_like of bool, optional
        Faces of bone exposed by a full-thickness lesion (thickness 0); see
        :func:`pfdea.lesions.contact_surface`.  Default: none.

    Attributes
    ----------
    centers, normals, areas : numpy.ndarray
        Face centroids (n, 3), unit face normals (n, 3) and face areas (n,) in the posed frame.
    thickness : numpy.ndarray
        Per-face thickness (mm), read-only.
    exposed : numpy.ndarray of bool
        Exposed-bone faces (read-only; all False for plain cartilage).
    T_pose : numpy.ndarray
        4x4 transform from the frame the surface was given in to the current (posed) frame.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.contact import Cartilage
    >>> sheet = trimesh.creation.box(extents=(10, 10, 1))
    >>> layer = Cartilage(sheet, np.full(len(sheet.faces), 2.0), min_area_mm2=0, min_faces=0)
    >>> T = np.eye(4); T[:3, 3] = [0, 0, 5]
    >>> round(float(layer.transformed(T).centers[:, 2].mean() - layer.centers[:, 2].mean()), 9)
    5.0
    """

    def __init__(self, surface, thickness, name: str = "cartilage", exposed=None,
                 min_area_mm2: float | None = None, min_faces: int | None = None):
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
        if exposed is None:
            exposed = np.zeros(len(faces), dtype=bool)
        else:
            exposed = np.asarray(exposed)
            if exposed.shape != (len(faces),) or exposed.dtype != bool:
                raise InputError(f"{name}: exposed must be a bool array of shape ({len(faces)},), "
                                 f"got {exposed.dtype} {exposed.shape}")
            if (thickness[exposed] != 0).any():
                raise InputError(f"{name}: exposed (bone) faces must have thickness 0; "
                                 f"{int((thickness[exposed] != 0).sum())} do not")
        if (thickness[~exposed] <= 0).any():
            raise InputError(f"{name}: thickness must be > 0 mm; {int((thickness[~exposed] <= 0).sum())} faces are "
                             f"not (flag exposed bone faces with exposed=)")
        tri = vertices[faces]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        double_area = np.linalg.norm(cross, axis=1)
        scale = max(float(np.ptp(vertices, axis=0).max()), 1e-300)
        bad = double_area <= 1e-12 * scale * scale
        if bad.any():
            raise InputError(f"{name}: {int(bad.sum())} faces have zero area (no normal); clean the mesh first "
                             f"(pfdea.mesh.load removes them)")
        n_flipped = _inconsistently_wound_edges(faces, len(vertices))
        if n_flipped:
            raise InputError(f"{name}: the surface's winding is inconsistent: {n_flipped} edges are shared by two "
                             f"faces wound the same way, so part of the surface faces into the cartilage and its "
                             f"faces could carry no contact (area and force silently too low); repair it with "
                             f"trimesh.repair.fix_winding(mesh) (pfdea.mesh.load does) and check its normals")
        from pfdea.mesh import MIN_CARTILAGE_AREA_MM2, MIN_CARTILAGE_FACES, check_cartilage_size

        check_cartilage_size(surface, name,
                             MIN_CARTILAGE_AREA_MM2 if min_area_mm2 is None else min_area_mm2,
                             MIN_CARTILAGE_FACES if min_faces is None else min_faces)
        thickness = thickness.copy()
        thickness.setflags(write=False)
        exposed = exposed.copy()
        exposed.setflags(write=False)
        self.name = name
        self.thickness = thickness
        self.exposed = exposed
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
        >>> c = Cartilage(s, np.ones(len(s.faces)), min_area_mm2=0, min_faces=0)
        >>> R = np.diag([-1.0, -1.0, 1.0, 1.0])   # 180 degrees about z
        >>> bool(np.allclose(c.transformed(R).normals, -c.normals * [1, 1, -1]))
        True
        """
        T = _checks.rigid(T, f"{self.name}: T")
        return self._with_pose(T @ self.T_pose)

    def _with_pose(self, T_pose) -> "Cartilage":
        """A copy of the root surface posed by ``T_pose`` (from the root frame; not checked)."""
        posed = object.__new__(Cartilage)
        root = self._root
        posed.__dict__.update({k: root.__dict__[k] for k in (
            "name", "thickness", "exposed", "_root_vertices", "_faces", "_root_triangles", "_root_normals",
            "_root_centers", "areas")})
        posed._root = root
        posed._surface = None
        posed.T_pose = T_pose
        R, t = T_pose[:3, :3], T_pose[:3, 3]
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
        """Geometry of the root (unposed) surface, built once and shared by every posed copy.

        Held in the root's own ``_geometry`` dict (the surface is immutable once wrapped: the
        Cartilage keeps its own copies of vertices and faces).
        """
        root = self._root
        cache = root.__dict__.setdefault("_geometry", {})
        if key not in cache:
            cache[key] = build(root)
        return cache[key]

    def ray_index(self, engine: str | None = None):
        """The ray engine's search structure of this surface (built once, in the unposed frame).

        Shared by every posed copy; :func:`solve` uses it.  ``engine``: ``"embree"``
        (:class:`pfdea.raycast.EmbreeIndex`), ``"exact"`` (:class:`pfdea.raycast.RayIndex`), or
        ``None`` for the default.

        Examples
        --------
        >>> import numpy as np, trimesh
        >>> from pfdea.contact import Cartilage
        >>> c = Cartilage(trimesh.creation.box(), np.ones(12), min_area_mm2=0, min_faces=0)
        >>> c.ray_index("exact") is c.transformed(np.eye(4)).ray_index("exact")
        True
        """
        return self._ray_index(check_engine(engine))

    def _ray_index(self, engine: str = "exact"):
        """Ray index of the root surface for ``engine`` (built once, shared by every pose).

        ``"exact"``: :class:`pfdea.raycast.RayIndex`; ``"embree"``: :class:`pfdea.raycast.EmbreeIndex`.
        """
        if engine == "exact":
            return self._root_cache("ray_index:exact", lambda root: RayIndex.build(root._root_triangles))
        return self._root_cache("ray_index:embree",
                                lambda root: EmbreeIndex(root._root_vertices, root._faces))

    def _ray_rows(self) -> np.ndarray:
        """(n, 7) rows ``[c, 1, n]`` of the root face centres and normals.

        ``rows @ B`` with a (7, 6) block matrix gives the rays ``[R c + t, -R n]`` of a pose in one
        product (see :func:`_pose_block`).
        """
        def build(root):
            return np.ascontiguousarray(np.hstack([root._root_centers, np.ones((root.n_faces, 1)),
                                                   root._root_normals]))
        return self._root_cache("ray_rows", build)

    def _ray_columns32(self):
        """``(XT, c0)``: the transpose of :meth:`_ray_rows` with the centres taken about their mean
        ``c0``, (7, n) float32 and contiguous (:func:`_pose_rays32`).

        Centred, the single-precision product's rounding is that of the surface's extent and of
        the rays' own coordinates, however far the root frame's origin lies from the surface.
        """
        def build(root):
            X = root._ray_rows()
            c0 = X[:, :3].mean(axis=0)
            XT = np.array(X.T, dtype=np.float64)
            XT[:3] -= c0[:, None]
            return np.ascontiguousarray(XT, dtype=np.float32), c0
        return self._root_cache("ray_columns32", build)

    def _incenter_tree(self):
        return self._root_cache("incenter_tree", lambda root: cKDTree(root._incenters))

    def _vertex_tree(self):
        return self._root_cache("vertex_tree", lambda root: cKDTree(root._root_vertices))

    def _center_tree(self):
        """KD-tree of the root-frame face centres (built once, shared by every pose)."""
        return self._root_cache("center_tree", lambda root: cKDTree(root._root_centers))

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


def _inconsistently_wound_edges(faces: np.ndarray, n_vertices: int) -> int:
    """Edges shared by exactly two faces that traverse it in the same direction (0 when consistent)."""
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
    undirected = np.sort(directed, axis=1)
    _, inverse, count = np.unique(undirected[:, 0] * n_vertices + undirected[:, 1], return_inverse=True,
                                  return_counts=True)
    interior = count[inverse] == 2                      # manifold interior edges (boundary/non-manifold skipped)
    _, same_way = np.unique(directed[interior, 0] * n_vertices + directed[interior, 1], return_counts=True)
    return int(np.count_nonzero(same_way == 2))


def _check_number(owner, name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise InputError(f"{owner}: {name}={value!r} must be a number")
    if not np.isfinite(value):
        raise InputError(f"{owner}: {name}={value!r} must be finite")


@dataclass(frozen=True)
class BoneLayer:
    """Stiff subchondral bone layer under each articular surface (lesion-aware contact).

    Each body is given a bone layer of thickness ``thickness_mm`` and aggregate modulus
    ``K = (1 - nu) E / ((1 + nu)(1 - 2 nu))``; the two layers act in series, so beyond full
    cartilage compression a spring stiffens by ``K / (2 thickness_mm)`` MPa per mm of further
    depth (:func:`stiffened_stress`).  Bone is rigid while cartilage remains (the seed's model).

    The defaults are stated modelling choices, not measurements of a knee: ``E`` is of the order
    of the subchondral bone tissue modulus (about 1.15 GPa, Choi et al. 1990, J Biomech 23:1103),
    ``nu`` is a typical value for bone, ``thickness_mm`` an assumed subchondral plate thickness.
    Cohen and co-workers (the seed's ref. [253], tuberosity-transfer models) stiffened the contact
    for "excessive" (bone-to-bone) penetration; this layer is the stiff-layer form of that idea,
    not their exact law.

    Parameters
    ----------
    E : float
        Modulus of the bone layer (MPa), > 0.
    nu : float
        Poisson's ratio of the layer, 0 < nu < 0.5.
    thickness_mm : float
        Thickness of the layer of each body (mm), > 0.

    Examples
    --------
    >>> from pfdea.contact import BoneLayer
    >>> round(BoneLayer().K, 1), BoneLayer().thickness_mm
    (1548.1, 1.0)
    """

    E: float = 1150.0
    nu: float = 0.3
    thickness_mm: float = 1.0

    def __post_init__(self):
        for name in ("E", "nu", "thickness_mm"):
            _check_number("BoneLayer", name, getattr(self, name))
        if not self.E > 0:
            raise InputError(f"BoneLayer: E={self.E!r} MPa must be > 0")
        if not 0 < self.nu < 0.5:
            raise InputError(f"BoneLayer: nu={self.nu!r} must satisfy 0 < nu < 0.5")
        if not self.thickness_mm > 0:
            raise InputError(f"BoneLayer: thickness_mm={self.thickness_mm!r} must be > 0")

    @property
    def K(self) -> float:
        """Aggregate modulus of the layer (MPa)."""
        return (1.0 - self.nu) * self.E / ((1.0 + self.nu) * (1.0 - 2.0 * self.nu))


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
    bone : BoneLayer, optional
        Stiff bone layer taking over beyond full cartilage compression (``d > h``, and bone on
        bone, ``h = 0``): :func:`stiffened_stress`.  Default None: the seed's cartilage-only model.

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
    bone: BoneLayer | None = None

    def __post_init__(self):
        for name in ("E", "nu"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise InputError(f"Material: {name}={value!r} must be a number")
            if not np.isfinite(value):
                raise InputError(f"Material: {name}={value!r} must be finite")
        if not self.E > 0:
            raise InputError(f"Material: E={self.E!r} MPa must be > 0")
        if self.E > MAX_MODULUS_MPA:
            raise InputError(f"Material: E={self.E!r} MPa is beyond any material ({MAX_MODULUS_MPA:g} MPa = "
                             f"{MAX_MODULUS_MPA / 1e3:g} GPa, diamond's order; cartilage is about 1-15 MPa): is E "
                             f"in Pa instead of MPa? Stresses and forces would be meaningless or infinite")
        if not 0 < self.nu < 0.5:
            raise InputError(f"Material: nu={self.nu!r} must satisfy 0 < nu < 0.5")
        if self.law not in _LAWS:
            raise InputError(f"Material: law={self.law!r}; use one of {_LAWS}")
        if self.bone is not None and not isinstance(self.bone, BoneLayer):
            raise InputError(f"Material: bone must be a pfdea.contact.BoneLayer or None, got {type(self.bone).__name__}")

    @property
    def K(self) -> float:
        """Aggregate modulus ``(1 - nu) E / ((1 + nu)(1 - 2 nu))`` (MPa)."""
        return (1.0 - self.nu) * self.E / ((1.0 + self.nu) * (1.0 - 2.0 * self.nu))

    def spring_stress(self, depth, h_casting, h_target) -> tuple[np.ndarray, np.ndarray]:
        """Total thickness ``h = h_casting + h_target`` and :meth:`stress` (MPa) of springs of deformation
        ``depth`` between a casting face and the target face it meets (mm).

        The one call by which every solver (one pose, trajectories) turns spring depths into stress: a
        material whose law needs each layer on its own (each its own E, nu and h, e.g.
        :class:`pfdea.jam.LayeredMaterial`) has the same method.

        Examples
        --------
        >>> from pfdea.contact import Material
        >>> h, p = Material().spring_stress([1.0], [1.5], [2.5])
        >>> h.tolist(), p.round(4).tolist()
        ([4.0], [0.6382])
        """
        h = np.asarray(h_casting, dtype=np.float64) + np.asarray(h_target, dtype=np.float64)
        return h, self.stress(depth, h)

    def stress(self, depth, h) -> np.ndarray:
        """Contact stress (MPa) of springs of deformation ``depth`` and total thickness ``h`` (mm).

        ``depth <= 0`` gives 0.  With the log law, ``d / h`` above :data:`LOG_LAW_LIMIT` follows the
        tangent line at that point (finite, continuous, increasing; such springs are over-compressed
        and :func:`solve` flags those with ``d >= h``).  ``h = 0`` (bone on bone) gives 0, unless
        ``bone`` is set: then the law is :func:`stiffened_stress`.

        Examples
        --------
        >>> from pfdea.contact import Material
        >>> m = Material(E=1.0, nu=0.42)
        >>> m.stress([1.0, 0.0], [4.0, 4.0]).round(4).tolist()
        [0.6382, 0.0]
        """
        if self.bone is not None:
            return stiffened_stress(depth, h, self)
        d = np.maximum(np.asarray(depth, dtype=np.float64), 0.0)
        h = np.asarray(h, dtype=np.float64)
        positive = h > 0
        if positive.all():
            ratio = d / h        # (the same quotients as the masked division below, without its mask)
        else:
            ratio = np.divide(d, h, out=np.zeros(np.broadcast(d, h).shape), where=positive)
        if self.law == "linear":
            return self.K * ratio
        lim = LOG_LAW_LIMIT
        below = -self.K * np.log1p(-np.minimum(ratio, lim))
        slope = self.K / (1.0 - lim)  # d p / d (d/h) at the limit
        return np.where(ratio <= lim, below, -self.K * np.log1p(-lim) + slope * (ratio - lim))


class ContactWarning(PfdeaWarning):
    """A contact result that may be wrong (for example springs beyond the search depth)."""


def stiffened_stress(depth, h, material: Material, bone: BoneLayer | None = None) -> np.ndarray:
    """Cartilage law up to full compression, then a stiff bone layer (lesion-aware contact).

    ::

        p = p_c(d, h)                                      d <= h
        p = p_c(h, h) + K_b (d - h) / (2 t_b)              d >  h
        p = K_b d / (2 t_b)                                h = 0 (bone on bone)

    ``p_c`` is the cartilage law of ``material`` (linear or log, :meth:`Material.stress` without a
    bone layer), ``K_b`` and ``t_b`` the aggregate modulus and thickness of the bone layer of each
    body (two layers in series).  ``p`` is continuous in ``d`` at ``d = h`` for every ``h``,
    increasing, finite for any finite depth, and 0 for ``d <= 0``.  At ``h = 0`` only the bone
    layers act (the cartilage term ``p_c(h, h)``, ``K`` for the linear law, is absent there).

    Parameters
    ----------
    depth, h : array_like
        Spring deformation and total cartilage thickness at the pair (mm), broadcast together.
    material : Material
        Cartilage constants and law.
    bone : BoneLayer, optional
        Default ``material.bone``.

    Returns
    -------
    numpy.ndarray
        Stress (MPa).

    Raises
    ------
    InputError
        No bone layer given (neither ``bone`` nor ``material.bone``), or ``h < 0``.

    Examples
    --------
    >>> from pfdea.contact import BoneLayer, Material, stiffened_stress
    >>> m = Material(bone=BoneLayer(E=1000.0, nu=0.3, thickness_mm=1.0))
    >>> stiffened_stress([1.0, 2.0, 2.1, 0.1], [2.0, 2.0, 2.0, 0.0], m).round(3).tolist()
    [1.276, 2.553, 69.861, 67.308]
    """
    if not isinstance(material, Material):
        raise InputError(f"material: expected a pfdea.contact.Material, got {type(material).__name__}")
    bone = material.bone if bone is None else bone
    if not isinstance(bone, BoneLayer):
        raise InputError("stiffened_stress: no bone layer (pass bone=BoneLayer() or Material(bone=BoneLayer()))")
    d = np.clip(np.asarray(depth, dtype=np.float64), 0.0, None)
    h = np.asarray(h, dtype=np.float64)
    if (h < 0).any():
        raise InputError(f"stiffened_stress: h must be >= 0 mm; {int((h < 0).sum())} values are not")
    cartilage = replace(material, bone=None).stress(np.minimum(d, h), h)
    return cartilage + bone.K * np.clip(d - h, 0.0, None) / (2.0 * bone.thickness_mm)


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
    hit_rule : str
        The ray method's hit rule (``"facing"`` or ``"first"``, see :func:`solve`).
    engine : str
        Ray engine (``"embree"`` or ``"exact"``); ``""`` for the seed method.
    max_depth_mm : float
        The spring search depth the result was computed with.
    beyond_search : (n,) bool ndarray
        Faces with no spring because their partner lies deeper than ``max_depth_mm`` (found by
        searching on to ``BEYOND_SEARCH_FACTOR * max_depth_mm``): these springs are *missing* from
        the totals, which then fall as the overlap grows.  ``n_beyond_search`` is their count; a
        :class:`ContactWarning` is issued and its text kept in ``warnings``.
    warnings : tuple of str
        Warnings issued for this result.
    status : str
        What the pose is (set by :func:`solve`): ``"contact"``; ``"beyond_search"`` (contact, with
        springs missing beyond the search depth); and, with zero area, ``"separated"`` (the bodies
        are apart by ``gap_mm``) or ``"interpenetrating"`` (the patella lies behind the femoral
        surface, by ``gap_mm`` < 0, deeper than the search can see: zero is not a measurement, and
        a :class:`ContactWarning` says so).  ``""`` when not classified.
    gap_mm : float
        With zero area: the signed distance of the patellar face closest to the femoral surface
        (> 0 apart, < 0 behind it); NaN otherwise.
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
    hit_rule: str = "facing"
    engine: str = ""
    max_depth_mm: float = float("nan")
    beyond_search: np.ndarray | None = None
    warnings: tuple = ()
    status: str = ""
    gap_mm: float = float("nan")
    area_mm2: float = field(init=False)
    force_n: float = field(init=False)
    force_vector: np.ndarray = field(init=False)
    n_over_thickness: int = field(init=False)
    n_beyond_search: int = field(init=False)

    def __post_init__(self):
        if self.beyond_search is None:
            self.beyond_search = np.zeros(len(self.depth), dtype=bool)
        rows = np.flatnonzero(self.in_contact)
        self.__dict__.update(_totals(self.areas[rows], self.stress[rows], self.normals[rows],
                                     int(np.count_nonzero(self.over_thickness)),
                                     int(np.count_nonzero(self.beyond_search))))

    @classmethod
    def _from_springs(cls, totals: dict, springs: "_Springs", **fields) -> "ContactResult":
        """The result of :func:`_assemble`, whose totals it computed from the sparse springs.

        The same numbers as ``ContactResult(**fields)`` with the dense arrays of ``springs`` (the
        springs are its contact faces in order), without finding the contact faces again.  The
        per-face arrays (``depth``, ``stress``, ``in_contact``, ``partner``, ``h``,
        ``over_thickness``, ``beyond_search``) are built from ``springs`` on first access
        (:meth:`__getattr__`), so a caller that reads only the totals never pays for them.
        """
        result = cls.__new__(cls)
        result.__dict__.update(fields, **totals)
        result.__dict__["_springs"] = springs
        return result

    def __getattr__(self, name):
        # called only for attributes missing from __dict__: a per-face array of a result made by
        # _from_springs, built once from its sparse springs and kept
        springs = self.__dict__.get("_springs")
        if springs is None or name not in _Springs.DENSE:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        value = springs.dense(name)
        self.__dict__[name] = value
        return value

    @property
    def faces_over_thickness(self) -> np.ndarray:
        """Indices of the patellar faces with ``depth >= h``."""
        return np.flatnonzero(self.over_thickness)

    @property
    def faces_beyond_search(self) -> np.ndarray:
        """Indices of the patellar faces whose spring lies beyond ``max_depth_mm``."""
        return np.flatnonzero(self.beyond_search)

    @property
    def peak_mpa(self) -> float:
        """Largest stress (MPa), 0 without contact."""
        springs = self.__dict__.get("_springs")
        if "stress" not in self.__dict__ and springs is not None:
            return float(springs.stress.max(initial=0.0))   # the same maximum, without the dense array
        return float(self.stress.max(initial=0.0))


@dataclass(frozen=True)
class _Springs:
    """The sparse springs of one pose (:func:`_assemble`), from which :class:`ContactResult` builds its
    per-face arrays when they are first read."""

    n: int
    rows: np.ndarray
    depth: np.ndarray
    stress: np.ndarray
    h: np.ndarray
    partner: np.ndarray
    over: np.ndarray
    beyond_rows: np.ndarray

    DENSE = frozenset(("depth", "stress", "h", "partner", "in_contact", "over_thickness", "beyond_search"))

    def dense(self, name: str) -> np.ndarray:
        """The (n,) per-face array ``name`` of :class:`ContactResult`."""
        if name in ("depth", "stress", "h"):
            out = np.zeros(self.n)
            out[self.rows] = getattr(self, name)
        elif name == "partner":
            out = np.full(self.n, -1, dtype=np.int64)
            out[self.rows] = self.partner
        else:
            out = np.zeros(self.n, dtype=bool)
            out[{"in_contact": self.rows, "over_thickness": self.rows[self.over],
                 "beyond_search": self.beyond_rows}[name]] = True
        return out


def _totals(areas, stress, normals, n_over_thickness: int, n_beyond_search: int) -> dict:
    """The totals of :class:`ContactResult` from its contacting faces' areas, stresses and normals."""
    pa = stress * areas
    # (not pa @ normals: a BLAS product that OpenBLAS may thread, and stall on a busy machine)
    return {"area_mm2": float(areas.sum()), "force_n": float(pa.sum()),
            "force_vector": -np.einsum("i,ij->j", pa, normals),
            "n_over_thickness": n_over_thickness, "n_beyond_search": n_beyond_search}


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


def _relative_pose(patella: Cartilage, femur: Cartilage) -> np.ndarray:
    """``T_femurroot_patellaroot``: the patella's root frame in the femur's root frame."""
    Rf, tf = femur.T_pose[:3, :3], femur.T_pose[:3, 3]
    M = np.eye(4)
    M[:3, :3] = Rf.T @ patella.T_pose[:3, :3]
    M[:3, 3] = Rf.T @ (patella.T_pose[:3, 3] - tf)
    return M


def _pose_block(M) -> np.ndarray:
    """(7, 6) ``B`` with ``[c, 1, n] @ B = [R c + t, -R n]``: the rays of pose ``M`` from the face
    centres along ``-n``.
    """
    B = np.zeros((7, 6))
    B[:3, :3] = M[:3, :3].T
    B[3, :3] = M[:3, 3]
    B[4:, 3:] = -B[:3, :3]
    return B


#: Rays per matrix product when rays are built (OpenBLAS threads larger products, which stalls
#: badly on a busy machine: 50k rays took 47 ms instead of 0.14 ms on two shared cores).
_ROWS_PER_PRODUCT = 8192


def _pose_rays32(columns, B, backoff: float, out=None):
    """The (n, 6) float32 rays of pose block ``B``, started ``backoff`` behind the face centres.

    ``columns`` is ``(XT, c0)`` of :meth:`Cartilage._ray_columns32`.  The rays are ``X @ B`` with
    ``backoff R n`` added to the origins (``backoff`` along ``-d``), computed as ``B'.T @ XT`` into
    the transpose of ``out`` (OpenBLAS is three times faster for this shape), where ``B'`` moves
    the centring ``c0`` into the translation, in single precision, in blocks of rays.  These are
    the rays Embree casts; the refinement intersects the double-precision rays of the rows that hit
    (:func:`_exact_rays`).  Rounding moves an origin by a few units in the last place of the rays'
    coordinates and of the surface's extent, well inside the ``backoff`` of
    :class:`pfdea.raycast.EmbreeIndex` (a test checks this far from the frame's origin).
    """
    XT, c0 = columns
    n = XT.shape[1]
    out = np.empty((n, 6), dtype=np.float32) if out is None else out
    BT = B.T.copy()
    BT[:3, 3] += BT[:3, :3] @ c0
    BT[:3, 4:] = -backoff * BT[3:, 4:]
    BT = BT.astype(np.float32)
    for a in range(0, n, _ROWS_PER_PRODUCT):
        np.matmul(BT, XT[:, a:a + _ROWS_PER_PRODUCT], out=out[a:a + _ROWS_PER_PRODUCT].T)
    return out


def _exact_rays(X, blocks):
    """``exact_rays(rows) -> (origins, directions)`` in float64 for rows of the rays ``X @ blocks[j]``.

    ``X`` (n, 7) are the ray rows (:meth:`Cartilage._ray_rows`) and ``blocks`` the pose blocks
    (:func:`_pose_block`) of one or more frames cast together; row ``j * n + i`` of the cast is
    ray ``i`` of frame ``j``, and ``rows`` must be sorted.  The origins are the face centres
    themselves (the cast's rays start ``backoff`` behind them, :func:`_pose_rays32`).  Each frame's
    rows are one product, the same in a single solve and in a trajectory.
    """
    n = len(X)

    def exact_rays(rows):
        # X.take(rows, axis=0): the rows X[rows] holds, about five times faster
        if len(blocks) == 1:
            r = X.take(rows, axis=0) @ blocks[0]
        else:
            frame, ray = np.divmod(rows, n)
            cuts = np.searchsorted(frame, np.arange(len(blocks) + 1))
            r = np.empty((len(rows), 6))
            for j in np.flatnonzero(np.diff(cuts)):
                np.matmul(X.take(ray[cuts[j]:cuts[j + 1]], axis=0), blocks[j], out=r[cuts[j]:cuts[j + 1]])
        return r[:, :3], r[:, 3:]
    return exact_rays


def patella_rays(patella: Cartilage, femur: Cartilage) -> np.ndarray:
    """The float32 rays ``[ox, oy, oz, dx, dy, dz]`` the Embree engine casts for this pose.

    From each patellar face centre along ``-n_patella``, in the femur's unposed frame, started
    :attr:`pfdea.raycast.EmbreeIndex.backoff` behind the centre: ``femur.ray_index("embree").cast``
    of them is the bare cast under :func:`solve` (the benchmark's floor).

    Examples
    --------
    >>> from pfdea.testing import flat_on_flat
    >>> p, f = flat_on_flat(2.0)
    >>> patella_rays(p, f).shape == (p.n_faces, 6)
    True
    """
    _check_bodies(patella, femur, Material())
    index = femur.ray_index("embree")
    return _pose_rays32(patella._ray_columns32(), _pose_block(_relative_pose(patella, femur)), index.backoff)


def _ray_hits(patella: Cartilage, femur: Cartilage, M, search: float, hit_rule: str, engine: str):
    """Sparse nearest hits of the patellar rays (root frames, pose ``M``) within ``search``.

    Returns ``rows, t, face, n_dot`` (``n_dot = n_p . n_f`` at the hit) for the rays that hit; with
    the Embree engine ``t`` may exceed ``search`` (or be ``inf``) on some of them (the search cut is
    left to :func:`_spring_rule`, which makes it in the same pass as its own tests).
    """
    index = femur._ray_index(engine)
    if engine == "embree":
        B = _pose_block(M)
        rows, t, face, _, nd = index.hits(_pose_rays32(patella._ray_columns32(), B, index.backoff), search,
                                          _exact_rays(patella._ray_rows(), [B]),
                                          "against_ray" if hit_rule == "facing" else None,
                                          cut=False, directions=False)
        return rows, t, face, -nd
    R, tt = M[:3, :3], M[:3, 3]
    c_root, n_root = patella._root._root_centers, patella._root._root_normals
    origins, dirs = c_root @ R.T + tt, n_root @ -R.T
    t, face = first_hits(index, origins, dirs, search, facing_normals=-dirs if hit_rule == "facing" else None)
    rows = np.flatnonzero(np.isfinite(t))
    t, face, d = t[rows], face[rows], dirs[rows]
    return rows, t, face, -np.einsum("ij,ij->i", d, femur._root_normals[face])


def _ray_springs(patella: Cartilage, femur: Cartilage, M, max_depth: float, max_normal_dot: float,
                 hit_rule: str, engine: str):
    """Sparse springs ``(rows, depth, partner)`` and the rows beyond the search depth."""
    rows, t, face, n_dot = _ray_hits(patella, femur, M, BEYOND_SEARCH_FACTOR * max_depth, hit_rule, engine)
    spring, beyond = _spring_rule(t, n_dot, max_depth, max_normal_dot, hit_rule)
    return rows[spring], t[spring], face[spring], rows[beyond]


def _spring_rule(t, n_dot, max_depth: float, max_normal_dot: float, hit_rule: str):
    """Masks ``(spring, beyond)`` of ray hits at distance ``t`` with ``n_dot = n_p . n_f``.

    Hits beyond the search (``t > BEYOND_SEARCH_FACTOR * max_depth``, ``inf`` included) are neither.
    """
    deeper = (t > max_depth) & (t <= BEYOND_SEARCH_FACTOR * max_depth)
    if hit_rule == "facing":
        # only facing triangles are hits; grazing ones (n_p . n_f >= max_normal_dot) are no springs
        ok = n_dot < max_normal_dot
        spring = ok & (t > 0.0) & (t <= max_depth)
        beyond = ok & deeper & (n_dot < 0.0)
    else:
        # JAM: every hit is a spring; a hit beyond the search counts as a missed spring when it faces
        spring = (t > 0.0) & (t <= max_depth)
        beyond = deeper & (n_dot < 0.0)
    return spring, beyond


def _nearest_vertex_fallback(points, femur: Cartilage, max_depth: float):
    """Seed fallback: nearest femoral vertex, then the nearest incentre among its attached faces.

    Vertices farther than ``max_depth`` + the longest femoral edge are not searched (-1): any
    spring from them is at least ``max_depth`` long and fails the seed's distance test anyway.
    """
    longest = femur._root_cache("longest_edge", lambda root: float(
        np.linalg.norm(root._root_triangles - np.roll(root._root_triangles, 1, axis=1), axis=2).max()))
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
    facing = paired & (unit_dot < SEED_THRESHOLD) & (normal_dot < max_normal_dot)
    overlap = facing & (length < max_depth)
    beyond = facing & (length >= max_depth) & (length < BEYOND_SEARCH_FACTOR * max_depth)
    lone = np.flatnonzero(~paired)
    if len(lone):
        # faces with no partner within the search: would one deeper than max_depth pass the tests?
        far = _nearest_vertex_fallback(ic_p[lone], femur, BEYOND_SEARCH_FACTOR * max_depth)
        lone, far = lone[far >= 0], far[far >= 0]
        s_far = ic_f[far] - ic_p[lone]
        l_far = np.linalg.norm(s_far, axis=1)
        beyond[lone] = ((np.einsum("ij,ij->i", n_p[lone], s_far) / np.where(l_far > 0, l_far, 1.0) < SEED_THRESHOLD)
                        & (np.einsum("ij,ij->i", n_p[lone], n_f[far]) < max_normal_dot)
                        & (l_far >= max_depth) & (l_far < BEYOND_SEARCH_FACTOR * max_depth))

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
    return depth, overlap, np.where(overlap, partner, -1), beyond & ~overlap


def solve(patella: Cartilage, femur: Cartilage, material: Material, method: str = "ray",
          max_depth_mm: float = 10.0, max_normal_dot: float = SEED_THRESHOLD,
          hit_rule: str = "facing", engine: str | None = None) -> ContactResult:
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
        spring. Pass ``0.0`` to keep every facing hit.  Not used by ``hit_rule="first"``.
    hit_rule : {"facing", "first"}
        Which hit of the ray makes the spring (``method="ray"`` only):

        ``"facing"`` (default, pfdea's rule): the nearest femoral triangle that faces the patellar
        face (``n_p . n_f < 0``; back-facing triangles are passed through), and only when the two
        face each other within ``max_normal_dot``.
        ``"first"`` (OpenSim JAM's rule, Smith et al. 2018): the first femoral triangle the ray
        meets within ``(0, max_depth_mm]``, whatever its facing; no normal test.  JAM's
        proximity range (the model's ``min_proximity`` 0 and ``max_proximity``, 20 mm in the
        Lenhart 2015 model) is ``max_depth_mm``.
    engine : {"embree", "exact"}, optional
        Ray engine of ``method="ray"`` (:mod:`pfdea.raycast`): Intel Embree through Open3D (the
        default when it imports; depths refined in double precision) or the exact float64
        marcher (the reference, and the fallback).  Each femoral surface builds its search
        structure once, in its unposed frame, and reuses it for every pose.  Not used by
        ``method="seed"``.

    Returns
    -------
    ContactResult
        No overlap gives a valid result with zero contact.  Faces whose spring lies deeper than
        ``max_depth_mm`` (up to ``BEYOND_SEARCH_FACTOR`` times it) are reported in
        ``beyond_search`` with a :class:`ContactWarning`.
        Exposed bone faces (:func:`pfdea.lesions.contact_surface`) have thickness 0, so ``h`` is
        the opposing thickness alone; bone on bone (``h = 0``) carries stress only with
        ``Material(bone=BoneLayer())`` (else a :class:`ContactWarning`, kept in ``warnings``).

    Raises
    ------
    InputError
        Wrong types, unknown ``method`` or ``hit_rule``, non-positive or non-finite ``max_depth_mm``.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.contact import Cartilage, Material, solve
    >>> square = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    >>> femur = trimesh.Trimesh(10 * square, [[0, 1, 2], [0, 2, 3]])               # z = 0, normal +z
    >>> patella = trimesh.Trimesh(5 * square - [0, 0, 0.5], [[0, 2, 1], [0, 3, 2]])  # 0.5 mm below, normal -z
    >>> res = solve(Cartilage(patella, [2.0, 2.0], min_area_mm2=0, min_faces=0), Cartilage(femur, [2.0, 2.0], min_area_mm2=0, min_faces=0), Material())
    >>> res.depth.tolist(), res.stress.round(4).tolist(), res.area_mm2, round(res.force_n, 3)
    ([0.5, 0.5], [0.3191, 0.3191], 100.0, 31.91)
    """
    _check_bodies(patella, femur, material)
    settings = _solve_settings(method, max_depth_mm, max_normal_dot, hit_rule, engine)
    return _assemble(patella, femur, material, *_springs(patella, femur, settings), settings)


def _check_bodies(patella, femur, material):
    if not isinstance(patella, Cartilage):
        raise InputError(f"patella: expected a pfdea.contact.Cartilage, got {type(patella).__name__}")
    if not isinstance(femur, Cartilage):
        raise InputError(f"femur: expected a pfdea.contact.Cartilage, got {type(femur).__name__}")
    if not callable(getattr(material, "spring_stress", None)):
        raise InputError(f"material: expected a pfdea.contact.Material (or a layered material with a "
                         f"spring_stress(depth, h_casting, h_target) method, such as pfdea.jam.LayeredMaterial), "
                         f"got {type(material).__name__}")


def _solve_settings(method, max_depth_mm, max_normal_dot, hit_rule, engine) -> dict:
    """The checked settings of :func:`solve` (engine resolved)."""
    if method not in _METHODS:
        raise InputError(f"method={method!r}: use one of {_METHODS}")
    if isinstance(max_depth_mm, bool) or not isinstance(max_depth_mm, (int, float, np.floating, np.integer)) \
            or not np.isfinite(max_depth_mm) or max_depth_mm <= 0:
        raise InputError(f"max_depth_mm={max_depth_mm!r}: must be a positive finite number of mm")
    if isinstance(max_normal_dot, bool) or not isinstance(max_normal_dot, (int, float, np.floating, np.integer)) \
            or not -1.0 <= max_normal_dot <= 0.0:
        raise InputError(f"max_normal_dot={max_normal_dot!r}: must be a number in [-1, 0]")
    if hit_rule not in HIT_RULES:
        raise InputError(f"hit_rule={hit_rule!r}: use one of {HIT_RULES}")
    if method == "seed" and hit_rule != "facing":
        raise InputError(f"hit_rule={hit_rule!r} applies to method='ray' only (the seed method has its own "
                         f"pairing rules)")
    return {"method": method, "max_depth": float(max_depth_mm), "max_normal_dot": float(max_normal_dot),
            "hit_rule": hit_rule, "engine": check_engine(engine) if method == "ray" else ""}


def _springs(patella, femur, settings):
    """Sparse springs ``(rows, depth, partner)`` and the rows beyond the search, of one pose."""
    if settings["method"] == "ray":
        return _ray_springs(patella, femur, _relative_pose(patella, femur), settings["max_depth"],
                            settings["max_normal_dot"], settings["hit_rule"], settings["engine"])
    depth, in_contact, partner, beyond = _seed_springs(patella, femur, settings["max_depth"],
                                                       settings["max_normal_dot"])
    rows = np.flatnonzero(in_contact)
    return rows, depth[rows], partner[rows], np.flatnonzero(beyond)


def _beyond_message(n_faces: int, max_depth: float, where: str = "") -> str:
    return (f"{where}{n_faces} patellar faces have their spring deeper than max_depth_mm={max_depth:g} mm "
            f"(found by searching to {BEYOND_SEARCH_FACTOR * max_depth:g} mm): they carry no load, so area "
            f"and force are too low and fall as the overlap grows; raise max_depth_mm or check the pose "
            f"(ContactResult.beyond_search)")


def _bone_on_bone_message(n_springs: int, where: str = "") -> str:
    return (f"{where}{n_springs} springs are bone on bone (h = 0: exposed faces on both sides); the cartilage-only "
            f"law gives them no stress (they are in over_thickness); pass Material(bone=BoneLayer()) to load them")


def _assemble(patella, femur, material, rows, depth_s, partner_s, beyond_rows, settings, warn=True) -> ContactResult:
    """Totals and (built when first read) dense per-face arrays from the sparse springs (``rows``
    sorted and distinct, as every spring finder gives them)."""
    n = patella.n_faces
    h_s, stress_s = material.spring_stress(depth_s, patella.thickness.take(rows), femur.thickness.take(partner_s))
    over_s = depth_s >= h_s
    springs = _Springs(n, rows, depth_s, stress_s, h_s, partner_s, over_s, beyond_rows)
    notes = ()
    status, gap = ("beyond_search" if len(beyond_rows) else "contact"), float("nan")
    if len(beyond_rows):
        notes = (_beyond_message(len(beyond_rows), settings["max_depth"]),)
    elif not len(rows):
        status, gap = _no_contact_status(patella, femur, settings["max_depth"])
        if status == "interpenetrating":
            notes = (_interpenetrating_message(gap, settings["max_depth"]),)
    n_bone = int(np.count_nonzero(h_s == 0)) if material.bone is None else 0
    if n_bone:
        notes += (_bone_on_bone_message(n_bone),)
    if warn:
        for note in notes:
            warnings.warn(note, ContactWarning, stacklevel=3)
    totals = _totals(patella.areas.take(rows), stress_s, patella.normals.take(rows, axis=0),
                     int(np.count_nonzero(over_s)), len(beyond_rows))
    # beyond_search now: the dataclass's class-level default (None) would hide it from __getattr__
    return ContactResult._from_springs(
        totals, springs, beyond_search=springs.dense("beyond_search"), areas=patella.areas, centers=patella.centers,
        normals=patella.normals,
        method=settings["method"], law=material.law, hit_rule=settings["hit_rule"], engine=settings["engine"],
        max_depth_mm=settings["max_depth"], warnings=notes, status=status, gap_mm=gap)


def _no_contact_status(patella: Cartilage, femur: Cartilage, max_depth: float, tree=None) -> tuple[str, float]:
    """``("separated", gap)`` or ``("interpenetrating", -depth)`` of a pose without springs: the
    patellar face centre nearest the femoral surface, on which side of its nearest femoral face
    (a patella farther than 5 search depths from every femoral face is separated, on either side)."""
    F, Fn = femur.centers, femur.normals
    points, posed = patella.centers, False
    if tree is None:
        # the femur's tree is cached in its root frame (no build per pose); when the femur is posed, the
        # patellar centres go to that frame and the distances are taken in the posed one, as a tree of
        # the posed centres gives them
        tree = femur._center_tree()
        if not np.array_equal(femur.T_pose, np.eye(4)):
            points, posed = _in_root_frame(patella.centers, patella.normals, femur)[0], True

    def nearest_centres(bound=np.inf):
        distance, nearest = tree.query(points, k=1, distance_upper_bound=bound)
        if posed:
            found = nearest < tree.n
            near = F.take(np.where(found, nearest, 0), axis=0)
            distance = np.where(found, np.sqrt(np.square(patella.centers - near).sum(axis=1)), np.inf)
        return distance, nearest

    # A full nearest-centre query costs 0.1-0.3 s on the Lenhart knee when the bodies are apart; bounded
    # by the nearest distance of a few patellar centres it prunes all but the closest ones, and still
    # finds the nearest of all (the same pair, the same distance)
    bound = float(tree.query(points[::max(1, len(points) // 64)], k=1)[0].min())
    distance, nearest = nearest_centres(bound * (1.0 + 1e-9) + 1e-9)
    i = int(np.argmin(distance))
    side = float(np.dot(patella.centers[i] - F[nearest[i]], Fn[nearest[i]]))
    if side >= 0 or distance[i] > 5.0 * max_depth:
        return "separated", float(distance[i])
    # behind the femoral surface: how deep the deepest patellar centre lies below its nearest femoral face
    distance, nearest = nearest_centres()
    behind = np.einsum("ij,ij->i", patella.centers - F[nearest], Fn[nearest])
    return "interpenetrating", float(behind.min())


def _interpenetrating_message(gap: float, max_depth: float) -> str:
    return (f"no contact found, but the patella lies behind the femoral cartilage surface (up to {-gap:.3g} mm, "
            f"beyond the search depth max_depth_mm={max_depth:g} mm): the bodies are pushed through each other, "
            f"and area 0 / force 0 is not a measurement; check the pose (swapped body labels, wrong units, a "
            f"jump) or raise max_depth_mm (ContactResult.status = 'interpenetrating')")


# ------------------------------------------------------------------------------------------------
# whole trajectories
#: Columns of :attr:`Trajectory.frames` (one row per frame).
TRAJECTORY_COLUMNS = ("frame", "area_mm2", "force_n", "mean_mpa", "peak_mpa", "cop_x", "cop_y", "cop_z",
                      "force_x_n", "force_y_n", "force_z_n", "n_faces", "n_over_thickness", "n_beyond_search")
_FACET_COLUMNS = ("frame", "facet", "area_mm2", "mean_mpa", "peak_mpa", "force_n", "cop_x", "cop_y", "cop_z",
                  "n_faces", "n_over_thickness", "n_beyond_search")
_SOLVE_KWARGS = ("method", "max_depth_mm", "max_normal_dot", "hit_rule", "engine")
#: Rays per Embree call when a trajectory is cast in batches of frames.
_RAYS_PER_BATCH = 250_000


@dataclass
class Trajectory:
    """Contact over a sequence of poses, from :func:`solve_trajectory`.

    Attributes
    ----------
    frames : pandas.DataFrame
        One row per frame: ``frame`` (0 ... N-1), ``area_mm2``, ``force_n`` (sum of stress x area),
        ``mean_mpa`` (plain mean stress over the contacting faces, as the seed and
        :func:`pfdea.facets.summarize`), ``peak_mpa``, the centre of pressure ``cop_x, cop_y, cop_z``
        and the force on the patella ``force_x_n, force_y_n, force_z_n``, both in the femur's frame
        (the frame ``femur`` was given in), ``n_faces`` (contacting faces), ``n_over_thickness`` and
        ``n_beyond_search`` (see :class:`ContactResult`).  Frames without contact have zeros.
    facets : pandas.DataFrame or None
        With ``labels``: long form, one row per frame and facet (``lateral``, ``medial``, ``total``),
        columns ``frame`` then exactly those of :func:`pfdea.facets.summarize` (centre of pressure in
        the femur's frame).  ``None`` without labels.
    depth, stress : (N, n_faces) float arrays or None
        Per-frame, per-patellar-face spring depth (mm) and stress (MPa), with ``per_face=True``.
    in_contact : (N, n_faces) bool array or None
        The same for the contact mask.
    partner : (N, n_faces) int array or None
        The same for the femoral face of each spring (-1 off contact, as :attr:`ContactResult.partner`).
    method, law, hit_rule, engine : str
        How it was computed (``engine`` is ``""`` for the seed method).
    max_depth_mm : float
    seconds : float
        Wall time of the whole call.
    warnings : tuple of str
        One summary line per kind of problem (for example frames with springs beyond the search).
    """

    frames: "object"
    facets: "object"
    depth: np.ndarray | None
    stress: np.ndarray | None
    in_contact: np.ndarray | None
    method: str
    law: str
    hit_rule: str
    engine: str
    max_depth_mm: float
    seconds: float
    warnings: tuple = ()
    partner: np.ndarray | None = None

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return len(self.frames)

    @property
    def frames_per_second(self) -> float:
        """Frames solved per second of wall time (all summaries included)."""
        return self.n_frames / self.seconds if self.seconds > 0 else float("inf")


def _trajectory_poses(T, patella: Cartilage, femur: Cartilage):
    """Per-frame ``M_i = T_femurroot_patellaroot`` and ``T_world_femurgiven`` (None if relative)."""
    from pfdea import _checks

    arr = T
    if isinstance(T, (tuple, list)) and len(T) == 2 and all(np.ndim(x) == 3 for x in T):
        arr = np.stack([np.asarray(T[0], dtype=float), np.asarray(T[1], dtype=float)]) \
            if np.shape(T[0]) == np.shape(T[1]) else None
        if arr is None:
            raise InputError(f"T_femur_patella: the pair of pose arrays differ in shape "
                             f"({np.shape(T[0])} vs {np.shape(T[1])})")
    try:
        arr = np.asarray(arr, dtype=float)
    except (TypeError, ValueError) as err:
        raise InputError(f"T_femur_patella: cannot be read as numeric 4x4 transforms ({err})") from None
    if arr.size == 0:
        raise InputError(f"T_femur_patella: no frames (shape {arr.shape})")
    if arr.ndim == 3 and arr.shape[1:] == (4, 4):
        rel = _checks.rigid_stack(arr, "T_femur_patella")
        world_femur = None
        P = rel @ patella.T_pose
    elif arr.ndim == 4 and arr.shape[0] == 2 and arr.shape[2:] == (4, 4):
        P = _checks.rigid_stack(arr[0], "T_femur_patella[0] (T_world_patella)") @ patella.T_pose
        world_femur = _checks.rigid_stack(arr[1], "T_femur_patella[1] (T_world_femur)")
    else:
        raise InputError(f"T_femur_patella: has shape {arr.shape}; expected (N, 4, 4) poses of the patella in "
                         f"the femur's frame, or a pair of (N, 4, 4) arrays (T_world_patella, T_world_femur)")
    F = np.broadcast_to(femur.T_pose if world_femur is None else world_femur @ femur.T_pose, P.shape)
    Rt = np.swapaxes(F[:, :3, :3], 1, 2)
    Finv = np.zeros(P.shape)
    Finv[:, :3, :3] = Rt
    Finv[:, :3, 3] = -np.einsum("nij,nj->ni", Rt, F[:, :3, 3])
    Finv[:, 3, 3] = 1.0
    return Finv @ P


def _facet_codes(labels, n: int):
    labels = np.asarray(labels)
    if labels.shape != (n,):
        raise InputError(f"labels: shape {labels.shape}, expected ({n},) (one label per patellar face)")
    unknown = set(np.unique(labels).tolist()) - {"medial", "lateral"}
    if unknown:
        raise InputError(f"labels: unknown facet labels {sorted(map(str, unknown))}; use 'medial'/'lateral'")
    return np.where(labels == "lateral", 0, 1)


def _embree_batches(patella, femur, Ms, settings, progress_bar):
    """Sparse springs of every frame, Embree rays cast for many frames at a time."""
    index = femur._ray_index("embree")
    X, columns = patella._ray_rows(), patella._ray_columns32()
    n = patella.n_faces
    per = max(1, _RAYS_PER_BATCH // n)
    search = BEYOND_SEARCH_FACTOR * settings["max_depth"]
    facing = "against_ray" if settings["hit_rule"] == "facing" else None
    out = []
    buffer = np.empty((min(per, len(Ms)) * n, 6), dtype=np.float32)   # one ray buffer for every batch
    for k0 in range(0, len(Ms), per):
        Mk = Ms[k0:k0 + per]
        rays32 = buffer[:len(Mk) * n]
        blocks = [_pose_block(M) for M in Mk]
        for j, B in enumerate(blocks):
            _pose_rays32(columns, B, index.backoff, out=rays32[j * n:(j + 1) * n])
        rows, t, face, _, nd = index.hits(rays32, search, _exact_rays(X, blocks), facing, cut=False,
                                          directions=False)
        n_dot = -nd
        f, r = np.divmod(rows, n)
        out.append((f + k0, r, t, face, n_dot))
        progress_bar.update(len(Mk))
    return [np.concatenate(x) for x in zip(*out)]


def solve_trajectory(patella: Cartilage, femur: Cartilage, material: Material, T_femur_patella, labels=None,
                     per_face: bool = False, progress=None, **solve_kwargs) -> Trajectory:
    """Contact of a whole sequence of poses in one call (a motion, a Monte Carlo sample, a sweep).

    Every frame gives what ``solve(patella.transformed(T_femur_patella[i]), femur, material,
    **solve_kwargs)`` gives (the test suite checks this frame by frame), summarised per frame;
    the ray method with the Embree engine casts the rays of many frames in one batch.

    Parameters
    ----------
    patella, femur : Cartilage
        The two surfaces in their own (body) frames.
    material : Material
    T_femur_patella : (N, 4, 4) array_like, or a pair of (N, 4, 4) arrays
        The patella's pose relative to the femur in each frame (``p_femur = T @ p_patella``,
        applied after the patella's current pose, as :meth:`Cartilage.transformed`); or
        ``(T_world_patella, T_world_femur)``, both bodies posed in a common frame per frame.
        Each transform is checked to be rigid (the error names the frame).
    labels : (n_faces,) array_like of {"medial", "lateral"}, optional
        Facet of each patellar face (:func:`pfdea.facets.label_facets`): adds :attr:`Trajectory.facets`.
    per_face : bool
        Also return the (N, n_faces) arrays ``depth``, ``stress``, ``in_contact`` and ``partner``.
    progress : bool, optional
        Show a tqdm progress bar; default: when N > 50 and standard error is a terminal.
    **solve_kwargs
        ``method``, ``max_depth_mm``, ``max_normal_dot``, ``hit_rule``, ``engine`` of :func:`solve`.

    Returns
    -------
    Trajectory
        ``frames`` (one row per frame), ``facets`` (long form, with labels), per-face arrays on
        request.  Frames with springs beyond the search depth give one :class:`ContactWarning`
        for the whole call, naming them (``frames.n_beyond_search``).

    Raises
    ------
    InputError
        Bad bodies, material or settings (as :func:`solve`), an unknown keyword, transforms of the
        wrong shape or not rigid, labels that do not match the patellar faces.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.contact import Cartilage, Material, solve_trajectory
    >>> square = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    >>> femur = Cartilage(trimesh.Trimesh(10 * square, [[0, 1, 2], [0, 2, 3]]), [2.0, 2.0], min_area_mm2=0, min_faces=0)
    >>> patella = Cartilage(trimesh.Trimesh(5 * square, [[0, 2, 1], [0, 3, 2]]), [2.0, 2.0], min_area_mm2=0, min_faces=0)
    >>> T = np.tile(np.eye(4), (3, 1, 1)); T[:, 2, 3] = [0.5, -0.5, -1.0]   # apart, 0.5 and 1 mm deep
    >>> traj = solve_trajectory(patella, femur, Material(), T)
    >>> traj.frames[["frame", "area_mm2", "force_n"]].round(2).values.tolist()
    [[0.0, 0.0, 0.0], [1.0, 100.0, 31.91], [2.0, 100.0, 63.82]]
    """
    import time

    import pandas as pd

    t0 = time.perf_counter()
    _check_bodies(patella, femur, material)
    unknown = sorted(set(solve_kwargs) - set(_SOLVE_KWARGS))
    if unknown:
        raise InputError(f"solve_trajectory: unknown keyword(s) {unknown}; solve's are {list(_SOLVE_KWARGS)}")
    kw = {"method": "ray", "max_depth_mm": 10.0, "max_normal_dot": SEED_THRESHOLD, "hit_rule": "facing",
          "engine": None, **solve_kwargs}
    settings = _solve_settings(**kw)
    Ms = _trajectory_poses(T_femur_patella, patella, femur)
    N, n = len(Ms), patella.n_faces
    codes = None if labels is None else _facet_codes(labels, n)
    if progress is None:
        import sys
        progress = N > 50 and bool(getattr(sys.stderr, "isatty", lambda: False)())
    from tqdm.auto import tqdm

    bar = tqdm(total=N, desc="contact frames", unit="frame", disable=not progress)
    try:
        if settings["method"] == "ray" and settings["engine"] == "embree":
            frame, row, t, face, n_dot = _embree_batches(patella, femur, Ms, settings, bar)
            spring, beyond = _spring_rule(t, n_dot, settings["max_depth"], settings["max_normal_dot"],
                                          settings["hit_rule"])
            b_frame, b_row = frame[beyond], row[beyond]
            frame, row, depth, partner = frame[spring], row[spring], t[spring], face[spring]
        else:
            parts, bparts = [], []
            F = femur.T_pose
            for i, M in enumerate(Ms):
                rows, depth_i, partner_i, beyond_rows = _springs(patella._with_pose(F @ M), femur, settings)
                parts.append((np.full(len(rows), i), rows, depth_i, partner_i))
                bparts.append((np.full(len(beyond_rows), i), beyond_rows))
                bar.update(1)
            frame, row, depth, partner = (np.concatenate(x) for x in zip(*parts))
            b_frame, b_row = (np.concatenate(x) for x in zip(*bparts))
    finally:
        bar.close()
    frame = frame.astype(np.int64)
    b_frame = b_frame.astype(np.int64)
    h, stress = material.spring_stress(depth, patella.thickness.take(row), femur.thickness.take(partner))
    area = patella.areas.take(row)
    load = stress * area
    over = depth >= h
    # centre of pressure and force in the femur's (given) frame: root-frame geometry by M, then F
    # (one 4x4 product per frame, not per spring; rows gathered by take: the same numbers, several times faster)
    FM = femur.T_pose @ Ms
    R_rows, t_rows = FM[:, :3, :3].take(frame, axis=0), FM[:, :3, 3].take(frame, axis=0)
    centre = np.einsum("mij,mj->mi", R_rows, patella._root._root_centers.take(row, axis=0)) + t_rows
    normal = np.einsum("mij,mj->mi", R_rows, patella._root._root_normals.take(row, axis=0))

    def table(group, n_groups, b_group):
        count = np.bincount(group, minlength=n_groups)
        force = np.bincount(group, load, n_groups)
        safe = np.where(force > 0, force, 1.0)
        peak = np.zeros(n_groups)
        np.maximum.at(peak, group, stress)
        cols = {
            "area_mm2": np.bincount(group, area, n_groups),
            "mean_mpa": np.bincount(group, stress, n_groups) / np.maximum(count, 1),
            "peak_mpa": peak,
            "force_n": force,
        }
        for k, axis in enumerate("xyz"):
            cols[f"cop_{axis}"] = np.where(force > 0, np.bincount(group, load * centre[:, k], n_groups) / safe, 0.0)
        for k, axis in enumerate("xyz"):
            cols[f"force_{axis}_n"] = -np.bincount(group, load * normal[:, k], n_groups)
        cols["n_faces"] = count
        cols["n_over_thickness"] = np.bincount(group, over, n_groups).astype(np.int64)
        cols["n_beyond_search"] = np.bincount(b_group, minlength=n_groups)
        return cols

    cols = table(frame, N, b_frame)
    frames_df = pd.DataFrame({"frame": np.arange(N), **{c: cols[c] for c in TRAJECTORY_COLUMNS[1:]}})
    facets_df = None
    if codes is not None:
        per_facet = table(frame * 2 + codes[row], 2 * N, b_frame * 2 + codes[b_row])
        blocks = {c: np.column_stack([per_facet[c][0::2], per_facet[c][1::2], cols[c]]).ravel()
                  for c in _FACET_COLUMNS[2:]}
        facets_df = pd.DataFrame({"frame": np.repeat(np.arange(N), 3), "facet": np.tile(["lateral", "medial", "total"], N),
                                  **blocks})
    arrays = (None, None, None, None)
    if per_face:
        d_all, s_all, c_all = np.zeros((N, n)), np.zeros((N, n)), np.zeros((N, n), dtype=bool)
        p_all = np.full((N, n), -1, dtype=np.int64)
        d_all[frame, row] = depth
        s_all[frame, row] = stress
        c_all[frame, row] = True
        p_all[frame, row] = partner
        arrays = (d_all, s_all, c_all, p_all)
    notes = ()
    bad = np.flatnonzero(cols["n_beyond_search"])
    if len(bad):
        shown = ", ".join(map(str, bad[:10])) + (", ..." if len(bad) > 10 else "")
        notes = (f"solve_trajectory: {len(bad)} of {N} frames (frames {shown}) have springs deeper than "
                 f"max_depth_mm={settings['max_depth']:g} mm, {int(cols['n_beyond_search'].sum())} faces in all "
                 f"(found by searching to {BEYOND_SEARCH_FACTOR * settings['max_depth']:g} mm): they carry no "
                 f"load, so area and force are too low there; raise max_depth_mm or check the poses "
                 f"(Trajectory.frames.n_beyond_search)",)
        warnings.warn(notes[0], ContactWarning, stacklevel=2)
    # frames without a spring: apart, or pushed through each other beyond the search (zero is then no measurement)
    empty = np.flatnonzero((cols["n_faces"] == 0) & (cols["n_beyond_search"] == 0))
    if len(empty):
        femur_root = femur._root._with_pose(np.eye(4))
        tree = femur._center_tree()
        through = [(int(f), gap) for f in empty
                   for status, gap in [_no_contact_status(patella._root._with_pose(Ms[f]), femur_root,
                                                          settings["max_depth"], tree)]
                   if status == "interpenetrating"]
        if through:
            shown = ", ".join(str(f) for f, _ in through[:10]) + (", ..." if len(through) > 10 else "")
            notes += (f"solve_trajectory: {len(through)} of {N} frames (frames {shown}) have no contact because the "
                      f"patella lies behind the femoral cartilage surface (up to {-min(g for _, g in through):.3g} mm, "
                      f"beyond the search depth max_depth_mm={settings['max_depth']:g} mm): the bodies are pushed "
                      f"through each other there (swapped body labels, wrong units, a pose jump?), and their area "
                      f"0 / force 0 is not a measurement",)
            warnings.warn(notes[-1], ContactWarning, stacklevel=2)
    n_bone = int(np.count_nonzero(h == 0)) if material.bone is None else 0
    if n_bone:
        notes += (_bone_on_bone_message(n_bone, "solve_trajectory: over all frames, "),)
        warnings.warn(notes[-1], ContactWarning, stacklevel=2)
    return Trajectory(frames=frames_df, facets=facets_df, depth=arrays[0], stress=arrays[1], in_contact=arrays[2],
                      partner=arrays[3],
                      method=settings["method"], law=material.law, hit_rule=settings["hit_rule"],
                      engine=settings["engine"], max_depth_mm=settings["max_depth"],
                      seconds=time.perf_counter() - t0, warnings=notes)
