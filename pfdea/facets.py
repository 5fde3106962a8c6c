"""Medial / lateral patellar facets and their contact summaries (seed App. B.1.3 and B.1.6).

The seed builds a patellar coordinate system from four points picked on the unloaded articular
surface (superior, inferior, medial, lateral) and splits the faces by the sign of their coordinate
along the medial-lateral axis, i.e. by the plane through the superior-inferior line that is normal
to the medial-lateral axis ("a line through the inferior apex to the superior-most point").

Here :func:`patellar_frame` follows the seed's construction and returns it in the project's
anatomical convention (docs/architecture.md: x to the subject's right, y anterior, z superior, right-handed):
for a right knee x points laterally (exactly the seed's frame); for a left knee x points medially
(the seed's left-knee frame turned 180 degrees about y, so that z stays superior).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from pfdea import _checks
from pfdea.errors import InputError

__all__ = ["patellar_frame", "label_facets", "summarize", "FACETS"]

#: Row order of :func:`summarize`.
FACETS = ("lateral", "medial", "total")
_SIDES = ("R", "L")


def _point(value, name):
    arr = np.asarray(value, dtype=float) if not isinstance(value, str) else None
    if arr is None or arr.shape != (3,):
        raise InputError(f"{name}: expected 3 coordinates (mm), got {value!r}")
    if not np.isfinite(arr).all():
        raise InputError(f"{name}: coordinates must be finite, got {arr.tolist()}")
    return arr


def _side(side):
    if side not in _SIDES:
        raise InputError(f"side={side!r}: use 'R' or 'L'")
    return side


def patellar_frame(sup, inf, med, lat, side: str = "R") -> np.ndarray:
    """Patellar facet frame ``T_world_patella`` from four articular landmarks (seed App. B.1.3).

    Construction (seed): ``m = (med + lat) / 2``, ``c = (sup + inf) / 2``; the medial-lateral axis
    ``x0 = lat - m`` (lateral positive); ``a = c - m``; the origin is ``c`` projected on the
    medial-lateral line, ``m + (a . x0 / x0 . x0) x0``; ``z = a x x``, ``y = z x x``.  For a right
    knee ``x = x0``; for a left knee ``x = -x0`` (toward the subject's right, medially), which keeps
    ``z`` superior.

    Parameters
    ----------
    sup, inf, med, lat : (3,) array_like
        Superior, inferior, medial and lateral points of the articular surface (mm).
    side : {"R", "L"}
        Knee side.

    Returns
    -------
    (4, 4) numpy.ndarray
        Rigid ``T_world_patella``: columns x, y, z and the origin.

    Raises
    ------
    InputError
        Points not 3-vectors or not finite, coincident medial/lateral points, collinear
        landmarks, unknown side, or landmarks whose superior direction disagrees with ``side``
        (the constructed z points inferior: a left knee declared right, or the reverse).

    Examples
    --------
    >>> from pfdea.facets import patellar_frame
    >>> T = patellar_frame(sup=[0, 1, 20], inf=[0, 1, -20], med=[-20, 3, 0], lat=[20, 3, 0], side="R")
    >>> (T.round(6) + 0.0).tolist()
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 3.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    """
    side = _side(side)
    sup, inf, med, lat = (_point(p, n) for p, n in ((sup, "sup"), (inf, "inf"), (med, "med"), (lat, "lat")))
    medlat_mid = 0.5 * (med + lat)
    supinf_mid = 0.5 * (sup + inf)
    x0 = lat - medlat_mid
    if np.linalg.norm(x0) < 1e-9:
        raise InputError("med, lat: the medial and lateral points coincide")
    ap = supinf_mid - medlat_mid
    origin = medlat_mid + (ap @ x0) / (x0 @ x0) * x0
    x = x0 if side == "R" else -x0
    z = np.cross(ap, x)
    if np.linalg.norm(z) < 1e-9 * max(1.0, np.linalg.norm(ap) * np.linalg.norm(x)):
        raise InputError("sup, inf, med, lat: the superior-inferior midpoint lies on the medial-lateral line "
                         "(landmarks are collinear); no anterior direction can be built")
    y = np.cross(z, x)
    x, y, z = (v / np.linalg.norm(v) for v in (x, y, z))
    if z @ (sup - inf) <= 0:
        raise InputError(f"side={side!r}: with these landmarks the frame's superior axis points from sup to inf; "
                         f"the landmarks look like a {'left' if side == 'R' else 'right'} knee (or sup/inf or "
                         f"med/lat are swapped)")
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, origin
    return T


def label_facets(articular, frame, side: str = "R") -> np.ndarray:
    """``"medial"`` or ``"lateral"`` for each articular face (seed App. B.1.3 division plane).

    A face is lateral when its centroid lies on the lateral side of the plane ``x = 0`` of
    ``frame`` (the plane through the superior-inferior line normal to the medial-lateral axis).
    With the convention of :func:`patellar_frame`, lateral is ``x > 0`` for a right knee and
    ``x < 0`` for a left knee.  Centroids exactly on the plane are labelled medial.

    Parameters
    ----------
    articular : trimesh.Trimesh or pfdea.contact.Cartilage
        The patellar articular surface, in the frame the landmarks were picked in.
    frame : (4, 4) array_like
        ``T_world_patella`` from :func:`patellar_frame` (checked to be rigid).
    side : {"R", "L"}
        Knee side (the same as given to :func:`patellar_frame`).

    Returns
    -------
    (n_faces,) numpy.ndarray of str

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.facets import label_facets
    >>> sheet = trimesh.Trimesh([[-2, 0, 0], [0, 0, 1], [0, 0, -1], [2, 0, 0]], [[0, 1, 2], [3, 2, 1]])
    >>> label_facets(sheet, np.eye(4), side="R").tolist()
    ['medial', 'lateral']
    >>> label_facets(sheet, np.eye(4), side="L").tolist()
    ['lateral', 'medial']
    """
    from pfdea.contact import Cartilage
    import trimesh

    side = _side(side)
    T = _checks.rigid(frame, "frame")
    if isinstance(articular, Cartilage):
        centres = articular.centers
    elif isinstance(articular, trimesh.Trimesh):
        if len(articular.faces) == 0:
            raise InputError("articular: surface has no faces")
        centres = np.asarray(articular.triangles_center, dtype=float)
    else:
        raise InputError(f"articular: expected a trimesh.Trimesh or Cartilage, got {type(articular).__name__}")
    x = (centres - T[:3, 3]) @ T[:3, 0]
    lateral = x > 0 if side == "R" else x < 0
    return np.where(lateral, "lateral", "medial")


def summarize(result, labels, frame=None) -> pd.DataFrame:
    """Per-facet contact area, mean / peak stress, force and centre of pressure (seed App. B.1.6).

    Parameters
    ----------
    result : pfdea.contact.ContactResult
    labels : (n_faces,) array_like of {"medial", "lateral"}
        From :func:`label_facets`, aligned with the patellar faces.
    frame : (4, 4) array_like, optional
        Express the centre of pressure in this frame (``T_world_frame``, e.g. the patellar frame);
        default: the frame the result is in.

    Returns
    -------
    pandas.DataFrame
        Rows ``lateral``, ``medial``, ``total``; columns ``facet``, ``area_mm2`` (sum of contacting
        face areas), ``mean_mpa`` (arithmetic mean stress over contacting faces, as the seed's
        ``mean(stress(stress ~= 0))``; 0 without contact), ``peak_mpa`` (0 without contact),
        ``force_n`` (sum of stress x area), ``cop_x``, ``cop_y``, ``cop_z`` (stress x area weighted
        centroid; 0, 0, 0 without load, which ``n_faces == 0`` / ``force_n == 0`` identify),
        ``n_faces`` (contacting faces), ``n_over_thickness`` (of them, springs deeper than the
        total thickness, ``ContactResult.over_thickness``) and ``n_beyond_search`` (faces of the
        facet whose spring lies deeper than the search depth and is missing from the totals,
        ``ContactResult.beyond_search``; anything but 0 means area and force are too low).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.contact import Cartilage, Material, solve
    >>> from pfdea.facets import summarize
    >>> square = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    >>> femur = trimesh.Trimesh(10 * square, [[0, 1, 2], [0, 2, 3]])
    >>> patella = trimesh.Trimesh(5 * square - [0, 0, 0.5], [[0, 2, 1], [0, 3, 2]])
    >>> res = solve(Cartilage(patella, [2.0, 2.0], min_area_mm2=0, min_faces=0), Cartilage(femur, [2.0, 2.0], min_area_mm2=0, min_faces=0), Material())
    >>> summarize(res, ["medial", "lateral"])[["facet", "area_mm2", "force_n", "n_faces"]].round(2)
         facet  area_mm2  force_n  n_faces
    0  lateral      50.0    15.96        1
    1   medial      50.0    15.96        1
    2    total     100.0    31.91        2
    """
    from pfdea.contact import ContactResult

    if not isinstance(result, ContactResult):
        raise InputError(f"result: expected a pfdea.contact.ContactResult, got {type(result).__name__}")
    labels = np.asarray(labels)
    n = len(result.depth)
    if labels.shape != (n,):
        raise InputError(f"labels: shape {labels.shape}, expected ({n},) (one label per patellar face)")
    unknown = set(np.unique(labels).tolist()) - {"medial", "lateral"}
    if unknown:
        raise InputError(f"labels: unknown facet labels {sorted(map(str, unknown))}; use 'medial'/'lateral'")
    centres = result.centers
    if frame is not None:
        T = _checks.rigid(frame, "frame")
        centres = (centres - T[:3, 3]) @ T[:3, :3]
    rows = []
    for facet in FACETS:
        in_facet = (labels == facet) if facet != "total" else np.ones(n, dtype=bool)
        sel = result.in_contact & in_facet
        stress = result.stress[sel]
        load = stress * result.areas[sel]
        force = float(load.sum())
        cop = (load @ centres[sel]) / force if force > 0 else np.zeros(3)
        rows.append({
            "facet": facet,
            "area_mm2": float(result.areas[sel].sum()),
            "mean_mpa": float(stress.mean()) if len(stress) else 0.0,
            "peak_mpa": float(stress.max()) if len(stress) else 0.0,
            "force_n": force,
            "cop_x": float(cop[0]), "cop_y": float(cop[1]), "cop_z": float(cop[2]),
            "n_faces": int(sel.sum()),
            "n_over_thickness": int(np.count_nonzero(result.over_thickness & sel)),
            "n_beyond_search": int(np.count_nonzero(result.beyond_search & in_facet)),
        })
    return pd.DataFrame(rows)
