"""Full-thickness cartilage lesions of the phantom OA knees (issue 15, item 3).

The dissertation's OA knees had large lesions, "primarily on the lateral facet" (seed 5.4,
Figure 5.3).  The phantom cohort's OA subjects get them too: when the cohort is written
(:func:`pfdea.synth.cohort.write_cohort`), :func:`write_lesions` drills each OA subject's MR
cartilage meshes and rewrites them.  The files keep the documented layout: a closed cartilage
solid with a hole through it (a tunnel; still watertight and consistently wound), nothing else.
The superior-lateral thinning of the OA knees (``KneeShape.superolateral_thinning``) stays.

The lesions of a subject (:func:`lesion_plan`) depend on its id, group, knee shape and the seed
only (their own random stream), so they are the same whatever else the cohort holds, and the
controls are not touched:

* **patella, lateral facet** (every OA subject): an ellipse of exposed bone with semi-axes drawn
  in :data:`PLAN` (``radius_mm`` times ``aspect``), centred on the lateral facet (offsets in
  fractions of the landmark half-width / half-height from the facet centre);
* **patella, medial facet** (some OA subjects, smaller): so that lesions are lateral-facet
  dominant, not lateral-only;
* **femur, lateral trochlear facet** (some OA subjects): opposite the patellar lateral facet in
  the loading response (there bone can meet bone).

Shape of a hole (:func:`drill`): the stated ellipse is the bone left bare (the bone-side opening);
the articular opening is wider by ``slope`` times the local thickness (a crater; walls at about
63 degrees to the bone for the default :data:`WALL_SLOPE` 0.5), so the wall faces face out of the cartilage and the articular/subchondral
split rules of :mod:`pfdea.mesh` put them on the articular side.  Faces are removed whole (a face
goes when its centre falls inside the ellipse projected on the tangent plane of the lesion
centre), so the outline follows the 1 mm cartilage mesh; the bare-bone area that
:func:`pfdea.lesions.find_lesions` measures is then close to, not equal to, the stated ellipse
area (``area_mm2`` in ``phantom.json``).  ``phantom.json`` states every lesion:
``truth[<id>]["lesions"]`` lists body, facet, centre (MR frame, mm), axis directions, semi-axes
and area of the bone-side ellipse, the mean cartilage thickness at the rim and the number of
faces removed.

Examples
--------
>>> import dataclasses
>>> from pfdea.synth.specimens import KneeShape
>>> plan = lesion_plan("s03", "oa", dataclasses.replace(KneeShape(), side="L"), seed=0)
>>> plan[0]["body"], plan[0]["facet"], plan == lesion_plan("s03", "oa", KneeShape(side="L"), seed=0)
('patella', 'lateral', True)
>>> lesion_plan("s04", "control", KneeShape(), seed=0)
[]
"""
from __future__ import annotations

import zlib

import numpy as np
import trimesh

from pfdea.errors import InputError

__all__ = ["MARGIN_MM", "PLAN", "WALL_SLOPE", "drill", "drill_subject", "lesion_plan", "write_lesions"]

#: Lesion parameters of the OA subjects (each range is drawn uniformly per subject).
#: patella: offsets along the lateral (+ lateral) and superior directions in fractions of the
#: landmark half-width / half-height from the centre of the four facet landmarks;
#: femur: ``lateral_mm`` from the groove floor (``KneeShape.groove_x_mm``), ``theta_deg`` the
#: sagittal angle (0 anterior, + distal; the proximal trochlea is negative);
#: ``radius_mm`` the major semi-axis of the bare bone, ``aspect`` minor / major,
#: ``probability`` that an OA subject has that lesion.
PLAN = {
    "patella_lateral": {"body": "patella", "facet": "lateral", "probability": 1.0,
                        "lateral": (0.35, 0.50), "superior": (-0.30, 0.00),
                        "radius_mm": (3.5, 6.0), "aspect": (0.65, 1.0)},
    "patella_medial": {"body": "patella", "facet": "medial", "probability": 0.4,
                       "lateral": (-0.50, -0.35), "superior": (-0.20, 0.10),
                       "radius_mm": (1.5, 2.5), "aspect": (0.7, 1.0)},
    "femur_lateral": {"body": "femur", "facet": "lateral", "probability": 0.6,
                      "lateral_mm": (9.0, 12.0), "theta_deg": (-13.0, -7.0),
                      "radius_mm": (2.5, 4.0), "aspect": (0.7, 1.0)},
}
#: Crater wall: the articular opening is wider than the bare bone by this times the thickness.
WALL_SLOPE = 0.5
#: Least distance (mm) of an articular opening to the cartilage margin: a lesion is a hole, not a
#: notch of the margin (:func:`pfdea.lesions.find_lesions` finds holes).  A planned lesion that comes
#: closer is moved toward the facet centre (10 % of its offset at a time; the offsets used are stated).
MARGIN_MM = 4.0
_STREAM = 15          # random-stream tag of the lesions (issue 15)


