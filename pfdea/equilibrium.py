"""Load-driven seating of the patella: the pose at which the DEA contact balances the applied loads.

The dissertation's model is displacement-driven: the measured kinematics pose the patella and the
overlap *is* the spring deformation, so a kinematic error of 0.1 mm changes the contact stress a
lot (seed 5.4).  The in-vitro rig, however, applied known loads (seed 3.1.2), so the patella must
be in equilibrium under them.  This module starts from the measured pose and moves the patella,
as a rigid body, until the contact force (and, with all six degrees of freedom, the contact
moment) of :func:`pfdea.contact.solve` balances the applied loads.

Model
-----
* **Bodies.** The femur is fixed.  The patella is rigid; its articular springs (seed Eq. 4.10) are
  the only contact, frictionless, compression-only: the force of face ``i`` is
  ``f_i = -p_i A_i n_i`` acting at the face centre (:attr:`ContactResult.force_vector` is their
  sum).  No capsule, retinaculum or other soft tissue acts on the patella.
* **Loads** on the patella, in one of three forms that may be combined:

  - ``force_n``: a net external force (N, common frame), acting at the *moment centre* (the
    area-weighted centroid of the patellar articular surface, which moves with the patella), and
    optionally a couple ``moment_nmm`` (N mm, common frame);
  - :class:`TendonLoad`: a tendon force of known magnitude pulling along a direction fixed in the
    femur's anatomical frame (the rig's cables run over fixed pulleys) or in the patella's frame,
    applied at a point of the patella (e.g. the quadriceps insertion);
  - :class:`PatellarTendon`: an inextensible line from a patellar point (inferior pole) to a fixed
    tibial point (tuberosity; the rig locks the tibia to the femur) whose tension ``T >= 0`` is
    unknown.  Its length is kept at its length at the starting pose (or a given length): one more
    unknown (``T``) and one more equation (the length), as in classic patellofemoral models that
    treat the patellar ligament as inextensible.

* **Unknowns** (``dofs``): ``"translation"``: the three translations of the patella (its rotation
  kept as measured); force balance only, the unbalanced moment is reported (the kinematic
  constraint would carry it).  ``"all"``: translations and a rotation vector about the moment
  centre; force and moment balance.
* **Equations**: ``F_contact + F_loads = 0``, with ``"all"`` also
  ``M_contact + M_loads = 0`` about the moment centre, and with a patellar tendon
  ``|tibial point - patellar point| = length``.

Solver
------
:func:`scipy.optimize.least_squares` (``method="lm"``, MINPACK's Levenberg-Marquardt) on the
dimensionless residual (forces / load, moments / (load x lever), tendon length x contact stiffness
/ load), with an **analytic Jacobian**.  For the DEA force: along the ray of face ``i`` the depth
changes with a small rigid motion (velocity ``v`` of the moment centre ``o``, angular velocity
``w``) as ``dd_i = (v + w x (x_i - o)) . n_f / (n_p . n_f)``, ``x_i`` the ray's hit on the femoral
face of normal ``n_f`` (exact for a triangulated femur while the ray stays on that face), the
stress as ``dp/dd`` of the spring law, and every spring force turns with the patella.  Faces
entering or leaving contact do not enter the Jacobian (their depth is zero there, so the force
stays continuous).  The loads' Jacobian is analytic too (moving points, turning directions, the
tendon's direction and length).  For ``method="seed"`` the same surface-following Jacobian is used
(the seed's partner jumps make its own derivative useless).  Rows ``1e-6 x`` (unknowns) are
appended to the residual so that a motion the contact leaves free (a sphere turning in its seat,
a flat sliding on a flat) stays at the start instead of wandering; they bias the balance by far
less than the tolerance, which is always checked on the true residual.

The solve stops as soon as it meets the **tolerance**: force residual ``|F_contact + F_loads|``
below :data:`FORCE_TOL` (0.1 %) of the net external force ``|F_loads|``, with ``"all"`` moment
residual below :data:`FORCE_TOL` x ``|F_loads|`` x the patella's lever (RMS distance of its
articular surface from the moment centre), with a tendon its length within
:data:`LENGTH_TOL_MM`.

Errors
------
:class:`SeatingError` (an :class:`~pfdea.errors.InputError`) with the residual when no pose meets
the tolerance within ``max_evaluations`` contact solves, when no contact can carry the load (the
load pulls the patella off the femur; moving ``max_travel_mm`` along the load finds no contact;
the solve ends without contact), when the seated pose lies farther than ``max_travel_mm`` /
``max_rotation_deg`` from the start, or when the patellar tendon would have to push (``T < 0``).

Assumptions, stated
-------------------
Quasi-static, frictionless; rigid bones; springs only on the patellar faces (as
:func:`pfdea.contact.solve`); tendon directions do not change as the patella moves (fixed pulleys,
femur frame) unless given in the patella frame; tendon forces act at single points; the patellar
tendon is a straight inextensible line (no wrapping).  For the rig preset (:data:`RIG_MUSCLES`):
the three quadriceps parts act at one point (their insertion is not given by the seed); the
"mechanical axis of the femur" is the z axis of the femur's anatomical frame (its shaft axis: the
rig clamped the femur in a cylinder whose axis "was representative of the mechanical axis/long
axis", seed 3.1.2.3; no hip centre exists on a knee specimen); the angles lie
in the coronal (x-z) plane with no anterior-posterior component; the 350 N tibiofemoral
compression acts on the tibia, not on the patella, and is left out.

Examples
--------
>>> import numpy as np
>>> from pfdea.contact import Material
>>> from pfdea.equilibrium import seat
>>> from pfdea.testing import sphere_on_layer
>>> sphere, layer, _ = sphere_on_layer(1.0, radius_mm=40.0, depth_mm=1.5)
>>> s = seat(sphere, layer, Material(), [0.0, 0.0, -50.0])      # press the sphere down with 50 N
>>> bool(s.residual_n < 1e-3 * 50), round(float(s.result.force_vector[2]))
(True, 50)
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from pfdea.contact import Cartilage, ContactResult, Material, solve
from pfdea import _checks
from pfdea.errors import InputError

__all__ = [
    "FORCE_TOL", "LENGTH_TOL_MM", "MAX_TRAVEL_MM", "MAX_ROTATION_DEG", "MAX_EVALUATIONS",
    "TUBEROSITY_DEPTH_MM", "DOFS",
    "TendonLoad", "PatellarTendon", "RigMuscle", "RIG_MUSCLES", "Seating", "SeatingError",
    "rig_direction", "rig_loads", "contact_wrench", "seat", "pose_change", "patellar_poles", "tibial_tuberosity",
    "seat_joint",
]

#: Force residual tolerance, as a fraction of the net external force on the patella (0.1 %).
FORCE_TOL = 1e-3
#: Patellar tendon length tolerance (mm).
LENGTH_TOL_MM = 1e-4
#: Farthest the seated moment centre may lie from its starting position (mm).
MAX_TRAVEL_MM = 20.0
#: Largest rotation of the seated patella from its starting orientation (degrees).
MAX_ROTATION_DEG = 45.0
#: Contact solves allowed per seating.
MAX_EVALUATIONS = 60
#: :func:`tibial_tuberosity` looks this far below the tibial condyles (mm).
TUBEROSITY_DEPTH_MM = 20.0
#: The two choices of unknowns.
DOFS = ("translation", "all")
_FRAMES = ("femur", "patella", "common")
#: Weight of the rows ``eps * x`` appended to the residual: they make the least-squares problem full
#: rank where the contact leaves a motion free (a sphere turning in its seat, a flat sliding on a
#: flat), so that such motions stay near the start; the tolerance is checked on the true residual.
_REGULARISATION = 1e-6


class SeatingError(InputError):
    """The patella could not be seated: no convergence, or no contact can carry the load.

    Attributes
    ----------
    residual_n : float
        Force residual ``|F_contact + F_loads|`` (N) of the best pose found.
    load_n : float
        ``|F_loads|`` (N) at that pose.
    """

    def __init__(self, message, residual_n=float("nan"), load_n=float("nan")):
        super().__init__(message)
        self.residual_n = float(residual_n)
        self.load_n = float(load_n)


# ------------------------------------------------------------------------------------- loads
def _vector(value, name, unit=False):
    try:
        v = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected three numbers, got {value!r}") from None
    if v.shape != (3,) or not np.isfinite(v).all():
        raise InputError(f"{name}: expected three finite numbers, got {value!r}")
    if unit:
        n = np.linalg.norm(v)
        if n < 1e-12:
            raise InputError(f"{name}: direction has zero length")
        v = v / n
    return v


@dataclass(frozen=True)
class TendonLoad:
    """A tendon force of known magnitude on the patella.

    Parameters
    ----------
    name : str
    force_n : float
        Tension (N), >= 0.
    direction : (3,) array_like
        Direction of the pull on the patella (from the patella toward the muscle), normalised.
    point : (3,) array_like
        Point of application, in the patella's mesh frame (the frame its Cartilage was built in,
        where its landmarks live); it moves with the patella.
    frame : {"femur", "patella", "common"}
        Frame of ``direction``: the femur's anatomical frame (fixed; :func:`seat`'s
        ``femur_frame``), the patella's frame (turns with the patella; ``patella_frame``), or the
        common frame of the posed bodies.

    Examples
    --------
    >>> from pfdea.equilibrium import TendonLoad
    >>> TendonLoad("quadriceps", 100.0, [0, 0, 2], [0, 0, 20]).direction.tolist()
    [0.0, 0.0, 1.0]
    """

    name: str
    force_n: float
    direction: np.ndarray
    point: np.ndarray
    frame: str = "femur"

    def __post_init__(self):
        object.__setattr__(self, "force_n", _checks.finite_number(self.force_n, f"TendonLoad {self.name!r}: force_n", nonnegative=True))
        object.__setattr__(self, "direction", _vector(self.direction, f"TendonLoad {self.name!r}: direction",
                                                      unit=True))
        object.__setattr__(self, "point", _vector(self.point, f"TendonLoad {self.name!r}: point"))
        if self.frame not in _FRAMES:
            raise InputError(f"TendonLoad {self.name!r}: frame={self.frame!r}; use one of {_FRAMES}")


@dataclass(frozen=True)
class PatellarTendon:
    """The patellar tendon: an inextensible straight line of unknown tension ``T >= 0``.

    Parameters
    ----------
    patella_point : (3,) array_like
        Its patellar end (inferior pole), in the patella's mesh frame.
    tibia_point : (3,) array_like
        Its tibial end (tuberosity), in the common frame (the tibia does not move).
    length_mm : float, optional
        Its length; default: the length at the starting pose.

    Examples
    --------
    >>> from pfdea.equilibrium import PatellarTendon
    >>> PatellarTendon([0, 0, -20], [0, 5, -70]).length_mm is None
    True
    """

    patella_point: np.ndarray
    tibia_point: np.ndarray
    length_mm: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "patella_point", _vector(self.patella_point, "PatellarTendon: patella_point"))
        object.__setattr__(self, "tibia_point", _vector(self.tibia_point, "PatellarTendon: tibia_point"))
        if self.length_mm is not None:
            object.__setattr__(self, "length_mm", _checks.finite_number(self.length_mm, "PatellarTendon: length_mm",
                                                                        positive=True))


@dataclass(frozen=True)
class RigMuscle:
    """One quadriceps load of the in-vitro rig (seed 3.1.2).

    Attributes
    ----------
    name : str
    force_n : float
        Tension (N).
    coronal_angle_deg : float
        Angle from the femoral mechanical axis in the coronal plane (degrees).
    toward : {"medial", "lateral", None}
        Side the angle opens to (None: along the axis).
    """

    name: str
    force_n: float
    coronal_angle_deg: float
    toward: str | None


#: The rig's quadriceps loads, seed 3.1.2: "tensile forces of 51 N, 87 N, and 77 N were applied to
#: the vastus medialis, combined vastus intermedius and rectus femoris, and the vastus lateralis ...
#: at a coronal plane angle of 47 deg and 19 deg from the mechanical axis of the femur" (App. A's
#: protocol: 12, 20 and 18 lb).
RIG_MUSCLES = (
    RigMuscle("vastus_medialis", 51.0, 47.0, "medial"),
    RigMuscle("vastus_intermedius_rectus_femoris", 87.0, 0.0, None),
    RigMuscle("vastus_lateralis", 77.0, 19.0, "lateral"),
)


def _side(side):
    if side not in ("R", "L"):
        raise InputError(f"side={side!r}: must be 'R' or 'L'")
    return side


def rig_direction(muscle: RigMuscle, side: str = "R") -> np.ndarray:
    """Unit pull direction of a rig muscle in the femur's anatomical frame.

    Frame: x = medial-lateral toward the subject's right, y anterior, z superior (pfdea.frames).
    The pull is proximal (+z) tilted by ``coronal_angle_deg`` in the x-z plane toward ``toward``
    (medial is -x for a right knee, +x for a left one).

    Examples
    --------
    >>> from pfdea.equilibrium import RIG_MUSCLES, rig_direction
    >>> rig_direction(RIG_MUSCLES[0], "R").round(3).tolist()        # vastus medialis, right knee
    [-0.731, 0.0, 0.682]
    """
    _side(side)
    a = np.radians(muscle.coronal_angle_deg)
    lateral = 1.0 if side == "R" else -1.0          # +x is lateral on a right knee
    sign = {"lateral": lateral, "medial": -lateral, None: 0.0}[muscle.toward]
    return np.array([sign * np.sin(a), 0.0, np.cos(a)])


def rig_loads(point, side: str = "R", muscles=RIG_MUSCLES) -> tuple[TendonLoad, ...]:
    """The seed's rig loads (3.1.2) as :class:`TendonLoad` s with directions in the femur frame.

    Parameters
    ----------
    point : (3,) array_like or dict
        Quadriceps insertion on the patella (patella mesh frame), or one point per muscle name.
    side : {"R", "L"}
    muscles : sequence of RigMuscle
        Default :data:`RIG_MUSCLES`.

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.equilibrium import rig_loads
    >>> loads = rig_loads([0, 20, 25], "R")
    >>> [l.force_n for l in loads], round(float(sum(l.force_n * l.direction[2] for l in loads)), 1)
    ([51.0, 87.0, 77.0], 194.6)
    """
    out = []
    for m in muscles:
        p = point[m.name] if isinstance(point, dict) else point
        out.append(TendonLoad(m.name, m.force_n, rig_direction(m, side), p, frame="femur"))
    return tuple(out)


# ----------------------------------------------------------------------------------- results
@dataclass
class Seating:
    """A seated patella.

    Attributes
    ----------
    patella : pfdea.contact.Cartilage
        The patella posed at the seated pose (``T_delta`` applied after its starting pose).
    result : pfdea.contact.ContactResult
        Its contact with the femur (all faces).
    residual_n : float
        Force residual ``|F_contact + F_loads|`` (N).
    iterations : int
        Newton (trust-region) steps taken.
    dofs : str
    T_delta : (4, 4) ndarray
        Rigid motion from the starting to the seated pose, in the common frame.
    moved_mm, moved_deg : float
        Displacement of the moment centre (mm) and rotation angle (degrees) of ``T_delta``.
    load_n : (3,) ndarray
        Net external force on the patella at the seated pose (N), patellar tendon included.
    moment_residual_nmm : float
        ``|M_contact + M_loads|`` about the moment centre (N mm); with ``"translation"`` the
        moment the measured rotation would have to carry.
    tension_n : float or None
        Patellar tendon tension (N).
    center : (3,) ndarray
        Moment centre at the seated pose (common frame).
    evaluations : int
        Contact solves done.
    tolerance : float
        :data:`FORCE_TOL` used.
    warnings : tuple of str
        Warnings issued for the seated pose (also raised with :func:`warnings.warn`): the contact
        result's own, and springs compressed beyond the cartilage thickness.
    pose_change : dict or None
        Filled by :func:`seat_joint`: change of the Grood & Suntay PF angles (see :func:`pose_change`).
    """

    patella: Cartilage
    result: ContactResult
    residual_n: float
    iterations: int
    dofs: str
    T_delta: np.ndarray
    moved_mm: float
    moved_deg: float
    load_n: np.ndarray
    moment_residual_nmm: float
    tension_n: float | None
    center: np.ndarray
    evaluations: int
    tolerance: float
    warnings: tuple = ()
    pose_change: dict | None = field(default=None)


def contact_wrench(result: ContactResult, center) -> tuple[np.ndarray, np.ndarray]:
    """Force (N) and moment about ``center`` (N mm) of the contact on the patella (common frame).

    Examples
    --------
    >>> from pfdea.contact import Material, solve
    >>> from pfdea.equilibrium import contact_wrench
    >>> from pfdea.testing import flat_on_flat
    >>> p, f = flat_on_flat(1.0)
    >>> F, M = contact_wrench(solve(p, f, Material()), [0, 0, -0.5])
    >>> round(float(F[2]), 2), bool(abs(M).max() < 1e-9)
    (31.91, True)
    """
    if not isinstance(result, ContactResult):
        raise InputError(f"result: expected a pfdea.contact.ContactResult, got {type(result).__name__}")
    c = _vector(center, "center")
    f = -(result.stress * result.areas)[:, None] * result.normals
    return f.sum(axis=0), _cross(result.centers - c, f).sum(axis=0)


# ------------------------------------------------------------------------------- the solver
def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _cross(a, b):
    """``numpy.cross`` of 3-vectors (one or rows, broadcast): the same products and differences,
    without its axis handling (which is most of its time on the few vectors of a seating step)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _left_jacobian(w):
    """Left Jacobian of SO(3): spatial angular velocity = J(w) d(w) for R = exp([w]x)."""
    th = float(np.linalg.norm(w))
    K = _skew(w)
    if th < 1e-8:
        return np.eye(3) + 0.5 * K
    return np.eye(3) + (1 - np.cos(th)) / th ** 2 * K + (th - np.sin(th)) / th ** 3 * (K @ K)


