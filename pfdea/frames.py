"""Rigid transforms, plane fits, registration-block frames, anatomical frames and joint angles.

Conventions (see docs/architecture.md): 4x4 homogeneous transforms, column vectors, ``p_to = T @ p_from``,
named ``T_<to>_<from>``; millimetres and degrees in the public API.

Anatomical frames ``T_world_body`` have, for right and left knees alike,

* x = medial-lateral, pointing to the subject's **right**,
* y = anterior,
* z = superior,

so ``x, y, z`` is right-handed (``x cross y = z``). Joint angles follow Grood & Suntay (1983) on
these axes (see :func:`joint_angles`).
"""
from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pfdea import _checks
from pfdea.errors import InputError, PfdeaWarning

__all__ = [
    "is_rigid", "check_rigid", "invert", "compose", "apply", "rotation", "from_rt",
    "read_tfm", "from_row_major", "fit_plane", "block_frame", "block_fit", "BlockFit", "FrameWarning",
    "REGISTRATION_CUBE_MM", "MAX_FACE_RMS_MM", "ABSURD_FACE_RMS_MM", "OUTLIER_MIN_MM", "OUTLIER_SIGMAS",
    "MAX_FACE_COS", "digitized_cube_faces",
    "experimental_pose", "relative_experimental_pose", "chain", "anatomical_frame", "joint_angles",
    "pose_from_joint_angles", "rotation_angle_deg", "nearest_rotation", "LANDMARK_KEYS",
]


# --------------------------------------------------------------------------------------------
# transforms
# --------------------------------------------------------------------------------------------
def is_rigid(T, tol: float = 1e-6) -> bool:
    """True when ``T`` is a 4x4 rigid transform: finite, orthonormal rotation, det +1, last row 0 0 0 1.

    Examples
    --------
    >>> import numpy as np
    >>> is_rigid(np.eye(4)), is_rigid(np.diag([-1.0, 1, 1, 1])), is_rigid(np.eye(3))
    (True, False, False)
    """
    return _checks.is_rigid(T, tol)


def check_rigid(T, name: str = "T", tol: float = 1e-6) -> np.ndarray:
    """Return ``T`` as a float (4, 4) array, or raise :class:`InputError` saying what is wrong
    (wrong shape, NaN/inf, non-orthonormal rotation, reflection, last row other than 0 0 0 1).

    Examples
    --------
    >>> import numpy as np
    >>> try:
    ...     check_rigid(np.diag([1.0, 1, -1, 1]), name="T_lab_ct")
    ... except ValueError as err:
    ...     print(err)
    T_lab_ct: rotation part has det -1.000000 < 0: a reflection, not a rotation
    """
    return _checks.rigid(T, name, tol)


def invert(T) -> np.ndarray:
    """Inverse of a rigid transform (exact: ``[R^T, -R^T t]``).

    Examples
    --------
    >>> import numpy as np
    >>> T = from_rt(rotation("z", 30)[:3, :3], [1.0, 2.0, 3.0])
    >>> np.allclose(invert(T) @ T, np.eye(4))
    True
    """
    T = check_rigid(T, "invert(T)")
    R, t = T[:3, :3], T[:3, 3]
    return from_rt(R.T, -R.T @ t)


def compose(*Ts) -> np.ndarray:
    """Product ``Ts[0] @ Ts[1] @ ...`` of rigid transforms (each checked), e.g.
    ``compose(T_lab_ct, T_ct_mr) = T_lab_mr``.

    Examples
    --------
    >>> import numpy as np
    >>> T = compose(from_rt(np.eye(3), [1, 0, 0]), rotation("z", 90))
    >>> np.round(apply(T, [[1.0, 0, 0]]), 6)
    array([[1., 1., 0.]])
    """
    if not Ts:
        raise InputError("compose(): needs at least one transform")
    out = np.eye(4)
    for i, T in enumerate(Ts):
        out = out @ check_rigid(T, f"compose() argument {i}")
    return out


def apply(T, points) -> np.ndarray:
    """Apply a rigid transform to points: ``(T @ [p, 1])[:3]`` for each row of an (N, 3) array.

    A single point of shape (3,) gives a (3,) result.

    Examples
    --------
    >>> import numpy as np
    >>> apply(from_rt(np.eye(3), [0, 0, 5.0]), [1.0, 2.0, 3.0])
    array([1., 2., 8.])
    """
    T = check_rigid(T, "apply(T)")
    p = _checks.points(points, "apply(points)", min_points=0, allow_single=True)
    out = p @ T[:3, :3].T + T[:3, 3]
    return out[0] if np.ndim(points) == 1 else out