def _stream(subject_id: str, seed: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), _STREAM, zlib.crc32(str(subject_id).encode("utf-8"))])


def lesion_plan(subject_id: str, group: str, shape, seed: int = 0) -> list[dict]:
    """The lesions of one subject (empty for a control), drawn from :data:`PLAN`.

    Parameters
    ----------
    subject_id, group : str
        As in subjects.csv; only ``group == "oa"`` gets lesions.
    shape : pfdea.synth.specimens.KneeShape
        The subject's knee (its ``side`` places the lesions on the mirrored knee for "L").
    seed : int
        Cohort seed.

    Returns
    -------
    list of dict
        Per lesion: ``name``, ``body``, ``facet`` and the drawn location and size (``lateral``,
        ``superior`` or ``lateral_mm``, ``theta_deg``; ``radius_mm``, ``aspect``, ``angle_deg``:
        rotation of the major axis from the superior (patella) / lateral (femur) direction).
    """
    if group != "oa":
        return []
    rng = _stream(subject_id, seed)
    out = []
    for name, p in PLAN.items():
        draw = {k: float(rng.uniform(*v)) for k, v in p.items() if isinstance(v, tuple)}
        draw["angle_deg"] = float(rng.uniform(-30.0, 30.0))
        if rng.random() < p["probability"]:
            out.append({"name": name, "body": p["body"], "facet": p["facet"], **draw})
    return out


# ------------------------------------------------------------------------------------------ drilling
def _directed_boundary(faces: np.ndarray) -> dict:
    """start vertex -> end vertex of the half-edges of ``faces`` whose twin is missing."""
    half = faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2)
    have = set(map(tuple, half.tolist()))
    out = {}
    for a, b in half.tolist():
        if (b, a) not in have:
            if a in out:
                raise InputError("drill: the hole outline is not a simple loop (a vertex is pinched)")
            out[a] = b
    return out


def _loops(nxt: dict) -> list[list[int]]:
    loops, seen = [], set()
    for start in nxt:
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        loops.append(loop)
    return loops