def _rotation_deg(T):
    return float(np.degrees(Rotation.from_matrix(T[:3, :3]).magnitude()))


class _Done(Exception):
    """Raised from inside least_squares' residual when the tolerance is met (early stop)."""


@dataclass
class _State:
    x: np.ndarray
    result: ContactResult
    F_c: np.ndarray
    M_c: np.ndarray
    F_ext: np.ndarray
    M_ext: np.ndarray
    length: float
    converged: bool


class _Seater:
    """The equations of one seating (see the module docstring)."""

    def __init__(self, patella, femur, material, method, max_depth_mm, force_n, moment_nmm, loads, tendon,
                 femur_frame, patella_frame, dofs, tol, solve_kwargs=None):
        self.patella, self.femur, self.material = patella, femur, material
        self.solve_kwargs = dict(solve_kwargs or {})
        self.method, self.max_depth = method, max_depth_mm
        self.dofs, self.tol = dofs, tol
        self.force = np.zeros(3) if force_n is None else force_n
        self.couple = np.zeros(3) if moment_nmm is None else moment_nmm
        self.loads, self.tendon = loads, tendon
        self.R_femur = femur_frame[:3, :3]
        self.R_patella_frame = patella_frame[:3, :3]
        self.T0 = patella.T_pose.copy()
        A = patella.areas
        self.o0 = (A[:, None] * patella.centers).sum(axis=0) / A.sum()
        self.lever = float(np.sqrt((A * ((patella.centers - self.o0) ** 2).sum(axis=1)).sum() / A.sum()))
        self.W = float(np.linalg.norm(self.force) + sum(ld.force_n for ld in loads)
                       + np.linalg.norm(self.couple) / max(self.lever, 1e-9))
        self.n_rot = 3 if dofs == "all" else 0
        self.n_x = 3 + self.n_rot + (1 if tendon is not None else 0)
        self.evaluations = 0
        self.length0 = None
        if tendon is not None:
            p0 = self.T0[:3, :3] @ tendon.patella_point + self.T0[:3, 3]
            self.length0 = (tendon.length_mm if tendon.length_mm is not None
                            else float(np.linalg.norm(tendon.tibia_point - p0)))
        self.length_scale = 1.0      # mm per unit residual; set from the contact stiffness
        self.best = None

    # -- pose -----------------------------------------------------------------------------------
    def split(self, x):
        t = x[:3]
        w = x[3:6] / self.lever if self.n_rot else np.zeros(3)
        T = x[-1] * self.W if self.tendon is not None else 0.0
        return t, w, T

    def T_delta(self, x):
        t, w, _ = self.split(x)
        R = Rotation.from_rotvec(w).as_matrix()
        out = np.eye(4)
        out[:3, :3] = R
        out[:3, 3] = self.o0 + t - R @ self.o0
        return out

    # -- loads ------------------------------------------------------------------------------------
    def external(self, x, with_jacobian=False):
        """Net external force, moment about the moment centre and tendon length at ``x``; with
        ``with_jacobian`` also their derivatives by the twist ``(v, w)`` and the tension ``T``:
        (dF/dv, dF/dw, dM/dv, dM/dw, dF/dT, dM/dT, dL/dv, dL/dw)."""
        t, _, T = self.split(x)
        Tp = self.T_delta(x) @ self.T0
        Rp, tp = Tp[:3, :3], Tp[:3, 3]
        o = self.o0 + t
        F = self.force.copy()
        M = self.couple.copy()
        Z = np.zeros((3, 3))
        dF_dw, dM_dw = Z.copy(), Z.copy()
        for ld in self.loads:
            turns = ld.frame == "patella"
            if ld.frame == "femur":
                u = self.R_femur @ ld.direction
            elif turns:
                u = Rp @ (self.R_patella_frame @ ld.direction)
            else:
                u = ld.direction
            f = ld.force_n * u
            a = Rp @ ld.point + tp - o
            F += f
            M += _cross(a, f)
            if with_jacobian:
                if turns:                      # the force turns with the patella: rotates the moment
                    dF_dw -= _skew(f)
                    dM_dw -= _skew(_cross(a, f))
                else:                          # fixed force, moving point: (w x a) x f
                    dM_dw += _skew(f) @ _skew(a)
        length = np.nan
        dF_dv, dM_dv, dF_dT, dM_dT = Z.copy(), Z.copy(), np.zeros(3), np.zeros(3)
        dL_dv, dL_dw = np.zeros(3), np.zeros(3)
        if self.tendon is not None:
            P = Rp @ self.tendon.patella_point + tp
            d = self.tendon.tibia_point - P
            length = float(np.linalg.norm(d))
            u = d / length
            f = T * u
            a = P - o
            F += f
            M += _cross(a, f)
            if with_jacobian:
                dP_dw = -_skew(a)                                   # dP = v + w x a
                df_dP = -T * (np.eye(3) - np.outer(u, u)) / length
                dF_dv += df_dP
                dF_dw += df_dP @ dP_dw
                dM_dv += _skew(a) @ df_dP
                dM_dw += _skew(f) @ _skew(a) + _skew(a) @ df_dP @ dP_dw
                dF_dT, dM_dT = u, _cross(a, u)
                dL_dv, dL_dw = -u, -u @ dP_dw
        if not with_jacobian:
            return F, M, length
        return F, M, length, (dF_dv, dF_dw, dM_dv, dM_dw, dF_dT, dM_dT, dL_dv, dL_dw)

    # -- residual -------------------------------------------------------------------------------
    def evaluate(self, x):
        x = np.asarray(x, dtype=float)
        posed = self.patella.transformed(self.T_delta(x))
        with warnings.catch_warnings():
            # trial poses may warn (e.g. springs beyond the search depth); the seated pose's own
            # warnings are issued again by seat()
            warnings.simplefilter("ignore")
            res = solve(posed, self.femur, self.material, method=self.method, max_depth_mm=self.max_depth,
                        **self.solve_kwargs)
        self.evaluations += 1
        o = self.o0 + x[:3]
        F_c, M_c = contact_wrench(res, o)
        return self.restate(x, res, F_c, M_c)

    def restate(self, x, res, F_c, M_c):
        """The state at ``x`` from its contact (contact depends on the pose only, not on the tension)."""
        x = np.asarray(x, dtype=float)
        F_e, M_e, length = self.external(x)
        load = float(np.linalg.norm(F_e))
        f_res = float(np.linalg.norm(F_c + F_e))
        ok = res.force_n > 0 and f_res <= self.tol * load
        if self.n_rot:
            ok &= float(np.linalg.norm(M_c + M_e)) <= self.tol * load * self.lever
        if self.tendon is not None:
            ok &= abs(length - self.length0) <= LENGTH_TOL_MM
        state = _State(x.copy(), res, F_c, M_c, F_e, M_e, length, bool(ok))
        key = (state.converged, -float(np.sum(self.residual(state) ** 2)))
        if self.best is None or key > (self.best.converged, -float(np.sum(self.residual(self.best) ** 2))):
            self.best = state
        return state

    def residual(self, state):
        """Dimensionless residual: forces / W, moments / (W lever), tendon length / length_scale."""
        r = [(state.F_c + state.F_ext) / self.W]
        if self.n_rot:
            r.append((state.M_c + state.M_ext) / (self.W * self.lever))
        if self.tendon is not None:
            r.append([(state.length - self.length0) / self.length_scale])
        return np.concatenate(r)

    def contact_jacobian(self, state):
        """d(F_c, M_c about the centre) / d(v, w) of the rigid motion (analytic, module docstring)."""
        res = state.result
        idx = np.flatnonzero(res.in_contact & (res.stress > 0))
        o = self.o0 + state.x[:3]
        J = np.zeros((6, 6))
        J[:3, 3:] = -_skew(state.F_c)
        J[3:, 3:] = -_skew(state.M_c)
        if len(idx) == 0:
            return J
        n_p = res.normals[idx]
        c = res.centers[idx]
        d = res.depth[idx]
        h = res.h[idx]
        A = res.areas[idx]
        n_f = self.femur.normals[res.partner[idx]]
        s = np.einsum("ij,ij->i", n_p, n_f)
        s = np.where(np.abs(s) > 1e-3, s, -1e-3)
        eps = 1e-6 * np.maximum(h, 1e-3)
        k = (self.material.stress(d + eps, h) - self.material.stress(np.maximum(d - eps, 0.0), h)) \
            / (d + eps - np.maximum(d - eps, 0.0))
        hit = c - d[:, None] * n_p
        Gv = n_f / s[:, None]
        Gw = _cross(hit - o, n_f) / s[:, None]
        wk = (A * k)[:, None]
        arm = _cross(c - o, n_p)
        J[:3, :3] = -(wk * n_p).T @ Gv
        J[:3, 3:] += -(wk * n_p).T @ Gw
        J[3:, :3] = -(wk * arm).T @ Gv
        J[3:, 3:] += -(wk * arm).T @ Gw
        return J

    def jacobian(self, state):
        """d residual / d x: contact part analytic (:meth:`contact_jacobian`), loads analytic."""
        x = state.x
        Jc = self.contact_jacobian(state)
        _, w, _ = self.split(x)
        *_, (eF_v, eF_w, eM_v, eM_w, eF_T, eM_T, eL_v, eL_w) = self.external(x, with_jacobian=True)
        Fv, Fw = Jc[:3, :3] + eF_v, Jc[:3, 3:] + eF_w
        Mv, Mw = Jc[3:, :3] + eM_v, Jc[3:, 3:] + eM_w
        # parameters: v = dt, w_spatial = J_l(w) dw, dw = dx_rot / lever, T = W x_T
        Jl = _left_jacobian(w) / self.lever
        blocks = [[Fv / self.W] + ([Fw @ Jl / self.W] if self.n_rot else [])]
        if self.n_rot:
            s = self.W * self.lever
            blocks.append([Mv / s, Mw @ Jl / s])
        J = np.block(blocks)
        if self.tendon is not None:
            col = np.concatenate([eF_T, eM_T / self.lever if self.n_rot else []])
            row = np.concatenate([eL_v, eL_w @ Jl if self.n_rot else [], [0.0]]) / self.length_scale
            J = np.vstack([np.hstack([J, col[:, None]]), row[None, :]])
        return J


