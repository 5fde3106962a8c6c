"""Rigid shape matching: landmark (Kabsch/Horn) alignment and ICP (Open3D), seed 5.1.2.5 and App. D.

The MR-to-CT use is :func:`match_mr_to_ct`: an initial alignment from paired anatomical landmarks
(App. D.1.1), then iterative closest point on the bone surfaces (App. D.1.2), giving ``T_ct_mr``
with the mean and RMS closest-point distance of the moved MR model to the CT surface, the two
numbers Table D.1 reports.

Open3D is imported only when :func:`icp` runs; it needs the system library ``libusb-1.0-0``
(``make setup`` installs it).
"""
from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import trimesh

from pfdea import _checks
from pfdea.errors import InputError, PfdeaWarning
from pfdea.frames import check_rigid, from_rt, nearest_rotation

__all__ = ["Registration", "RegistrationWarning", "landmark_transform", "icp", "match_mr_to_ct",
           "surface_distances", "MAX_MEAN_ERROR_MM"]

#: Default largest plausible mean surface error (mm) of an MR-to-CT bone registration: the seed's
#: Table D.1 reports 0.45-1.36 mm for 22 bones; an ICP that ends farther off has matched the wrong
#: shape or stopped in a wrong pose, whatever its fitness says.
MAX_MEAN_ERROR_MM = 2.0


class RegistrationWarning(PfdeaWarning):
    """A registration ended with an implausibly large error for the surfaces given."""


@dataclass(frozen=True)
class Registration:
    """Result of a rigid registration of a moving model onto a fixed one.

    Attributes
    ----------
    transform : (4, 4) ndarray
        ``T_fixed_moving``: maps moving-model coordinates onto the fixed model (e.g. ``T_ct_mr``).
    mean_error_mm, rms_error_mm : float
        Mean and root-mean-square closest-point distance from the moved model's sample points to
        the fixed surface (all points, no cut-off), as in seed Table D.1.
    fitness : float
        Fraction of the moving sample points within ``max_dist_mm`` of the fixed model at the end.
    n_points : int
        Number of moving sample points used for the fit and the errors.
    max_mean_error_mm : float
        The plausibility threshold the result was judged by (NaN when not judged).
    plausible : bool
        ``mean_error_mm <= max_mean_error_mm``. An implausible result also warns
        (:class:`RegistrationWarning`); ``fitness`` alone can be 1.00 for unrelated shapes when
        ``max_dist_mm`` is generous.
    warnings : tuple of str
        The warning messages issued for this result.
    """

    transform: np.ndarray
    mean_error_mm: float
    rms_error_mm: float
    fitness: float
    n_points: int
    max_mean_error_mm: float = float("nan")
    plausible: bool = True
    warnings: tuple = ()


def _landmark_array(pts, name: str) -> np.ndarray:
    p = _checks.points(pts, name, min_points=3)
    centred = p - p.mean(axis=0)
    s = np.linalg.svd(centred, compute_uv=False)
    if s[0] < 1e-9 or s[1] / s[0] < 1e-6:
        raise InputError(f"{name}: the {len(p)} landmarks are collinear or coincident; "
                         "a rigid fit needs at least 3 non-collinear landmarks")
    return p


def landmark_transform(src_pts, dst_pts, return_rms: bool = False):
    """Least-squares rigid transform mapping paired landmarks ``src`` onto ``dst``
    (Kabsch/Horn by SVD). Never reflects, never scales: for a mirrored landmark set it returns
    the best *proper* rotation (and a large residual), not the mirror.

    Parameters
    ----------
    src_pts, dst_pts : (N, 3) array_like
        Paired landmarks (row i of one matches row i of the other), N >= 3, not collinear.
    return_rms : bool
        Also return the RMS landmark residual (mm) after the fit.

    Returns
    -------
    T_dst_src : (4, 4) ndarray
    rms : float, only when ``return_rms``

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.frames import apply, rotation
    >>> src = np.array([[0, 0, 0], [10.0, 0, 0], [0, 10, 0], [0, 0, 10]])
    >>> T = rotation("z", 30); T[:3, 3] = [1, 2, 3]
    >>> np.allclose(landmark_transform(src, apply(T, src)), T)
    True
    """
    src = _landmark_array(src_pts, "landmark_transform(src_pts)")
    dst = _landmark_array(dst_pts, "landmark_transform(dst_pts)")
    if src.shape != dst.shape:
        raise InputError(f"landmark_transform: src_pts has shape {src.shape} but dst_pts has "
                         f"{dst.shape}; landmarks must be paired row by row")
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    H = (src - cs).T @ (dst - cd)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, 1.0 if np.linalg.det(Vt.T @ U.T) >= 0 else -1.0])
    R = Vt.T @ D @ U.T
    T = from_rt(R, cd - R @ cs)
    if return_rms:
        res = src @ R.T + T[:3, 3] - dst
        return T, float(np.sqrt(np.mean(np.sum(res**2, axis=1))))
    return T