def _pinched(faces: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """Vertices with more than two boundary half-edges leaving (pinched outline)."""
    half = faces[keep][:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2)
    key = half[:, 0] * (faces.max() + 1) + half[:, 1]
    rev = half[:, 1] * (faces.max() + 1) + half[:, 0]
    free = ~np.isin(key, rev)
    starts, counts = np.unique(half[free, 0], return_counts=True)
    return starts[counts > 1]


def _teeth(faces: np.ndarray, keep: np.ndarray, vertices, centre, e1, e2) -> np.ndarray:
    """Kept faces owning a hole-outline edge that runs backwards (or nearly radially) in angle about
    the centre: a tooth of the outline, where the wall would fold or stand on edge."""
    idx = np.flatnonzero(keep)
    half = faces[idx][:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2)
    owner = np.repeat(idx, 3)
    m = int(faces.max()) + 1
    free = ~np.isin(half[:, 0] * m + half[:, 1], half[:, 1] * m + half[:, 0])
    half, owner = half[free], owner[free]
    q0, q1 = vertices[half[:, 0]] - centre, vertices[half[:, 1]] - centre
    step = np.angle(np.exp(1j * (np.arctan2(q1 @ e2, q1 @ e1) - np.arctan2(q0 @ e2, q0 @ e1))))
    out = []
    loops = _loops({int(a): int(b) for a, b in half.tolist()})
    edge_of = {(int(a), int(b)): k for k, (a, b) in enumerate(half.tolist())}
    for loop in loops:
        k = np.array([edge_of[(loop[i], loop[(i + 1) % len(loop)])] for i in range(len(loop))])
        turn = np.sign(step[k].sum())
        bad = k[step[k] * turn <= 0.25 * np.abs(step[k]).mean()]   # backwards, or radial
        out.extend(owner[bad].tolist())
    return np.unique(np.array(out, dtype=np.int64))


def _angle_param(points: np.ndarray, centre, e1, e2) -> np.ndarray:
    """Loop parameter in [0, 1): the angle about the lesion centre, unwrapped from the first point
    (made non-decreasing, so that a jagged outline still advances)."""
    q = points - centre
    ang = np.unwrap(np.arctan2(q @ e2, q @ e1))
    ang = (ang - ang[0]) * np.sign(ang[-1] - ang[0] if len(ang) > 1 else 1.0)
    return np.clip(np.maximum.accumulate(ang) / (2 * np.pi), 0.0, 1.0)


def _zip(top: list, bottom: list, vertices: np.ndarray, e1, e2, centre) -> np.ndarray:
    """Wall triangles between the top and bottom hole loops (both in wall orientation: the wall
    holds the half-edges top[i] -> top[i+1] and bottom[j] -> bottom[j+1])."""
    top = list(top)
    bottom = list(bottom)[::-1]              # walked backwards: the same way round as ``top``

    def ang(v):
        q = vertices[v] - centre
        return np.arctan2(q @ e2, q @ e1)

    a0 = ang(top[0])
    shift = int(np.argmin(np.abs(np.angle(np.exp(1j * (np.array([ang(v) for v in bottom]) - a0))))))
    bottom = bottom[shift:] + bottom[:shift]
    tp = np.r_[_angle_param(vertices[top], centre, e1, e2), 1.0]
    bp = np.r_[_angle_param(vertices[bottom], centre, e1, e2), 1.0]
    m, k = len(top), len(bottom)
    i = j = 0
    tris = []
    while i < m or j < k:
        if j >= k or (i < m and tp[i + 1] <= bp[j + 1]):
            tris.append((top[i % m], top[(i + 1) % m], bottom[j % k]))
            i += 1
        else:
            tris.append((bottom[(j + 1) % k], bottom[j % k], top[i % m]))
            j += 1
    return np.array(tris, dtype=np.int64)


def drill(mesh: trimesh.Trimesh, centre, normal, major_axis, semi_axes_mm, slope: float = WALL_SLOPE,
          margin_mm: float = MARGIN_MM):
    """Drill a full-thickness crater through a closed cartilage solid.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        Closed, consistently wound cartilage (outward normals), mm.
    centre : (3,) array_like
        Lesion centre on (or near) the articular surface.
    normal : (3,) array_like
        Articular outward direction at ``centre`` (toward the other body).
    major_axis : (3,) array_like
        Direction of the major semi-axis (projected on the tangent plane here).
    semi_axes_mm : (2,) array_like
        Semi-axes (major, minor) of the bone-side opening (the bone left bare), mm, > 0.
    slope : float
        The articular opening is wider by ``slope`` x the local thickness (>= 0).
    margin_mm : float
        Least distance (mm) from the articular opening to the cartilage margin (its rim faces).

    Returns
    -------
    mesh : trimesh.Trimesh
        The solid with the hole: watertight, consistently wound, two fewer Euler characteristic.
    info : dict
        ``thickness_mm`` (median thickness around the hole), ``faces_removed``, ``semi_axes_mm``,
        ``area_mm2`` (ellipse area of the bare bone, pi a b), ``opening_area_mm2`` (area of the
        bone-side cartilage faces removed: the bare bone as meshed) and ``margin_mm`` (distance of
        the articular opening to the cartilage margin).

    Raises
    ------
    InputError
        Not a closed solid, the hole closer than ``margin_mm`` to the cartilage margin, or an outline that is not one
        simple loop on each side (the lesion is then too small for the mesh or off the surface).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.synth.lesions import drill
    >>> slab = trimesh.creation.box(extents=[30.0, 30.0, 3.0])
    >>> slab = slab.subdivide().subdivide().subdivide().subdivide().subdivide()
    >>> holed, info = drill(slab, [0, 0, 1.5], [0, 0, 1], [1, 0, 0], [4.0, 3.0])
    >>> holed.is_watertight, holed.is_winding_consistent, holed.euler_number
    (True, True, 0)
    """
    if not (isinstance(mesh, trimesh.Trimesh) and mesh.is_watertight and mesh.is_winding_consistent):
        raise InputError("drill: mesh must be a closed, consistently wound trimesh.Trimesh")
    c = np.asarray(centre, float)
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    e1 = np.asarray(major_axis, float)
    e1 = e1 - (e1 @ n) * n
    if np.linalg.norm(e1) < 1e-9:
        raise InputError("drill: major_axis is parallel to normal")
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    a, b = (float(x) for x in semi_axes_mm)
    if not (a > 0 and b > 0 and np.isfinite(a + b)):
        raise InputError(f"drill: semi_axes_mm={semi_axes_mm!r} must be > 0")
    vertices = np.asarray(mesh.vertices, float)
    faces = np.asarray(mesh.faces, np.int64)
    centres = vertices[faces].mean(axis=1)
    normals = np.asarray(mesh.face_normals)
    q = centres - c
    x1, x2, h = q @ e1, q @ e2, q @ n
    near = (np.abs(x1) < a + 12.0) & (np.abs(x2) < b + 12.0) & (np.abs(h) < 12.0)
    up = normals @ n
    top = near & (up > 0) & (np.abs(h) < 3.0)
    bottom = near & (up < 0) & ~top
    # local thickness: bottom faces under the rim of the bare ellipse
    rim = bottom & ((x1 / (a + 1.0)) ** 2 + (x2 / (b + 1.0)) ** 2 < 1.0)
    if not rim.any():
        raise InputError("drill: no cartilage under the lesion centre (is it on the surface?)")
    t = float(np.median(-h[rim]))
    if not t > 0:
        raise InputError("drill: could not measure the thickness at the lesion (normal reversed?)")
    ta, tb = a + slope * t, b + slope * t
    remove = (top & ((x1 / ta) ** 2 + (x2 / tb) ** 2 < 1.0)) | (bottom & ((x1 / a) ** 2 + (x2 / b) ** 2 < 1.0))
    rim_faces = near & (np.abs(up) < 0.3)
    margin = float(np.min(np.linalg.norm(centres[remove & top][:, None] - centres[rim_faces][None], axis=2))) \
        if rim_faces.any() and (remove & top).any() else np.inf
    if (np.abs(up[remove]) < 0.3).any() or margin < margin_mm:
        raise InputError(f"drill: the lesion comes {margin:.1f} mm from the cartilage margin (< {margin_mm:g}); "
                         "move it inward or make it smaller")
    opening = float(np.asarray(mesh.area_faces)[remove & bottom].sum())
    for _ in range(50):   # clean the outlines: no pinched vertex, no tooth sticking into the hole
        pinched = _pinched(faces, ~remove)
        if len(pinched):
            remove |= np.isin(faces, pinched).any(axis=1) & near & (top | bottom)
            continue
        teeth = _teeth(faces, ~remove, vertices, c, e1, e2)
        if len(teeth) == 0:
            break
        remove[teeth] = True
    keep = ~remove
    loops = _loops(_directed_boundary(faces[keep]))
    if len(loops) != 2:
        raise InputError(f"drill: the hole left {len(loops)} outlines, expected 2 (one per side)")
    lo_h = [float(np.mean(vertices[lp] @ n - c @ n)) for lp in loops]
    top_loop, bottom_loop = (loops[0], loops[1]) if lo_h[0] > lo_h[1] else (loops[1], loops[0])
    # outlines onto their ellipses (a vertex moves less than an edge, in the tangent plane), so
    # that they are star-shaped about the centre and the wall is stitched without folds
    vertices = vertices.copy()
    kept = faces[keep]

    def normals_of(fs, pts):
        return np.cross(pts[fs[:, 1]] - pts[fs[:, 0]], pts[fs[:, 2]] - pts[fs[:, 0]])

    for loop, (ea, eb) in ((top_loop, (ta, tb)), (bottom_loop, (a, b))):
        for v in loop:   # each vertex as far onto its ellipse as its faces allow without flipping
            qv = vertices[v] - c
            u1, u2 = qv @ e1, qv @ e2
            k = 1.0 / np.sqrt((u1 / ea) ** 2 + (u2 / eb) ** 2)
            target = c + (qv @ n) * n + k * u1 * e1 + k * u2 * e2
            adj = kept[(kept == v).any(axis=1)]
            ref = normals_of(adj, vertices)
            for f in (1.0, 0.5, 0.25):
                trial = vertices.copy()
                trial[v] = vertices[v] + f * (target - vertices[v])
                new = normals_of(adj, trial)
                if (np.einsum("ij,ij->i", ref, new) > 0.25 * np.einsum("ij,ij->i", ref, ref)).all():
                    vertices[v] = trial[v]
                    break
    # wall orientation: the twins of the remaining faces' boundary half-edges
    wall = _zip(top_loop[::-1], bottom_loop[::-1], vertices, e1, e2, c)
    wall_n = np.cross(vertices[wall[:, 1]] - vertices[wall[:, 0]], vertices[wall[:, 2]] - vertices[wall[:, 0]])
    if ((wall_n @ n) <= 0).any():
        raise InputError("drill: the crater wall folds (a wall face looks down); lesion too small for the mesh?")
    out = trimesh.Trimesh(vertices, np.vstack([faces[keep], wall]), process=False)
    out.remove_unreferenced_vertices()
    if not (out.is_watertight and out.is_winding_consistent and out.volume > 0):
        raise InputError("drill: the drilled solid is not closed and consistently wound (lesion too small "
                         "for the mesh?)")
    info = {"thickness_mm": round(t, 3), "faces_removed": int(remove.sum()),
            "semi_axes_mm": [round(a, 3), round(b, 3)], "area_mm2": round(float(np.pi * a * b), 2),
            "opening_area_mm2": round(opening, 2), "margin_mm": round(min(margin, 99.0), 2)}
    return out, info


# ------------------------------------------------------------------------------------------ subjects
def _ray_hit(mesh: trimesh.Trimesh, origin, direction, farthest: bool) -> tuple[np.ndarray, int]:
    loc, _, tri = mesh.ray.intersects_location([origin], [direction])
    if len(loc) == 0:
        raise InputError("lesions: the placement ray missed the cartilage (shape out of range?)")
    s = (loc - origin) @ direction
    k = int(np.argmax(s) if farthest else np.argmin(s))
    return loc[k], int(tri[k])


def _surface_normal(mesh: trimesh.Trimesh, point, face: int, radius: float = 2.5) -> np.ndarray:
    """Area-weighted normal of the faces within ``radius`` of ``point`` that face like ``face``."""
    fn = np.asarray(mesh.face_normals)
    ok = (np.linalg.norm(mesh.triangles_center - point, axis=1) < radius) & (fn @ fn[face] > 0.5)
    v = (fn[ok] * np.asarray(mesh.area_faces)[ok, None]).sum(axis=0)
    return v / np.linalg.norm(v)


def _rotate(e1, e2, deg):
    t = np.radians(deg)
    return np.cos(t) * e1 + np.sin(t) * e2


def _placement(lesion: dict, shape, meshes: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre, outward normal, major-axis direction) of a planned lesion on the subject's meshes."""
    from pfdea.synth.specimens import landmarks

    sgn = 1.0 if shape.side == "R" else -1.0
    if lesion["body"] == "patella":
        cart = meshes["patella_cartilage"]
        lm = landmarks(shape)["patella"]
        x = lm["lateral"] - lm["medial"]
        z = lm["superior"] - lm["inferior"]
        hw, hh = np.linalg.norm(x) / 2, np.linalg.norm(z) / 2
        x, z = x / (2 * hw), z / (2 * hh)
        post = np.asarray(cart.center_mass - meshes["patella_bone"].center_mass)
        post = post - (post @ x) * x - (post @ z) * z
        post /= np.linalg.norm(post)
        target = (lm["medial"] + lm["lateral"] + lm["superior"] + lm["inferior"]) / 4 \
            + lesion["lateral"] * hw * x + lesion["superior"] * hh * z
        point, face = _ray_hit(cart, target + 30.0 * post, -post, farthest=False)
        normal = _surface_normal(cart, point, face)
        major = _rotate(z, x, lesion["angle_deg"])
    else:
        cart = meshes["femur_cartilage"]
        th = np.radians(lesion["theta_deg"])
        origin = np.array([sgn * (shape.groove_x_mm + lesion["lateral_mm"]), 0.0, 0.0])
        point, face = _ray_hit(cart, origin, np.array([0.0, np.cos(th), -np.sin(th)]), farthest=True)
        normal = _surface_normal(cart, point, face)
        major = _rotate(np.array([sgn, 0.0, 0.0]), np.array([0.0, np.sin(th), np.cos(th)]), lesion["angle_deg"])
    return point, normal, major


def drill_subject(subject, seed: int = 0) -> tuple[dict, list[dict]]:
    """MR meshes of a phantom subject with its lesions drilled, and their description.

    Parameters
    ----------
    subject : pfdea.synth.cohort.Subject
        As built by :func:`pfdea.synth.cohort.cohort` (MR meshes in the MR frame, mirrored for
        left knees).
    seed : int
        Cohort seed.

    Returns
    -------
    mr : dict
        ``subject.mr`` with the cartilage meshes replaced where lesions were drilled (the same
        objects otherwise: a control's dict is returned unchanged).
    lesions : list of dict
        Per lesion, for ``phantom.json``: ``name``, ``body``, ``facet``, ``centre_mm``,
        ``normal``, ``major_axis``, ``semi_axes_mm``, ``area_mm2`` (bare bone ellipse),
        ``thickness_mm``, ``faces_removed``, and the drawn ``plan``.
    """
    plan = lesion_plan(subject.id, subject.group, subject.shape, seed)
    mr = dict(subject.mr)
    out = []
    for lesion in plan:
        key = f"{lesion['body']}_cartilage"
        semi = (lesion["radius_mm"], lesion["radius_mm"] * lesion["aspect"])
        offsets = ("lateral", "superior") if lesion["body"] == "patella" else ("theta_deg",)
        for attempt in range(8):
            try:
                centre, normal, major = _placement(lesion, subject.shape, mr)
                mr[key], info = drill(mr[key], centre, normal, major, semi)
                break
            except InputError as err:
                # a lesion too near the margin, or whose crater wall folds in the mesh: moved 10 % toward
                # the facet's centre and drilled again (subjects drilled at the first attempt are unchanged)
                if not any(text in str(err) for text in ("cartilage margin", "crater wall folds")) or attempt == 7:
                    raise
                lesion = {**lesion, **{k: 0.9 * lesion[k] for k in offsets}}
        out.append({"name": lesion["name"], "body": lesion["body"], "facet": lesion["facet"],
                    "centre_mm": [round(float(v), 4) + 0.0 for v in centre],
                    "normal": [round(float(v), 6) + 0.0 for v in normal],
                    "major_axis": [round(float(v), 6) + 0.0 for v in major],
                    **info, "plan": {k: round(v, 6) if isinstance(v, float) else v for k, v in lesion.items()
                                     if k not in ("name", "body", "facet")}})
    return mr, out


def write_lesions(subject, folder, seed: int = 0, write=None) -> dict:
    """Drill an OA subject's lesions into its written MR cartilage files (``<folder>/mr/``).

    Called by :func:`pfdea.synth.cohort.write_cohort` after a subject's files are written, with
    ``write`` its STL writer (``write(path, mesh)``, :func:`pfdea.synth.cohort.write_stl`); a
    control is left untouched (nothing rewritten, empty dict).

    Returns
    -------
    dict
        ``{"lesions": [...]}`` (:func:`drill_subject`) for ``phantom.json``, or ``{}``.
    """
    from pathlib import Path

    mr, lesions = drill_subject(subject, seed)
    if not lesions:
        return {}
    if not callable(write):
        raise InputError("write_lesions: write must be the cohort's STL writer, write(path, mesh)")
    for key in sorted({f"{x['body']}_cartilage" for x in lesions}):
        write(Path(folder) / "mr" / f"{key}.stl", mr[key])
    return {"lesions": lesions}