def _check_cartilage(value, name):
    if not isinstance(value, Cartilage):
        raise InputError(f"{name}: expected a pfdea.contact.Cartilage, got {type(value).__name__}")
    return value


def seat(patella, femur, material, force_n=None, dofs: str = "translation", *, loads=(), tendon=None,
         moment_nmm=None, femur_frame=None, patella_frame=None, method: str = "ray",
         max_depth_mm: float = 10.0, tol: float = FORCE_TOL, max_evaluations: int = MAX_EVALUATIONS,
         max_travel_mm: float = MAX_TRAVEL_MM, max_rotation_deg: float = MAX_ROTATION_DEG,
         solve_kwargs: dict | None = None) -> Seating:
    """Seat the patella: move it from its posed (measured) pose until the contact balances the loads.

    Parameters
    ----------
    patella, femur : pfdea.contact.Cartilage
        Posed in one (common) frame, as for :func:`pfdea.contact.solve`; the femur stays put.
    material : pfdea.contact.Material
    force_n : (3,) array_like, optional
        Net external force on the patella (N, common frame), acting at the moment centre (the
        area-weighted centroid of the patellar articular surface, moving with the patella).  It
        pushes the patella toward the femur; the contact force at the seated pose is ``-force_n``.
    dofs : {"translation", "all"}
        Unknowns: the three translations (rotation kept as posed), or all six degrees of freedom
        (translation and rotation about the moment centre; moment balance too).
    loads : sequence of TendonLoad
        Tendon forces (e.g. :func:`rig_loads`), added to ``force_n``.
    tendon : PatellarTendon, optional
        Inextensible patellar tendon of unknown tension.
    moment_nmm : (3,) array_like, optional
        External couple (N mm, common frame); ``dofs="all"`` only.
    femur_frame : (4, 4) array_like, optional
        ``T_common_femur``: the femur's anatomical frame in the common frame (for loads with
        ``frame="femur"``); default identity (the common frame is the femur's frame).
    patella_frame : (4, 4) array_like, optional
        The patella's frame in its mesh frame (for loads with ``frame="patella"``); default identity.
    method : {"ray", "seed"}
        Contact method (:func:`pfdea.contact.solve`).
    max_depth_mm : float
        Passed to :func:`pfdea.contact.solve`.
    tol : float
        Force tolerance as a fraction of the net external force (default :data:`FORCE_TOL`, 0.1 %).
    max_evaluations : int
        Contact solves allowed (per stage, see below).
    max_travel_mm, max_rotation_deg : float
        Largest motion from the starting pose accepted.
    solve_kwargs : dict, optional
        Further keyword arguments of :func:`pfdea.contact.solve` (e.g. ``engine``, ``hit_rule``,
        ``max_normal_dot``), used for every contact solve of the seating.

    Returns
    -------
    Seating

    Raises
    ------
    InputError
        Wrong types or values.
    SeatingError
        No convergence, no contact can carry the load, motion beyond the limits, or a patellar
        tendon in compression; the message gives the residual.

    Notes
    -----
    With ``dofs="all"`` and a tendon, the solve can end on a floating equilibrium: the tendon
    balancing the loads with the patella off the femur (draw 182 at 0_neutral of notebook 07's
    Monte Carlo did, 1 of its 400 all-DOF seatings).  The patella is then seated by
    continuation: the translations alone from the start, then every degree of freedom from that
    seated pose (each stage with ``max_evaluations`` contact solves); the result says so in its
    warnings.  Only when no stage finds contact is
    :class:`SeatingError` raised.

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.contact import Material
    >>> from pfdea.equilibrium import seat
    >>> from pfdea.testing import sphere_on_layer
    >>> sphere, layer, _ = sphere_on_layer(1.0, radius_mm=40.0, depth_mm=1.5)
    >>> s = seat(sphere, layer, Material(), [0.0, 0.0, -80.0])        # built 1.5 mm deep; 80 N on it
    >>> depth = 1.5 - s.T_delta[2, 3]
    >>> analytic = np.sqrt(80.0 * 4.0 / (np.pi * Material().K * 40.0))   # F = pi K R d^2 / h
    >>> round(float(depth), 2), round(float(analytic), 2)
    (1.0, 1.0)
    """
    _check_cartilage(patella, "patella")
    _check_cartilage(femur, "femur")
    if not isinstance(material, Material):
        raise InputError(f"material: expected a pfdea.contact.Material, got {type(material).__name__}")
    if dofs not in DOFS:
        raise InputError(f"dofs={dofs!r}: use one of {DOFS}")
    force = None if force_n is None else _vector(force_n, "force_n")
    couple = None if moment_nmm is None else _vector(moment_nmm, "moment_nmm")
    if couple is not None and dofs != "all":
        raise InputError("moment_nmm: a couple needs dofs='all' (with 'translation' the rotation is held)")
    if isinstance(loads, TendonLoad):
        loads = (loads,)
    loads = tuple(loads or ())
    for k, ld in enumerate(loads):
        if not isinstance(ld, TendonLoad):
            raise InputError(f"loads[{k}]: expected a TendonLoad, got {type(ld).__name__}")
    if tendon is not None and not isinstance(tendon, PatellarTendon):
        raise InputError(f"tendon: expected a PatellarTendon, got {type(tendon).__name__}")
    from pfdea.frames import check_rigid

    femur_frame = np.eye(4) if femur_frame is None else check_rigid(femur_frame, name="femur_frame")
    patella_frame = np.eye(4) if patella_frame is None else check_rigid(patella_frame, name="patella_frame")
    tol = _checks.finite_number(tol, "tol", positive=True)
    max_travel_mm = _checks.finite_number(max_travel_mm, "max_travel_mm", positive=True)
    max_rotation_deg = _checks.finite_number(max_rotation_deg, "max_rotation_deg", positive=True)
    if isinstance(max_evaluations, bool) or not isinstance(max_evaluations, (int, np.integer)) or max_evaluations < 1:
        raise InputError(f"max_evaluations={max_evaluations!r}: must be a positive integer")
    total = (0.0 if force is None else np.linalg.norm(force)) + sum(ld.force_n for ld in loads)
    if total <= 0:
        raise InputError("seat: no load (force_n is zero or missing and no tendon loads): with no load the "
                         "patella separates from the femur; give force_n or loads")

    if solve_kwargs is not None and not isinstance(solve_kwargs, dict):
        raise InputError(f"solve_kwargs: expected a dict of pfdea.contact.solve arguments, got "
                         f"{type(solve_kwargs).__name__}")
    def seater(which):
        return _Seater(patella, femur, material, method, max_depth_mm, force, couple, loads, tendon, femur_frame,
                       patella_frame, which, tol, solve_kwargs)

    S = seater(dofs)
    x0, st = _start(S, np.zeros(S.n_x), tendon, max_travel_mm)
    steps = _run(S, x0, max_evaluations, first=st)
    notes = []
    if dofs == "all" and S.best.result.force_n <= 0 and tendon is not None:
        # a floating equilibrium (the tendon balancing the loads with no contact): seat the
        # translations first, then every degree of freedom from there
        St = seater("translation")
        x0, st = _start(St, np.zeros(St.n_x), tendon, max_travel_mm)
        t_steps = _run(St, x0, max_evaluations, first=st)
        if St.best.result.force_n > 0:
            x = np.zeros(S.n_x)
            x[:3], x[-1] = St.best.x[:3], St.best.x[-1]
            used = S.evaluations + St.evaluations
            S.best, S.evaluations = None, 0                # each stage has max_evaluations
            x0, st = _start(S, x, None, max_travel_mm)
            steps += t_steps + _run(S, x0, max_evaluations, first=st)
            S.evaluations += used
            notes.append(f"the first solve ended on a floating equilibrium (no contact; the tendon balancing "
                         f"the loads): seated by continuation, translations first, then every degree of "
                         f"freedom from there")
    best = S.best
    _raise_unless_seated(S, best, max_travel_mm, max_rotation_deg)
    notes += [f"contact at the seated pose: {w}" for w in getattr(best.result, "warnings", ())]
    if best.result.n_over_thickness:
        notes.append(f"{best.result.n_over_thickness} springs are compressed beyond the total cartilage "
                     f"thickness at the seated pose: the load is more than the cartilage layer can take in "
                     f"this model; treat the stresses with care")
    for note in notes:
        warnings.warn(f"seat: {note}", UserWarning, stacklevel=2)
    Td = S.T_delta(best.x)
    _, _, T = S.split(best.x)
    o = S.o0 + best.x[:3]
    return Seating(
        patella=patella.transformed(Td), result=best.result,
        residual_n=float(np.linalg.norm(best.F_c + best.F_ext)), iterations=steps, dofs=dofs, T_delta=Td,
        moved_mm=float(np.linalg.norm(best.x[:3])), moved_deg=_rotation_deg(Td), load_n=best.F_ext,
        moment_residual_nmm=float(np.linalg.norm(best.M_c + best.M_ext)),
        tension_n=float(T) if tendon is not None else None, center=o, evaluations=S.evaluations, tolerance=tol,
        warnings=tuple(notes))


