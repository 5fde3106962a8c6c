"""Validators shared by every pfdea module (scikit-image's ``_shared`` pattern): one copy each.

Private to the package: modules import ``pfdea._checks``; users call the public faces of these
checks (:func:`pfdea.frames.check_rigid`, :func:`pfdea.frames.is_rigid`). Every check raises
:class:`pfdea.errors.InputError` with the name of the argument or file it was given.

Examples
--------
>>> import numpy as np
>>> from pfdea import _checks
>>> _checks.rigid(np.eye(4), "T").shape, _checks.points([[0, 0, 0]], "p").shape
((4, 4), (1, 3))
"""
from __future__ import annotations

import numbers

import numpy as np
import trimesh

from pfdea.errors import InputError


# --------------------------------------------------------------------------------- transforms
def rigid_problem(T, tol: float) -> str | None:
    """Return a description of why ``T`` is not a rigid 4x4 transform, or None when it is."""
    T = np.asarray(T)
    if T.shape != (4, 4):
        return f"has shape {T.shape}, expected (4, 4)"
    if not np.issubdtype(T.dtype, np.number):
        return f"has non-numeric dtype {T.dtype}"
    T = T.astype(float)
    if not np.all(np.isfinite(T)):
        return "contains NaN or inf"
    last = T[3]
    if np.max(np.abs(last - [0.0, 0.0, 0.0, 1.0])) > tol:
        return f"last row is {np.array2string(last, precision=6)}, expected [0 0 0 1]"
    R = T[:3, :3]
    ortho = float(np.max(np.abs(R.T @ R - np.eye(3))))
    det = float(np.linalg.det(R))
    if det < 0:
        return f"rotation part has det {det:.6f} < 0: a reflection, not a rotation"
    if ortho > tol:
        return (f"rotation part is not orthonormal: max |R^T R - I| = {ortho:.3g} "
                f"(tolerance {tol:g}); det = {det:.6f} (scale or shear?)")
    return None


def is_rigid(T, tol: float = 1e-6) -> bool:
    """True when ``T`` is a 4x4 rigid transform: finite, orthonormal rotation, det +1, last row 0 0 0 1.

    Parameters
    ----------
    T : array_like
        Candidate transform.
    tol : float
        Tolerance on ``max |R^T R - I|`` and on the last row.

    Examples
    --------
    >>> import numpy as np
    >>> is_rigid(np.eye(4)), is_rigid(np.diag([-1.0, 1, 1, 1])), is_rigid(np.eye(3))
    (True, False, False)
    """
    try:
        return rigid_problem(T, tol) is None
    except (TypeError, ValueError):
        return False


def rigid(T, name: str = "T", tol: float = 1e-6) -> np.ndarray:
    """Return ``T`` as a float (4, 4) array, or raise :class:`InputError` saying what is wrong.

    Parameters
    ----------
    T : array_like
        Candidate 4x4 homogeneous transform.
    name : str
        Name used in the error message (the argument or file it came from).
    tol : float
        Tolerance, as in :func:`is_rigid`.

    Returns
    -------
    ndarray, shape (4, 4)

    Raises
    ------
    InputError
        For a wrong shape, NaN/inf, a non-orthonormal rotation (the message gives by how much),
        a reflection (det -1) or a last row other than ``0 0 0 1``.

    Examples
    --------
    >>> import numpy as np
    >>> rigid(np.eye(4)).shape
    (4, 4)
    >>> try:
    ...     rigid(np.diag([1.0, 1, -1, 1]), name="T_lab_ct")
    ... except ValueError as err:
    ...     print(err)
    T_lab_ct: rotation part has det -1.000000 < 0: a reflection, not a rotation
    """
    try:
        arr = np.asarray(T)
        problem = rigid_problem(arr, tol)
    except (TypeError, ValueError) as err:
        raise InputError(f"{name}: cannot be read as a 4x4 numeric array ({err})") from None
    if problem is not None:
        raise InputError(f"{name}: {problem}")
    return arr.astype(float)


def rigid_stack(Ts, name: str, tol: float = 1e-6) -> np.ndarray:
    """Vectorised rigidity check of a (4, 4) or (N, 4, 4) stack; returns an (N, 4, 4) float array."""
    try:
        arr = np.asarray(Ts, dtype=float)
    except (TypeError, ValueError) as err:
        raise InputError(f"{name}: cannot be read as numeric 4x4 transforms ({err})") from None
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != (4, 4):
        raise InputError(f"{name}: has shape {np.shape(Ts)}, expected (4, 4) or (N, 4, 4)")
    R = arr[:, :3, :3]
    ortho = np.max(np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)), axis=(1, 2))
    det = np.linalg.det(R)
    last = np.max(np.abs(arr[:, 3] - [0.0, 0.0, 0.0, 1.0]), axis=1)
    bad = ~np.isfinite(arr).all(axis=(1, 2)) | (ortho > tol) | (det < 0) | (last > tol)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{name}[{i}] ({int(bad.sum())} of {len(arr)} bad): {rigid_problem(arr[i], tol)}")
    return arr


# ------------------------------------------------------------------------------------- arrays
def points(points, name: str, min_points: int = 1, allow_single: bool = False) -> np.ndarray:
    """Validate an (N, 3) finite float array (or a single (3,) point when allowed)."""
    try:
        p = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as err:
        raise InputError(f"{name}: not a numeric (N, 3) array ({err})") from None
    if allow_single and p.shape == (3,):
        p = p[None]
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"{name}: has shape {p.shape}, expected (N, 3)")
    if not np.all(np.isfinite(p)):
        raise InputError(f"{name}: contains NaN or inf")
    if len(p) < min_points:
        raise InputError(f"{name}: has {len(p)} points, needs at least {min_points}")
    return p


def finite_number(value, name: str, positive: bool = False, nonnegative: bool = False) -> float:
    """``value`` as a finite float (``positive``: > 0; ``nonnegative``: >= 0), else InputError.

    Examples
    --------
    >>> finite_number(2, "E", positive=True)
    2.0
    """
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise InputError(f"{name}: expected a number, got {value!r}")
    v = float(value)
    if not np.isfinite(v):
        raise InputError(f"{name}: must be finite, got {value!r}")
    if positive and v <= 0:
        raise InputError(f"{name}: must be > 0, got {value!r}")
    if nonnegative and v < 0:
        raise InputError(f"{name}: must be >= 0, got {value!r}")
    return v



# ------------------------------------------------------------------------------------- meshes
def mesh(mesh, name: str = "mesh") -> trimesh.Trimesh:
    """``mesh`` if it is a usable Trimesh (faces, finite vertices); else InputError naming ``name``."""
    if not isinstance(mesh, trimesh.Trimesh):
        raise InputError(f"{name}: expected a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0:
        raise InputError(f"{name}: mesh has no faces")
    if not np.isfinite(mesh.vertices).all():
        raise InputError(f"{name}: mesh has NaN or infinite vertex coordinates")
    return mesh
