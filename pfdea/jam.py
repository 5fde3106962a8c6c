"""OpenSim JAM's articular contact, reproduced by pfdea and checked against JAM's own outputs.

OpenSim JAM (``Smith2018ArticularContactForce`` between two ``Smith2018ContactMesh``) is the
elastic-foundation contact the field runs in musculoskeletal simulations.  This module reads a JAM
model's contact settings (:func:`contact_settings`, from a model read by
:func:`pfdea.opensim.read_model`), builds the same contact pair with pfdea
(:class:`ContactModel`: meshes, JAM's per-face thickness, JAM's law), solves it with
:func:`pfdea.contact.solve` / :func:`pfdea.contact.solve_trajectory` and sets the result beside
JAM's outputs (:func:`compare_with_jam`), from a ForceReporter ``.sto`` file or JAM's HDF5 analysis
file (:func:`read_jam_h5`).  :func:`shipped_contact_model` gives the shipped models ready to solve.

JAM, as its sources do it (``src/Smith2018ContactMesh.cpp``, ``src/Smith2018ArticularContactForce.cpp``
in clnsmith/opensim-jam):

* **Thickness.**  Uniform (``thickness``) or, with ``use_variable_thickness``, per triangle: a ray
  from the triangle's centre along its negative normal to the ``mesh_back_file`` (the bone); the
  hit distance, raised to ``min_thickness`` below it, set to ``min_thickness`` when it exceeds
  ``max_thickness`` (not lowered to the maximum), and ``min_thickness`` when the ray misses
  (:func:`pfdea.thickness.cartilage_thickness` with ``method="jam"``).
* **Springs.**  A ray from each casting triangle's centre along its negative normal to the first
  target triangle between ``min_proximity`` and ``max_proximity`` (pfdea's ``hit_rule="first"``);
  the proximity ``d`` is the spring's depth; pressure is zero for ``d <= 0``.
* **Lumped laws** (``use_lumped_contact_model``): ``E`` and ``nu`` the means of the two meshes',
  ``h = h_casting + h_target`` (the casting triangle's and the target triangle it hits),
  ``K = (1 - nu) E / ((1 + nu)(1 - 2 nu))``; linear ``p = K d / h``, nonlinear
  ``p = -K ln(1 - d / h)``: the seed's log law (:class:`pfdea.contact.Material` ``law="log"``).
* **Non-lumped laws**: each mesh keeps its own ``K_i`` and ``h_i``; linear, the two layers in series
  ``p = d / (h_c / K_c + h_t / K_t)``; nonlinear, the pressure at which the layers' log-law depths
  ``d_i = h_i (1 - exp(-p / K_i))`` add up to ``d`` (JAM solves it per triangle with MINPACK's
  ``lmdif``, tolerances 1e-4, starting from the linear pressure; pfdea solves it to machine precision
  with a vectorised Newton iteration: :class:`LayeredMaterial`).
* **Outputs** (per mesh): contact area = summed area of the triangles with pressure > 0, mean
  pressure = their plain mean, max pressure, force = ``sum(p A (-n))``, centre of pressure
  ``sum(p A c) / sum(p A)`` (:meth:`ContactModel.frame_stats`).

Where pfdea differs on purpose: JAM's nonlinear laws have no solution for ``d >= h`` (the log of a
negative number, or an unsolvable equation); pfdea follows the tangent line beyond
``d = LOG_LAW_LIMIT h`` (:data:`pfdea.contact.LOG_LAW_LIMIT`) and flags such springs
(``n_over_thickness``).  Refused (:class:`~pfdea.errors.InputError`, with the reason) rather than
computed differently: another contact formulation than ``Smith2018ArticularContactForce``,
``min_proximity > 0``, a variable-thickness mesh without its back mesh, a thickness or
``min_thickness`` that is not > 0.

Examples
--------
>>> from pfdea.jam import contact_settings, shipped_contact_model
>>> s = contact_settings(shipped_contact_model("smith2019").model)
>>> s.formulation, s.lumped, s.casting.use_variable_thickness, s.E_mpa
('linear', True, True, 5.0)
"""
from __future__ import annotations

import math
import time as _time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pfdea.contact import LOG_LAW_LIMIT, SEED_THRESHOLD, Cartilage, Material, solve, solve_trajectory
from pfdea.errors import InputError, PfdeaWarning
from pfdea.frames import invert
from pfdea.opensim import OsimModel, body_transform, read_model, read_storage

__all__ = [
    "JAM_CONSISTENCY_TOL",
    "JAM_QUANTITIES",
    "SHIPPED_MODELS",
    "ContactMeshSettings",
    "ContactModel",
    "ContactSettings",
    "JamResults",
    "JamWarning",
    "LayeredMaterial",
    "compare_hit_rules",
    "compare_with_jam",
    "contact_settings",
    "facet_labels",
    "read_jam_h5",
    "relative_errors",
    "shipped_contact_model",
]

#: pfdea column -> JAM column of :func:`compare_with_jam` (the four quantities compared).
JAM_QUANTITIES = {"area_mm2": "jam_area_mm2", "force_n": "jam_force_n", "mean_mpa": "jam_mean_mpa",
                  "max_mpa": "jam_max_mpa"}

#: Largest relative difference between the total force magnitudes JAM reports for the two meshes of
#: one contact (action and reaction) on a frame whose output is consistent.  On the shipped COMAK
#: walking run they agree within 1.6 % on 100 of 101 frames; the one other frame is off by 30 %.
JAM_CONSISTENCY_TOL = 0.05

#: The models :func:`shipped_contact_model` builds: name -> (package data folder, .osim file).
SHIPPED_MODELS = {
    "lenhart2015_2020": ("lenhart2015", "lenhart2015.osim"),
    "lenhart2015": ("jam_resources", "lenhart2015.osim"),
    "smith2019": ("jam_resources", "smith2019.osim"),
}

#: Stand-in surfaces of the shipped current models (pfdea/data/jam_resources/SOURCE.md): the file
#: the model names -> the shipped file of pfdea/data/lenhart2015 used for it.
_STAND_INS = {
    "lenhart2015": {"lenhart2015-R-femur-bone.stl": "lenhart2015-R-femur-subchondral-bone.stl"},
    "smith2019": {"smith2019-R-patella-cartilage.stl": "lenhart2015-R-patella-cartilage.stl",
                  "smith2019-R-patella-bone.stl": "lenhart2015-R-patella-bone.stl",
                  "smith2019-R-femur-cartilage.stl": "lenhart2015-R-femur-cartilage.stl",
                  "smith2019-R-femur-bone.stl": "lenhart2015-R-femur-subchondral-bone.stl"},
}

_JAM_MESH = "Smith2018ContactMesh"
_JAM_FORCE = "Smith2018ArticularContactForce"
_M_TO_MM = 1000.0
_PA_TO_MPA = 1e-6
_M2_TO_MM2 = 1e6


class JamWarning(PfdeaWarning):
    """JAM's own output may be wrong on some frames (e.g. its two meshes of one contact disagree)."""


# ================================================================================================
# settings
# ================================================================================================
@dataclass(frozen=True)
class ContactMeshSettings:
    """A JAM ``Smith2018ContactMesh``: the mesh file, where it sits and its material (mm, MPa)."""

    name: str
    body: str
    mesh_file: str
    location_mm: np.ndarray
    orientation_rad: np.ndarray
    scale_factors: np.ndarray
    elastic_modulus_mpa: float
    poissons_ratio: float
    thickness_mm: float
    use_variable_thickness: bool
    mesh_back_file: str
    min_thickness_mm: float
    max_thickness_mm: float

    @property
    def T_body_mesh(self) -> np.ndarray:
        """Pose of the mesh file's coordinates in its body frame (mm)."""
        from scipy.spatial.transform import Rotation

        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("XYZ", self.orientation_rad).as_matrix()  # body-fixed X-Y-Z: Rx Ry Rz
        T[:3, 3] = self.location_mm
        return T