def _start(S: _Seater, x0, tendon, max_travel_mm):
    """``(x0, state)`` to start the solve from: the starting tendon tension (``tendon`` given), in
    contact (:func:`_approach` when there is none), with the tendon equation's length scale set."""
    x0 = np.array(x0, dtype=float)
    st = S.evaluate(x0)
    if tendon is not None:
        # starting tension: balance the loads along the tendon with the starting contact force
        F_e, _, _ = S.external(x0)
        u = (tendon.tibia_point - (S.T0[:3, :3] @ tendon.patella_point + S.T0[:3, 3])) / S.length0
        x0[-1] = max(-u @ (F_e + st.F_c), 0.0) / S.W
        S.best = None
        st = S.restate(x0, st.result, st.F_c, st.M_c)
    if st.result.force_n <= 0:
        x0, st = _approach(S, x0, max_travel_mm)
    if S.tendon is not None:
        # length scale of the tendon equation: a length error worth the force it would make in contact
        k = np.linalg.norm(S.contact_jacobian(st)[:3, :3], 2)
        S.length_scale = S.W / max(k, 1e-9)
        S.best = st
    return x0, st


def _run(S: _Seater, x0, max_evaluations, first=None):
    """least_squares from ``x0`` (state ``first`` already evaluated there); returns the steps taken."""
    cache = {} if first is None else {np.asarray(x0, float).tobytes(): first}
    steps = [0]

    def state_at(x):
        key = np.asarray(x, float).tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = S.evaluate(x)
        return cache[key]

    def fun(x):
        st = state_at(x)
        if st.converged:
            raise _Done
        if S.evaluations >= max_evaluations:
            raise _Done
        return np.concatenate([S.residual(st), _REGULARISATION * np.asarray(x, float)])

    def jac(x):
        steps[0] += 1
        return np.vstack([S.jacobian(state_at(x)), _REGULARISATION * np.eye(len(x))])

    st = state_at(x0)
    if st.converged:
        return 0
    try:
        least_squares(fun, x0, jac=jac, method="lm", x_scale=1.0, ftol=1e-12, xtol=1e-12, gtol=1e-12,
                      max_nfev=max(max_evaluations - S.evaluations + 1, 1))
    except _Done:
        pass
    return steps[0]