def _check_model(model, name: str) -> trimesh.Trimesh | np.ndarray:
    if isinstance(model, trimesh.Trimesh):
        if len(model.faces) == 0:
            raise InputError(f"{name}: mesh has no faces")
        if not np.all(np.isfinite(model.vertices)):
            raise InputError(f"{name}: mesh vertices contain NaN or inf")
        if model.area <= 0:
            raise InputError(f"{name}: mesh has zero surface area")
        return model
    if isinstance(model, (trimesh.Scene, trimesh.PointCloud)) or not hasattr(model, "__len__"):
        raise InputError(f"{name}: expected a trimesh.Trimesh or an (N, 3) point array, "
                         f"got {type(model).__name__}")
    return _landmark_array(model, name)


def _sample(model, n_samples: int, seed: int):
    """Points (and normals for a mesh, else None) sampled on a model."""
    if isinstance(model, trimesh.Trimesh):
        pts, face = trimesh.sample.sample_surface(model, n_samples, seed=seed)
        return np.asarray(pts, dtype=float), np.asarray(model.face_normals[face], dtype=float)
    return model, None


def surface_distances(points, fixed) -> np.ndarray:
    """Unsigned distance (mm) from each point to a fixed model: exact point-to-triangle distance
    for a mesh (:func:`pfdea.thickness.closest_point_on_surface`), nearest-point distance for a point array.

    Examples
    --------
    >>> import trimesh
    >>> box = trimesh.creation.box(extents=[10, 10, 10])
    >>> surface_distances([[0, 0, 7.0], [0, 0, 4.0]], box).round(6)
    array([2., 1.])
    """
    p = _checks.points(points, "surface_distances(points)")
    fixed = _check_model(fixed, "surface_distances(fixed)")
    if isinstance(fixed, trimesh.Trimesh):
        from pfdea.raycast import closest_point_on_surface

        return closest_point_on_surface(fixed, p)[1]
    from scipy.spatial import cKDTree

    return cKDTree(fixed).query(p)[0]


def _open3d():
    from pfdea.raycast import import_open3d

    try:
        o3d = import_open3d()
    except ImportError as err:  # pragma: no cover - depends on the system
        raise ImportError(f"pfdea.registration.icp needs open3d, which failed to import ({err}); "
                          "on Debian/Ubuntu run `make setup` or `apt-get install libusb-1.0-0 "
                          "libgl1 libegl1`") from err
    return o3d