@dataclass(frozen=True)
class ContactSettings:
    """A JAM ``Smith2018ArticularContactForce`` with its two meshes resolved (mm, MPa).

    ``E_mpa``, ``nu`` and ``h_mm`` are the lumped values JAM uses (mean modulus, mean Poisson's
    ratio, summed uniform thickness); ``material`` is the law pfdea solves with:
    :class:`pfdea.contact.Material` for a lumped model, :class:`LayeredMaterial` otherwise.
    """

    name: str
    casting: ContactMeshSettings
    target: ContactMeshSettings
    min_proximity_mm: float
    max_proximity_mm: float
    formulation: str
    lumped: bool
    applies_force: bool

    @property
    def E_mpa(self) -> float:
        return 0.5 * (self.casting.elastic_modulus_mpa + self.target.elastic_modulus_mpa)

    @property
    def nu(self) -> float:
        return 0.5 * (self.casting.poissons_ratio + self.target.poissons_ratio)

    @property
    def h_mm(self) -> float:
        return self.casting.thickness_mm + self.target.thickness_mm

    @property
    def variable_thickness(self) -> bool:
        return self.casting.use_variable_thickness or self.target.use_variable_thickness

    @property
    def material(self):
        if self.lumped:
            return Material(E=self.E_mpa, nu=self.nu, law="linear" if self.formulation == "linear" else "log")
        return LayeredMaterial(E_casting=self.casting.elastic_modulus_mpa, nu_casting=self.casting.poissons_ratio,
                               E_target=self.target.elastic_modulus_mpa, nu_target=self.target.poissons_ratio,
                               formulation=self.formulation)

    def as_dict(self) -> dict:
        """Plain settings (for provenance records and printed tables)."""
        out = {"force": self.name, "casting_mesh": self.casting.mesh_file, "casting_body": self.casting.body,
               "target_mesh": self.target.mesh_file, "target_body": self.target.body,
               "E_mpa": self.E_mpa, "nu": self.nu, "h_casting_mm": self.casting.thickness_mm,
               "h_target_mm": self.target.thickness_mm, "min_proximity_mm": self.min_proximity_mm,
               "max_proximity_mm": self.max_proximity_mm, "formulation": self.formulation,
               "lumped": self.lumped}
        for role, mesh in (("casting", self.casting), ("target", self.target)):
            out[f"{role}_E_mpa"] = mesh.elastic_modulus_mpa
            out[f"{role}_nu"] = mesh.poissons_ratio
            out[f"{role}_variable_thickness"] = mesh.use_variable_thickness
            if mesh.use_variable_thickness:
                out[f"{role}_back_mesh"] = mesh.mesh_back_file
                out[f"{role}_thickness_range_mm"] = [mesh.min_thickness_mm, mesh.max_thickness_mm]
        return out


def _floats(component, tag, n, where, default=None) -> list:
    text = component.properties.get(tag)
    if text is None or text == "":
        if default is None:
            raise InputError(f"{where}: missing <{tag}>")
        return list(np.broadcast_to(np.asarray(default, dtype=float), (n,)))
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        raise InputError(f"{where} <{tag}>: {text!r} is not a list of numbers") from None
    if len(values) != n:
        raise InputError(f"{where} <{tag}>: expected {n} numbers, got {text!r}")
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"{where} <{tag}>: non-finite value in {text!r}")
    return values


def _flag(component, tag, where, default: bool) -> bool:
    text = component.properties.get(tag, "").strip().lower()
    if text == "":
        return default
    if text in ("true", "yes"):
        return True
    if text in ("false", "no"):
        return False
    raise InputError(f"{where} <{tag}>: {text!r} is not true/false")


def _mesh_settings(component, where) -> ContactMeshSettings:
    if component.kind != _JAM_MESH:
        raise InputError(f"{where}: is a {component.kind}, not a {_JAM_MESH}; pfdea.jam reproduces JAM's "
                         f"triangulated contact meshes only")
    frame = component.properties.get("socket_frame", "").strip()
    if not (frame.startswith("/bodyset/") and frame.count("/") == 2) and frame != "/ground":
        raise InputError(f"{where}: socket_frame {frame!r} is not a body; pfdea.jam needs contact meshes "
                         f"attached to a body (/bodyset/<name>)")
    variable = _flag(component, "use_variable_thickness", where, False)
    return ContactMeshSettings(
        name=component.name, body="ground" if frame == "/ground" else frame.split("/")[2],
        mesh_file=component.properties.get("mesh_file", ""),
        location_mm=_M_TO_MM * np.asarray(_floats(component, "location", 3, where, 0.0)),
        orientation_rad=np.asarray(_floats(component, "orientation", 3, where, 0.0)),
        scale_factors=np.asarray(_floats(component, "scale_factors", 3, where, 1.0)),
        elastic_modulus_mpa=_PA_TO_MPA * _floats(component, "elastic_modulus", 1, where)[0],
        poissons_ratio=_floats(component, "poissons_ratio", 1, where)[0],
        thickness_mm=_M_TO_MM * _floats(component, "thickness", 1, where, 0.0 if variable else None)[0],
        use_variable_thickness=variable,
        mesh_back_file=component.properties.get("mesh_back_file", ""),
        min_thickness_mm=_M_TO_MM * _floats(component, "min_thickness", 1, where, 0.0)[0],
        max_thickness_mm=_M_TO_MM * _floats(component, "max_thickness", 1, where, 0.0)[0])


def contact_settings(model, force: str = "pf_contact") -> ContactSettings:
    """The JAM contact settings of one ``Smith2018ArticularContactForce`` of the model.

    Parameters
    ----------
    model : pfdea.opensim.OsimModel or path
    force : str
        Name of the contact force (default ``"pf_contact"``).

    Raises
    ------
    InputError
        No contact force of that name; a contact force of another formulation (e.g. OpenSim's
        ``ElasticFoundationForce``: pfdea does not reproduce it); meshes that are not in the
        ``ContactGeometrySet`` or not ``Smith2018ContactMesh``; malformed numbers or flags; an
        ``elastic_foundation_formulation`` other than linear / nonlinear.

    Examples
    --------
    >>> from pfdea.jam import contact_settings
    >>> from pfdea.paths import knee_geometry_dir
    >>> s = contact_settings(knee_geometry_dir() / "lenhart2015.osim", "pf_contact")
    >>> s.casting.mesh_file, s.E_mpa, s.nu, s.h_mm, s.max_proximity_mm
    ('lenhart2015-R-patella-cartilage.stl', 10.0, 0.45, 6.0, 20.0)
    """
    model = read_model(model)
    if force not in model.contact_forces:
        raise InputError(f"{model.path}: no {_JAM_FORCE} named {force!r}; the model's contact forces are "
                         f"{sorted(model.contact_forces)}")
    comp = model.contact_forces[force]
    where = f"{model.path}: contact force {force!r}"
    if comp.kind != _JAM_FORCE:
        raise InputError(f"{where} is a {comp.kind}, not a {_JAM_FORCE}: another contact formulation, which "
                         f"pfdea.jam does not reproduce (it would compute something else without a word)")
    refs = {}
    for role in ("casting", "target"):
        ref = comp.properties.get(f"socket_{role}_mesh", "").strip()
        key = ref.split("/")[-1]
        if not ref.startswith("/contactgeometryset/") or key not in model.contact_meshes:
            raise InputError(f"{where}: socket_{role}_mesh {ref!r} is not a mesh of the ContactGeometrySet")
        refs[role] = _mesh_settings(model.contact_meshes[key], f"{model.path}: contact mesh {key!r}")
    formulation = comp.properties.get("elastic_foundation_formulation", "linear").strip().lower() or "linear"
    if formulation not in ("linear", "nonlinear"):
        raise InputError(f"{where}: elastic_foundation_formulation={formulation!r}; expected linear/nonlinear")
    return ContactSettings(
        name=force, casting=refs["casting"], target=refs["target"],
        min_proximity_mm=_M_TO_MM * _floats(comp, "min_proximity", 1, where, 0.0)[0],
        max_proximity_mm=_M_TO_MM * _floats(comp, "max_proximity", 1, where, 0.01)[0],
        formulation=formulation, lumped=_flag(comp, "use_lumped_contact_model", where, True),
        applies_force=_flag(comp, "appliesForce", where, True))


# ================================================================================================
# laws
# ================================================================================================
def _aggregate(E, nu):
    return (1.0 - nu) * E / ((1.0 + nu) * (1.0 - 2.0 * nu))