def _approach(S: _Seater, x0, max_travel_mm, step_mm=0.25):
    """No contact at the start: slide the patella along the load until the femur touches it."""
    F_e, _, _ = S.external(x0)
    direction = F_e.copy()
    if S.tendon is not None:
        P = S.T0[:3, :3] @ S.tendon.patella_point + S.T0[:3, 3]
        u = (S.tendon.tibia_point - P) / np.linalg.norm(S.tendon.tibia_point - P)
        F_q = F_e - x0[-1] * S.W * u
        direction = F_q - (F_q @ u) * u
    n = np.linalg.norm(direction)
    if n < 1e-12 * max(S.W, 1.0):
        raise SeatingError("seat: no contact at the starting pose and the load has no component that could "
                           "press the patella onto the femur: no contact can carry it",
                           residual_n=float(np.linalg.norm(F_e)), load_n=float(np.linalg.norm(F_e)))
    direction /= n
    for s in np.arange(step_mm, max_travel_mm + 1e-9, step_mm):
        x = x0.copy()
        x[:3] = s * direction
        st = S.evaluate(x)
        if st.result.force_n > 0:
            return x, st
    raise SeatingError(f"seat: no contact can carry the load: moving the patella {max_travel_mm:g} mm along "
                       f"the load ({np.round(direction, 3).tolist()}) from the starting pose finds no contact "
                       f"with the femur (residual {np.linalg.norm(F_e):.4g} N, the whole load)",
                       residual_n=float(np.linalg.norm(F_e)), load_n=float(np.linalg.norm(F_e)))