def icp(moving, fixed, init=None, max_dist_mm: float = 2.0, method: str = "point_to_plane",
        max_iter: int = 200, n_samples: int = 20000, seed: int = 0,
        tolerance: float = 1e-10, max_mean_error_mm: float = MAX_MEAN_ERROR_MM) -> Registration:
    """Iterative closest point registration of ``moving`` onto ``fixed`` (Open3D).

    Parameters
    ----------
    moving, fixed : trimesh.Trimesh or (N, 3) array_like
        Models in mm. A mesh is sampled with ``n_samples`` area-uniform points (the fixed mesh's
        points carry their face normals); a point array is used as it is, and for
        ``point_to_plane`` a fixed point array gets normals estimated from its 30 nearest points.
    init : (4, 4) array_like, optional
        Initial ``T_fixed_moving`` (e.g. from :func:`landmark_transform`); identity by default.
    max_dist_mm : float
        Correspondences farther apart than this are ignored.
    method : {"point_to_plane", "point_to_point"}
    max_iter : int
        Iteration limit; ICP also stops when fitness and inlier RMSE change by less than
        ``tolerance`` (relative).
    n_samples : int
        Points sampled on each mesh.
    seed : int
        Seed of the surface sampling (same seed, same result).
    tolerance : float
        Relative change of fitness and inlier RMSE below which ICP stops.
    max_mean_error_mm : float
        Plausibility threshold: a final mean surface error above it (default
        :data:`MAX_MEAN_ERROR_MM`, 2 mm, above the worst of the seed's Table D.1) marks the result
        ``plausible=False`` and warns (:class:`RegistrationWarning`); ``inf`` turns the check off.

    Returns
    -------
    Registration
        ``transform`` = ``T_fixed_moving`` (rounded to 1e-9 so that reruns are bit-identical
        despite Open3D's parallel sums); errors = closest-point distances of the moved moving
        points to the fixed *surface* (see :func:`surface_distances`), over all points;
        ``max_mean_error_mm``, ``plausible`` and ``warnings`` state the plausibility check.

    Raises
    ------
    InputError
        Bad models, a non-rigid ``init``, a bad parameter, or no moving point within
        ``max_dist_mm`` of the fixed model (the initial alignment is too poor).

    Warns
    -----
    RegistrationWarning
        The mean error exceeds ``max_mean_error_mm`` (unrelated shapes, a wrong start, wrong units).

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.frames import apply, rotation
    >>> fixed = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    >>> fixed.vertices *= [1.5, 1.0, 0.7]               # a tri-axial ellipsoid: a unique fit
    >>> T_true = rotation("z", 3.0); T_true[:3, 3] = [1.0, 0.5, 0.0]
    >>> moving = fixed.copy().apply_transform(np.linalg.inv(T_true))
    >>> reg = icp(moving, fixed, n_samples=4000)
    >>> bool(np.allclose(reg.transform, T_true, atol=0.02)), reg.mean_error_mm < 0.05
    (True, True)
    """
    o3d = _open3d()
    moving = _check_model(moving, "icp(moving)")
    fixed = _check_model(fixed, "icp(fixed)")
    if method not in ("point_to_plane", "point_to_point"):
        raise InputError(f"icp(method): {method!r} must be 'point_to_plane' or 'point_to_point'")
    if not (np.isfinite(max_dist_mm) and max_dist_mm > 0):
        raise InputError(f"icp(max_dist_mm): {max_dist_mm!r} must be a positive number of mm")
    if not (isinstance(max_mean_error_mm, (int, float, np.integer, np.floating)) and max_mean_error_mm > 0):
        raise InputError(f"icp(max_mean_error_mm): {max_mean_error_mm!r} must be a positive number of mm "
                         f"(inf turns the plausibility check off)")
    for label, value in (("max_iter", max_iter), ("n_samples", n_samples)):
        if int(value) != value or value < 1:
            raise InputError(f"icp({label}): {value!r} must be a positive integer")
    T0 = np.eye(4) if init is None else check_rigid(init, "icp(init)")

    src_pts, _ = _sample(moving, int(n_samples), seed)
    dst_pts, dst_normals = _sample(fixed, int(n_samples), seed + 1)
    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(src_pts))
    dst = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(dst_pts))
    reg = o3d.pipelines.registration
    if method == "point_to_plane":
        if dst_normals is None:
            dst.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=30))
        else:
            dst.normals = o3d.utility.Vector3dVector(dst_normals)
        estimation = reg.TransformationEstimationPointToPlane()
    else:
        estimation = reg.TransformationEstimationPointToPoint(False)  # False: no scaling
    criteria = reg.ICPConvergenceCriteria(relative_fitness=tolerance, relative_rmse=tolerance,
                                          max_iteration=int(max_iter))
    result = reg.registration_icp(src, dst, float(max_dist_mm), T0, estimation, criteria)
    if result.fitness == 0.0:
        raise InputError(f"icp: no moving point lies within max_dist_mm={max_dist_mm} of the fixed "
                         "model from the initial pose; give a better init (landmarks) or a larger "
                         "max_dist_mm")
    T = _stable_transform(np.asarray(result.transformation))
    d = surface_distances(src_pts @ T[:3, :3].T + T[:3, 3], fixed)
    mean = float(d.mean())
    plausible = bool(mean <= max_mean_error_mm)
    messages = ()
    if not plausible:
        within = float(np.mean(d <= max_dist_mm))
        message = (f"icp: implausible registration: mean surface error {mean:.3g} mm exceeds "
                   f"max_mean_error_mm={max_mean_error_mm:g} mm (fitness {result.fitness:.2f} counts "
                   f"points within max_dist_mm={max_dist_mm:g} mm of the fixed sample points; "
                   f"{100 * within:.0f}% of the points lie that close to the fixed surface); are these "
                   f"the same bone, in the same units, from a close enough start (init)?")
        messages = (message,)
        warnings.warn(messages[0], RegistrationWarning, stacklevel=2)
    return Registration(transform=T, mean_error_mm=mean,
                        rms_error_mm=float(np.sqrt(np.mean(d**2))),
                        fitness=float(result.fitness), n_points=int(len(src_pts)),
                        max_mean_error_mm=float(max_mean_error_mm), plausible=plausible,
                        warnings=messages)