@dataclass(frozen=True)
class LayeredMaterial:
    """JAM's non-lumped elastic foundation: each layer its own modulus, Poisson's ratio and thickness.

    ``K_i = (1 - nu_i) E_i / ((1 + nu_i)(1 - 2 nu_i))`` of the casting (``c``) and target (``t``)
    layer; a spring of depth ``d`` between layers of thickness ``h_c`` and ``h_t`` carries

    * linear: ``p = d / (h_c / K_c + h_t / K_t)`` (two linear springs in series);
    * nonlinear: the ``p`` at which ``h_c (1 - exp(-p / K_c)) + h_t (1 - exp(-p / K_t)) = d``: each
      layer follows the log law ``p = -K_i ln(1 - d_i / h_i)`` and the depths add up to ``d``.
      Solved for all springs at once by Newton's method from ``-min(K) ln(1 - d / h)`` (a lower
      bound of the root; the residual is concave and increasing in ``p``, so the iterates rise
      monotonically to it) until the residual is at round-off.  Beyond ``d = LOG_LAW_LIMIT h``
      (``h = h_c + h_t``) the stress follows the tangent line at that point, as
      :class:`pfdea.contact.Material` does for the log law.

    With equal materials both laws are the lumped ones (``p = K d / h``, ``p = -K ln(1 - d / h)``).
    ``h = 0`` gives 0 (bone on bone; :func:`pfdea.contact.solve` reports such springs).  Used through
    :func:`pfdea.contact.solve` / :func:`pfdea.contact.solve_trajectory` like a
    :class:`~pfdea.contact.Material` (they call :meth:`spring_stress`, which both have).

    Parameters
    ----------
    E_casting, nu_casting, E_target, nu_target : float
        MPa and Poisson's ratios (checked as :class:`pfdea.contact.Material` checks them).
    formulation : {"linear", "nonlinear"}

    Examples
    --------
    >>> from pfdea.jam import LayeredMaterial
    >>> m = LayeredMaterial(5.0, 0.45, 10.0, 0.45, "nonlinear")
    >>> h, p = m.spring_stress([1.0], [2.0], [3.0])
    >>> float(h[0]), round(float(p[0]), 4)
    (5.0, 6.1297)
    >>> dc, dt = m.layer_depths(p, [2.0], [3.0])
    >>> round(float(dc[0] + dt[0]), 12)
    1.0
    """

    E_casting: float
    nu_casting: float
    E_target: float
    nu_target: float
    formulation: str = "linear"

    def __post_init__(self):
        Material(E=self.E_casting, nu=self.nu_casting)
        Material(E=self.E_target, nu=self.nu_target)
        if self.formulation not in ("linear", "nonlinear"):
            raise InputError(f"LayeredMaterial: formulation={self.formulation!r}; use 'linear' or 'nonlinear'")

    @property
    def bone(self):
        """No bone layer (JAM has none)."""
        return None

    @property
    def law(self) -> str:
        """``"linear"`` or ``"log"`` (the law of each layer)."""
        return "linear" if self.formulation == "linear" else "log"

    @property
    def K_casting(self) -> float:
        return _aggregate(self.E_casting, self.nu_casting)

    @property
    def K_target(self) -> float:
        return _aggregate(self.E_target, self.nu_target)

    def layer_depths(self, pressure, h_casting, h_target) -> tuple[np.ndarray, np.ndarray]:
        """Each layer's depth (mm) at ``pressure`` (MPa): ``h_i p / K_i`` or ``h_i (1 - exp(-p / K_i))``."""
        p = np.asarray(pressure, dtype=np.float64)
        hc, ht = np.asarray(h_casting, dtype=np.float64), np.asarray(h_target, dtype=np.float64)
        if self.formulation == "linear":
            return hc * p / self.K_casting, ht * p / self.K_target
        return -hc * np.expm1(-p / self.K_casting), -ht * np.expm1(-p / self.K_target)

    def spring_stress(self, depth, h_casting, h_target) -> tuple[np.ndarray, np.ndarray]:
        """Total thickness ``h_c + h_t`` and stress (MPa) of springs of ``depth`` (mm); 0 for ``depth <= 0``."""
        d = np.maximum(np.asarray(depth, dtype=np.float64), 0.0)
        hc, ht = np.broadcast_arrays(np.asarray(h_casting, dtype=np.float64), np.asarray(h_target, dtype=np.float64))
        d, hc, ht = np.broadcast_arrays(d, hc, ht)
        h = hc + ht
        Kc, Kt = self.K_casting, self.K_target
        compliance = hc / Kc + ht / Kt
        ok = compliance > 0
        if self.formulation == "linear":
            return h, np.divide(d, compliance, out=np.zeros(d.shape), where=ok)
        p = np.zeros(d.shape)
        d_lim = LOG_LAW_LIMIT * h
        beyond = ok & (d > d_lim)
        on = ok & (d > 0)
        target = np.where(beyond, d_lim, d)[on]
        root = self._nonlinear_root(target, hc[on], ht[on])
        p[on] = root
        if beyond.any():
            sel = beyond[on]
            e_c, e_t = np.exp(-root[sel] / Kc), np.exp(-root[sel] / Kt)
            slope = 1.0 / (hc[beyond] / Kc * e_c + ht[beyond] / Kt * e_t)
            p[beyond] = root[sel] + slope * (d[beyond] - d_lim[beyond])
        return h, p

    def _nonlinear_root(self, d, hc, ht) -> np.ndarray:
        """``p`` with ``hc (1 - exp(-p/Kc)) + ht (1 - exp(-p/Kt)) = d`` for ``0 < d < hc + ht`` (vectorised Newton)."""
        Kc, Kt = self.K_casting, self.K_target
        h = hc + ht
        p = -min(Kc, Kt) * np.log1p(-d / h)          # f(p) <= 0 here: a lower bound of the root
        tol = 16.0 * np.finfo(np.float64).eps * h      # the residual at round-off (mm)
        for _ in range(100):
            f = -hc * np.expm1(-p / Kc) - ht * np.expm1(-p / Kt) - d
            if not len(p) or (np.abs(f) <= tol).all():
                break
            p = p - f / (hc / Kc * np.exp(-p / Kc) + ht / Kt * np.exp(-p / Kt))
        return p


# ================================================================================================
# the contact pair
# ================================================================================================
def _resolve(name: str, geometry: Path | None, mesh_files: Mapping, what: str) -> Path:
    if not name:
        raise InputError(f"{what}: the model names no file")
    if name in mesh_files:
        path = Path(mesh_files[name])
        if not path.is_absolute() and geometry is not None:
            path = geometry / path
        if not path.is_file():
            raise InputError(f"mesh_files[{name!r}]: {path} is not a file ({what})")
        return path
    path = (geometry / name) if geometry is not None else Path(name)
    if not path.is_file():
        raise InputError(f"{geometry}: the model's file {name!r} ({what}) is not in this folder; give it in "
                         f"mesh_files={{{name!r}: path}}")
    return path


def _load_mesh(settings: ContactMeshSettings, path: Path, check_degenerate: bool = True):
    import trimesh
    from pfdea.mesh import load

    mesh, report = load(path, units="m", return_report=True)
    if check_degenerate and report.n_degenerate_faces_removed:
        raise InputError(f"{path}: {report.n_degenerate_faces_removed} degenerate faces; JAM keeps them, so the "
                         f"faces would no longer align with JAM's triangles; clean the mesh in both")
    T = settings.T_body_mesh
    vertices = (np.asarray(mesh.vertices) * settings.scale_factors) @ T[:3, :3].T + T[:3, 3]
    return trimesh.Trimesh(vertices, np.asarray(mesh.faces), process=False)