def _raise_unless_seated(S: _Seater, best: _State, max_travel_mm, max_rotation_deg):
    load = float(np.linalg.norm(best.F_ext))
    res_n = float(np.linalg.norm(best.F_c + best.F_ext))
    pct = 100.0 * res_n / max(load, 1e-300)
    if best.result.force_n <= 0:
        raise SeatingError(f"seat: no contact can carry the load: the solve ends with the patella off the femur "
                           f"(force residual {res_n:.4g} N = the whole load of {load:.4g} N; the load pulls the "
                           f"patella away from the femur or slides it off)", residual_n=res_n, load_n=load)
    Td = S.T_delta(best.x)
    moved, turned = float(np.linalg.norm(best.x[:3])), _rotation_deg(Td)
    if moved > max_travel_mm or turned > max_rotation_deg:
        raise SeatingError(f"seat: the pose that balances the load lies {moved:.3g} mm / {turned:.3g} deg from "
                           f"the start, beyond max_travel_mm={max_travel_mm:g} / max_rotation_deg="
                           f"{max_rotation_deg:g} (force residual {res_n:.4g} N, {pct:.3g} % of the load)",
                           residual_n=res_n, load_n=load)
    if not best.converged:
        parts = [(f"force residual {res_n:.4g} N ({pct:.3g} % of the {load:.4g} N load; tolerance "
                  f"{100 * S.tol:g} %)")]
        if S.n_rot:
            parts.append(f"moment residual {np.linalg.norm(best.M_c + best.M_ext):.4g} N mm (tolerance "
                         f"{S.tol * load * S.lever:.4g})")
        if S.tendon is not None:
            parts.append(f"tendon length error {best.length - S.length0:.3g} mm")
        raise SeatingError(f"seat: did not converge in {S.evaluations} contact solves: " + ", ".join(parts)
                           + "; the contact cannot balance this load (e.g. a force the surfaces cannot carry "
                             "without friction), or raise max_evaluations", residual_n=res_n, load_n=load)
    if S.tendon is not None:
        _, _, T = S.split(best.x)
        if T < 0:
            raise SeatingError(f"seat: the patellar tendon would have to push (tension {T:.4g} N < 0): the "
                               f"loads drive the patella toward the tibia; no tension-only tendon balances them",
                               residual_n=res_n, load_n=load)


