"""Cartilage lesions from the segmentation, and contact surfaces that include the exposed bone.

The dissertation's DEA cannot estimate stress where large lesions leave bone bare (seed 5.4): a
spring needs cartilage on both sides.  This module finds the lesions and builds the surfaces that
let :func:`pfdea.contact.solve` load the exposed bone.

Full-thickness lesions (:func:`find_lesions`)
    A face of the bone is *covered* when the ray from its centre along its outward normal leaves
    the cartilage through the articular surface (it meets an articular face from the cartilage
    side, ``n_articular . ray > 0``) within ``reach_mm``.  The bone faces that are not covered
    fall into connected regions (faces sharing a vertex).  One of them (or a few) is the rest of the bone around the
    cartilage's margin; the others lie under holes of the articular surface and are the lesions.
    Which is which is decided by the boundary of the articular surface: its boundary edges form
    loops, and in each connected piece of the surface the longest loop is the piece's margin
    (rim), every other loop a hole.  An uncovered region is a lesion when most of its faces that
    border covered bone lie within ``reach_mm`` of a hole loop.  Consequences, stated:

    * lesions are the bone under holes of the articular surface; a defect that opens onto the
      cartilage margin (a notch) is part of the margin and is not found;
    * a cartilage island inside a lesion is fine (the lesion is the ring around it);
    * meshes as segmentation gives them work: open or closed, with holes in the cartilage or in
      the bone, duplicated vertices (merged here by exact position), a bone wound inside out or
      inconsistently (re-wound and flipped here, and said so in ``notes``).  A lesion whose bone
      has a hole is measured on the bone that is there, flagged (``touches_bone_hole``) and
      warned about, because its area is too small.

    Areas are sums of whole bone faces (a face belongs to the lesion when its centre does), so the
    lesion's outline has the resolution of the bone mesh.

Partial-thickness thinning
    Cartilage faces thinner than ``thin_fraction`` (default 0.5) times the area-weighted median
    thickness of their facet.

Facets
    ``facets`` is None (one region, ``"total"``), labels per articular face (carried to the bone:
    a covered bone face takes the label of the articular face above it, a lesion face that of the
    nearest articular face), or a function ``mesh -> labels`` applied to the articular surface and
    to the bone alike (for example ``lambda m: pfdea.facets.label_facets(m, frame, side)``).  It
    works for the femur as for the patella.

Contact with exposed bone (:func:`contact_surface`, :func:`exposed_load`)
    The articular faces followed by the exposed bone faces, as one :class:`pfdea.contact.Cartilage`
    with thickness 0 on the bone; a spring then has ``h`` = the opposing thickness alone, or 0 bone
    on bone, where the stiff bone layer of :func:`pfdea.contact.stiffened_stress` (pass
    ``Material(bone=BoneLayer())``) takes over.  Without lesions the surface is the articular
    surface itself, so results are those of the cartilage-only model.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from pfdea import _checks
from pfdea.contact import Cartilage, ContactResult, Trajectory
from pfdea.errors import InputError
from pfdea.mesh import check_mesh
from pfdea.raycast import RayIndex, first_hits
from pfdea.thickness import closest_point_on_surface

__all__ = [
    "LesionMap",
    "LesionSurface",
    "find_lesions",
    "contact_surface",
    "exposed_load",
    "lesion_table",
    "DEFAULT_THIN_FRACTION",
    "TOTAL",
]

#: Thinning threshold: a face is thin below this fraction of its facet's median thickness.
DEFAULT_THIN_FRACTION = 0.5
_ORIENTATION_SAMPLES = 2000   # articular faces that vote on the orientation of both surfaces
#: Label of the whole-surface row of the tables (and of every face when no facets are given).
TOTAL = "total"


# ------------------------------------------------------------------------------------------------
# mesh topology (vertices merged by exact position, so that duplicated STL vertices do not cut it)
@dataclass(frozen=True)
class _Topology:
    vertices: np.ndarray      # (m, 3) merged vertex positions
    faces: np.ndarray         # (n, 3) faces on the merged vertices
    pairs: np.ndarray         # (k, 2) faces sharing an edge
    free_edges: np.ndarray    # (b, 2) merged vertex ids of edges used by one face
    free_edge_face: np.ndarray  # (b,) the face of each free edge


def _topology(mesh: trimesh.Trimesh) -> _Topology:
    vertices, inverse = np.unique(np.asarray(mesh.vertices, dtype=np.float64), axis=0, return_inverse=True)
    faces = inverse.ravel()[np.asarray(mesh.faces, dtype=np.int64)]
    edges = np.sort(faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
    owner = np.repeat(np.arange(len(faces)), 3)
    proper = edges[:, 0] != edges[:, 1]           # a face with a repeated vertex has a null edge
    edges, owner = edges[proper], owner[proper]
    _, e_id, counts = np.unique(edges, axis=0, return_inverse=True, return_counts=True)
    e_id = e_id.ravel()
    order = np.argsort(e_id, kind="stable")
    e_sorted, f_sorted = e_id[order], owner[order]
    same = e_sorted[1:] == e_sorted[:-1]
    pairs = np.stack([f_sorted[:-1][same], f_sorted[1:][same]], axis=1)
    free = counts[e_id] == 1
    return _Topology(vertices, faces, pairs, edges[free], owner[free])


def _components(n: int, pairs: np.ndarray, keep: np.ndarray | None = None) -> np.ndarray:
    """Component label of each of ``n`` nodes under the edges ``pairs`` (-1 where not ``keep``)."""
    if keep is not None:
        pairs = pairs[keep[pairs[:, 0]] & keep[pairs[:, 1]]]
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    if keep is None:
        return label
    out = np.full(n, -1, dtype=np.int64)
    _, out[keep] = np.unique(label[keep], return_inverse=True)
    return out


def _vertex_pairs(faces: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Pairs of kept faces that share a vertex (enough of them to connect every such group)."""
    idx = np.flatnonzero(keep)
    vert = faces[idx].ravel()
    face = np.repeat(idx, 3)
    order = np.lexsort((face, vert))
    vert, face = vert[order], face[order]
    same = vert[1:] == vert[:-1]
    return np.stack([face[:-1][same], face[1:][same]], axis=1)