class ContactModel:
    """A model's JAM contact pair, ready to solve with pfdea (meshes and thickness computed once).

    Parameters
    ----------
    model : pfdea.opensim.OsimModel or path
    geometry : path, optional
        Folder holding the mesh files the model names (default: the model file's folder).
    force : str
        The ``Smith2018ArticularContactForce`` to reproduce (default ``"pf_contact"``).
    mesh_files : mapping, optional
        File names as the model writes them (``mesh_file``, ``mesh_back_file``) -> the files to
        read instead (absolute, or relative to ``geometry``), for meshes kept elsewhere or under
        other names.
    engine : {"embree", "exact"}, optional
        Ray engine of JAM's thickness rule.

    Attributes
    ----------
    settings : ContactSettings
    casting, target : pfdea.contact.Cartilage
        The casting (springs, e.g. patella) and target (e.g. femur) surfaces in their body frames
        (mm), each with JAM's per-face thickness (uniform, or JAM's variable-thickness rule).
    material : pfdea.contact.Material or LayeredMaterial
        JAM's law: lumped (mean E and nu; linear, or the log law for "nonlinear") or non-lumped.
    mesh_paths : dict
        ``{"casting": path, "target": path}`` and, with variable thickness, ``"casting_back"`` /
        ``"target_back"``: the files read.
    thickness_reports : dict
        ``{"casting": ThicknessReport, "target": ...}`` for variable-thickness meshes.
    stand_ins : dict
        The ``mesh_files`` given (model's name -> file used).

    Notes
    -----
    Refused (``InputError``), because pfdea would not compute what JAM computes: a contact force
    of another formulation, ``min_proximity > 0``, ``max_proximity <= 0``, a uniform thickness
    that is not > 0, a variable-thickness mesh without a ``mesh_back_file`` or whose back mesh is
    not found, ``min_thickness <= 0`` or ``max_thickness <= min_thickness``.  JAM's pressure is
    zero for a proximity <= 0, so ``min_proximity <= 0`` changes no pressure; springs are searched
    up to ``max_proximity`` (``max_depth_mm`` of :func:`pfdea.contact.solve`).

    Examples
    --------
    >>> from pfdea.jam import shipped_contact_model
    >>> cm = shipped_contact_model("smith2019")
    >>> round(float(cm.casting.thickness.mean()), 2), round(float(cm.target.thickness.mean()), 2)
    (2.44, 1.96)
    """

    def __init__(self, model, geometry=None, force: str = "pf_contact", mesh_files: Mapping | None = None,
                 engine: str | None = None):
        from pfdea.thickness import cartilage_thickness

        self.model = read_model(model)
        self.settings = contact_settings(self.model, force)
        s = self.settings
        geometry = Path(self.model.path).parent if geometry is None else Path(geometry)
        if not geometry.is_dir():
            raise InputError(f"geometry: {geometry} is not a folder")
        if mesh_files is None:
            mesh_files = {}
        if not isinstance(mesh_files, Mapping):
            raise InputError(f"mesh_files: expected a mapping of file names to paths, got {type(mesh_files).__name__}")
        where = f"{self.model.path}: contact force {s.name!r}"
        if s.min_proximity_mm > 0:
            raise InputError(f"{where} has min_proximity {s.min_proximity_mm / _M_TO_MM:g} m > 0; pfdea.jam "
                             f"reproduces min_proximity <= 0 only (JAM's pressure is zero for proximity <= 0 either way)")
        if not s.max_proximity_mm > 0:
            raise InputError(f"{where}: max_proximity must be > 0")
        for mesh in (s.casting, s.target):
            mwhere = f"{self.model.path}: contact mesh {mesh.name!r}"
            if mesh.use_variable_thickness:
                if not mesh.mesh_back_file:
                    raise InputError(f"{mwhere} uses variable thickness but names no mesh_back_file: JAM's thickness "
                                     f"rule needs the bone under the cartilage, so pfdea cannot reproduce it")
                if not (mesh.min_thickness_mm > 0 and mesh.max_thickness_mm > mesh.min_thickness_mm):
                    raise InputError(f"{mwhere}: min_thickness {mesh.min_thickness_mm / _M_TO_MM:g} m and max_thickness "
                                     f"{mesh.max_thickness_mm / _M_TO_MM:g} m must satisfy 0 < min < max")
            elif not mesh.thickness_mm > 0:
                raise InputError(f"{mwhere}: thickness must be > 0")
        self.material = s.material
        self.mesh_paths, self.thickness_reports = {}, {}
        self.stand_ins = dict(mesh_files)
        bodies = {}
        for role, mesh in (("casting", s.casting), ("target", s.target)):
            path = _resolve(mesh.mesh_file, geometry, mesh_files, f"contact mesh {mesh.name!r}")
            surface = _load_mesh(mesh, path)
            self.mesh_paths[role] = path
            if mesh.use_variable_thickness:
                back_path = _resolve(mesh.mesh_back_file, geometry, mesh_files,
                                     f"back mesh of contact mesh {mesh.name!r}, needed for its variable thickness")
                back = _load_mesh(mesh, back_path, check_degenerate=False)
                self.mesh_paths[f"{role}_back"] = back_path
                thickness, report = cartilage_thickness(
                    surface, back, method="jam", min_mm=mesh.min_thickness_mm, max_mm=mesh.max_thickness_mm,
                    return_report=True, engine=engine, check_plausible=False, name=mesh.name)
                self.thickness_reports[role] = report
            else:
                thickness = np.full(len(surface.faces), mesh.thickness_mm)
            bodies[role] = Cartilage(surface, thickness, name=mesh.name)
        self.casting, self.target = bodies["casting"], bodies["target"]

    def pose(self, coords, in_degrees: bool | None = None) -> np.ndarray:
        """``T_target_casting`` (mm): the casting body in the target body's frame (see
        :func:`pfdea.opensim.body_transform`)."""
        return body_transform(self.model, self.settings.target.body, self.settings.casting.body, coords, in_degrees)

    def with_material(self, material) -> "ContactModel":
        """A copy solving with another law (same meshes and thickness), e.g. to set laws side by side."""
        if not callable(getattr(material, "spring_stress", None)):
            raise InputError(f"material: expected a pfdea.contact.Material or a LayeredMaterial, "
                             f"got {type(material).__name__}")
        out = object.__new__(ContactModel)
        out.__dict__.update(self.__dict__)
        out.material = material
        return out

    def solve(self, coords=None, hit_rule: str = "first", T=None, in_degrees: bool | None = None,
              engine: str | None = None):
        """:class:`pfdea.contact.ContactResult` of one pose, in the target body's frame.

        ``coords`` is one row of coordinate values (or pass ``T = T_target_casting`` directly);
        ``hit_rule="first"`` is JAM's rule (the first hit along the ray), ``"facing"`` pfdea's
        default; ``engine`` the ray engine (see :func:`pfdea.contact.solve`).
        """
        if T is None:
            if isinstance(coords, pd.DataFrame):
                raise InputError("ContactModel.solve: coords is a table; pass one row (table.iloc[i]) or use run()")
            T = self.pose(coords, in_degrees)
        return solve(self.casting.transformed(T), self.target, self.material, method="ray",
                     max_depth_mm=self.settings.max_proximity_mm, hit_rule=hit_rule, engine=engine)

    def frame_stats(self, result) -> dict:
        """JAM's summary of one result: area, force magnitude, plain mean and max pressure, COP.

        JAM's definitions (OpenSim JAM ``Smith2018ArticularContactForce``): contact area = summed
        area of the casting triangles with pressure > 0; mean pressure = plain mean over those
        triangles (not area weighted); force = magnitude of ``sum(p A (-n_casting))``; centre of
        pressure = ``sum(p A c) / sum(p A)`` in the casting mesh's frame.  Also pfdea's
        area-weighted mean (``sum(p A) / sum(A)``).  Without contact: area, force, means and max
        are 0, the centre of pressure NaN (it does not exist).
        """
        p = result.stress
        on = p > 0
        A = result.areas
        load = p * A
        total = float(load.sum())
        force = np.linalg.norm(-(load[:, None] * result.normals).sum(axis=0))
        centres = self.casting.centers  # unposed: the casting body frame
        T_mesh_body = invert(self.settings.casting.T_body_mesh)
        centres = centres @ T_mesh_body[:3, :3].T + T_mesh_body[:3, 3]
        cop = (load @ centres) / total if total > 0 else np.full(3, np.nan)
        area = float(A[on].sum())
        return {"area_mm2": area, "force_n": float(force),
                "mean_mpa": float(p[on].mean()) if on.any() else 0.0,
                "max_mpa": float(p.max(initial=0.0)),
                "mean_area_weighted_mpa": total / area if area > 0 else 0.0,
                "force_sum_n": total, "n_contact_faces": int(on.sum()),
                "n_over_thickness": int(result.n_over_thickness),
                "cop_x_mm": float(cop[0]), "cop_y_mm": float(cop[1]), "cop_z_mm": float(cop[2])}

    def run(self, states, hit_rule: str = "first", in_degrees: bool | None = None, facets=None,
            frames=None, engine: str | None = None) -> pd.DataFrame:
        """Solve every row of a states / coordinates table: one row of :meth:`frame_stats` per frame.

        All frames go through :func:`pfdea.contact.solve_trajectory` in one call (each frame gives
        what :meth:`solve` gives; the columns have :meth:`frame_stats`'s definitions).

        Parameters
        ----------
        states : pandas.DataFrame or path
            A table from :func:`pfdea.opensim.read_storage` or :attr:`JamResults.states` (either
            column style, degrees or radians as its header says) with a ``time`` column.
        hit_rule : {"first", "facing"}
        in_degrees : bool, optional
            Override the storage's ``inDegrees``.
        facets : (n_casting_faces,) array of "medial"/"lateral", optional
            Add per-facet columns (``lateral_area_mm2``, ``lateral_mean_mpa``, ``lateral_peak_mpa``,
            ``lateral_force_n`` (sum of p A), ``lateral_cop_x_mm``.., and the same for ``medial``),
            as :func:`pfdea.facets.summarize` defines them; centres of pressure in the casting mesh
            frame, NaN where the facet carries no load.
        frames : array of int, optional
            Row positions to solve (default all).
        engine : {"embree", "exact"}, optional
            Ray engine of :func:`pfdea.contact.solve` (default: its default).

        Returns
        -------
        pandas.DataFrame
            ``frame``, ``time`` and the :meth:`frame_stats` columns; ``attrs["settings"]`` holds
            the contact settings, ``attrs["seconds"]`` the run time, ``attrs["warnings"]`` the
            states table's warnings and the trajectory's (e.g. springs deeper than
            ``max_proximity``).
        """
        table = read_storage(states) if isinstance(states, (str, Path)) else states
        if not isinstance(table, pd.DataFrame):
            raise InputError(f"states: expected a DataFrame from read_storage or a path, got {type(table).__name__}")
        if "time" not in table.columns:
            raise InputError(f"{table.attrs.get('path', 'states')}: no 'time' column")
        rows = np.arange(len(table)) if frames is None else np.asarray(frames, dtype=int)
        if len(rows) and (rows.min() < 0 or rows.max() >= len(table)):
            raise InputError(f"frames: positions must lie in 0..{len(table) - 1}")
        if facets is not None:
            facets = np.asarray(facets)
            if facets.shape != (self.casting.n_faces,):
                raise InputError(f"facets: shape {facets.shape}, expected ({self.casting.n_faces},)")
        t0 = _time.perf_counter()
        Ts = np.asarray(self.pose(table.iloc[rows], in_degrees)).reshape(len(rows), 4, 4)
        traj = solve_trajectory(self.casting, self.target, self.material, Ts, labels=facets, progress=False,
                                method="ray", max_depth_mm=self.settings.max_proximity_mm, hit_rule=hit_rule,
                                engine=engine)
        f = traj.frames
        T_mesh_body = invert(self.settings.casting.T_body_mesh)

        def in_casting_mesh(cop, force):
            """Centres of pressure from the target body frame to the casting mesh frame; NaN without load."""
            R, t = Ts[:, :3, :3], Ts[:, :3, 3]
            local = np.einsum("kji,kj->ki", R, cop - t)          # R^T (c - t): casting body frame
            local = local @ T_mesh_body[:3, :3].T + T_mesh_body[:3, 3]
            return np.where((force > 0)[:, None], local, np.nan)

        force_vec = f[["force_x_n", "force_y_n", "force_z_n"]].to_numpy()
        area = f["area_mm2"].to_numpy()
        force_sum = f["force_n"].to_numpy()
        cop = in_casting_mesh(f[["cop_x", "cop_y", "cop_z"]].to_numpy(), force_sum)
        df = pd.DataFrame({
            "frame": rows.astype(int), "time": table["time"].to_numpy(dtype=float)[rows],
            "area_mm2": area, "force_n": np.linalg.norm(force_vec, axis=1), "mean_mpa": f["mean_mpa"].to_numpy(),
            "max_mpa": f["peak_mpa"].to_numpy(),
            "mean_area_weighted_mpa": np.divide(force_sum, area, out=np.zeros_like(area), where=area > 0),
            "force_sum_n": force_sum, "n_contact_faces": f["n_faces"].to_numpy(dtype=int),
            "n_over_thickness": f["n_over_thickness"].to_numpy(dtype=int),
            "cop_x_mm": cop[:, 0], "cop_y_mm": cop[:, 1], "cop_z_mm": cop[:, 2]})
        if facets is not None:
            for facet in ("lateral", "medial"):
                part = traj.facets[traj.facets["facet"] == facet].sort_values("frame")
                fcop = in_casting_mesh(part[["cop_x", "cop_y", "cop_z"]].to_numpy(), part["force_n"].to_numpy())
                df[f"{facet}_area_mm2"] = part["area_mm2"].to_numpy()
                df[f"{facet}_mean_mpa"] = part["mean_mpa"].to_numpy()
                df[f"{facet}_peak_mpa"] = part["peak_mpa"].to_numpy()
                df[f"{facet}_force_n"] = part["force_n"].to_numpy()
                for k, axis in enumerate("xyz"):
                    df[f"{facet}_cop_{axis}_mm"] = fcop[:, k]
        df.attrs.update({"settings": self.settings.as_dict(), "hit_rule": hit_rule, "engine": traj.engine,
                         "seconds": _time.perf_counter() - t0, "states": table.attrs.get("path"),
                         "model": self.model.path, "meshes": {k: str(v) for k, v in self.mesh_paths.items()},
                         "stand_ins": {k: str(v) for k, v in self.stand_ins.items()},
                         "warnings": list(table.attrs.get("warnings", [])) + list(traj.warnings)})
        return df