# ------------------------------------------------------------------------- joint convenience
def pose_change(T_start_patella, T_seated_patella, femur_frame, patella_frame, side: str = "R") -> dict:
    """Change of the Grood & Suntay PF angles (seated - start) of a patella pose pair.

    Parameters
    ----------
    T_start_patella, T_seated_patella : (4, 4) array_like
        Patella mesh frame -> common frame, before and after seating.
    femur_frame : (4, 4) array_like
        Femur's anatomical frame in the common frame.
    patella_frame : (4, 4) array_like
        Patella's anatomical frame in its mesh frame.
    side : {"R", "L"}

    Returns
    -------
    dict
        ``d_<key>`` for every key of :func:`pfdea.frames.joint_angles` (``PF``), plus ``moved_mm``
        (displacement of the patellar frame's origin) and ``moved_deg`` (rotation angle).

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.equilibrium import pose_change
    >>> T = np.eye(4); T[0, 3] = 0.5
    >>> d = pose_change(np.eye(4), T, np.eye(4), np.eye(4))
    >>> round(d["d_shift_mm"], 6), round(d["moved_mm"], 6)
    (0.5, 0.5)
    """
    from pfdea.frames import check_rigid, invert, joint_angles

    Ts = check_rigid(T_start_patella, name="T_start_patella")
    Te = check_rigid(T_seated_patella, name="T_seated_patella")
    Tf = check_rigid(femur_frame, name="femur_frame")
    Tpf = check_rigid(patella_frame, name="patella_frame")
    a0 = joint_angles(Tf, Ts @ Tpf, joint="PF", side=_side(side))
    a1 = joint_angles(Tf, Te @ Tpf, joint="PF", side=side)
    out = {f"d_{k}": float(a1[k] - a0[k]) for k in a0}
    P0, P1 = Ts @ Tpf, Te @ Tpf
    out["moved_mm"] = float(np.linalg.norm(P1[:3, 3] - P0[:3, 3]))
    out["moved_deg"] = _rotation_deg(invert(P0) @ P1)
    return out


def patellar_poles(bone, patella_frame) -> tuple[np.ndarray, np.ndarray]:
    """Superior and inferior poles of a patella bone: its extreme vertices along the patellar long axis.

    Parameters
    ----------
    bone : trimesh.Trimesh or (n, 3) array_like
        Patella bone surface (or vertices), in the patella's mesh frame.
    patella_frame : (4, 4) array_like
        The patella's anatomical frame in its mesh frame (z superior).

    Returns
    -------
    superior, inferior : (3,) ndarray
        In the patella's mesh frame: where :func:`seat_joint` puts the quadriceps insertion and
        the patellar tendon's origin.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.equilibrium import patellar_poles
    >>> sup, inf = patellar_poles(trimesh.creation.icosphere(radius=20.0), np.eye(4))
    >>> sup.round(6).tolist(), inf.round(6).tolist()
    ([0.0, 0.0, 20.0], [0.0, 0.0, -20.0])
    """
    from pfdea.frames import check_rigid

    T = check_rigid(patella_frame, name="patella_frame")
    v = np.asarray(getattr(bone, "vertices", bone), dtype=float)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0 or not np.isfinite(v).all():
        raise InputError("patellar_poles: bone must be a mesh or an (n, 3) array of finite vertices")
    z = (v - T[:3, 3]) @ T[:3, 2]
    return v[np.argmax(z)].copy(), v[np.argmin(z)].copy()


