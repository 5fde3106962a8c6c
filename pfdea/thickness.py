"""Per-face cartilage thickness (seed section 4.1.1.2 "Cartilage thickness computation", App. B.1.2).

The dissertation gives every articular face a thickness: the Euclidean distance from the face
centre to the underlying bone (MATLAB ``nearestNeighbor``, which returns the nearest bone *vertex*).
Here the distance is measured to the exact closest point on the bone *surface* (``method="nearest"``),
or along the inward normal of the face to the first bone triangle it meets (``method="ray"``, as the
notes of the shipped Lenhart 2015 knee do), or by OpenSim JAM's own rule (``method="jam"``: the same
ray, with JAM's clamping: too short, too long and no hit all give the minimum).  The nearest distance runs on a KD-tree of triangle
centres followed by exact, vectorised point-triangle tests, with a bound that makes the candidate
search provably complete (no approximation beyond floating point); the ray distance goes through
pfdea's ray engine (:mod:`pfdea.raycast`: Embree refined in double precision, or the exact marcher).

Thickness is clamped to ``[min_mm, max_mm]`` (defaults 0.5 and 10.0 mm; the Lenhart notes use 1-10)
and the clamped faces are reported by :class:`ThicknessReport`.

Plausibility
------------
A bone that is not registered to its cartilage (moved a few millimetres, another specimen's bone,
a bone in other units or scaled) still gives a number for every face, mostly the clamp. So
:func:`cartilage_thickness` judges its own result and issues a :class:`ThicknessWarning` (kept in
:attr:`ThicknessReport.warnings`) when more than :data:`MAX_CLAMPED_HIGH_FRACTION` of the faces clamp
at ``max_mm``, more than :data:`MAX_CLAMPED_LOW_FRACTION` at ``min_mm``, the median raw thickness
exceeds :data:`PLAUSIBLE_MEDIAN_MM`, more than :data:`MAX_NORMALS_TOWARD_BONE_FRACTION` of the face
normals point toward the bone (the bone pierces the cartilage; above one half it is an error; with
``check_normals=False`` neither is judged) or, for ``method="ray"``, more than
:data:`MAX_RAY_FALLBACK_FRACTION` of the rays miss the bone. The real Lenhart 2015 knee and the
phantom specimens stay inside every limit (tests). A bone of about the right size that is off by
a millimetre or two still gives a plausible map: thickness alone cannot tell.

The two geometric engines are public because the contact code needs the same queries:
:func:`closest_point_on_surface` and :func:`first_ray_hit`.
"""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import trimesh

from pfdea.errors import InputError, PfdeaWarning
from pfdea import _checks
from pfdea.raycast import check_engine, closest_point_on_surface, first_ray_hit

__all__ = [
    "ThicknessReport",
    "ThicknessWarning",
    "cartilage_thickness",
    "closest_point_on_surface",
    "first_ray_hit",
    "DEFAULT_MIN_MM",
    "DEFAULT_MAX_MM",
    "MAX_CLAMPED_HIGH_FRACTION",
    "MAX_CLAMPED_LOW_FRACTION",
    "PLAUSIBLE_MEDIAN_MM",
    "MAX_NORMALS_TOWARD_BONE_FRACTION",
    "MAX_RAY_FALLBACK_FRACTION",
]

_METHODS = ("nearest", "ray", "jam")

#: Default lower clamp (mm): thinner values are segmentation slivers that would blow up p = K d / h.
DEFAULT_MIN_MM = 0.5
#: Default upper clamp (mm): no patellofemoral cartilage is thicker; equals contact's max_depth_mm.
DEFAULT_MAX_MM = 10.0
#: Largest plausible share of faces clamped at ``max_mm``: more means the bone lies far from the
#: cartilage (not registered to it). The Lenhart femur has 2.3 %, the phantom 0 %; a bone moved 5 mm
#: off its cartilage clamps 25-50 % of the patellar faces, 10 mm 95 %.
MAX_CLAMPED_HIGH_FRACTION = 0.20
#: Largest plausible share of faces clamped at ``min_mm``: more means the bone lies on or in the
#: cartilage. The Lenhart patella has 20 % at a 1 mm clamp (a thin rim), the phantom under 9 %.
MAX_CLAMPED_LOW_FRACTION = 0.50
#: Largest plausible median raw thickness (mm) of patellofemoral cartilage (human patellar cartilage
#: averages 2-4 mm, thickest at the ridge at about 6-7 mm; the phantom's median is 4.0-4.8 mm).
PLAUSIBLE_MEDIAN_MM = 6.0
#: Largest plausible share of articular normals pointing clearly toward the bone (more than 60 deg
#: past sideways: the bone pierces the cartilage there); above 0.5 of all normals pointing toward
#: it at all, the surface is taken as inside out and refused.
MAX_NORMALS_TOWARD_BONE_FRACTION = 0.15
#: Largest plausible share of ``method="ray"`` faces whose ray misses the bone (Lenhart femur: 15 %,
#: its subchondral patch is smaller than the cartilage).
MAX_RAY_FALLBACK_FRACTION = 0.50