def _area_weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    order = np.argsort(values, kind="stable")
    cum = np.cumsum(weights[order])
    return float(values[order][np.searchsorted(cum, 0.5 * cum[-1])])


def _check_thickness(thickness, n: int) -> np.ndarray:
    t = np.asarray(thickness, dtype=np.float64) if np.ndim(thickness) else np.array([thickness], float)
    if t.shape != (n,):
        raise InputError(f"thickness: shape {t.shape}, expected ({n},) (one value per articular face)")
    if not np.isfinite(t).all():
        raise InputError(f"thickness: {int((~np.isfinite(t)).sum())} NaN/inf values")
    if (t <= 0).any():
        raise InputError(f"thickness: must be > 0 mm; {int((t <= 0).sum())} articular faces are not")
    return t


def _labels(facets, articular: trimesh.Trimesh, bone: trimesh.Trimesh):
    """(articular labels, bone labels or None: to be carried over from the articular faces)."""
    if facets is None:
        return np.full(len(articular.faces), TOTAL, dtype=object), np.full(len(bone.faces), TOTAL, dtype=object)
    if callable(facets):
        out = []
        for mesh, what in ((articular, "articular"), (bone, "bone")):
            lab = np.asarray(facets(mesh), dtype=object)
            if lab.shape != (len(mesh.faces),):
                raise InputError(f"facets: returned shape {lab.shape} for the {what} surface, "
                                 f"expected ({len(mesh.faces)},)")
            out.append(lab)
        art, bon = out
    else:
        art = np.asarray(facets, dtype=object)
        if art.shape != (len(articular.faces),):
            raise InputError(f"facets: shape {art.shape}, expected ({len(articular.faces)},) "
                             f"(one label per articular face), or a function mesh -> labels")
        bon = None
    if any(str(x) == TOTAL for x in np.unique(art.astype(str))):
        raise InputError(f"facets: {TOTAL!r} is reserved for the whole-surface row; rename that label")
    return art.astype(str).astype(object), None if bon is None else bon.astype(str).astype(object)


# ------------------------------------------------------------------------------------------------
@dataclass
class LesionMap:
    """Lesions of one body's articular cartilage (:func:`find_lesions`).

    Attributes
    ----------
    bone : trimesh.Trimesh
        The bone as used (a re-wound / flipped copy when its normals pointed inward; same faces
        in the same order).
    covered : (n_bone,) bool ndarray
        Bone faces under cartilage.
    lesion : (n_bone,) int ndarray
        Lesion number (1, 2, ... by decreasing area) of each bone face, 0 elsewhere.
    covering_face : (n_bone,) int ndarray
        Articular face above each covered bone face, -1 elsewhere.
    bone_labels, articular_labels : ndarray of str
        Facet of each bone / articular face (``"total"`` without facets).
    thin : (n_articular,) bool ndarray
        Partial-thickness thinning (thickness below ``thin_fraction`` x facet median).
    lesions : pandas.DataFrame
        One row per lesion: ``lesion``, ``n_faces``, ``area_mm2``, ``facet`` (holding most of its
        area), ``area_in_facet_mm2``, ``fraction_of_facet`` (that area over the facet's articular
        region), ``centroid_x/y/z``, ``touches_bone_hole``.
    facets : pandas.DataFrame
        One row per facet and a ``"total"`` row: ``region_area_mm2`` (the bone's articular region:
        covered + lesion), ``cartilage_area_mm2``, ``lesion_area_mm2``, ``lesion_fraction`` (of the
        region), ``n_lesions``, ``median_thickness_mm`` (area-weighted), ``thin_threshold_mm``
        (NaN on the total row when there are facets: each facet has its own), ``thin_area_mm2``,
        ``thin_fraction`` (of the cartilage area).
    n_cartilage_holes : int
        Holes (non-margin boundary loops) of the articular surface.
    thin_fraction, reach_mm, min_area_mm2 : float
        Parameters used.
    notes : tuple of str
        What was repaired or may be wrong (also issued as warnings where results may be wrong).
    """

    bone: trimesh.Trimesh = field(repr=False)
    covered: np.ndarray = field(repr=False)
    lesion: np.ndarray = field(repr=False)
    covering_face: np.ndarray = field(repr=False)
    bone_labels: np.ndarray = field(repr=False)
    articular_labels: np.ndarray = field(repr=False)
    thin: np.ndarray = field(repr=False)
    lesions: pd.DataFrame
    facets: pd.DataFrame
    n_cartilage_holes: int
    thin_fraction: float
    reach_mm: float
    min_area_mm2: float
    notes: tuple = ()

    @property
    def exposed(self) -> np.ndarray:
        """Bone faces in a lesion (bool per bone face)."""
        return self.lesion > 0

    @property
    def n_lesions(self) -> int:
        """Number of lesions."""
        return len(self.lesions)

    @property
    def lesion_area_mm2(self) -> float:
        """Total full-thickness lesion area (mm^2)."""
        return float(self.bone.area_faces[self.exposed].sum())

    def summary(self, **ids) -> pd.DataFrame:
        """The facet table with identifying columns first (``summary(subject="s03", body="patella")``).

        Examples
        --------
        >>> import trimesh
        >>> from pfdea.lesions import find_lesions
        >>> bone = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
        >>> ball = trimesh.creation.icosphere(subdivisions=3, radius=22.0)
        >>> cup = trimesh.Trimesh(ball.vertices, ball.faces[ball.triangles_center[:, 2] < 0])
        >>> m = find_lesions(cup, bone, [2.0] * len(cup.faces))
        >>> m.summary(subject="s01")[["subject", "facet", "lesion_area_mm2"]].values.tolist()
        [['s01', 'total', 0.0]]
        """
        table = self.facets.copy()
        for i, (key, value) in enumerate(ids.items()):
            table.insert(i, key, value)
        return table