def tibial_tuberosity(bone, landmarks, side: str = "R", depth_mm: float = TUBEROSITY_DEPTH_MM) -> np.ndarray:
    """Estimate of the tibial tuberosity on a tibia surface (tibia mesh frame, mm).

    The most anterior vertex of ``bone`` within 3 mm of the level ``depth_mm`` below the midpoint of
    the tibial condyle landmarks (along the tibial long axis) and within 10 mm of the axis
    medial-laterally, in the tibia's anatomical frame (:func:`pfdea.frames.anatomical_frame`).
    An estimate for specimens without a digitised tuberosity; pass your own point when you have one.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.equilibrium import tibial_tuberosity
    >>> shaft = trimesh.creation.cylinder(radius=20.0, height=100.0)
    >>> lm = {"medial_condyle": [-30, 0, 50], "lateral_condyle": [30, 0, 50],
    ...       "shaft_proximal": [0, 0, 40], "shaft_distal": [0, 0, -40]}
    >>> (np.round(tibial_tuberosity(shaft, lm)) + 0.0).tolist()    # 20 mm below the condyles, in front
    [0.0, 20.0, 30.0]
    """
    from pfdea.frames import anatomical_frame

    T = anatomical_frame("tibia", landmarks, side=_side(side))
    v = np.asarray(getattr(bone, "vertices", bone), dtype=float)
    if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
        raise InputError("tibial_tuberosity: bone must be a mesh or an (n, 3) array of vertices")
    local = (v - T[:3, 3]) @ T[:3, :3]
    band = (np.abs(local[:, 2] + depth_mm) <= 3.0) & (np.abs(local[:, 0]) <= 10.0)
    if not band.any() and hasattr(bone, "faces"):
        # a coarse mesh may have no vertex in the band: sample its surface instead
        import trimesh

        v = trimesh.sample.sample_surface_even(bone, 20000, seed=0)[0]
        local = (v - T[:3, 3]) @ T[:3, :3]
        band = (np.abs(local[:, 2] + depth_mm) <= 3.0) & (np.abs(local[:, 0]) <= 10.0)
    if not band.any():
        raise InputError(f"tibial_tuberosity: the tibia surface has no point {depth_mm:g} mm below the "
                         f"condyles near the long axis; give the tibial point yourself")
    i = np.flatnonzero(band)[np.argmax(local[band, 1])]
    p = local[i].copy()
    p[2] = -depth_mm
    return T[:3, :3] @ p + T[:3, 3]


def seat_joint(model, T_femur_patella, T_femur_tibia=None, *, dofs: str = "all", material=None, loads=None,
               tibial_point=None, tendon_length_mm=None, method: str = "ray", max_depth_mm: float = 10.0,
               **kwargs) -> Seating:
    """Seat a joint model's patella under the rig loads (seed 3.1.2) from a measured pose.

    The common frame is the femur's mesh (MR) frame, as in :func:`pfdea.contact.solve` calls of the
    study: the patella is posed by ``T_femur_patella``.  Loads: :func:`rig_loads` at the patella's
    ``superior`` landmark, directions in the femur's anatomical frame (from its landmarks); the
    patellar tendon from the ``inferior`` landmark to ``tibial_point`` or, by default, to the
    :func:`tibial_tuberosity` of the model's tibia posed by ``T_femur_tibia``, at its length at the
    measured pose.

    Parameters
    ----------
    model : pfdea.model.JointModel
        Needs ``patella.cartilage``, ``femur.cartilage``, ``landmarks`` (femur, patella and, for the
        default tibial point, tibia) and ``side``; ``tibia.bone`` for the default tibial point.
    T_femur_patella : (4, 4) array_like
        Measured pose: patella mesh -> femoral frame.
    T_femur_tibia : (4, 4) array_like, optional
        Tibia mesh -> femoral frame (needed for the default tibial point).
    dofs : {"all", "translation"}
    material : pfdea.contact.Material, optional
        Default: the seed's E = 1 MPa, v = 0.42, linear law.
    loads : sequence of TendonLoad, optional
        Instead of the rig preset.
    tibial_point : (3,) array_like, optional
        Tibial end of the patellar tendon in the femoral frame.
    tendon_length_mm : float, optional
        Default: its length at the measured pose.
    method, max_depth_mm, **kwargs
        Passed to :func:`seat`.

    Returns
    -------
    Seating
        With ``pose_change`` (:func:`pose_change`: seated - measured Grood & Suntay PF angles).
        ``seating.patella.T_pose`` is the seated ``T_femur_patella`` (patella mesh -> femoral
        frame) and ``seating.result`` its contact, ready for :func:`pfdea.facets.summarize` with the
        model's facet labels; ``moved_mm`` / ``moved_deg`` say how far the pose moved.

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.equilibrium import seat_joint
    >>> from pfdea.synth.example import example_model
    >>> m = example_model()                                   # a SYNTHETIC phantom specimen
    >>> truth = m.info["true_poses"]["45_neutral/trial_1"]    # the phantom's true pose of a position
    >>> T_fp, T_ft = (np.reshape(truth[k], (4, 4)) for k in ("T_femur_patella", "T_femur_tibia"))
    >>> s = seat_joint(m, T_fp, T_ft, dofs="translation")
    >>> bool(s.residual_n <= 1e-3 * np.linalg.norm(s.load_n)), s.tension_n > 0, sorted(s.pose_change)[:2]
    (True, True, ['d_anterior_mm', 'd_flexion_deg'])
    """
    from pfdea.frames import anatomical_frame, check_rigid

    T_fp = check_rigid(T_femur_patella, name="T_femur_patella")
    side = getattr(model, "side", "R")
    lm = model.landmarks
    for body in ("femur", "patella"):
        if body not in lm:
            raise InputError(f"seat_joint: model has no {body} landmarks")
    femur_frame = anatomical_frame("femur", lm["femur"], side=side)
    patella_frame = anatomical_frame("patella", lm["patella"], side=side)
    bone = getattr(model.patella, "bone", None)
    if bone is not None:
        superior, inferior = patellar_poles(bone, patella_frame)
    else:
        superior, inferior = lm["patella"]["superior"], lm["patella"]["inferior"]
    if loads is None:
        loads = rig_loads(superior, side)
    if tibial_point is None:
        tibia = getattr(model, "tibia", None)
        if T_femur_tibia is None or tibia is None or getattr(tibia, "bone", None) is None or "tibia" not in lm:
            raise InputError("seat_joint: the patellar tendon needs a tibial point: pass tibial_point (femoral "
                             "frame), or T_femur_tibia with a model that has a tibia bone and tibia landmarks")
        T_ft = check_rigid(T_femur_tibia, name="T_femur_tibia")
        tub = tibial_tuberosity(tibia.bone, lm["tibia"], side)
        tibial_point = T_ft[:3, :3] @ tub + T_ft[:3, 3]
    tendon = PatellarTendon(inferior, tibial_point, tendon_length_mm)
    if material is None:
        material = Material(E=1.0, nu=0.42, law="linear")
    patella = model.patella.cartilage.transformed(T_fp)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # issued again below, from the caller's line
        s = seat(patella, model.femur.cartilage, material, None, dofs, loads=loads, tendon=tendon,
                 femur_frame=femur_frame, patella_frame=patella_frame, method=method, max_depth_mm=max_depth_mm,
                 **kwargs)
    for note in s.warnings:
        warnings.warn(f"seat_joint {getattr(model, 'name', '')}: {note}", UserWarning, stacklevel=2)
    s.pose_change = pose_change(T_fp, s.T_delta @ T_fp, femur_frame, patella_frame, side)
    return s