class ThicknessWarning(PfdeaWarning):
    """A thickness map that is implausible for cartilage on its bone (most likely the bone and the
    cartilage are not registered: moved, another specimen's bone, other units or scaled)."""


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
        ``"nearest"``, ``"ray"`` or ``"jam"``.
    min_mm, max_mm : float
        The clamp.
    clamped_low, clamped_high : numpy.ndarray
        Indices of faces raised to ``min_mm`` / lowered to ``max_mm`` (``method="jam"``: set to
        ``min_mm``, JAM's rule).
    ray_fallback : numpy.ndarray
        ``method="ray"``: faces whose inward ray met no bone within ``ray_max_mm``; they got the
        ``ray_miss`` fallback (nearest distance, or ``min_mm``).  Empty for ``"nearest"``.
    ray_max_mm : float
        How far the rays were traced (``nan`` for ``"nearest"``).
    fraction_normals_toward_bone : float
        Share of faces whose normal points toward the bone (should be about 0).
    seconds : float
        Wall time of the computation.
    warnings : tuple of str
        The :class:`ThicknessWarning` messages issued for this result (empty when plausible).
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
    warnings: tuple = ()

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
            "warnings": list(self.warnings),
        }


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
    engine: str | None = None,
    *,
    check_plausible: bool = True,
    name: str = "",
):
    """Per-face cartilage thickness (mm) from each articular face centre to the bone surface.

    Parameters
    ----------
    articular : trimesh.Trimesh
        Articular cartilage surface, normals pointing out of the cartilage (away from the bone).
    bone : trimesh.Trimesh
        The surface the cartilage sits on: a bone mesh, a subchondral bone patch, or the
        subchondral side of a split cartilage solid.
    method : {"nearest", "ray", "jam"}
        ``"nearest"``: exact Euclidean distance from the face centre to the closest point of the
        bone surface (the seed's nearest-neighbour thickness, made exact).  ``"ray"``: distance along
        the inward normal (``-normal``) from the face centre to the first bone triangle; faces whose
        ray meets nothing within ``ray_max_mm`` get the ``ray_miss`` fallback (reported).
        ``"jam"``: OpenSim JAM's variable-thickness rule (``Smith2018ContactMesh``
        ``computeVariableThickness``): the same inward ray, unbounded (``ray_max_mm`` defaults to
        the two surfaces' joint bounding-box diagonal, beyond which no hit lies), and every face
        whose distance is below ``min_mm``, *above* ``max_mm``, or whose ray misses the bone gets
        ``min_mm`` (JAM's code does not lower a long ray to the maximum; ``ray_miss`` is ignored).
        This differs from pfdea's own rules in those three places; on the shipped Lenhart 2015 knee
        (clamp 1-10 mm for both rules, femur on its subchondral bone patch) JAM's map is 0.09 mm
        thicker than ``"nearest"`` on the patella (mean 2.14 vs 2.06 mm: a ray is never shorter than
        the nearest distance) and 0.62 mm thinner on the femur (1.96 vs 2.58 mm): -0.65 mm of that
        mean comes from the femoral rim (2782 faces whose ray leaves the bone patch, JAM 1 mm) and
        the 1720 faces whose ray runs past 10 mm (JAM 1 mm), +0.03 mm from the longer rays
        elsewhere; against ``"ray"`` with ``ray_miss="min"`` the two maps differ by 0.003 mm
        (patella) and 0.001 mm (femur) on average, at the few faces whose ray hits
        between ``max_mm`` and ``2 max_mm`` (tests/test_jam.py).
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
    engine : {"embree", "exact"}, optional
        Ray engine of ``method="ray"`` (:func:`first_ray_hit`; default Embree when Open3D's
        raycasting imports, else the exact float64 marcher).
    check_plausible : bool
        Judge the result (module docstring, "Plausibility") and issue a :class:`ThicknessWarning`,
        kept in the report's ``warnings``, when it is implausible for cartilage on its bone. Turn it
        off only for layers that are not cartilage (the result is the same either way).
    name : str
        What the surfaces are (e.g. ``"specimen_1 patella"``), used in the warning text.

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

    Warns
    -----
    ThicknessWarning
        ``check_plausible`` and the result is implausible: many faces clamped, a median thickness
        beyond :data:`PLAUSIBLE_MEDIAN_MM`, normals toward the bone, rays missing the bone.

    Examples
    --------
    >>> import trimesh
    >>> from pfdea.thickness import cartilage_thickness
    >>> bone = trimesh.creation.icosphere(subdivisions=4, radius=20.0)
    >>> cartilage = trimesh.creation.icosphere(subdivisions=4, radius=22.5)
    >>> h = cartilage_thickness(cartilage, bone, method="ray")
    >>> bool(abs(h.mean() - 2.5) < 0.05)
    True

    A bone that is not registered to its cartilage (here 10 mm too small in radius) is flagged:

    >>> import warnings
    >>> small = trimesh.creation.icosphere(subdivisions=4, radius=10.0)
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")
    ...     h, report = cartilage_thickness(cartilage, small, return_report=True)
    >>> print(report.warnings[0][:98])
    cartilage_thickness: implausible thickness: 100% of the faces (5120 of 5120) clamp at max_mm=10 mm
    """
    t0 = time.perf_counter()
    articular = _checks.mesh(articular, "articular")
    bone = _checks.mesh(bone, "bone")
    if method not in _METHODS:
        raise InputError(f"method={method!r}: use one of {_METHODS}")
    engine = check_engine(engine)
    if ray_miss not in ("nearest", "min"):
        raise InputError(f"ray_miss={ray_miss!r}: use 'nearest' or 'min'")
    for label, value in (("min_mm", min_mm), ("max_mm", max_mm)):
        if not isinstance(value, (int, float, np.integer, np.floating)) or isinstance(value, bool) \
                or not np.isfinite(value) or value < 0:
            raise InputError(f"{label}={value!r}: must be a finite number >= 0")
    if not max_mm > min_mm:
        raise InputError(f"max_mm={max_mm!r} must be greater than min_mm={min_mm!r}")
    if ray_max_mm is not None:
        ray_max = float(ray_max_mm)
    elif method == "jam":  # JAM's ray is unbounded: no hit can lie beyond the two surfaces' joint bounding box
        both = np.vstack([articular.bounds, bone.bounds])
        ray_max = float(np.linalg.norm(both.max(axis=0) - both.min(axis=0))) + 1.0
    else:
        ray_max = 2.0 * float(max_mm)
    if not np.isfinite(ray_max) or ray_max <= 0:
        raise InputError(f"ray_max_mm={ray_max_mm!r}: must be a positive finite number")

    centres = np.asarray(articular.triangles_center, dtype=np.float64)
    normals = np.asarray(articular.face_normals, dtype=np.float64)
    closest, d_near, _ = closest_point_on_surface(bone, centres)

    away = np.einsum("ij,ij->i", normals, centres - closest)
    measurable = d_near > 1e-9 * max(1.0, float(bone.scale))
    fraction_toward = float((away[measurable] < 0).mean()) if measurable.any() else 0.0
    # for plausibility, only normals clearly toward the bone (more than 60 deg past sideways): the rim
    # faces of a thin sheet (a segmentation's cartilage edge) point sideways, either way by a little
    cos_toward = away[measurable] / d_near[measurable]
    fraction_clearly_toward = float((cos_toward < -0.5).mean()) if measurable.any() else 0.0
    if check_normals and fraction_toward > 0.5:
        from pfdea.mesh import orientation_advice

        median = float(np.median(d_near))
        far = ""
        if median > max_mm:  # the bone is not where cartilage could sit on it: orientation is the lesser suspect
            far = (f" -- but first check the registration: the bone lies {median:.3g} mm (median) from the articular "
                   f"surface, beyond max_mm={max_mm:g} mm, so it is probably not registered to this cartilage (moved, "
                   f"another specimen's bone, or other units)")
        raise InputError(
            f"articular: {100 * fraction_toward:.0f}% of the articular face normals point toward the bone "
            f"(into the cartilage); {orientation_advice(articular, 'articular', 'bone')}{far}"
        )

    fallback = np.zeros(0, dtype=np.int64)
    if method == "nearest":
        raw = d_near
    else:
        t_hit, _ = first_ray_hit(bone, centres, -normals, max_distance=ray_max, t_start=d_near * (1 - 1e-9),
                                 engine=engine)
        miss = ~np.isfinite(t_hit)
        fallback = np.flatnonzero(miss)
        if method == "jam":
            raw = np.where(miss, float(min_mm), t_hit)
        else:
            raw = np.where(miss, d_near if ray_miss == "nearest" else float(min_mm), t_hit)

    if method == "jam":  # JAM's clamping: below the minimum, above the maximum and no hit all give the minimum
        thickness = np.where((raw < min_mm) | (raw > max_mm), float(min_mm), raw)
    else:
        thickness = np.clip(raw, min_mm, max_mm)
    clamped_low, clamped_high = np.flatnonzero(raw < min_mm), np.flatnonzero(raw > max_mm)
    messages = ()
    if check_plausible:
        messages = _plausibility(name, method, raw, min_mm, max_mm, len(clamped_low), len(clamped_high),
                                 len(fallback), fraction_clearly_toward if check_normals else 0.0)
        for message in messages:
            warnings.warn(message, ThicknessWarning, stacklevel=2)
    if not return_report:
        return thickness
    report = ThicknessReport(
        thickness=thickness,
        raw_mm=raw,
        method=method,
        min_mm=float(min_mm),
        max_mm=float(max_mm),
        clamped_low=clamped_low,
        clamped_high=clamped_high,
        ray_fallback=fallback,
        ray_max_mm=ray_max if method in ("ray", "jam") else float("nan"),
        fraction_normals_toward_bone=fraction_toward,
        seconds=time.perf_counter() - t0,
        warnings=messages,
    )
    return thickness, report