def _stable_transform(T: np.ndarray) -> np.ndarray:
    """Round a transform to 1e-9 (mm, and ~1e-9 rad) and re-project the rotation (SVD).

    Open3D's parallel reductions change the last bits of its result from run to run; rounding
    makes repeated runs bit-identical (except, with probability ~1e-5, when a value straddles a
    rounding boundary) at an accuracy far below any that matters.
    """
    T = check_rigid(T, "icp result")
    return from_rt(nearest_rotation(np.round(T[:3, :3], 9)), np.round(T[:3, 3], 9))


def _paired_landmarks(mr_landmarks, ct_landmarks):
    """Two (N, 3) arrays from paired arrays or from dicts (their shared keys, sorted)."""
    if isinstance(mr_landmarks, Mapping) != isinstance(ct_landmarks, Mapping):
        raise InputError("match_mr_to_ct: give both landmark sets as dicts or both as (N, 3) arrays")
    if isinstance(mr_landmarks, Mapping):
        shared = sorted(set(mr_landmarks) & set(ct_landmarks))
        if len(shared) < 3:
            raise InputError(f"match_mr_to_ct: MR and CT landmarks share {len(shared)} names "
                             f"({shared}); at least 3 are needed. MR has {sorted(mr_landmarks)}, "
                             f"CT has {sorted(ct_landmarks)}")
        return (np.array([mr_landmarks[k] for k in shared], dtype=float),
                np.array([ct_landmarks[k] for k in shared], dtype=float))
    return mr_landmarks, ct_landmarks


def match_mr_to_ct(mr_mesh, ct_mesh, mr_landmarks, ct_landmarks, max_dist_mm: float = 2.0,
                   method: str = "point_to_plane", **icp_options) -> Registration:
    """MR-to-CT shape matching of one bone, as seed App. D: paired-landmark initial alignment
    (D.1.1), then ICP of the MR model onto the CT reference (D.1.2).

    Parameters
    ----------
    mr_mesh, ct_mesh : trimesh.Trimesh
        The same bone from MR (moving) and from CT (fixed, the reference), mm.
    mr_landmarks, ct_landmarks : dict or (N, 3) array_like
        Paired landmarks: dicts name -> [x, y, z] (the shared names are used) or arrays row by row.
    max_dist_mm, method, **icp_options
        Passed to :func:`icp` (``max_mean_error_mm`` among them: the plausibility threshold).

    Returns
    -------
    Registration
        ``transform`` is ``T_ct_mr``; compose with DSX tracking as
        ``pfdea.frames.chain(T_lab_ct, T_ct_mr)``.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.frames import apply, rotation
    >>> ct = trimesh.creation.icosphere(subdivisions=3, radius=20.0); ct.vertices *= [1.5, 1.0, 0.7]
    >>> T_ct_mr = rotation("x", 20.0); T_ct_mr[:3, 3] = [5.0, -3.0, 2.0]
    >>> mr = ct.copy().apply_transform(np.linalg.inv(T_ct_mr))
    >>> lm_mr = mr.vertices[[0, 5, 10, 20]]
    >>> reg = match_mr_to_ct(mr, ct, lm_mr, apply(T_ct_mr, lm_mr), n_samples=4000)
    >>> bool(np.allclose(reg.transform, T_ct_mr, atol=1e-2))
    True
    """
    for label, mesh in (("mr_mesh", mr_mesh), ("ct_mesh", ct_mesh)):
        if not isinstance(mesh, trimesh.Trimesh):
            raise InputError(f"match_mr_to_ct({label}): expected a trimesh.Trimesh, got "
                             f"{type(mesh).__name__}")
    src, dst = _paired_landmarks(mr_landmarks, ct_landmarks)
    init = landmark_transform(src, dst)
    return icp(mr_mesh, ct_mesh, init=init, max_dist_mm=max_dist_mm, method=method, **icp_options)