def compare_hit_rules(model: ContactModel, states, frames=None, in_degrees: bool | None = None,
                      max_normal_dot: float | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """JAM's hit rule (``"first"``) against pfdea's default (``"facing"``), frame by frame and face by face.

    Parameters
    ----------
    model : ContactModel
    states : pandas.DataFrame or path
        Coordinates table (:func:`read_storage`).
    frames : array of int, optional
        Row positions (default all).
    in_degrees : bool, optional
        Override the storage's ``inDegrees``.
    max_normal_dot : float, optional
        The facing rule's threshold (default :data:`pfdea.contact.SEED_THRESHOLD`, -0.7).

    Returns
    -------
    per_frame : pandas.DataFrame
        ``frame``, ``time``, area and force (``force_n``: magnitude of the force vector) of both
        rules (``*_first``, ``*_facing``), their differences (``d_area_mm2``, ``d_force_n`` = first
        - facing) and the counts of differing faces by reason.
    per_face : pandas.DataFrame
        One row per (frame, casting face) whose spring differs: ``frame``, ``face``,
        ``depth_first_mm``, ``depth_facing_mm`` (0 = no spring), ``n_dot`` (``n_casting . n_target``
        at the first hit) and ``reason``: ``"grazing"`` (the first hit faces the casting face but
        at ``n_dot >= max_normal_dot``, refused by the facing rule), ``"back-facing"`` (the first
        hit is a triangle seen from behind, ``n_dot >= 0``: the facing rule passes through it),
        or ``"other"``.

    Examples
    --------
    >>> from pfdea.jam import ContactModel, compare_hit_rules
    >>> from pfdea.opensim import read_storage
    >>> from pfdea.paths import knee_geometry_dir
    >>> d = knee_geometry_dir()
    >>> cm = ContactModel(d / "lenhart2015.osim", d)
    >>> per_frame, per_face = compare_hit_rules(cm, read_storage(d / "passive_flexion_states.sto"), frames=[0])
    >>> int(per_frame["n_faces_differ"].iloc[0]), len(per_face)
    (0, 0)
    """
    if not isinstance(model, ContactModel):
        raise InputError(f"model: expected a ContactModel, got {type(model).__name__}")
    threshold = SEED_THRESHOLD if max_normal_dot is None else float(max_normal_dot)
    table = read_storage(states) if isinstance(states, (str, Path)) else states
    rows = np.arange(len(table)) if frames is None else np.asarray(frames, dtype=int)
    Ts = model.pose(table.iloc[rows], in_degrees)
    target_normals = model.target.normals
    per_frame, per_face = [], []
    for i, T in zip(rows, Ts):
        first = model.solve(T=T, hit_rule="first")
        facing = solve(model.casting.transformed(T), model.target, model.material, method="ray",
                       max_depth_mm=model.settings.max_proximity_mm, max_normal_dot=threshold, hit_rule="facing")
        differ = np.flatnonzero((first.in_contact != facing.in_contact) | (first.partner != facing.partner)
                                | (np.abs(first.depth - facing.depth) > 1e-9))
        n_dot = np.full(len(differ), np.nan)
        hit = first.partner[differ] >= 0
        n_dot[hit] = np.einsum("ij,ij->i", first.normals[differ[hit]], target_normals[first.partner[differ[hit]]])
        reason = np.where(n_dot >= 0, "back-facing", np.where(n_dot >= threshold, "grazing", "other"))
        sa, sb = model.frame_stats(first), model.frame_stats(facing)
        per_frame.append({"frame": int(i), "time": float(table["time"].iloc[i]),
                          "area_mm2_first": sa["area_mm2"], "area_mm2_facing": sb["area_mm2"],
                          "force_n_first": sa["force_n"], "force_n_facing": sb["force_n"],
                          "d_area_mm2": sa["area_mm2"] - sb["area_mm2"], "d_force_n": sa["force_n"] - sb["force_n"],
                          "n_faces_differ": len(differ), "n_grazing": int((reason == "grazing").sum()),
                          "n_back_facing": int((reason == "back-facing").sum()),
                          "n_other": int((reason == "other").sum())})
        for k, face in enumerate(differ):
            per_face.append({"frame": int(i), "face": int(face), "depth_first_mm": float(first.depth[face]),
                             "depth_facing_mm": float(facing.depth[face]), "n_dot": float(n_dot[k]),
                             "reason": str(reason[k])})
    columns = ["frame", "face", "depth_first_mm", "depth_facing_mm", "n_dot", "reason"]
    return pd.DataFrame(per_frame), pd.DataFrame(per_face, columns=columns)


def facet_labels(model: ContactModel, side: str | None = None) -> np.ndarray:
    """Medial / lateral label of each casting (patellar) face, from the OpenSim body axes.

    The four landmarks of :func:`pfdea.facets.patellar_frame` are taken as the extreme vertices of
    the unposed patellar articular surface along the OpenSim body axes (Y superior, Z to the
    subject's right: lateral for a right knee): superior = max Y, inferior = min Y, and
    lateral / medial = max / min Z (right knee) or min / max Z (left knee); the division plane
    is then the seed's (App. B.1.3).  This is a reproducible stand-in for landmarks picked by
    hand.

    Parameters
    ----------
    model : ContactModel
    side : {"R", "L"}, optional
        Default from the casting body's name (``*_r`` / ``*_l``).

    Examples
    --------
    >>> from pfdea.jam import ContactModel, facet_labels
    >>> from pfdea.paths import knee_geometry_dir
    >>> d = knee_geometry_dir()
    >>> labels = facet_labels(ContactModel(d / "lenhart2015.osim", d))
    >>> sorted(set(labels.tolist())), len(labels)
    (['lateral', 'medial'], 6052)
    """
    from pfdea.facets import label_facets, patellar_frame

    if not isinstance(model, ContactModel):
        raise InputError(f"model: expected a ContactModel, got {type(model).__name__}")
    body = model.settings.casting.body
    if side is None:
        if body.lower().endswith("_r"):
            side = "R"
        elif body.lower().endswith("_l"):
            side = "L"
        else:
            raise InputError(f"facet_labels: cannot tell the side from body {body!r}; pass side='R' or 'L'")
    v = np.asarray(model.casting.surface.vertices)
    sup, inf = v[np.argmax(v[:, 1])], v[np.argmin(v[:, 1])]
    right, left = v[np.argmax(v[:, 2])], v[np.argmin(v[:, 2])]
    lat, med = (right, left) if side == "R" else (left, right)
    frame = patellar_frame(sup, inf, med, lat, side=side)
    return label_facets(model.casting, frame, side=side)


def _jam_columns(forces: pd.DataFrame, force: str, casting_mesh: str = "casting") -> dict:
    """JAM output column names of one contact force's casting mesh (``<force>.casting.total.*``,
    ``<force>.casting.*`` as the ForceReporter writes them, or ``<force>.<mesh name>.total.*`` as
    :func:`read_jam_h5` names JAM's HDF5 outputs)."""
    source = forces.attrs.get("path", "forces")
    wanted = ("contact_area", "mean_pressure", "max_pressure", "contact_force_x", "contact_force_y",
              "contact_force_z", "center_of_pressure_x", "center_of_pressure_y", "center_of_pressure_z")
    for prefix in (f"{force}.casting.total.", f"{force}.casting.", f"{force}.{casting_mesh}.total."):
        if all(prefix + w in forces.columns for w in wanted[:6]):
            return {w: prefix + w for w in wanted if prefix + w in forces.columns}
    raise InputError(f"{source}: no JAM contact outputs of {force!r} (expected columns such as "
                     f"{force}.casting.total.contact_area, .mean_pressure, .max_pressure, .contact_force_x/y/z)")


def compare_with_jam(states, forces, model, geometry, force: str = "pf_contact",
                     hit_rule: str = "first", engine: str | None = None) -> pd.DataFrame:
    """pfdea's contact on every frame of a JAM forward simulation, beside JAM's own outputs.

    Each frame of ``states`` poses the model's casting mesh on its target mesh (the joints between
    their bodies, :func:`pfdea.opensim.body_transform`); :func:`pfdea.contact.solve` computes the
    springs with the model's contact settings (:func:`contact_settings`: meshes, JAM's law and
    thickness, proximity range) and JAM's hit rule; the results are summarised with JAM's
    definitions (:meth:`ContactModel.frame_stats`).  JAM's values are read from the forces table and
    converted to mm^2, N and MPa.  Nothing here is specific to one motion: any JAM simulation of the
    model (forward, COMAK) with its states and contact outputs can be given.

    Parameters
    ----------
    states : pandas.DataFrame or path
        JAM's ``*_states.sto`` (or any coordinates table) read by :func:`pfdea.opensim.read_storage`,
        or :attr:`JamResults.states` of JAM's HDF5 file (:func:`read_jam_h5`).
    forces : pandas.DataFrame or path
        JAM's ``*_ForceReporter_forces.sto`` with the contact force's outputs, same frames, or
        :attr:`JamResults.forces`.
    model : OsimModel, path or ContactModel
        The model; a :class:`ContactModel` (meshes already loaded) is used as it is.
    geometry : path or None
        Folder holding the model's mesh files (not used when ``model`` is a ContactModel; None: the
        model file's folder).
    force : str
        Contact force to reproduce (default ``"pf_contact"``; must match a given ContactModel).
    hit_rule : {"first", "facing"}
        ``"first"`` (JAM's); ``"facing"`` gives pfdea's default for comparison.
    engine : {"embree", "exact"}, optional
        Ray engine of :func:`pfdea.contact.solve` (default: its default).

    Returns
    -------
    pandas.DataFrame
        One row per frame: ``frame``, ``time``, pfdea's ``area_mm2``, ``force_n`` (magnitude of the
        force vector), ``mean_mpa`` (plain mean over faces with pressure > 0), ``max_mpa``,
        ``mean_area_weighted_mpa`` (pfdea's), ``force_sum_n``, ``n_contact_faces``,
        ``n_over_thickness``, ``cop_x_mm``.. (casting mesh frame); JAM's ``jam_area_mm2``,
        ``jam_force_n``, ``jam_mean_mpa``, ``jam_max_mpa``, ``jam_cop_x_mm``..; when the forces
        table also holds the target mesh's outputs (:func:`read_jam_h5`), ``jam_force_target_n`` and
        ``jam_consistent`` (the two meshes' force magnitudes within :data:`JAM_CONSISTENCY_TOL`);
        attrs: settings, sources, run time (``attrs["seconds"]``) and ``warnings``.

    Raises
    ------
    InputError
        Files that cannot be read, frames whose times differ between the two files, a forces file
        without the contact force's outputs, and everything :class:`ContactModel` refuses.

    Warns
    -----
    JamWarning
        JAM's output is not consistent on some frames (``jam_consistent`` False; also in
        ``attrs["warnings"]``).

    Examples
    --------
    >>> from pfdea.jam import compare_with_jam, relative_errors
    >>> from pfdea.opensim import read_storage
    >>> from pfdea.paths import knee_geometry_dir
    >>> d = knee_geometry_dir()
    >>> st = read_storage(d / "passive_flexion_states.sto").iloc[[0, 250]]
    >>> fo = read_storage(d / "passive_flexion_ForceReporter_forces.sto").iloc[[0, 250]]
    >>> cmp = compare_with_jam(st, fo, d / "lenhart2015.osim", d)
    >>> bool((relative_errors(cmp).abs().max() < 0.005).all())
    True
    """
    states = read_storage(states) if isinstance(states, (str, Path)) else states
    forces = read_storage(forces) if isinstance(forces, (str, Path)) else forces
    for name, table in (("states", states), ("forces", forces)):
        if not isinstance(table, pd.DataFrame):
            raise InputError(f"{name}: expected a DataFrame from read_storage or a path, got {type(table).__name__}")
        if "time" not in table.columns:
            raise InputError(f"{table.attrs.get('path', name)}: no 'time' column")
    if len(states) != len(forces) or not np.allclose(states["time"].to_numpy(), forces["time"].to_numpy(),
                                                     rtol=0, atol=1e-9):
        raise InputError(f"{states.attrs.get('path', 'states')} and {forces.attrs.get('path', 'forces')}: the "
                         f"frames differ ({len(states)} vs {len(forces)} rows, or different times)")
    contact = model if isinstance(model, ContactModel) else ContactModel(model, geometry, force)
    cols = _jam_columns(forces, force, contact.settings.casting.name)
    if contact.settings.name != force:
        raise InputError(f"compare_with_jam: the ContactModel reproduces {contact.settings.name!r}, not {force!r}")
    df = contact.run(states, hit_rule=hit_rule, engine=engine)
    jam_f = np.linalg.norm(forces[[cols[f"contact_force_{c}"] for c in "xyz"]].to_numpy(dtype=float), axis=1)
    df["jam_area_mm2"] = _M2_TO_MM2 * forces[cols["contact_area"]].to_numpy(dtype=float)
    df["jam_force_n"] = jam_f
    df["jam_mean_mpa"] = _PA_TO_MPA * forces[cols["mean_pressure"]].to_numpy(dtype=float)
    df["jam_max_mpa"] = _PA_TO_MPA * forces[cols["max_pressure"]].to_numpy(dtype=float)
    for c in "xyz":
        key = f"center_of_pressure_{c}"
        df[f"jam_cop_{c}_mm"] = _M_TO_MM * forces[cols[key]].to_numpy(dtype=float) if key in cols else np.nan
    # JAM's outputs for the other mesh of the contact, when the table has them (JAM's HDF5 results): the
    # two sides carry equal and opposite loads, so a frame where their force magnitudes disagree is not
    # what one pose gives (JamResults.consistency); it is flagged, never dropped
    other = [f"{force}.{contact.settings.target.name}.total.contact_force_{c}" for c in "xyz"]
    if all(col in forces.columns for col in other):
        target_f = np.linalg.norm(forces[other].to_numpy(dtype=float), axis=1)
        diff = np.divide(target_f, jam_f, out=np.full(len(jam_f), np.inf), where=jam_f > 0) - 1.0
        diff[(jam_f == 0) & (target_f == 0)] = 0.0
        df["jam_force_target_n"] = target_f
        df["jam_consistent"] = np.abs(diff) <= JAM_CONSISTENCY_TOL
        bad = df.loc[~df["jam_consistent"], "frame"].tolist()
        if bad:
            note = (f"{forces.attrs.get('path', 'forces')}: on {len(bad)} frame(s) {bad[:10]} JAM's two meshes of "
                    f"{force!r} report force magnitudes more than {100 * JAM_CONSISTENCY_TOL:g} % apart: JAM's output "
                    f"there is not what one pose gives (column jam_consistent)")
            warnings.warn(note, JamWarning, stacklevel=2)
            df.attrs["warnings"] = list(df.attrs.get("warnings", [])) + [note]
    df.attrs["forces"] = forces.attrs.get("path")
    df.attrs["jam_columns"] = cols
    return df


def relative_errors(comparison: pd.DataFrame) -> pd.DataFrame:
    """``pfdea / JAM - 1`` of the four compared quantities, on the frames where JAM reports contact.

    Parameters
    ----------
    comparison : pandas.DataFrame
        From :func:`compare_with_jam`.

    Returns
    -------
    pandas.DataFrame
        Columns ``area_mm2``, ``force_n``, ``mean_mpa``, ``max_mpa`` (fractions, not %), indexed by
        ``frame``; frames where JAM's contact area is 0 are left out (no relative error exists).

    Examples
    --------
    >>> import pandas as pd
    >>> from pfdea.jam import relative_errors
    >>> c = pd.DataFrame({"frame": [0, 1], "area_mm2": [10.1, 0], "jam_area_mm2": [10.0, 0],
    ...                   "force_n": [2, 0], "jam_force_n": [2, 0], "mean_mpa": [1, 0],
    ...                   "jam_mean_mpa": [1, 0], "max_mpa": [1, 0], "jam_max_mpa": [1, 0]})
    >>> relative_errors(c).round(4).to_dict("list")
    {'area_mm2': [0.01], 'force_n': [0.0], 'mean_mpa': [0.0], 'max_mpa': [0.0]}
    """
    missing = [c for k, v in JAM_QUANTITIES.items() for c in (k, v) if c not in comparison.columns]
    if missing:
        raise InputError(f"comparison: missing columns {missing} (expected the table of compare_with_jam)")
    on = comparison["jam_area_mm2"].to_numpy(dtype=float) > 0
    sub = comparison[on]
    out = pd.DataFrame({k: sub[k].to_numpy(dtype=float) / sub[v].to_numpy(dtype=float) - 1.0
                        for k, v in JAM_QUANTITIES.items()},
                       index=sub["frame"] if "frame" in sub.columns else sub.index)
    return out


# ================================================================================================
# JAM's HDF5 results
# ================================================================================================
#: HDF5 dataset of a mesh's outputs -> (column suffix, number of components); the first four are required.
_H5_OUTPUTS = {"total_contact_area": ("contact_area", 1), "total_mean_pressure": ("mean_pressure", 1),
               "total_max_pressure": ("max_pressure", 1), "total_contact_force": ("contact_force", 3),
               "total_center_of_pressure": ("center_of_pressure", 3), "total_contact_moment": ("contact_moment", 3)}
_H5_REQUIRED = ("total_contact_area", "total_mean_pressure", "total_max_pressure", "total_contact_force")


@dataclass(frozen=True)
class JamResults:
    """JAM's HDF5 analysis output of one simulation, as pfdea tables (:func:`read_jam_h5`).

    Attributes
    ----------
    path : str
    model_name : str
        The model group of the file (e.g. ``"smith2019"``).
    states : pandas.DataFrame
        ``time`` and every coordinate's value (plain column style, e.g. ``pf_flex_r``), in the file's
        units (rotations in degrees, translations in metres): the form
        :func:`pfdea.opensim.read_storage` gives, ``attrs["in_degrees"]`` set.
    forces : pandas.DataFrame
        ``time`` and, for every ``Smith2018ArticularContactForce`` and each of its meshes, JAM's
        outputs in SI units as ``<force>.<mesh>.total.contact_area``, ``.mean_pressure``,
        ``.max_pressure``, ``.contact_force_x/y/z``, ``.center_of_pressure_x/y/z``,
        ``.contact_moment_x/y/z``: the form :func:`compare_with_jam` takes.
    convergence : pandas.DataFrame or None
        The solver's own record (``comak/``: ``time``, ``converged``, ``iterations``,
        ``max_udot_error``, on the solver's time points), None when the file has none.
    contact_meshes : dict
        ``{force: (mesh, ...)}`` of the contact outputs found.
    """

    path: str
    model_name: str
    states: pd.DataFrame = field(repr=False)
    forces: pd.DataFrame = field(repr=False)
    convergence: pd.DataFrame | None = field(repr=False)
    contact_meshes: dict = field(repr=False)

    def consistency(self, force: str = "pf_contact", casting: str | None = None, target: str | None = None,
                    tol: float = JAM_CONSISTENCY_TOL) -> pd.DataFrame:
        """Is JAM's output of a contact force consistent with itself, frame by frame?

        The two meshes of one contact carry equal and opposite loads, so the total force
        magnitudes JAM reports for them should agree (up to the difference of two triangulations,
        about 1 % on the shipped walking run).  A frame where they differ by more than ``tol`` is
        not what one pose gives: it is flagged ``consistent = False``.  The solver's convergence at
        the nearest of its own time points is added (``converged``, ``iterations``,
        ``max_udot_error``; NaN without a record): a frame may be consistent without the solver
        having converged there, and the reverse.

        Parameters
        ----------
        force : str
        casting, target : str, optional
            Mesh names (default the force's two meshes in file order).
        tol : float
            Largest relative difference of the two force magnitudes (default
            :data:`JAM_CONSISTENCY_TOL`).

        Returns
        -------
        pandas.DataFrame
            ``frame``, ``time``, ``force_<casting>_n``, ``force_<target>_n``, ``force_difference``
            (``|F_t| / |F_c| - 1``), ``area_<casting>_mm2``, ``area_<target>_mm2``, ``consistent``
            and the solver columns.
        """
        if force not in self.contact_meshes:
            raise InputError(f"{self.path}: no contact outputs of {force!r}; the file has {sorted(self.contact_meshes)}")
        meshes = self.contact_meshes[force]
        if len(meshes) != 2 and (casting is None or target is None):
            raise InputError(f"{self.path}: {force!r} has outputs for {list(meshes)}; name casting= and target=")
        casting = meshes[0] if casting is None else casting
        target = meshes[1] if target is None else target
        f = self.forces
        mags, areas = {}, {}
        for mesh in (casting, target):
            prefix = f"{force}.{mesh}.total."
            if prefix + "contact_area" not in f.columns:
                raise InputError(f"{self.path}: no outputs of mesh {mesh!r} of {force!r}; it has {list(meshes)}")
            mags[mesh] = np.linalg.norm(f[[prefix + f"contact_force_{c}" for c in "xyz"]].to_numpy(), axis=1)
            areas[mesh] = _M2_TO_MM2 * f[prefix + "contact_area"].to_numpy()
        fc, ft = mags[casting], mags[target]
        both_zero = (fc == 0) & (ft == 0)
        diff = np.divide(ft, fc, out=np.full(len(fc), np.inf), where=fc > 0) - 1.0
        diff[both_zero] = 0.0
        out = pd.DataFrame({"frame": np.arange(len(f)), "time": f["time"].to_numpy(),
                            f"force_{casting}_n": fc, f"force_{target}_n": ft, "force_difference": diff,
                            f"area_{casting}_mm2": areas[casting], f"area_{target}_mm2": areas[target],
                            "consistent": np.abs(diff) <= tol})
        conv = self.convergence
        if conv is not None and len(conv):
            ct = conv["time"].to_numpy()
            nearest = np.abs(ct[None, :] - out["time"].to_numpy()[:, None]).argmin(axis=1)
            for col in ("converged", "iterations", "max_udot_error"):
                out[col] = conv[col].to_numpy()[nearest] if col in conv.columns else np.nan
        else:
            for col in ("converged", "iterations", "max_udot_error"):
                out[col] = np.nan
        return out


def _h5_1d(dset, n, where):
    import h5py

    if not isinstance(dset, h5py.Dataset):
        raise InputError(f"{where}: is a group, expected a dataset of {n} numbers")
    if dset.shape != (n,) or dset.dtype.kind not in "fiub":
        raise InputError(f"{where}: shape {dset.shape} ({dset.dtype}), expected ({n},) numbers like 'time'")
    return np.asarray(dset[()], dtype=np.float64)


def read_jam_h5(path, in_degrees: bool = True) -> JamResults:
    """Read JAM's HDF5 analysis output (coordinates, contact outputs, solver record) with h5py.

    The layout (OpenSim JAM's MATLAB analysis, e.g. a COMAK walking run): ``time`` (n,);
    ``<model>/coordinateset/<coord>/value`` (n,) for every coordinate; ``<model>/forceset/
    Smith2018ArticularContactForce/<force>/<mesh>/total_contact_area``, ``total_mean_pressure``,
    ``total_max_pressure`` (n,), ``total_contact_force`` (n, 3), and optionally
    ``total_center_of_pressure`` and ``total_contact_moment`` (n, 3); optionally ``comak/`` with
    ``time``, ``converged``, ``iterations``, ``max_udot_error`` on the solver's own time points.
    Other groups (ligaments, muscles, ``regional_*`` outputs) are left alone.  Nothing in the file
    names a model: ``<model>`` is the one top-level group holding ``coordinateset`` and ``forceset``.

    Parameters
    ----------
    path : str or pathlib.Path
    in_degrees : bool
        Are the rotational coordinates in degrees?  JAM's analysis writes degrees (and metres); the
        file does not record it, so it is stated here (``states.attrs["in_degrees"]``).

    Returns
    -------
    JamResults
        ``compare_with_jam(r.states, r.forces, model, None)`` sets pfdea beside JAM.

    Raises
    ------
    InputError
        A missing file, a file that is not HDF5, and a file that is not JAM's layout: no ``time``,
        no model group or several, no ``coordinateset`` values or no
        ``Smith2018ArticularContactForce`` outputs, datasets missing or of the wrong shape (naming
        the dataset).

    Examples
    --------
    >>> from pfdea.datasets import data_path
    >>> from pfdea.jam import read_jam_h5
    >>> r = read_jam_h5(data_path("jam_resources", "smith2019_walking_0.h5"))
    >>> r.model_name, r.states.shape, r.contact_meshes["pf_contact"]
    ('smith2019', (101, 65), ('femur_cartilage', 'patella_cartilage'))
    >>> round(float(r.states["pf_flex_r"].iloc[0]), 2), r.states.attrs["in_degrees"]
    (7.91, True)
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    if not h5py.is_hdf5(path):
        raise InputError(f"{path}: not an HDF5 file (JAM's analysis output is HDF5)")
    if not isinstance(in_degrees, (bool, np.bool_)):
        raise InputError(f"in_degrees={in_degrees!r}: use True or False")
    try:
        h5 = h5py.File(path, "r")
    except OSError as err:
        raise InputError(f"{path}: cannot be opened as HDF5 ({err})") from None
    with h5:
        if "time" not in h5:
            raise InputError(f"{path}: no 'time' dataset at the top level: not JAM's analysis layout")
        tdset = h5["time"]
        if not isinstance(tdset, h5py.Dataset) or tdset.ndim != 1 or tdset.shape[0] == 0:
            raise InputError(f"{path}: 'time' must be a non-empty 1-D dataset, got "
                             f"{getattr(tdset, 'shape', 'a group')}")
        n = tdset.shape[0]
        time = _h5_1d(tdset, n, f"{path}: time")
        if not np.isfinite(time).all() or (np.diff(time) <= 0).any():
            raise InputError(f"{path}: 'time' must be finite and increasing")
        groups = [k for k in h5 if isinstance(h5[k], h5py.Group) and "coordinateset" in h5[k] and "forceset" in h5[k]]
        if len(groups) != 1:
            raise InputError(f"{path}: expected one model group holding 'coordinateset' and 'forceset', found "
                             f"{groups or 'none'} (top level: {sorted(h5)})")
        name = groups[0]
        cset = h5[f"{name}/coordinateset"]
        coords = {}
        for coord in cset:
            where = f"{path}: {name}/coordinateset/{coord}"
            if not isinstance(cset[coord], h5py.Group) or "value" not in cset[coord]:
                raise InputError(f"{where}: no 'value' dataset")
            coords[coord] = _h5_1d(cset[coord]["value"], n, f"{where}/value")
        if not coords:
            raise InputError(f"{path}: {name}/coordinateset holds no coordinates")
        fgroup = h5[f"{name}/forceset"].get(_JAM_FORCE)
        if fgroup is None or not isinstance(fgroup, h5py.Group) or not len(fgroup):
            raise InputError(f"{path}: no JAM contact outputs ({name}/forceset/{_JAM_FORCE}/<force>/<mesh>/...)")
        outputs, meshes = {"time": time}, {}
        for force in fgroup:
            meshes[force] = tuple(m for m in fgroup[force] if isinstance(fgroup[force][m], h5py.Group))
            if not meshes[force]:
                raise InputError(f"{path}: {name}/forceset/{_JAM_FORCE}/{force} holds no mesh outputs")
            for mesh in meshes[force]:
                g = fgroup[force][mesh]
                where = f"{path}: {name}/forceset/{_JAM_FORCE}/{force}/{mesh}"
                for key, (suffix, k) in _H5_OUTPUTS.items():
                    if key not in g:
                        if key in _H5_REQUIRED:
                            raise InputError(f"{where}: no {key!r} dataset")
                        continue
                    dset = g[key]
                    column = f"{force}.{mesh}.total.{suffix}"
                    if k == 1:
                        outputs[column] = _h5_1d(dset, n, f"{where}/{key}")
                    else:
                        if not isinstance(dset, h5py.Dataset) or dset.shape != (n, 3) or dset.dtype.kind not in "fiu":
                            raise InputError(f"{where}/{key}: shape {getattr(dset, 'shape', 'a group')}, expected "
                                             f"({n}, 3) numbers")
                        values = np.asarray(dset[()], dtype=np.float64)
                        for j, c in enumerate("xyz"):
                            outputs[f"{column}_{c}"] = values[:, j]
        convergence = None
        if "comak" in h5 and isinstance(h5["comak"], h5py.Group):
            comak = h5["comak"]
            if "time" not in comak:
                raise InputError(f"{path}: comak/ has no 'time' dataset")
            m = comak["time"].shape[0] if comak["time"].ndim == 1 else -1
            if m <= 0:
                raise InputError(f"{path}: comak/time must be a non-empty 1-D dataset")
            record = {"time": _h5_1d(comak["time"], m, f"{path}: comak/time")}
            for key in ("converged", "iterations", "max_udot_error"):
                if key in comak:
                    record[key] = _h5_1d(comak[key], m, f"{path}: comak/{key}")
            convergence = pd.DataFrame(record)
    states = pd.DataFrame({"time": time, **coords})
    states.attrs.update({"path": str(path), "name": name, "header": {}, "header_lines": [],
                         "in_degrees": bool(in_degrees), "column_style": "plain", "warnings": [],
                         "units": {"rotations": "deg" if in_degrees else "rad", "translations": "m"}})
    forces = pd.DataFrame(outputs)
    forces.attrs.update({"path": str(path), "name": name, "warnings": []})
    return JamResults(path=str(path), model_name=name, states=states, forces=forces, convergence=convergence,
                      contact_meshes=meshes)


# ================================================================================================
# the shipped models
# ================================================================================================
def shipped_contact_model(name: str, force: str = "pf_contact", engine: str | None = None) -> ContactModel:
    """A shipped JAM model's contact pair, ready to solve, with the stand-in surfaces of its SOURCE note.

    Parameters
    ----------
    name : {"lenhart2015_2020", "lenhart2015", "smith2019"}
        ``"lenhart2015_2020"``: the 2020 release shipped in ``pfdea/data/lenhart2015`` (uniform
        3 mm + 3 mm, E = 10 MPa, linear, lumped).  ``"lenhart2015"``: the current Lenhart model
        (nonlinear, not lumped, variable thickness); ``"smith2019"``: the smith2019 knee (linear,
        lumped, variable thickness), both from ``pfdea/data/jam_resources`` (SOURCE.md there).  Their
        femoral back mesh (``*-R-femur-bone.stl``) is not shipped: the femoral subchondral bone
        patch stands for it (femoral rim faces beyond the patch get JAM's miss rule, the minimum
        thickness); smith2019's patellar files are byte-identical to lenhart2015's and its femoral
        cartilage is the same knee's (the shipped lenhart2015 surface stands for it).
    force : str
        Contact force (default ``"pf_contact"``).
    engine : {"embree", "exact"}, optional
        Ray engine of the thickness rule.

    Returns
    -------
    ContactModel
        ``stand_ins`` lists the substituted files.

    Examples
    --------
    >>> from pfdea.jam import shipped_contact_model
    >>> cm = shipped_contact_model("lenhart2015")
    >>> cm.settings.formulation, cm.settings.lumped, type(cm.material).__name__
    ('nonlinear', False, 'LayeredMaterial')
    >>> sorted(cm.stand_ins)
    ['lenhart2015-R-femur-bone.stl']
    """
    from pfdea.datasets import data_path
    from pfdea.paths import knee_geometry_dir

    if name not in SHIPPED_MODELS:
        raise InputError(f"name={name!r}: the shipped models are {sorted(SHIPPED_MODELS)}")
    folder, osim = SHIPPED_MODELS[name]
    knee = knee_geometry_dir()
    model_path = knee / osim if folder == "lenhart2015" else data_path(folder, osim)
    mesh_files = {k: knee / v for k, v in _STAND_INS.get(name, {}).items()}
    return ContactModel(model_path, knee, force=force, mesh_files=mesh_files, engine=engine)