def find_lesions(articular, bone, thickness, facets=None, thin_fraction: float = DEFAULT_THIN_FRACTION,
                 reach_mm: float | None = None, min_area_mm2: float = 0.0, subchondral=None) -> LesionMap:
    """Full-thickness lesions and thinning of an articular cartilage on its bone (module docstring).

    Parameters
    ----------
    articular : trimesh.Trimesh
        Articular cartilage surface (mm), normals out of the cartilage; may have holes (lesions).
    bone : trimesh.Trimesh
        The bone under it (closed or open; inside-out normals are fixed on a copy).
    thickness : (n_articular,) array_like
        Cartilage thickness per articular face (mm, > 0), e.g. from
        :func:`pfdea.thickness.cartilage_thickness`.
    facets : None, (n_articular,) array_like of str, or callable
        Facet labels (module docstring).  ``"total"`` is reserved.
    thin_fraction : float
        Thinning threshold as a fraction of the facet's area-weighted median thickness, in (0, 1].
    reach_mm : float, optional
        How far above a bone face cartilage is looked for (mm); default twice the largest
        thickness (never less than 1 mm).
    min_area_mm2 : float
        Lesions of this area (mm^2) or less are not reported (their bone still counts in the
        facet's articular region).  Default 0: every hole with bare bone under it.
    subchondral : trimesh.Trimesh, optional
        The rest of the cartilage solid (:attr:`pfdea.model.Body.subchondral`), normals out of the
        cartilage.  A split by normals (the femoral sphere rule, seed B.1.1) can put part of a
        lesion's wall on this side; a bone ray that leaves the cartilage through such a face is
        covered too (without it, the bare bone under a wall counts as lesion: femoral phantom
        lesions came out 31-52 % too large).  Its faces that the rays enter (the deep surface)
        change nothing.

    Returns
    -------
    LesionMap

    Raises
    ------
    InputError
        Not meshes, thickness of the wrong shape or not > 0, bad parameters, an articular surface
        whose normals point into the cartilage, or no articular face above the bone at all.

    Examples
    --------
    A flat cartilage sheet 2 mm above a flat bone, with a 4 mm hole:

    >>> import numpy as np, trimesh
    >>> from pfdea.lesions import find_lesions
    >>> def sheet(z, half, hole=0.0):
    ...     g = np.arange(-half, half + 0.25, 0.5)
    ...     x, y = np.meshgrid(g, g)
    ...     pts = np.c_[x.ravel(), y.ravel()]
    ...     from scipy.spatial import Delaunay
    ...     tri = Delaunay(pts).simplices
    ...     keep = np.hypot(*pts[tri].mean(axis=1).T) >= hole
    ...     m = trimesh.Trimesh(np.c_[pts, np.full(len(pts), z)], tri[keep], process=False)
    ...     m.faces[m.face_normals[:, 2] < 0] = m.faces[m.face_normals[:, 2] < 0][:, ::-1]
    ...     return trimesh.Trimesh(m.vertices, m.faces, process=False)
    >>> cart, bone = sheet(0.0, 10.0, hole=4.0), sheet(-2.0, 12.0)
    >>> m = find_lesions(cart, bone, np.full(len(cart.faces), 2.0))
    >>> m.n_lesions, bool(abs(m.lesion_area_mm2 / (np.pi * 16) - 1) < 0.1)
    (1, True)
    """
    articular = check_mesh(articular, "articular")
    bone = check_mesh(bone, "bone")
    thickness = _check_thickness(thickness, len(articular.faces))
    if articular.is_watertight:
        raise InputError("articular: is a closed surface; pass the articular side of the cartilage "
                         "(pfdea.mesh.split_patellar_cartilage / split_femoral_cartilage), not the whole solid")
    thin_fraction = _checks.finite_number(thin_fraction, "thin_fraction", positive=True)
    if thin_fraction > 1:
        raise InputError(f"thin_fraction: must lie in (0, 1], got {thin_fraction!r}")
    min_area_mm2 = _checks.finite_number(min_area_mm2, "min_area_mm2", nonnegative=True)
    reach = max(2.0 * float(thickness.max()), 1.0) if reach_mm is None else \
        _checks.finite_number(reach_mm, "reach_mm", positive=True)
    a_lab, b_lab = _labels(facets, articular, bone)
    notes = []

    # -- orientation: articular normals out of the cartilage (refused otherwise), bone normals out
    a_centres = np.asarray(articular.triangles_center)
    a_normals = np.asarray(articular.face_normals)
    a_areas = np.asarray(articular.area_faces)
    vote = slice(None, None, max(1, len(a_centres) // _ORIENTATION_SAMPLES))   # every k-th face votes
    foot, dist, foot_face = closest_point_on_surface(bone, a_centres[vote])
    gap = a_centres[vote] - foot
    measurable = dist > 1e-9 * max(1.0, float(bone.scale))
    if not measurable.any():
        raise InputError("articular: lies on the bone everywhere (zero thickness); nothing to measure")
    weight = a_areas[vote][measurable]
    art_out = np.einsum("ij,ij->i", a_normals[vote], gap)[measurable]
    if (weight * np.sign(art_out)).sum() < 0:
        raise InputError("articular: its face normals point into the cartilage (toward the bone); fix it with "
                         "pfdea.mesh.orient_away_from(articular, bone)")
    bone = trimesh.Trimesh(np.asarray(bone.vertices), np.asarray(bone.faces), process=False)
    if not bone.is_winding_consistent:
        trimesh.repair.fix_winding(bone)
        notes.append("bone: winding was inconsistent; re-wound (a copy)")
    bone_out = np.einsum("ij,ij->i", np.asarray(bone.face_normals)[foot_face], gap)[measurable]
    if (weight * np.sign(bone_out)).sum() < 0:
        bone = trimesh.Trimesh(bone.vertices, np.asarray(bone.faces)[:, ::-1], process=False)
        notes.append("bone: normals pointed inward; flipped (a copy)")
    b_centres = np.asarray(bone.triangles_center)
    b_normals = np.asarray(bone.face_normals)
    b_areas = np.asarray(bone.area_faces)
    n_bone = len(b_centres)

    # -- covered bone faces: the outward ray leaves the cartilage through the articular surface
    a_tri = np.asarray(articular.triangles)
    a_radius = float(np.linalg.norm(a_tri - a_centres[:, None, :], axis=2).max())
    near = cKDTree(a_centres).query(b_centres, k=1, distance_upper_bound=reach + a_radius)[0]
    cand = np.flatnonzero(np.isfinite(near) & (b_areas > 0))
    if len(cand) == 0:
        raise InputError(f"articular: no articular face lies within reach_mm={reach:g} of the bone; "
                         f"are the two meshes in the same frame and units?")
    walls = np.zeros((0, 3, 3))
    if subchondral is not None:
        walls = _oriented_walls(check_mesh(subchondral, "subchondral"), bone, b_normals)
    t_hit, f_hit = first_hits(RayIndex.build(np.concatenate([a_tri, walls])), b_centres[cand], b_normals[cand],
                              reach, facing_normals=-b_normals[cand])
    covered = np.zeros(n_bone, dtype=bool)
    covering = np.full(n_bone, -1, dtype=np.int64)
    ok = np.isfinite(t_hit)
    covered[cand[ok]] = True
    covering[cand[ok]] = f_hit[ok]
    by_wall = np.flatnonzero(covering >= len(a_tri))
    if len(by_wall):
        # covered through a wall face of the subchondral side: the nearest articular face covers it
        covering[by_wall] = cKDTree(a_centres).query(b_centres[by_wall], k=1)[1]

    # -- articular boundary loops: margin (longest loop of each piece) or hole
    a_top = _topology(articular)
    piece = _components(len(a_top.faces), a_top.pairs)
    n_holes = 0
    hole_vertex = np.zeros(0, dtype=np.int64)
    if len(a_top.free_edges):
        bverts, local = np.unique(a_top.free_edges, return_inverse=True)
        local = local.reshape(-1, 2)
        loop = _components(len(bverts), local)[local[:, 0]]            # loop id of each free edge
        length = np.linalg.norm(np.diff(a_top.vertices[a_top.free_edges], axis=1)[:, 0], axis=1)
        n_loops = int(loop.max()) + 1
        loop_len = np.bincount(loop, weights=length, minlength=n_loops)
        loop_piece = np.zeros(n_loops, dtype=np.int64)
        loop_piece[loop] = piece[a_top.free_edge_face]
        is_rim = np.zeros(n_loops, dtype=bool)
        for p in np.unique(loop_piece):
            members = np.flatnonzero(loop_piece == p)
            is_rim[members[np.argmax(loop_len[members])]] = True
        n_holes = int((~is_rim).sum())
        loop_of_vertex = np.zeros(len(bverts), dtype=np.int64)
        loop_of_vertex[local.ravel()] = np.repeat(loop, 2)
        hole_vertex = bverts[~is_rim[loop_of_vertex]]

    # -- uncovered regions of the bone: lesion when their border lies under a hole loop
    b_top = _topology(bone)
    # regions joined through shared vertices too, so that a jagged outline stays one lesion
    region = _components(n_bone, _vertex_pairs(b_top.faces, ~covered), keep=~covered)
    lesion_faces = []
    in_hole = np.zeros(n_bone, dtype=bool)         # under a hole, whatever the lesion's size
    if n_holes and (region >= 0).any():
        pairs = b_top.pairs
        mixed = covered[pairs[:, 0]] != covered[pairs[:, 1]]
        border = np.unique(np.where(covered[pairs[mixed, 0]], pairs[mixed, 1], pairs[mixed, 0]))
        d_hole, _ = cKDTree(a_top.vertices[hole_vertex]).query(b_centres[border], k=1)
        votes = d_hole <= reach
        n_border = np.bincount(region[border], minlength=int(region.max()) + 1)
        n_votes = np.bincount(region[border], weights=votes, minlength=len(n_border))
        for r in np.flatnonzero((n_border > 0) & (n_votes > 0.5 * n_border)):
            members = np.flatnonzero(region == r)
            in_hole[members] = True
            if b_areas[members].sum() > min_area_mm2:
                lesion_faces.append(members)
    lesion_faces.sort(key=lambda m: -b_areas[m].sum())
    lesion = np.zeros(n_bone, dtype=np.int64)
    for k, members in enumerate(lesion_faces, start=1):
        lesion[members] = k
    on_free = np.zeros(n_bone, dtype=bool)
    on_free[b_top.free_edge_face] = True

    # -- facet labels
    if b_lab is None:
        b_lab = np.full(n_bone, TOTAL, dtype=object)
        b_lab[covered] = a_lab[covering[covered]]
        rest = np.flatnonzero(~covered)
        if len(rest):
            b_lab[rest] = a_lab[cKDTree(a_centres).query(b_centres[rest], k=1)[1]]
    facet_names = sorted(set(a_lab.tolist()) - {TOTAL})

    # -- thinning and tables
    thin = np.zeros(len(thickness), dtype=bool)
    art_region = covered | in_hole
    medians, thresholds = {}, {}
    for name in facet_names or [TOTAL]:
        sel_a = np.ones(len(a_lab), bool) if name == TOTAL else a_lab == name
        medians[name] = _area_weighted_median(thickness[sel_a], a_areas[sel_a])
        thresholds[name] = thin_fraction * medians[name]
        thin[sel_a] = thickness[sel_a] < thresholds[name]
    if facet_names:   # the whole surface: its median; thinning was judged facet by facet
        medians[TOTAL], thresholds[TOTAL] = _area_weighted_median(thickness, a_areas), np.nan
    lesion_rows = []
    for k, members in enumerate(lesion_faces, start=1):
        area = float(b_areas[members].sum())
        labs = b_lab[members]
        by = {f: float(b_areas[members][labs == f].sum()) for f in np.unique(labs)}
        main = max(by, key=by.get)
        facet_region = float(b_areas[art_region & (b_lab == main)].sum())
        c = (b_areas[members, None] * b_centres[members]).sum(axis=0) / area
        lesion_rows.append({"lesion": k, "n_faces": len(members), "area_mm2": area, "facet": main,
                            "area_in_facet_mm2": by[main], "fraction_of_facet": by[main] / facet_region,
                            "centroid_x": c[0], "centroid_y": c[1], "centroid_z": c[2],
                            "touches_bone_hole": bool(on_free[members].any())})
    lesions_df = pd.DataFrame(lesion_rows, columns=[
        "lesion", "n_faces", "area_mm2", "facet", "area_in_facet_mm2", "fraction_of_facet",
        "centroid_x", "centroid_y", "centroid_z", "touches_bone_hole"])
    rows = []
    for name in facet_names + [TOTAL]:
        sel_b = np.ones(n_bone, bool) if name == TOTAL else b_lab == name
        sel_a = np.ones(len(a_lab), bool) if name == TOTAL else a_lab == name
        region_area = float(b_areas[art_region & sel_b].sum())
        lesion_area = float(b_areas[(lesion > 0) & sel_b].sum())
        cart_area = float(a_areas[sel_a].sum())
        thin_area = float(a_areas[thin & sel_a].sum())
        n_les = len(np.unique(lesion[(lesion > 0) & sel_b]))
        rows.append({"facet": name, "region_area_mm2": region_area, "cartilage_area_mm2": cart_area,
                     "lesion_area_mm2": lesion_area,
                     "lesion_fraction": lesion_area / region_area if region_area > 0 else 0.0,
                     "n_lesions": n_les,
                     "median_thickness_mm": medians[name], "thin_threshold_mm": thresholds[name],
                     "thin_area_mm2": thin_area,
                     "thin_fraction": thin_area / cart_area if cart_area > 0 else 0.0})
    facets_df = pd.DataFrame(rows)

    for row in lesion_rows:
        if row["touches_bone_hole"]:
            msg = (f"lesion {row['lesion']} ({row['area_mm2']:.1f} mm^2): the bone mesh has a hole there, so "
                   f"its area is measured on the bone that exists and is too small")
            notes.append(msg)
            warnings.warn(msg, stacklevel=2)
    return LesionMap(bone=bone, covered=covered, lesion=lesion, covering_face=covering, bone_labels=b_lab,
                     articular_labels=a_lab, thin=thin, lesions=lesions_df, facets=facets_df,
                     n_cartilage_holes=n_holes, thin_fraction=thin_fraction, reach_mm=reach,
                     min_area_mm2=min_area_mm2, notes=tuple(notes))


# ------------------------------------------------------------------------------------------------
@dataclass
class LesionSurface:
    """A contact surface made of the articular faces followed by the exposed bone faces.

    Attributes
    ----------
    cartilage : pfdea.contact.Cartilage
        Faces ``0 .. n_articular - 1`` are the articular surface (its faces, in order), the rest
        the exposed bone faces of the lesions, with thickness 0 and ``cartilage.exposed`` set.
    exposed : (n_faces,) bool ndarray
        True on the exposed bone faces (the same as ``cartilage.exposed``).
    lesion_area_mm2 : float
        Area of the exposed bone faces (mm^2).
    n_articular : int
        Number of articular faces (the exposed ones follow).
    bone_faces : (n_exposed,) int ndarray
        Index in the bone mesh of each exposed face.
    labels : (n_faces,) ndarray of str
        Facet of each face (articular labels, then the bone faces' labels).
    lesions : LesionMap
        The lesion detection behind it.
    """

    cartilage: Cartilage = field(repr=False)
    exposed: np.ndarray = field(repr=False)
    lesion_area_mm2: float
    n_articular: int
    bone_faces: np.ndarray = field(repr=False)
    labels: np.ndarray = field(repr=False)
    lesions: LesionMap = field(repr=False)

    @property
    def n_exposed(self) -> int:
        """Number of exposed bone faces."""
        return int(self.exposed.sum())


def contact_surface(articular, bone, thickness, facets=None, name: str = "cartilage", lesions: LesionMap | None = None,
                    **find_kwargs) -> LesionSurface:
    """Contact surface of a body whose cartilage may have full-thickness lesions.

    Parameters
    ----------
    articular : trimesh.Trimesh
        Articular surface (normals out of the cartilage); may have holes.
    bone : trimesh.Trimesh
        The bone under it.
    thickness : (n_articular,) array_like
        Cartilage thickness per articular face (mm, > 0).
    facets : optional
        Facet labels, as for :func:`find_lesions`.
    name : str
        Name of the :class:`~pfdea.contact.Cartilage` (error messages).
    lesions : LesionMap, optional
        Reuse a detection made on the same ``articular`` and ``bone`` (it is not recomputed).
    **find_kwargs
        Passed to :func:`find_lesions` (``thin_fraction``, ``reach_mm``, ``min_area_mm2``,
        ``subchondral``).

    Returns
    -------
    LesionSurface
        Without lesions its ``cartilage`` is ``Cartilage(articular, thickness)`` itself, so that
        :func:`pfdea.contact.solve` gives exactly the cartilage-only results.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.lesions import contact_surface
    >>> bone = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    >>> cart = trimesh.creation.icosphere(subdivisions=3, radius=22.0)
    >>> z = cart.triangles_center[:, 2]
    >>> cup = trimesh.Trimesh(cart.vertices, cart.faces[(z < 0) & (z > -21.0)])   # a cup with a hole at the pole
    >>> s = contact_surface(cup, bone, np.full(len(cup.faces), 2.0))
    >>> s.n_articular == len(cup.faces), s.n_exposed > 0, float(s.cartilage.thickness[s.exposed].max())
    (True, True, 0.0)
    """
    articular = check_mesh(articular, "articular")
    thickness = _check_thickness(thickness, len(articular.faces))
    if lesions is None:
        lesions = find_lesions(articular, bone, thickness, facets=facets, **find_kwargs)
    elif not isinstance(lesions, LesionMap):
        raise InputError(f"lesions: expected a LesionMap from find_lesions, got {type(lesions).__name__}")
    elif len(lesions.articular_labels) != len(articular.faces) or len(lesions.bone.faces) != len(bone.faces):
        raise InputError("lesions: was made for other meshes (face counts differ from articular / bone)")
    n_art = len(articular.faces)
    picked = np.flatnonzero(lesions.exposed)
    bone_used = lesions.bone
    if len(picked):   # zero-area bone faces (no normal) cannot be springs; they add no area either
        tri = np.asarray(bone_used.triangles)[picked]
        double_area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        span = np.vstack([articular.vertices, tri.reshape(-1, 3)])
        scale = max(float(np.ptp(span, axis=0).max()), 1e-300)
        picked = picked[double_area > 1e-12 * scale * scale]
    if len(picked) == 0:
        cart = Cartilage(articular, thickness, name=name)
        exposed = np.zeros(n_art, dtype=bool)
        labels = lesions.articular_labels.copy()
    else:
        faces = np.asarray(bone_used.faces)[picked]
        used, local = np.unique(faces, return_inverse=True)
        vertices = np.vstack([np.asarray(articular.vertices), np.asarray(bone_used.vertices)[used]])
        all_faces = np.vstack([np.asarray(articular.faces), local.reshape(-1, 3) + len(articular.vertices)])
        surface = trimesh.Trimesh(vertices, all_faces, process=False)
        exposed = np.r_[np.zeros(n_art, dtype=bool), np.ones(len(picked), dtype=bool)]
        cart = Cartilage(surface, np.r_[thickness, np.zeros(len(picked))], name=name, exposed=exposed)
        labels = np.r_[lesions.articular_labels, lesions.bone_labels[picked]]
    return LesionSurface(cartilage=cart, exposed=cart.exposed.copy(), lesion_area_mm2=float(cart.areas[exposed].sum()),
                         n_articular=n_art, bone_faces=picked, labels=labels, lesions=lesions)


def _oriented_walls(subchondral, bone, bone_normals) -> np.ndarray:
    """The triangles of ``subchondral``, refused when its normals point into the cartilage.

    Its deep faces lie on the bone with normals toward it (out of the cartilage): area-weighted,
    the normals of a sample of faces must oppose the outward normal of the nearest bone face.
    Turned the other way, every deep face would cover the bone under it and hide every lesion.
    """
    centres = np.asarray(subchondral.triangles_center)
    vote = slice(None, None, max(1, len(centres) // _ORIENTATION_SAMPLES))
    _, _, foot_face = closest_point_on_surface(bone, centres[vote])
    toward = np.einsum("ij,ij->i", np.asarray(subchondral.face_normals)[vote], bone_normals[foot_face])
    if (np.asarray(subchondral.area_faces)[vote] * np.sign(toward)).sum() > 0:
        raise InputError("subchondral: its face normals point into the cartilage (away from the bone); fix it "
                         "with pfdea.mesh.orient_away_from(subchondral, articular)")
    return np.asarray(subchondral.triangles)


def _solved_cartilage(body, n, what) -> Cartilage:
    """The Cartilage of ``body`` (itself, or a LesionSurface's), checked to have ``n`` faces when given."""
    if isinstance(body, LesionSurface):
        body = body.cartilage
    if not isinstance(body, Cartilage):
        raise InputError(f"{what}: expected a pfdea.contact.Cartilage or LesionSurface, got {type(body).__name__}")
    if n is not None and body.n_faces != n:
        raise InputError(f"{what}: has {body.n_faces} faces, the result {n} (not the surface it was solved with?)")
    return body


def exposed_load(result, patella, femur, labels=None, frame: int | None = None) -> pd.DataFrame:
    """How much of the contact load exposed bone carries, per facet and in total.

    Parameters
    ----------
    result : pfdea.contact.ContactResult or pfdea.contact.Trajectory
        From ``solve(patella, femur, ...)``, or from ``solve_trajectory(patella, femur, ...,
        per_face=True)`` with ``frame`` the frame wanted.
    patella, femur : pfdea.contact.Cartilage or LesionSurface
        The surfaces the result was solved with (plain cartilage: nothing exposed).
    labels : (n_patellar_faces,) array_like of str, optional
        Facet of each patellar face; default the patella's :attr:`LesionSurface.labels` when it is
        one, else a single ``"total"`` row.
    frame : int, optional
        The frame of a trajectory (required for one, refused for a ContactResult).

    Returns
    -------
    pandas.DataFrame
        One row per facet and ``"total"``: ``force_n`` (all springs), ``exposed_force_n`` (springs
        with bone on at least one side), split into ``patella_bone_force_n`` (exposed patellar
        bone on femoral cartilage), ``femur_bone_force_n`` (patellar cartilage on exposed femoral
        bone) and ``bone_on_bone_force_n``; ``exposed_fraction`` (of ``force_n``, 0 without load),
        ``exposed_area_mm2`` (contact area of those springs) and ``peak_exposed_mpa``.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.contact import Cartilage, Material, solve
    >>> from pfdea.lesions import exposed_load
    >>> sq = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    >>> femur = Cartilage(trimesh.Trimesh(10 * sq, [[0, 1, 2], [0, 2, 3]]), [0.0, 2.0],
    ...                   exposed=np.array([True, False]), min_area_mm2=0, min_faces=0)   # one face is bare bone
    >>> patella = Cartilage(trimesh.Trimesh(5 * sq - [0, 0, 0.5], [[0, 2, 1], [0, 3, 2]]), [2.0, 2.0], min_area_mm2=0, min_faces=0)
    >>> res = solve(patella, femur, Material())
    >>> exposed_load(res, patella, femur)[["facet", "force_n", "femur_bone_force_n"]].round(2).values.tolist()
    [['total', 47.87, 31.91]]
    """
    stress, in_contact, partner = _frame_springs(result, frame)
    n = len(stress)
    if labels is None and isinstance(patella, LesionSurface):
        labels = patella.labels
    p_cart = _solved_cartilage(patella, n, "patella")
    p_exp, f_exp = np.asarray(p_cart.exposed), np.asarray(_solved_cartilage(femur, None, "femur").exposed)
    if partner.max(initial=-1) >= len(f_exp):
        raise InputError("femur: the result's partners index faces this femur does not have")
    partner_exp = np.where(partner >= 0, f_exp[np.maximum(partner, 0)], False)
    labels = np.full(n, TOTAL, dtype=object) if labels is None else np.asarray(labels, dtype=object)
    if labels.shape != (n,):
        raise InputError(f"labels: shape {labels.shape}, expected ({n},) (one per patellar face)")
    areas = p_cart.areas
    load = stress * areas
    kinds = {"patella_bone_force_n": p_exp & ~partner_exp, "femur_bone_force_n": ~p_exp & partner_exp,
             "bone_on_bone_force_n": p_exp & partner_exp}
    any_bone = in_contact & (p_exp | partner_exp)
    names = sorted(set(labels.astype(str).tolist()) - {TOTAL})
    rows = []
    for name in names + [TOTAL]:
        sel = np.ones(n, bool) if name == TOTAL else labels.astype(str) == name
        force = float(load[sel].sum())
        exposed_force = float(load[sel & any_bone].sum())
        row = {"facet": name, "force_n": force, "exposed_force_n": exposed_force}
        row.update({k: float(load[sel & m].sum()) for k, m in kinds.items()})
        row["exposed_fraction"] = exposed_force / force if force > 0 else 0.0
        row["exposed_area_mm2"] = float(areas[sel & any_bone].sum())
        row["peak_exposed_mpa"] = float(stress[sel & any_bone].max(initial=0.0))
        rows.append(row)
    return pd.DataFrame(rows)


def _frame_springs(result, frame):
    """``(stress, in_contact, partner)`` per patellar face of a result, or of one trajectory frame."""
    if isinstance(result, ContactResult):
        if frame is not None:
            raise InputError(f"frame={frame!r}: only for a Trajectory (a ContactResult is one pose)")
        return result.stress, result.in_contact, result.partner
    if not isinstance(result, Trajectory):
        raise InputError(f"result: expected a pfdea.contact.ContactResult or Trajectory, got {type(result).__name__}")
    if result.partner is None:
        raise InputError("result: a Trajectory without per-face arrays (solve it with per_face=True)")
    if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)) or not 0 <= frame < result.n_frames:
        raise InputError(f"frame={frame!r}: a Trajectory needs the frame, an integer in [0, {result.n_frames})")
    return result.stress[frame], result.in_contact[frame], result.partner[frame]


def lesion_table(maps, key: str = "subject", which: str = "facets") -> pd.DataFrame:
    """Lesion tables of many bodies in one tidy frame.

    Parameters
    ----------
    maps : mapping of id -> LesionMap, or of tuple id -> LesionMap
        For example ``{"s03": patella_map, ...}`` or ``{("s03", "patella"): m, ...}``.
    key : str or tuple of str
        Column name(s) for the ids (``("subject", "body")`` for tuple ids).
    which : {"facets", "lesions"}
        The per-facet table or the per-lesion table of each map.

    Returns
    -------
    pandas.DataFrame
        The tables stacked, id columns first (no rows for a map without lesions, ``which="lesions"``).

    Examples
    --------
    >>> import trimesh
    >>> from pfdea.lesions import find_lesions, lesion_table
    >>> bone = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    >>> ball = trimesh.creation.icosphere(subdivisions=3, radius=22.0)
    >>> cup = trimesh.Trimesh(ball.vertices, ball.faces[ball.triangles_center[:, 2] < 0])
    >>> m = find_lesions(cup, bone, [2.0] * len(cup.faces))
    >>> lesion_table({"s01": m, "s02": m})[["subject", "facet", "n_lesions"]].values.tolist()
    [['s01', 'total', 0], ['s02', 'total', 0]]
    """
    if which not in ("facets", "lesions"):
        raise InputError(f"which={which!r}: use 'facets' or 'lesions'")
    keys = (key,) if isinstance(key, str) else tuple(key)
    frames = []
    for ident, m in dict(maps).items():
        if not isinstance(m, LesionMap):
            raise InputError(f"maps[{ident!r}]: expected a LesionMap, got {type(m).__name__}")
        ids = ident if isinstance(ident, tuple) else (ident,)
        if len(ids) != len(keys):
            raise InputError(f"maps[{ident!r}]: {len(ids)} id parts for the columns {keys}")
        table = (m.facets if which == "facets" else m.lesions).copy()
        for i, (k, v) in enumerate(zip(keys, ids)):
            table.insert(i, k, v)
        frames.append(table)
    if not frames:
        raise InputError("maps: is empty")
    return pd.concat(frames, ignore_index=True)