def _plausibility(name, method, raw, min_mm, max_mm, n_low, n_high, n_fallback, fraction_toward) -> tuple:
    """The one warning message (or none) on an implausible thickness map, all its reasons together."""
    n = len(raw)
    reasons = []
    if n_high > MAX_CLAMPED_HIGH_FRACTION * n:
        reasons.append(f"{100 * n_high / n:.0f}% of the faces ({n_high} of {n}) clamp at max_mm={max_mm:g} mm "
                       f"(more than {100 * MAX_CLAMPED_HIGH_FRACTION:.0f}% is implausible)")
    if n_low > MAX_CLAMPED_LOW_FRACTION * n:
        reasons.append(f"{100 * n_low / n:.0f}% of the faces ({n_low} of {n}) clamp at min_mm={min_mm:g} mm "
                       f"(more than {100 * MAX_CLAMPED_LOW_FRACTION:.0f}% is implausible)")
    median = float(np.median(raw))
    if median > PLAUSIBLE_MEDIAN_MM:
        reasons.append(f"the median thickness before clamping is {median:.1f} mm (patellofemoral cartilage "
                       f"is rarely over {PLAUSIBLE_MEDIAN_MM:g} mm thick)")
    if fraction_toward > MAX_NORMALS_TOWARD_BONE_FRACTION:
        reasons.append(f"{100 * fraction_toward:.0f}% of the articular normals point toward the bone (more than "
                       f"60 deg past sideways; the bone pierces the cartilage there)")
    if method in ("ray", "jam") and n_fallback > MAX_RAY_FALLBACK_FRACTION * n:
        reasons.append(f"{100 * n_fallback / n:.0f}% of the rays ({n_fallback} of {n}) miss the bone")
    if not reasons:
        return ()
    where = f"cartilage_thickness({name})" if name else "cartilage_thickness"
    return (f"{where}: implausible thickness: {'; '.join(reasons)}. The bone and the cartilage look "
            f"unregistered (moved apart, another specimen's bone, other units or a scaled bone): check that "
            f"they come from the same segmentation, in the same frame and units; contact forces computed "
            f"with this thickness are wrong",)