def rotation(axis, angle_deg: float) -> np.ndarray:
    """4x4 rotation by ``angle_deg`` (right-hand rule) about ``axis`` ("x", "y", "z" or a 3-vector).

    Examples
    --------
    >>> import numpy as np
    >>> np.round(apply(rotation("z", 90), [1.0, 0, 0]), 6)
    array([0., 1., 0.])
    """
    if isinstance(axis, str):
        key = axis.lower()
        if key not in ("x", "y", "z"):
            raise InputError(f"rotation(axis): {axis!r} is not 'x', 'y', 'z' or a 3-vector")
        axis = np.eye(3)["xyz".index(key)]
    a = np.asarray(axis, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-12:
        raise InputError(f"rotation(axis): {axis!r} must be a finite non-zero 3-vector")
    if not np.isfinite(angle_deg):
        raise InputError(f"rotation(angle_deg): {angle_deg!r} is not finite")
    return from_rt(_axis_angle_matrix(a / np.linalg.norm(a), np.radians(angle_deg)), np.zeros(3))


def _axis_angle_matrix(unit_axes, angles_rad) -> np.ndarray:
    """Rodrigues rotation matrices; broadcasts (3,)/(N, 3) unit axes with scalar/(N,) angles."""
    k = np.asarray(unit_axes, dtype=float)
    th = np.asarray(angles_rad, dtype=float)
    K = np.zeros(np.broadcast_shapes(k.shape[:-1], th.shape) + (3, 3))
    k = np.broadcast_to(k, K.shape[:-1])
    K[..., 0, 1], K[..., 0, 2] = -k[..., 2], k[..., 1]
    K[..., 1, 0], K[..., 1, 2] = k[..., 2], -k[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -k[..., 1], k[..., 0]
    s, c = np.sin(th)[..., None, None], np.cos(th)[..., None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def from_rt(R, t) -> np.ndarray:
    """4x4 transform from a 3x3 rotation ``R`` and a translation ``t`` (mm); ``R`` is checked.

    Examples
    --------
    >>> from_rt([[1, 0, 0], [0, 1, 0], [0, 0, 1]], [1, 2, 3])[:3, 3]
    array([1., 2., 3.])
    """
    try:
        R = np.asarray(R, dtype=float)
        t = np.asarray(t, dtype=float)
    except (TypeError, ValueError) as err:
        raise InputError(f"from_rt(): R and t must be numeric ({err})") from None
    if R.shape != (3, 3):
        raise InputError(f"from_rt(R): has shape {R.shape}, expected (3, 3)")
    if t.shape != (3,):
        raise InputError(f"from_rt(t): has shape {t.shape}, expected (3,)")
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return check_rigid(T, "from_rt(R, t)")


def read_tfm(path) -> np.ndarray:
    """Read a 4x4 transform text file as exported by Geomagic (``.tfm``: four numbers per row).

    Blank lines and lines starting with ``#`` are ignored; commas are accepted as separators.

    Examples
    --------
    >>> import tempfile, os
    >>> with tempfile.NamedTemporaryFile("w", suffix=".tfm", delete=False) as f:
    ...     _ = f.write("1 0 0 5\\n0 1 0 0\\n0 0 1 0\\n0 0 0 1\\n")
    >>> float(read_tfm(f.name)[0, 3])
    5.0
    >>> os.remove(f.name)
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: transform file not found")
    rows = []
    for k, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.replace(",", " ").split()
        try:
            values = [float(v) for v in parts]
        except ValueError:
            raise InputError(f"{path}, line {k}: {line!r} is not four numbers") from None
        if len(values) != 4:
            raise InputError(f"{path}, line {k}: has {len(values)} numbers, expected 4")
        rows.append(values)
    if len(rows) != 4:
        raise InputError(f"{path}: has {len(rows)} rows of numbers, expected 4")
    return check_rigid(np.array(rows), str(path))


def from_row_major(values16, name: str = "values16") -> np.ndarray:
    """4x4 transform(s) from row-major values ``t00, t01, ..., t33``: shape (16,) -> (4, 4),
    (N, 16) -> (N, 4, 4) (e.g. the ``t00..t33`` columns of a DSX trial CSV). Each is checked.

    Examples
    --------
    >>> import numpy as np
    >>> from_row_major(np.eye(4).ravel()).shape, from_row_major(np.tile(np.eye(4).ravel(), (5, 1))).shape
    ((4, 4), (5, 4, 4))
    """
    try:
        v = np.asarray(values16, dtype=float)
    except (TypeError, ValueError) as err:
        raise InputError(f"{name}: not numeric ({err})") from None
    if v.shape[-1:] != (16,) or v.ndim not in (1, 2):
        raise InputError(f"{name}: has shape {v.shape}, expected (16,) or (N, 16)")
    Ts = _checks.rigid_stack(v.reshape(-1, 4, 4), name)
    return Ts[0] if v.ndim == 1 else Ts


def rotation_angle_deg(T) -> float:
    """Angle (degrees) of the rotation part of a rigid transform (0 for a pure translation).

    Examples
    --------
    >>> round(rotation_angle_deg(rotation([1, 1, 0], 7.5)), 9)
    7.5
    """
    R = check_rigid(T, "rotation_angle_deg(T)")[:3, :3]
    # atan2(|skew part| = 2 sin(angle), trace - 1 = 2 cos(angle)): accurate at small and large angles
    skew = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return float(np.degrees(np.arctan2(np.linalg.norm(skew), np.trace(R) - 1.0)))


# --------------------------------------------------------------------------------------------
# points, planes, registration blocks
# --------------------------------------------------------------------------------------------
def fit_plane(points, return_rms: bool = False, name: str = "points"):
    """Least-squares plane through 3-D points (total least squares by SVD; seed Eq. 4.3-4.4).

    Parameters
    ----------
    points : (N, 3) array_like
        At least 3 non-collinear points (mm).
    return_rms : bool
        Also return the RMS of the point-to-plane distances (mm).
    name : str
        Name used in error messages.

    Returns
    -------
    normal : (3,) ndarray
        Unit normal. Its sign is arbitrary but deterministic (largest-magnitude component
        positive); callers that need an orientation (e.g. :func:`block_frame`) set it.
    centroid : (3,) ndarray
        A point on the plane (the centroid of the points).
    rms : float, only when ``return_rms``
        RMS residual distance.

    Raises
    ------
    InputError
        Fewer than 3 points, NaN/inf, or collinear (or coincident) points.

    Examples
    --------
    >>> import numpy as np
    >>> n, c, rms = fit_plane([[0, 0, 1.0], [1, 0, 1], [0, 1, 1], [1, 1, 1]], return_rms=True)
    >>> np.round(n, 6), np.round(c, 6), round(rms, 9)
    (array([0., 0., 1.]), array([0.5, 0.5, 1. ]), 0.0)
    """
    p = _checks.points(points, name, min_points=3)
    centroid = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - centroid, full_matrices=False)
    scale = max(s[0], 1e-300)
    if s[0] < 1e-12 or s[1] / scale < 1e-9:
        raise InputError(f"{name}: the {len(p)} points are collinear or coincident; "
                         "a plane needs points spread in two directions")
    normal = vt[2]
    normal = normal * np.sign(normal[np.argmax(np.abs(normal))])
    if return_rms:
        return normal, centroid, float(s[2] / np.sqrt(len(p)))
    return normal, centroid


def nearest_rotation(M) -> np.ndarray:
    """Nearest rotation (Frobenius norm, det +1) to a 3x3 matrix, by SVD.

    Examples
    --------
    >>> import numpy as np
    >>> np.allclose(nearest_rotation(2 * np.eye(3)), np.eye(3))
    True
    """
    U, _, Vt = np.linalg.svd(np.asarray(M, dtype=float))
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt)) or 1.0])
    return U @ D @ Vt


#: Edge (mm) of the rig's registration cubes (seed 3.1.2.3; the phantom's
#: ``pfdea.synth.specimens.BLOCK_SIZE_MM``). :func:`block_fit` checks the spread of the digitised
#: points on each face against it: a 20 mm face digitised in metres spans about 0.02, in inches 0.7.
REGISTRATION_CUBE_MM = 20.0
#: Plane-fit RMS (mm) of a cube face above which :func:`block_fit` warns: a digitiser arm reaches
#: about 0.05 mm on a machined face, an MR segmentation of the cube about 0.15-0.3 mm.
MAX_FACE_RMS_MM = 0.5
#: RMS (mm) of a face's points, outliers left out, above which :func:`block_fit` refuses them: the
#: points do not lie on one flat face.
ABSURD_FACE_RMS_MM = 2.0
#: A point is an outlier when it lies farther from its face's plane (fitted without the outliers)
#: than the larger of OUTLIER_MIN_MM and OUTLIER_SIGMAS robust standard deviations of the face.
OUTLIER_MIN_MM = 1.0
OUTLIER_SIGMAS = 6.0
#: Largest absolute cosine of the angle between two face normals before :func:`block_fit` warns (a cube's
#: faces meet at 90 degrees; this is 3 degrees off).
MAX_FACE_COS = float(np.sin(np.radians(3.0)))


class FrameWarning(PfdeaWarning):
    """A registration-cube frame that may be wrong (noisy or outlying points, faces not square)."""


@dataclass(frozen=True)
class BlockFit:
    """A registration-cube frame with the diagnostics of its three plane fits (:func:`block_fit`).

    Attributes
    ----------
    transform : (4, 4) ndarray
        ``T_world_block``, as :func:`block_frame` returns it.
    rms_mm : (3,) ndarray
        Plane-fit RMS residual of faces x, y, z (mm), over the points the frame was fitted to.
    max_distance_mm : (3,) ndarray
        Largest distance of a point from its face's fitted plane (mm), same points.
    spread_mm : (3,) ndarray
        Extent of each face's points in their plane (mm): ``sqrt(12 x in-plane variance)``, the
        diagonal of a rectangle that the points cover evenly.
    n_points : (3,) ndarray of int
        Points given per face.
    outliers : tuple of three int ndarrays
        Indices (into each face's points) of the points far from their face's plane.
    max_cos : float
        Largest ``|n_i . n_j|`` of the three face normals (0 for a perfect cube).
    dropped_outliers : bool
        True when the frame was fitted without the outliers (``drop_outliers=True``).
    warnings : tuple of str
        The :class:`FrameWarning` messages issued for this fit (empty when plausible).
    """

    transform: np.ndarray
    rms_mm: np.ndarray
    max_distance_mm: np.ndarray
    spread_mm: np.ndarray
    n_points: np.ndarray
    outliers: tuple
    max_cos: float
    dropped_outliers: bool = False
    warnings: tuple = ()

    @property
    def n_outliers(self) -> tuple:
        """Outliers per face (x, y, z)."""
        return tuple(int(len(o)) for o in self.outliers)

    @property
    def plausible(self) -> bool:
        """True when no warning was issued."""
        return not self.warnings


def _frame_from_faces(faces, names):
    """(T_world_block, rms (3,), max distance (3,), max |n_i . n_j|) of three faces' points."""
    fits = [fit_plane(p, return_rms=True, name=n) for p, n in zip(faces, names)]
    normals = np.array([f[0] for f in fits])
    centroids = np.array([f[1] for f in fits])
    rms = np.array([f[2] for f in fits])
    dist = np.array([np.abs((p - c) @ n).max() for p, n, c in zip(faces, normals, centroids)])
    for i in range(3):
        others = np.vstack([faces[j] for j in range(3) if j != i]).mean(axis=0)
        if normals[i] @ (others - centroids[i]) < 0:
            normals[i] = -normals[i]
    N = normals.T  # columns: inward normals
    det = np.linalg.det(N)
    gram = np.abs(normals @ normals.T - np.eye(3)).max()
    if abs(det) < 0.5 or gram > 0.5:
        raise InputError(f"block_frame: the three face planes are far from mutually perpendicular "
                         f"(max |n_i . n_j| = {gram:.3f}); are the faces labelled correctly and adjacent?")
    if det < 0:
        N = -N
    R = nearest_rotation(N)
    corner = np.linalg.solve(normals, np.einsum("ij,ij->i", normals, centroids))
    return from_rt(R, corner), rms, dist, float(gram)


def _spread(p: np.ndarray) -> float:
    """Extent (mm) of points in their own plane: ``sqrt(12 x in-plane variance)``, the diagonal of a
    rectangle they cover evenly (rotation invariant, unlike a bounding box)."""
    s = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
    return float(np.sqrt(12.0 * (s[0] ** 2 + s[1] ** 2) / len(p)))


def _face_outliers(p: np.ndarray):
    """(outlier indices, RMS of the inliers) of one face, from a plane refitted without them."""
    inliers = np.ones(len(p), dtype=bool)
    normal, centre = fit_plane(p)
    for _ in range(20):
        d = (p - centre) @ normal
        di = d[inliers]
        sigma = 1.4826 * float(np.median(np.abs(di - np.median(di))))
        new = np.abs(d) <= max(OUTLIER_MIN_MM, OUTLIER_SIGMAS * sigma)
        if np.array_equal(new, inliers) or new.sum() < 3:
            break
        try:
            normal, centre = fit_plane(p[new])
        except InputError:     # the inliers are collinear: no better plane than all the points
            break
        inliers = new
    d = (p[inliers] - centre) @ normal
    return np.flatnonzero(~inliers), float(np.sqrt(np.mean(d ** 2)))


def _unit_guess(spread: float, edge: float) -> str:
    factors = {"metres": 1000.0, "centimetres": 10.0, "inches": 25.4}
    unit = min(factors, key=lambda k: abs(np.log(max(spread, 1e-300) * factors[k] / edge)))
    return f"they look like {unit} (x {factors[unit]:g} gives {spread * factors[unit]:.3g} mm)"


def _block_fit(faces_in, block_size_mm, drop_outliers, name, stacklevel) -> BlockFit:
    labels = ("face_x_pts", "face_y_pts", "face_z_pts")
    faces = [_checks.points(p, f"{name}({k})", min_points=3) for p, k in zip(faces_in, labels)]
    names = [f"{name}({k})" for k in labels]
    T, rms, dist, gram = _frame_from_faces(faces, names)
    spread = np.array([_spread(p) for p in faces])
    found = [_face_outliers(p) for p in faces]
    outliers = tuple(f[0] for f in found)
    inlier_rms = np.array([f[1] for f in found])
    if block_size_mm is not None:
        edge = float(block_size_mm)
        if not np.isfinite(edge) or edge <= 0:
            raise InputError(f"{name}: block_size_mm={block_size_mm!r} must be a positive length (mm) or None")
        if spread.max() < 0.1 * edge:
            raise InputError(f"{name}: the digitised points span at most {spread.max():.3g} across a face, "
                             f"but a face of the {edge:g} mm registration cube spans about {edge:g} mm: "
                             f"{_unit_guess(float(spread.max()), edge)}; give the points in mm (or pass "
                             f"block_size_mm=<the cube's edge in mm>)")
    bad = int(np.argmax(inlier_rms))
    if inlier_rms[bad] > ABSURD_FACE_RMS_MM:
        raise InputError(f"{names[bad]}: the points do not lie on one flat face: RMS {inlier_rms[bad]:.3g} mm "
                         f"from their best plane (outliers left out; a machined cube face is flat to well under "
                         f"0.1 mm); are the face labels right, and are these points of one face of one cube?")
    dropped = bool(drop_outliers) and any(len(o) for o in outliers)
    if dropped:
        kept = [np.delete(p, o, axis=0) for p, o in zip(faces, outliers)]
        T, rms, dist, gram = _frame_from_faces(kept, names)
    messages = []
    for k, o in enumerate(outliers):
        if len(o):
            normal, centre = fit_plane(np.delete(faces[k], o, axis=0))
            off = np.abs((faces[k][o] - centre) @ normal)
            shown = ", ".join(str(int(i)) for i in o[:8]) + (", ..." if len(o) > 8 else "")
            action = ("they were left out of the fit (drop_outliers=True)" if dropped else
                      "the frame includes them: remove them, or fit with block_fit(..., drop_outliers=True)")
            how_far = f"{off.max():.3g}" if len(o) == 1 else f"{off.min():.3g}-{off.max():.3g}"
            messages.append(f"{names[k]}: {len(o)} of {len(faces[k])} points lie {how_far} mm off the face's plane "
                            f"(outliers; point indices {shown}); {action}")
    for k in range(3):
        if rms[k] > MAX_FACE_RMS_MM:
            messages.append(f"{names[k]}: plane-fit RMS {rms[k]:.3g} mm exceeds {MAX_FACE_RMS_MM:g} mm (a "
                            f"digitised cube face fits to about 0.05-0.3 mm): the frame may be off by "
                            f"millimetres; check the points of this face")
    if gram > MAX_FACE_COS:
        angle = float(np.degrees(np.arccos(min(gram, 1.0))))
        messages.append(f"{name}: two face planes meet at {angle:.1f} degrees instead of 90 (max |n_i . n_j| = "
                        f"{gram:.3f}): a mislabelled face, points of a neighbouring face, or a damaged cube")
    if block_size_mm is not None:
        edge = float(block_size_mm)
        face_max = edge * np.sqrt(2.0)
        if spread.max() > 3.0 * face_max:
            k = int(np.argmax(spread))
            messages.append(f"{names[k]}: the points span {spread[k]:.4g} mm, far more than a face of the {edge:g} mm "
                            f"cube ({face_max:.3g} mm corner to corner): other units, points of another object, "
                            f"or block_size_mm is not the cube's edge")
        for k in range(3):
            if 0.1 * edge > spread[k] and spread.max() >= 0.1 * edge:
                messages.append(f"{names[k]}: the points span only {spread[k]:.3g} mm of the {edge:g} mm face: "
                                f"its plane, hence the frame's axes, is poorly determined; spread them over the face")
    for message in messages:
        warnings.warn(message, FrameWarning, stacklevel=stacklevel)
    return BlockFit(transform=T, rms_mm=rms, max_distance_mm=dist, spread_mm=spread,
                    n_points=np.array([len(p) for p in faces]), outliers=outliers, max_cos=gram,
                    dropped_outliers=dropped, warnings=tuple(messages))


def block_fit(face_x_pts, face_y_pts, face_z_pts, *, block_size_mm: float | None = REGISTRATION_CUBE_MM,
              drop_outliers: bool = False, name: str = "block_frame") -> BlockFit:
    """Frame of a registration cube (:func:`block_frame`) with the diagnostics of its plane fits.

    The frame is that of :func:`block_frame` (the same numbers for the same points). Checked:

    * units: the points of the faces must spread over a face of a ``block_size_mm`` cube; when
      even the widest face spans under a tenth of it the points are in other units (metres:
      0.02, inches: 0.7 for the rig's 20 mm cube) and :class:`~pfdea.errors.InputError` says which;
    * flatness: a face whose points, outliers left out, lie more than
      :data:`ABSURD_FACE_RMS_MM` RMS from a plane is refused; above :data:`MAX_FACE_RMS_MM` RMS
      (all points) it warns;
    * outliers: points farther from their face's plane than the larger of :data:`OUTLIER_MIN_MM`
      and :data:`OUTLIER_SIGMAS` robust SDs, found with the plane refitted without them; reported
      per face (how many, which, how far) and, with ``drop_outliers``, left out of the frame;
    * squareness: two face normals more than 3 degrees from perpendicular (:data:`MAX_FACE_COS`);
    * spread: a face spanning far more than a cube face, or a tenth of it.

    Every finding is a :class:`FrameWarning`, issued and kept in :attr:`BlockFit.warnings`.

    Parameters
    ----------
    face_x_pts, face_y_pts, face_z_pts : (N, 3) array_like
        Points on each face (mm), at least 3 non-collinear per face (see :func:`block_frame`).
    block_size_mm : float or None
        Edge of the cube (default :data:`REGISTRATION_CUBE_MM`, the rig's 20 mm); None skips the
        checks against the cube's size (units, spread).
    drop_outliers : bool
        Fit the frame without the outliers (default: report them, fit all the points).
    name : str
        What the points are (e.g. the file and body), used in messages.

    Returns
    -------
    BlockFit

    Raises
    ------
    InputError
        As :func:`block_frame`, and for points in other units or not on a flat face.

    Examples
    --------
    >>> import numpy as np
    >>> faces = digitized_cube_faces(np.eye(4), edge_mm=20.0, noise_mm=0.02, seed=1)
    >>> fit = block_fit(*faces)
    >>> fit.warnings, fit.n_outliers, bool(fit.rms_mm.max() < 0.03)
    ((), (0, 0, 0), True)
    >>> import warnings
    >>> stray = faces[2].copy(); stray[4] += [0.0, 0.0, 12.0]       # one point 12 mm off face z
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")
    ...     bad = block_fit(faces[0], faces[1], stray)
    >>> bad.n_outliers, bad.outliers[2].tolist()
    ((0, 0, 1), [4])
    >>> print(bad.warnings[0][:70])
    block_frame(face_z_pts): 1 of 50 points lie 12 mm off the face's plane
    """
    return _block_fit((face_x_pts, face_y_pts, face_z_pts), block_size_mm, drop_outliers, name, stacklevel=3)


def block_frame(face_x_pts, face_y_pts, face_z_pts, return_rms: bool = False, *, return_fit: bool = False,
                block_size_mm: float | None = REGISTRATION_CUBE_MM, name: str = "block_frame"):
    """Frame of a registration cube from points digitised on three faces that share a corner
    (seed 3.1.2.3, 4.1.1.2, Eq. 4.3-4.4; Fig. 4.6).

    Each face is fitted by :func:`fit_plane`. The **origin** is the corner where the three fitted
    planes intersect. The **axes** come from the three plane normals:

    1. sign: each normal is first oriented *into* the cube, i.e. from the face towards the
       centroid of the points of the two other faces (these lie on the cube, hence on the
       interior side of the face). Axis ``x`` belongs to ``face_x_pts`` and so on.
    2. handedness: if these inward normals (x, y, z) form a right-handed triple the cube lies in
       the frame's positive octant (axes run along the cube edges out of the corner); if the
       face labelling makes them left-handed, all three are flipped to the outward normals.
       This depends only on which physical face carries which label, so the same physical cube
       gives the same block-fixed frame in MR and in the lab.
    3. orthonormality: the nearest rotation (SVD) to the matrix of the three unit normals.

    The fits are checked as :func:`block_fit` describes (units against the cube's size, flatness,
    outliers, squareness): points in other units or not on a flat face raise, the rest warns
    (:class:`FrameWarning`); ``return_fit=True`` returns the :class:`BlockFit` with the residuals
    and the warnings.

    Parameters
    ----------
    face_x_pts, face_y_pts, face_z_pts : (N, 3) array_like
        Points on each face (mm), at least 3 non-collinear per face.
    return_rms : bool
        Also return the three plane-fit RMS residuals (mm).
    return_fit : bool
        Return the :class:`BlockFit` (frame, residuals, outliers, warnings) instead.
    block_size_mm : float or None
        Edge of the cube (mm) the units are checked against (:func:`block_fit`); None: unchecked.
    name : str
        What the points are (e.g. the file and body), used in messages.

    Returns
    -------
    T_world_block : (4, 4) ndarray
        Maps block coordinates to the frame of the points (MR or lab).
    rms : (3,) ndarray, only when ``return_rms``
    fit : BlockFit, only (and alone) when ``return_fit``

    Examples
    --------
    >>> import numpy as np
    >>> g = np.linspace(1, 9, 5)
    >>> u, v = [a.ravel() for a in np.meshgrid(g, g)]
    >>> zero = np.zeros_like(u)
    >>> T = block_frame(np.c_[zero, u, v], np.c_[u, zero, v], np.c_[u, v, zero])  # cube [0,10]^3
    >>> np.round(T, 6) + 0.0
    array([[1., 0., 0., 0.],
           [0., 1., 0., 0.],
           [0., 0., 1., 0.],
           [0., 0., 0., 1.]])

    The same points in metres are refused:

    >>> try:
    ...     block_frame(np.c_[zero, u, v] / 1000, np.c_[u, zero, v] / 1000, np.c_[u, v, zero] / 1000)
    ... except ValueError as err:
    ...     print(str(err)[:120])
    block_frame: the digitised points span at most 0.0139 across a face, but a face of the 20 mm registration cube spans abo
    """
    if return_rms and return_fit:
        raise InputError(f"{name}: ask for return_rms or return_fit, not both (the BlockFit holds rms_mm)")
    fit = _block_fit((face_x_pts, face_y_pts, face_z_pts), block_size_mm, False, name, stacklevel=3)
    if return_fit:
        return fit
    return (fit.transform, fit.rms_mm) if return_rms else fit.transform


def digitized_cube_faces(T_world_block, edge_mm: float = 10.0, n_per_face: int = 50,
                         noise_mm: float = 0.02, margin_mm: float = 0.5, seed: int = 0):
    """Synthetic digitiser points on the three faces of a registration cube that meet at its
    block-frame corner, in the convention of :func:`block_frame`.

    The cube is ``[0, edge_mm]^3`` in block coordinates; the faces are ``x = 0``, ``y = 0`` and
    ``z = 0`` (so ``block_frame`` of the noise-free points returns ``T_world_block``). Points are
    uniform on each face, ``margin_mm`` away from its edges, moved by ``T_world_block`` and given
    isotropic Gaussian noise of SD ``noise_mm`` (0.02 mm: about a Faro arm's precision).

    Returns
    -------
    face_x_pts, face_y_pts, face_z_pts : (n_per_face, 3) ndarrays

    Examples
    --------
    >>> import numpy as np
    >>> T = from_rt(rotation("z", 25)[:3, :3], [10.0, 20.0, 30.0])
    >>> faces = digitized_cube_faces(T, noise_mm=0.0, seed=1)
    >>> np.allclose(block_frame(*faces), T)
    True
    """
    T = check_rigid(T_world_block, "T_world_block")
    for label, v in (("edge_mm", edge_mm), ("noise_mm", noise_mm), ("margin_mm", margin_mm)):
        if not np.isfinite(v) or v < 0:
            raise InputError(f"digitized_cube_faces({label}): {v!r} must be a finite number >= 0")
    if not 0 <= margin_mm < edge_mm / 2:
        raise InputError(f"digitized_cube_faces: margin_mm={margin_mm} must be below edge_mm / 2")
    if int(n_per_face) != n_per_face or n_per_face < 3:
        raise InputError(f"digitized_cube_faces(n_per_face): {n_per_face!r} must be an integer >= 3")
    rng = np.random.default_rng(seed)
    faces = []
    for axis in range(3):
        p = np.zeros((int(n_per_face), 3))
        others = [k for k in range(3) if k != axis]
        p[:, others] = rng.uniform(margin_mm, edge_mm - margin_mm, (int(n_per_face), 2))
        faces.append(apply(T, p) + rng.normal(0.0, noise_mm, p.shape))
    return tuple(faces)


# --------------------------------------------------------------------------------------------
# positioning chains (Eq. 4.5 / App. B.1.4; App. D)
# --------------------------------------------------------------------------------------------
def experimental_pose(T_mr_block, T_lab_block) -> np.ndarray:
    """Transform that puts a body's MR-frame mesh in its experimental (lab) position, from its
    registration-block frame seen in MR and in the lab (seed Eq. 4.5, App. B.1.4):
    ``T_lab_mr = T_lab_block @ inv(T_mr_block)``.

    Accepts one block pose each, or (N, 4, 4) stacks (broadcast: one MR pose, N lab poses).

    Examples
    --------
    >>> import numpy as np
    >>> T_mr_block = from_rt(rotation("x", 10)[:3, :3], [5, 0, 0])
    >>> T_lab_mr_true = from_rt(rotation("z", 30)[:3, :3], [1, 2, 3])
    >>> np.allclose(experimental_pose(T_mr_block, T_lab_mr_true @ T_mr_block), T_lab_mr_true)
    True
    """
    A = _checks.rigid_stack(T_mr_block, "T_mr_block")
    B = _checks.rigid_stack(T_lab_block, "T_lab_block")
    _check_counts(len(A), len(B), "experimental_pose(): T_mr_block", "T_lab_block")
    out = B @ _invert_stack(A)
    single = np.ndim(T_mr_block) == 2 and np.ndim(T_lab_block) == 2
    return out[0] if single else out


def relative_experimental_pose(T_mr_femur_block, T_lab_femur_block, T_mr_patella_block,
                               T_lab_patella_block) -> np.ndarray:
    """Transform that moves the MR-frame patella to its loaded position relative to the femur,
    which stays where it is in MR (the relative positioning of seed App. B.1.4)::

        T = inv(T_lab_mr_femur) @ T_lab_mr_patella
          = T_mr_fblock @ inv(T_lab_fblock) @ T_lab_pblock @ inv(T_mr_pblock)

    Apply it to the patellar bone and cartilage; leave the femur unchanged. Contact results are
    then the same as with both bodies moved to the lab frame (rigid invariance), in the MR frame.

    Examples
    --------
    >>> import numpy as np
    >>> F, P = from_rt(np.eye(3), [0, 0, 10]), from_rt(np.eye(3), [0, 30, 10])
    >>> move = from_rt(rotation("x", -20)[:3, :3], [0, -3, -5])   # patella moves in the lab
    >>> lab = rotation("z", 40)                                   # and the lab frame differs
    >>> T = relative_experimental_pose(F, lab @ F, P, lab @ move @ P)
    >>> np.allclose(T, move)
    True
    """
    T_lab_mr_f = _checks.rigid_stack(experimental_pose(T_mr_femur_block, T_lab_femur_block), "femur")
    T_lab_mr_p = _checks.rigid_stack(experimental_pose(T_mr_patella_block, T_lab_patella_block), "patella")
    out = _invert_stack(T_lab_mr_f) @ T_lab_mr_p
    single = all(np.ndim(t) == 2 for t in (T_mr_femur_block, T_lab_femur_block,
                                            T_mr_patella_block, T_lab_patella_block))
    return out[0] if single else out


def chain(T_lab_ct, T_ct_mr) -> np.ndarray:
    """App. D chain per frame: ``T_lab_mr = T_lab_ct @ T_ct_mr``, vectorised.

    Parameters
    ----------
    T_lab_ct : (4, 4) or (N, 4, 4)
        Per-frame DSX tracking transforms of one bone (e.g. from :func:`from_row_major`).
    T_ct_mr : (4, 4) or (N, 4, 4)
        The MR-to-CT shape-matching transform of the same bone.

    Examples
    --------
    >>> import numpy as np
    >>> frames = np.stack([rotation("x", a) for a in (0, 10, 20)])
    >>> chain(frames, from_rt(np.eye(3), [1, 0, 0])).shape
    (3, 4, 4)
    """
    A = _checks.rigid_stack(T_lab_ct, "T_lab_ct")
    B = _checks.rigid_stack(T_ct_mr, "T_ct_mr")
    _check_counts(len(A), len(B), "chain(): T_lab_ct", "T_ct_mr")
    out = A @ B
    return out[0] if np.ndim(T_lab_ct) == 2 and np.ndim(T_ct_mr) == 2 else out


def _check_counts(n_a: int, n_b: int, name_a: str, name_b: str) -> None:
    if n_a != n_b and 1 not in (n_a, n_b):
        raise InputError(f"{name_a} has {n_a} transforms but {name_b} has {n_b}; "
                         "need equal counts or a single one")


def _invert_stack(Ts: np.ndarray) -> np.ndarray:
    R = Ts[:, :3, :3]
    Rt = np.transpose(R, (0, 2, 1))
    out = np.tile(np.eye(4), (len(Ts), 1, 1))
    out[:, :3, :3] = Rt
    out[:, :3, 3] = -np.einsum("nij,nj->ni", Rt, Ts[:, :3, 3])
    return out


# --------------------------------------------------------------------------------------------
# anatomical frames and the Grood & Suntay joint coordinate system
# --------------------------------------------------------------------------------------------
#: Landmark names each body needs in ``landmarks.json`` (further keys are ignored).
LANDMARK_KEYS = {
    "femur": ("medial_epicondyle", "lateral_epicondyle", "shaft_proximal", "shaft_distal"),
    "tibia": ("medial_condyle", "lateral_condyle", "shaft_proximal", "shaft_distal"),
    "patella": ("superior", "inferior", "medial", "lateral"),
}


def _side_sign(side: str) -> float:
    if side not in ("R", "L"):
        raise InputError(f"side: {side!r} must be 'R' or 'L'")
    return 1.0 if side == "R" else -1.0


def anatomical_frame(body: str, landmarks: Mapping, side: str = "R") -> np.ndarray:
    """Anatomical frame ``T_world_body`` of the femur, tibia or patella from digitised landmarks
    (seed 3.1.2.3, Grood & Suntay 1983).

    Axes, for right and left knees alike: x = medial-lateral pointing to the subject's right,
    y = anterior, z = superior (right-handed). The long axis is primary:

    * femur: z from ``shaft_distal`` to ``shaft_proximal`` (the point 10 cm up the shaft);
      x along the epicondylar line made perpendicular to z; origin at the midpoint of the
      epicondyles.
    * tibia: the same with ``medial_condyle`` / ``lateral_condyle``; origin at their midpoint.
    * patella: z from ``inferior`` to ``superior``; x along medial-lateral made perpendicular to
      z; origin on the medial-lateral line at the foot of the perpendicular from the
      superior-inferior midpoint (as in seed App. B.1.3).

    For ``side="R"`` x runs from medial to lateral, for ``side="L"`` from lateral to medial;
    y = z cross x.

    Parameters
    ----------
    body : {"femur", "tibia", "patella"}
    landmarks : mapping
        Landmark name -> (3,) point in the world frame (mm); see :data:`LANDMARK_KEYS`.
    side : {"R", "L"}

    Returns
    -------
    T_world_body : (4, 4) ndarray

    Examples
    --------
    >>> lm = {"superior": [0, 2, 20], "inferior": [0, 2, -20], "medial": [-20, 0, 0],
    ...       "lateral": [20, 0, 0]}
    >>> import numpy as np
    >>> np.round(anatomical_frame("patella", lm, side="R"), 6) + 0.0
    array([[1., 0., 0., 0.],
           [0., 1., 0., 0.],
           [0., 0., 1., 0.],
           [0., 0., 0., 1.]])
    """
    if body not in LANDMARK_KEYS:
        raise InputError(f"anatomical_frame(body): {body!r} is not one of {sorted(LANDMARK_KEYS)}")
    s = _side_sign(side)
    if not isinstance(landmarks, Mapping):
        raise InputError(f"anatomical_frame: landmarks for {body} must be a dict of name -> [x, y, z]")
    missing = [k for k in LANDMARK_KEYS[body] if k not in landmarks]
    if missing:
        raise InputError(f"anatomical_frame: {body} landmarks are missing {missing} "
                         f"(has {sorted(landmarks)})")
    p = {k: _checks.points(landmarks[k], f"{body} landmark {k!r}", allow_single=True)[0]
         for k in LANDMARK_KEYS[body]}
    if body == "patella":
        long_axis = p["superior"] - p["inferior"]
        med, lat = p["medial"], p["lateral"]
    else:
        long_axis = p["shaft_proximal"] - p["shaft_distal"]
        pre = "epicondyle" if body == "femur" else "condyle"
        med, lat = p[f"medial_{pre}"], p[f"lateral_{pre}"]
    ml = s * (lat - med)
    if np.linalg.norm(long_axis) < 1e-9 or np.linalg.norm(ml) < 1e-9:
        raise InputError(f"anatomical_frame: {body} landmarks coincide (zero-length long or "
                         "medial-lateral axis)")
    z = long_axis / np.linalg.norm(long_axis)
    y = np.cross(z, ml)
    if np.linalg.norm(y) < 1e-6 * np.linalg.norm(ml):
        raise InputError(f"anatomical_frame: {body} medial-lateral line is parallel to its long axis")
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    if body == "patella":
        mid = 0.5 * (p["superior"] + p["inferior"])
        u = (lat - med) / np.linalg.norm(lat - med)
        origin = med + ((mid - med) @ u) * u
    else:
        origin = 0.5 * (med + lat)
    return from_rt(np.column_stack([x, y, z]), origin)


_ANGLE_KEYS = {
    "PF": ("flexion_deg", "spin_deg", "tilt_deg", "shift_mm", "anterior_mm", "superior_mm"),
    "TF": ("flexion_deg", "valgus_deg", "external_rotation_deg", "lateral_mm", "anterior_mm",
           "distraction_mm"),
}


def _jcs_axes_in_prox(R_rel: np.ndarray) -> np.ndarray:
    """Columns e1, e2, e3 of the JCS, expressed in the proximal frame."""
    e1 = np.array([1.0, 0.0, 0.0])
    e3 = R_rel[:, 2]
    e2 = np.cross(e3, e1)
    n = np.linalg.norm(e2)
    if n < 1e-9:
        raise InputError("joint_angles: distal long axis is parallel to the proximal medial-lateral "
                         "axis (90 degrees of spin/varus): the joint coordinate system is undefined")
    return np.column_stack([e1, e2 / n, e3])


def joint_angles(T_world_prox, T_world_dist, joint: str = "PF", side: str = "R") -> dict:
    """Grood & Suntay (1983) joint coordinate system angles and translations.

    ``e1`` = proximal body's x (medial-lateral) axis, ``e3`` = distal body's z (long) axis,
    ``e2 = e3 x e1`` (normalised), the floating axis (anterior at neutral). Proximal/distal are
    femur/patella for ``joint="PF"`` and femur/tibia for ``joint="TF"``, both as anatomical
    frames from :func:`anatomical_frame`. The rotation of the distal frame relative to the
    proximal one is the intrinsic Cardan sequence ``R = Rx(a) Ry(b) Rz(g)`` (a about e1, b about
    e2, g about e3), which is the JCS and is sequence independent. The translation of the distal
    origin from the proximal origin is decomposed on the (non-orthogonal) basis e1, e2, e3:
    ``d = q1 e1 + q2 e2 + q3 e3`` (Grood & Suntay).

    Signs (``s = +1`` for ``side="R"``, ``-1`` for ``"L"``; the mirror of a right knee gives the
    same numbers as the right knee):

    ===========================  ==========  ==============================================
    key                          value       positive means
    ===========================  ==========  ==============================================
    flexion_deg                  ``-a``      flexion (distal long axis tilts anteriorly)
    spin_deg (PF)                ``-s b``    lateral spin: inferior pole moves laterally
    valgus_deg (TF)              ``-s b``    valgus (abduction of the tibia); negative = varus
    tilt_deg (PF)                ``-s g``    lateral tilt: anterior surface turns laterally
    external_rotation_deg (TF)   ``-s g``    external rotation of the tibia; negative = internal
    shift_mm (PF) / lateral_mm   ``s q1``    lateral shift / translation of the distal origin
    anterior_mm                  ``q2``      distal origin anterior
    superior_mm (PF)             ``q3``      patellar origin superior along the patellar axis
    distraction_mm (TF)          ``-q3``     tibial origin distal along the tibial axis
    ===========================  ==========  ==============================================

    Parameters
    ----------
    T_world_prox, T_world_dist : (4, 4) array_like
        Anatomical frames of the proximal and distal body in one world frame.
    joint : {"PF", "TF"}
    side : {"R", "L"}

    Returns
    -------
    dict
        The six keys above for the joint, floats (degrees, mm).

    Examples
    --------
    >>> import numpy as np
    >>> D = pose_from_joint_angles({"flexion_deg": 30.0, "tilt_deg": 5.0, "shift_mm": 2.0})
    >>> {k: round(v, 6) + 0.0 for k, v in joint_angles(np.eye(4), D).items()}
    {'flexion_deg': 30.0, 'spin_deg': 0.0, 'tilt_deg': 5.0, 'shift_mm': 2.0, 'anterior_mm': 0.0, 'superior_mm': 0.0}
    """
    if joint not in _ANGLE_KEYS:
        raise InputError(f"joint_angles(joint): {joint!r} must be 'PF' or 'TF'")
    s = _side_sign(side)
    P = check_rigid(T_world_prox, "T_world_prox")
    D = check_rigid(T_world_dist, "T_world_dist")
    R = P[:3, :3].T @ D[:3, :3]
    d = P[:3, :3].T @ (D[:3, 3] - P[:3, 3])
    a = np.arctan2(-R[1, 2], R[2, 2])
    b = np.arctan2(R[0, 2], np.hypot(R[0, 0], R[0, 1]))
    g = np.arctan2(-R[0, 1], R[0, 0])
    q = np.linalg.solve(_jcs_axes_in_prox(R), d)
    a, b, g = np.degrees([a, b, g])
    k = _ANGLE_KEYS[joint]
    third = q[2] if joint == "PF" else -q[2]
    values = (-a, -s * b, -s * g, s * q[0], q[1], third)
    return {key: float(v) + 0.0 for key, v in zip(k, values)}  # + 0.0: no "-0.0" in tables


def pose_from_joint_angles(angles: Mapping, joint: str = "PF", side: str = "R",
                           T_world_prox=None) -> np.ndarray:
    """Inverse of :func:`joint_angles`: the distal frame ``T_world_dist`` with the given JCS
    angles and translations relative to ``T_world_prox`` (identity by default).

    Parameters
    ----------
    angles : mapping
        Any subset of the keys :func:`joint_angles` returns for ``joint``; missing ones are 0.
    joint : {"PF", "TF"}
    side : {"R", "L"}
    T_world_prox : (4, 4) array_like, optional

    Examples
    --------
    >>> import numpy as np
    >>> D = pose_from_joint_angles({"flexion_deg": 90.0}, joint="TF")
    >>> np.round(D[:3, 2], 6) + 0.0        # tibial long axis now points anteriorly
    array([0., 1., 0.])
    """
    if joint not in _ANGLE_KEYS:
        raise InputError(f"pose_from_joint_angles(joint): {joint!r} must be 'PF' or 'TF'")
    s = _side_sign(side)
    keys = _ANGLE_KEYS[joint]
    if not isinstance(angles, Mapping):
        raise InputError("pose_from_joint_angles(angles): must be a dict of key -> value")
    unknown = sorted(set(angles) - set(keys))
    if unknown:
        raise InputError(f"pose_from_joint_angles: unknown keys {unknown} for joint {joint}; "
                         f"valid keys are {list(keys)}")
    v = []
    for key in keys:
        x = angles.get(key, 0.0)
        if not np.isfinite(x):
            raise InputError(f"pose_from_joint_angles: {key} = {x!r} is not finite")
        v.append(float(x))
    a, b, g = np.radians([-v[0], -s * v[1], -s * v[2]])
    q3 = v[5] if joint == "PF" else -v[5]
    ex, ey, ez = np.eye(3)
    R = _axis_angle_matrix(ex, a) @ _axis_angle_matrix(ey, b) @ _axis_angle_matrix(ez, g)
    d = _jcs_axes_in_prox(R) @ np.array([s * v[3], v[4], q3])
    P = np.eye(4) if T_world_prox is None else check_rigid(T_world_prox, "T_world_prox")
    return P @ from_rt(R, d)
