"""Appendix C and kinematic uncertainty: how the DEA's facet stresses depend on its inputs.

The dissertation (Gustafson 2017, Appendix C) varied the spring modulus E (0.5-4 MPa, Figure C.1)
and Poisson's ratio v (Figure C.2) at several knee positions and expected stress to be linear in E
(the springs are a linear elastic foundation) and to grow non-linearly with v. This module does the
same on a specimen folder (the synthetic phantom by default) and adds what the text only discusses:

* **material sweeps**: E and v at several positions; the linearity in E as numbers (slope,
  intercept, R^2 and the spread of stress / E, which is constant to machine precision for the
  linear law) and the v-dependence against the aggregate modulus
  ``K(v) = (1 - v) E / ((1 + v)(1 - 2 v))`` (stress / K is independent of v);
* **model variants**: linear vs log spring law (Eq. 4.10, App. B.1.6) and the seed's contact search
  vs the exact ray method, at the base material (E = 1 MPa, v = 0.42, seed 4.1.1.3);
* **kinematic uncertainty**: the patellar pose relative to the femur is perturbed by the precision
  of the biplane X-ray (DSX) system the seed quotes (5.1.2.4: better than 0.1-0.7 mm and
  0.4-0.9 degrees) in a seeded Monte Carlo, giving 2.5-97.5 % bands of facet mean / peak stress
  and force, and one-axis central differences give the % change per mm and per degree (the seed,
  citing Fregly et al., notes that +/- 0.1 mm of kinematic error changed a displacement-driven
  model's contact by up to 200 %).

Perturbations are rigid motions of the patella in the femoral anatomical frame
(:func:`pfdea.frames.anatomical_frame`: x medial-lateral to the subject's right, y anterior,
z superior): a rotation vector with components (rx, ry, rz) about axes through the posed
patellar-frame origin, then a translation (dx, dy, dz) along the same axes.

Every table is tidy (one row per position, variant, facet, ...) and :func:`run` saves them all
with provenance.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pfdea.contact import ContactResult, Material
from pfdea.aims import validation as _validation
from pfdea.aims.tables import StudyTables, as_dataframes, merge_parameters
from pfdea.errors import InputError
from pfdea.paths import PROCESSED, RAW

__all__ = ["SPECIMEN", "POSITIONS", "MC_POSITIONS", "E_VALUES", "NU_VALUES", "BASE_MATERIAL",
           "DSX_PRECISION", "METRICS", "PERTURBATION_AXES", "load_specimen", "position_pose",
           "position_poses", "solve_pose", "facet_summary", "material_sweep", "linearity_in_E",
           "poisson_effect", "model_variants", "perturbation", "draw_perturbations",
           "kinematic_monte_carlo", "femoral_axes", "patella_centre", "perturbed_summaries", "confidence_bands", "kinematic_uncertainty", "uncertainty_bands", "ratio_bands", "MC_METHODS", "pose_sensitivity", "displacement_sensitivity",
           "published_comparison", "table_c", "study_tables", "build", "DEFAULTS", "plot_material_sweep", "plot_bands", "run"]

#: Specimen folder (under ``<raw>/specimens``) the appendix is run on.
SPECIMEN = "specimen_1"
#: Positions of the material sweeps and model variants (0, 30, 60 degrees neutral, 15 IR5).
POSITIONS = ("0_neutral", "30_neutral", "60_neutral", "15_ir5")
#: Positions of the kinematic Monte Carlo (kept to two so the notebook stays under 3 minutes).
MC_POSITIONS = ("0_neutral", "15_ir5")
#: Contact methods of the kinematic Monte Carlo: the exact ray method and the seed's search.
MC_METHODS = ("ray", "seed")
#: Elastic moduli of Figure C.1 (MPa).
E_VALUES = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)
#: Poisson's ratios of Figure C.2 (0.3 to 0.49; 0.42 is the seed's value).
NU_VALUES = (0.30, 0.35, 0.40, 0.42, 0.45, 0.47, 0.49)
#: The seed's spring material (4.1.1.3: E = 1 MPa, v = 0.42, linear law).
BASE_MATERIAL = _validation.BASE_MATERIAL
#: DSX measurement precision quoted by the seed (5.1.2.4), per axis, as standard deviations:
#: the best ("lower") and worst ("upper") ends of "better than 0.1-0.7 mm and 0.4-0.9 degrees".
DSX_PRECISION = {"lower": {"sd_mm": 0.1, "sd_deg": 0.4}, "upper": {"sd_mm": 0.7, "sd_deg": 0.9}}
#: Facet outcomes every table reports.
METRICS = ("area_mm2", "mean_mpa", "peak_mpa", "force_n")
#: Perturbation components: translations (mm) then rotations (degrees), femoral anatomical axes.
PERTURBATION_AXES = ("dx_mm", "dy_mm", "dz_mm", "rx_deg", "ry_deg", "rz_deg")

_SUMMARY_COLUMNS = ["facet", *METRICS, "n_faces"]


# ------------------------------------------------------------------------------------ inputs
def load_specimen(raw_dir=RAW, specimen: str = SPECIMEN):
    """Read one specimen folder ``<raw_dir>/specimens/<specimen>`` as a JointModel.

    Examples
    --------
    >>> from pfdea.synth.example import example_raw_dir
    >>> raw = example_raw_dir()
    >>> load_specimen(raw).name
    'specimen_1'
    """
    from pfdea.aims import validation

    folder = Path(raw_dir) / "specimens" / str(specimen)
    if not folder.is_dir():
        raise InputError(f"{folder}: specimen folder not found; write the phantom with `pfdea phantom`")
    return validation.load_specimen(folder)


def _trial_dir(model, position: str, trial: int) -> Path:
    if model.path is None:
        raise InputError(f"model {model.name!r}: was not read from a folder (use JointModel.from_directory)")
    folder = Path(model.path) / "positions" / str(position) / f"trial_{int(trial)}"
    if not folder.is_dir():
        have = sorted(p.name for p in (Path(model.path) / "positions").glob("*"))
        raise InputError(f"{folder}: position {position!r} trial {trial} not found (positions: {have})")
    return folder


def position_pose(model, position: str, trial: int = 1) -> np.ndarray:
    """``T_femur_patella`` of one position from its digitised registration cubes (seed Eq. 4.5), by
    :func:`pfdea.aims.validation.position_pose` (the posing step of :func:`pfdea.aims.validation.solve_position`).

    Parameters
    ----------
    model : pfdea.model.JointModel
        Read from a specimen folder (with ``blocks_mr.csv``).
    position : str
        Position folder name, e.g. ``"0_neutral"``.
    trial : int
        Trial number (the seed modelled one trial per position).

    Examples
    --------
    >>> from pfdea.frames import is_rigid
    >>> from pfdea.synth.example import example_raw_dir
    >>> is_rigid(position_pose(load_specimen(example_raw_dir()), "0_neutral"))
    True
    """
    from pfdea.aims import validation

    return validation.position_pose(model, _trial_dir(model, position, trial))["T_femur_patella"]


def position_poses(model, positions=POSITIONS, trial: int = 1) -> dict:
    """``{position: T_femur_patella}`` for several positions (see :func:`position_pose`).

    Examples
    --------
    >>> from pfdea.synth.example import example_raw_dir
    >>> raw = example_raw_dir()
    >>> sorted(position_poses(load_specimen(raw), ["0_neutral", "15_ir5"]))
    ['0_neutral', '15_ir5']
    """
    if isinstance(positions, str) or len(positions) == 0:
        raise InputError(f"positions: expected a non-empty list of position names, got {positions!r}")
    return {p: position_pose(model, p, trial) for p in positions}


# ------------------------------------------------------------------------------------ solving
def solve_pose(model, T_femur_patella, material: Material | None = None, method: str = "ray") -> ContactResult:
    """Contact of the patella posed by ``T_femur_patella`` against the femur (femoral MR frame), by
    :func:`pfdea.aims.validation.solve_pose` (the step of :func:`pfdea.aims.validation.solve_position`).

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.synth.specimens import specimen, pf_pose
    >>> m = specimen(1, edge_mm=2.0)
    >>> res = solve_pose(m, pf_pose(m.shape, 30)["T_femur_patella"])
    >>> bool(res.force_n > 0)
    True
    """
    from pfdea.aims import validation

    return validation.solve_pose(model, T_femur_patella, BASE_MATERIAL if material is None else material, method)


def facet_summary(model, result: ContactResult) -> pd.DataFrame:
    """Per-facet area, mean / peak stress and force (:func:`pfdea.facets.summarize`) of a result.

    Adds ``n_over_thickness``: faces whose spring is deeper than the two cartilages (flagged by
    :func:`pfdea.contact.solve`; such springs can dominate the peak).

    Examples
    --------
    >>> from pfdea.synth.specimens import specimen, pf_pose
    >>> m = specimen(1, edge_mm=2.0)
    >>> s = facet_summary(m, solve_pose(m, pf_pose(m.shape, 30)["T_femur_patella"]))
    >>> s.facet.tolist()
    ['lateral', 'medial', 'total']
    """
    from pfdea.facets import summarize

    labels = model.patella.facet_labels
    out = summarize(result, labels)[_SUMMARY_COLUMNS].copy()
    over = result.over_thickness
    out["n_over_thickness"] = [int((over & (labels == "lateral")).sum()), int((over & (labels == "medial")).sum()),
                               int(over.sum())]
    return out


def _check_poses(poses):
    if not isinstance(poses, dict) or not poses:
        raise InputError("poses: expected a non-empty dict {position: T_femur_patella} (see position_poses)")
    return poses


def _tidy(rows):
    return pd.concat(rows, ignore_index=True)


# ------------------------------------------------------------------------------ material sweeps
def _values(values, name, lo, hi, lo_open=True, hi_open=True):
    v = np.asarray(values, dtype=float).ravel()
    if v.size == 0 or not np.isfinite(v).all():
        raise InputError(f"{name}: expected finite numbers, got {values!r}")
    bad = v[(v <= lo if lo_open else v < lo) | (v >= hi if hi_open else v > hi)]
    if bad.size:
        raise InputError(f"{name}: values {bad.tolist()} are outside ({lo}, {hi})")
    return v


def material_sweep(model, poses: dict, E_values=E_VALUES, nu_values=NU_VALUES, base: Material = BASE_MATERIAL,
                   method: str = "ray") -> pd.DataFrame:
    """Facet outcomes as E varies (v fixed at ``base.nu``) and as v varies (E fixed at ``base.E``).

    Each material is solved afresh (:func:`pfdea.contact.solve`), so the linearity checked by
    :func:`linearity_in_E` is a property of the whole pipeline, not of a reused array.

    Returns
    -------
    DataFrame
        ``position, parameter ("E" or "nu"), E_mpa, nu, K_mpa, law, method, facet, area_mm2,
        mean_mpa, peak_mpa, force_n, n_faces, n_over_thickness``.

    Examples
    --------
    >>> from pfdea.synth.specimens import specimen, pf_pose
    >>> m = specimen(1, edge_mm=2.0)
    >>> sw = material_sweep(m, {"30_neutral": pf_pose(m.shape, 30)["T_femur_patella"]}, [1, 2], [0.42])
    >>> t = sw[(sw.parameter == "E") & (sw.facet == "total")]
    >>> float(round(t.mean_mpa.iloc[1] / t.mean_mpa.iloc[0], 12))
    2.0
    """
    poses = _check_poses(poses)
    E_values = _values(E_values, "E_values", 0.0, np.inf)
    nu_values = _values(nu_values, "nu_values", 0.0, 0.5)
    materials = [("E", Material(E=float(E), nu=base.nu, law=base.law)) for E in E_values]
    materials += [("nu", Material(E=base.E, nu=float(nu), law=base.law)) for nu in nu_values]
    rows = []
    for position, T in poses.items():
        for parameter, mat in materials:
            s = facet_summary(model, solve_pose(model, T, mat, method))
            s.insert(0, "position", position)
            s.insert(1, "parameter", parameter)
            s.insert(2, "E_mpa", mat.E)
            s.insert(3, "nu", mat.nu)
            s.insert(4, "K_mpa", mat.K)
            s.insert(5, "law", mat.law)
            s.insert(6, "method", method)
            rows.append(s)
    return _tidy(rows)


def linearity_in_E(sweep: pd.DataFrame) -> pd.DataFrame:
    """Least-squares line of each outcome against E, per position and facet (Figure C.1 as numbers).

    Returns
    -------
    DataFrame
        ``position, facet, metric, slope_per_mpa, intercept, r2, ratio_to_E`` (mean of outcome / E)
        and ``ratio_rel_spread`` (``(max - min) / mean`` of outcome / E: 0 up to rounding, about
        1e-16, when the outcome is proportional to E; contact area does not depend on E, so for it
        the slope is 0 and the spread of the area itself is reported).

    Examples
    --------
    >>> import pandas as pd
    >>> sw = pd.DataFrame({"position": "p", "parameter": "E", "facet": "total", "E_mpa": [1.0, 2.0, 4.0],
    ...                    "area_mm2": 5.0, "mean_mpa": [0.3, 0.6, 1.2], "peak_mpa": [1.0, 2.0, 4.0],
    ...                    "force_n": [10.0, 20.0, 40.0]})
    >>> linearity_in_E(sw).set_index("metric").loc["mean_mpa", ["slope_per_mpa", "r2"]].round(6).tolist()
    [0.3, 1.0]
    """
    from scipy import stats

    need = {"position", "parameter", "facet", "E_mpa", *METRICS}
    if not need <= set(sweep.columns):
        raise InputError(f"sweep: missing columns {sorted(need - set(sweep.columns))} (use material_sweep)")
    e_rows = sweep[sweep.parameter == "E"]
    if e_rows.empty:
        raise InputError("sweep: has no rows with parameter == 'E'")
    out = []
    for (position, facet), g in e_rows.groupby(["position", "facet"], sort=False):
        E = g.E_mpa.to_numpy(float)
        if np.unique(E).size < 2:
            raise InputError(f"sweep: position {position!r} has fewer than two distinct E values")
        for metric in METRICS:
            y = g[metric].to_numpy(float)
            if metric == "area_mm2":
                spread = float(np.ptp(y) / y.mean()) if y.mean() > 0 else 0.0
                fit = stats.linregress(E, y) if np.ptp(y) > 0 else None
                out.append({"position": position, "facet": facet, "metric": metric,
                            "slope_per_mpa": 0.0 if fit is None else fit.slope,
                            "intercept": float(y.mean()) if fit is None else fit.intercept,
                            "r2": np.nan, "ratio_to_E": np.nan, "ratio_rel_spread": spread})
                continue
            fit = stats.linregress(E, y) if np.ptp(y) > 0 else None
            ratio = y / E
            out.append({"position": position, "facet": facet, "metric": metric,
                        "slope_per_mpa": 0.0 if fit is None else float(fit.slope),
                        "intercept": float(y.mean()) if fit is None else float(fit.intercept),
                        "r2": np.nan if fit is None else float(fit.rvalue ** 2),
                        "ratio_to_E": float(ratio.mean()),
                        "ratio_rel_spread": float(np.ptp(ratio) / ratio.mean()) if ratio.mean() > 0 else 0.0})
    return pd.DataFrame(out)


def poisson_effect(sweep: pd.DataFrame, reference_nu: float = BASE_MATERIAL.nu) -> pd.DataFrame:
    """Outcomes against v, relative to ``reference_nu``, beside ``K(v) / K(reference_nu)`` (Figure C.2).

    For the linear and the log law alike stress is K times a function of the geometry only, so the
    relative stress must equal the relative aggregate modulus; ``rel_minus_K`` is the difference.

    Returns
    -------
    DataFrame
        ``position, facet, nu, K_mpa, metric, value, relative`` (value / value at reference_nu),
        ``K_relative``, ``rel_minus_K``.

    Examples
    --------
    >>> import pandas as pd
    >>> from pfdea.contact import Material
    >>> K = [Material(nu=v).K for v in (0.3, 0.42)]
    >>> sw = pd.DataFrame({"position": "p", "parameter": "nu", "facet": "total", "nu": [0.3, 0.42],
    ...                    "K_mpa": K, "area_mm2": 5.0, "mean_mpa": K, "peak_mpa": K, "force_n": K})
    >>> bool(poisson_effect(sw).query("metric == 'mean_mpa'").rel_minus_K.abs().max() < 1e-12)
    True
    """
    need = {"position", "parameter", "facet", "nu", "K_mpa", *METRICS}
    if not need <= set(sweep.columns):
        raise InputError(f"sweep: missing columns {sorted(need - set(sweep.columns))} (use material_sweep)")
    nu_rows = sweep[sweep.parameter == "nu"]
    out = []
    for (position, facet), g in nu_rows.groupby(["position", "facet"], sort=False):
        ref = g[np.isclose(g.nu, reference_nu)]
        if ref.empty:
            raise InputError(f"sweep: position {position!r} has no row at the reference nu={reference_nu}")
        g = g.sort_values("nu")
        K_rel = g.K_mpa.to_numpy() / ref.K_mpa.iloc[0]
        for metric in ("mean_mpa", "peak_mpa", "force_n"):
            value = g[metric].to_numpy(float)
            r0 = float(ref[metric].iloc[0])
            rel = value / r0 if r0 > 0 else np.zeros_like(value)
            out.append(pd.DataFrame({"position": position, "facet": facet, "nu": g.nu.to_numpy(),
                                     "K_mpa": g.K_mpa.to_numpy(), "metric": metric, "value": value,
                                     "relative": rel, "K_relative": K_rel, "rel_minus_K": rel - K_rel}))
    if not out:
        raise InputError("sweep: has no rows with parameter == 'nu'")
    return _tidy(out)


# ------------------------------------------------------------------------------ model variants
#: label -> (law, method) of :func:`model_variants`: the spring law and the contact search.
VARIANTS = {"linear_ray": ("linear", "ray"), "log_ray": ("log", "ray"),
            "linear_seed": ("linear", "seed"), "log_seed": ("log", "seed")}


def model_variants(model, poses: dict, variants=tuple(VARIANTS), base: Material = BASE_MATERIAL) -> pd.DataFrame:
    """Facet outcomes of each spring law x contact method at the base E and v.

    Returns
    -------
    DataFrame
        ``position, variant, law, method, facet, area_mm2, mean_mpa, peak_mpa, force_n, n_faces,
        n_over_thickness, lat_med_mean_ratio`` (lateral / medial mean stress, the ratio the seed
        validated; repeated on the three facet rows).

    Examples
    --------
    >>> from pfdea.synth.specimens import specimen, pf_pose
    >>> m = specimen(1, edge_mm=2.0)
    >>> v = model_variants(m, {"30_neutral": pf_pose(m.shape, 30)["T_femur_patella"]}, ["linear_ray", "log_ray"])
    >>> t = v[v.facet == "total"].set_index("variant")
    >>> bool(t.loc["log_ray", "mean_mpa"] > t.loc["linear_ray", "mean_mpa"])
    True
    """
    poses = _check_poses(poses)
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or isinstance(variants, str):
        raise InputError(f"variants: unknown {unknown or variants!r}; use some of {list(VARIANTS)}")
    rows = []
    for position, T in poses.items():
        for label in variants:
            law, method = VARIANTS[label]
            s = facet_summary(model, solve_pose(model, T, Material(E=base.E, nu=base.nu, law=law), method))
            s.insert(0, "position", position)
            s.insert(1, "variant", label)
            s.insert(2, "law", law)
            s.insert(3, "method", method)
            m = s.set_index("facet").mean_mpa
            s["lat_med_mean_ratio"] = m["lateral"] / m["medial"] if m["medial"] > 0 else np.nan
            rows.append(s)
    return _tidy(rows)


# --------------------------------------------------------------------------- kinematic uncertainty
def femoral_axes(model) -> np.ndarray:
    """Columns: the femur's anatomical x, y, z axes in its MR frame (the axes of the perturbations)."""
    from pfdea.frames import anatomical_frame

    return anatomical_frame("femur", model.femur.landmarks, side=model.side)[:3, :3]


def patella_centre(model, T_femur_patella) -> np.ndarray:
    """The patellar frame's origin posed by ``T_femur_patella`` (the centre of the perturbations)."""
    origin = np.asarray(model.patella.frame, float)[:3, 3]
    T = np.asarray(T_femur_patella, float)
    return T[:3, :3] @ origin + T[:3, 3]


def perturbation(translation_mm, rotation_deg, centre=(0.0, 0.0, 0.0), axes=None) -> np.ndarray:
    """Rigid perturbation ``delta`` (4x4) to apply as ``delta @ T_femur_patella``.

    A rotation by the rotation vector ``axes @ rotation_deg`` (degrees; components about the
    columns of ``axes``) about ``centre``, then a translation by ``axes @ translation_mm``.

    Parameters
    ----------
    translation_mm, rotation_deg : (3,) array_like
    centre : (3,) array_like
        Point the rotation is about (the posed patellar-frame origin in :func:`kinematic_monte_carlo`).
    axes : (3, 3) array_like, optional
        Orthonormal axes as columns (the femoral anatomical axes); default the identity.

    Examples
    --------
    >>> import numpy as np
    >>> d = perturbation([1, 0, 0], [0, 0, 90], centre=[1, 0, 0])
    >>> np.round(d @ [2.0, 0, 0, 1], 9).tolist()    # rotated about (1,0,0) to (1,1,0), shifted +x
    [2.0, 1.0, 0.0, 1.0]
    """
    from scipy.spatial.transform import Rotation

    t = np.asarray(translation_mm, dtype=float)
    r = np.asarray(rotation_deg, dtype=float)
    c = np.asarray(centre, dtype=float)
    A = np.eye(3) if axes is None else np.asarray(axes, dtype=float)
    for name, v in (("translation_mm", t), ("rotation_deg", r), ("centre", c)):
        if v.shape != (3,) or not np.isfinite(v).all():
            raise InputError(f"perturbation({name}): expected 3 finite numbers, got {v.tolist()}")
    if A.shape != (3, 3) or not np.allclose(A.T @ A, np.eye(3), atol=1e-6):
        raise InputError("perturbation(axes): expected a 3x3 matrix with orthonormal columns")
    R = Rotation.from_rotvec(A @ np.radians(r)).as_matrix()
    delta = np.eye(4)
    delta[:3, :3] = R
    delta[:3, 3] = c - R @ c + A @ t
    return delta


def _sds(value, name):
    try:
        v = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    except (TypeError, ValueError):
        v = None
    if v is None or not np.isfinite(v).all() or (v < 0).any():
        raise InputError(f"{name}: expected a non-negative number or 3 non-negative numbers, got {value!r}")
    return v


def draw_perturbations(n_draws: int, sd_mm=0.7, sd_deg=0.9, seed: int = 0) -> pd.DataFrame:
    """Seeded normal pose errors: ``draw, dx_mm, dy_mm, dz_mm, rx_deg, ry_deg, rz_deg``.

    ``sd_mm`` and ``sd_deg`` are per-axis standard deviations (a number for all three axes, or
    three numbers).  The underlying standard normals depend only on ``seed`` and ``n_draws``, so
    two precisions drawn with one seed are the same errors scaled (common random numbers).

    Examples
    --------
    >>> d = draw_perturbations(1000, 0.7, 0.9, seed=1)
    >>> d.shape, round(float(d.dx_mm.std()), 1), round(float(d.rz_deg.std()), 1)
    ((1000, 7), 0.7, 0.9)
    """
    if isinstance(n_draws, bool) or not isinstance(n_draws, (int, np.integer)) or n_draws < 1:
        raise InputError(f"n_draws: expected a positive integer, got {n_draws!r}")
    scale = np.r_[_sds(sd_mm, "sd_mm"), _sds(sd_deg, "sd_deg")]
    z = np.random.default_rng(seed).standard_normal((int(n_draws), 6))
    out = pd.DataFrame(z * scale, columns=list(PERTURBATION_AXES))
    out.insert(0, "draw", np.arange(int(n_draws)))
    return out


def perturbed_summaries(model, T_femur_patella, components, material: Material | None = None,
                        method: str = "ray", progress: bool = False) -> pd.DataFrame:
    """Facet outcomes of one pose under many perturbations, solved as one trajectory.

    Pose ``k`` is ``perturbation(components[k, :3], components[k, 3:], centre, axes) @ T_femur_patella``
    with the centre :func:`patella_centre` and the axes :func:`femoral_axes`; all of them go
    through :func:`pfdea.contact.solve_trajectory` in one call (each frame equals
    :func:`solve_pose` of its pose, which the trajectory's tests check frame by frame).

    Parameters
    ----------
    components : (n, 6) array_like
        ``dx_mm, dy_mm, dz_mm, rx_deg, ry_deg, rz_deg`` of each perturbation (:data:`PERTURBATION_AXES`).

    Returns
    -------
    DataFrame
        ``frame`` (row ``k`` of ``components``), then the columns of :func:`facet_summary`, three
        rows (lateral, medial, total) per frame.

    Examples
    --------
    >>> from pfdea.synth.specimens import specimen, pf_pose
    >>> m = specimen(1, edge_mm=2.0)
    >>> T = pf_pose(m.shape, 30)["T_femur_patella"]
    >>> s = perturbed_summaries(m, T, [[0.0] * 6, [0.5, 0, 0, 0, 0, 0]])
    >>> s.frame.tolist() == [0, 0, 0, 1, 1, 1], s.facet.tolist()[:3]
    (True, ['lateral', 'medial', 'total'])
    """
    from pfdea.contact import solve_trajectory

    T = np.asarray(T_femur_patella, float)
    comps = np.asarray(components, float).reshape(-1, len(PERTURBATION_AXES))
    centre, axes = patella_centre(model, T), femoral_axes(model)
    poses = np.stack([perturbation(c[:3], c[3:], centre, axes) @ T for c in comps])
    traj = solve_trajectory(model.patella.cartilage, model.femur.cartilage,
                            BASE_MATERIAL if material is None else material, poses,
                            labels=model.patella.facet_labels, method=method, progress=progress)
    return traj.facets[["frame", *_SUMMARY_COLUMNS, "n_over_thickness"]]


def kinematic_monte_carlo(model, poses: dict, sd_mm=0.7, sd_deg=0.9, n_draws: int = 200, seed: int = 0,
                          material: Material | None = None, method: str = "ray", progress: bool = False) -> pd.DataFrame:
    """Facet outcomes under random patellar pose errors (DSX precision), all draws of a position
    solved as one trajectory (``perturbed_summaries``).

    The same draws (:func:`draw_perturbations`) are used at every position.  Draw ``-1`` is the
    unperturbed pose (the nominal result the bands are compared with).

    Returns
    -------
    DataFrame
        ``position, draw, dx_mm ... rz_deg, facet, area_mm2, mean_mpa, peak_mpa, force_n, n_faces,
        n_over_thickness``.

    Examples
    --------
    >>> from pfdea.synth.specimens import specimen, pf_pose
    >>> m = specimen(1, edge_mm=2.0)
    >>> mc = kinematic_monte_carlo(m, {"30_neutral": pf_pose(m.shape, 30)["T_femur_patella"]}, 0.0, 0.0, n_draws=2)
    >>> t = mc[mc.facet == "total"]
    >>> bool((t.mean_mpa == t.mean_mpa.iloc[0]).all())
    True
    """
    poses = _check_poses(poses)
    draws = draw_perturbations(n_draws, sd_mm, sd_deg, seed)
    nominal = pd.DataFrame([[-1] + [0.0] * 6], columns=draws.columns)
    table = pd.concat([nominal, draws], ignore_index=True)
    comps = table[list(PERTURBATION_AXES)].to_numpy()
    rows = []
    for position, T in poses.items():
        s = perturbed_summaries(model, T, comps, material, method, progress=None if progress else False)
        head = table.iloc[s.frame.to_numpy()].reset_index(drop=True)
        rows.append(pd.concat([head.assign(position=position)[["position", *table.columns]],
                               s.drop(columns="frame").reset_index(drop=True)], axis=1))
    return _tidy(rows)


def confidence_bands(mc: pd.DataFrame, level: float = 0.95) -> pd.DataFrame:
    """Percentile bands of each facet outcome over the Monte Carlo draws (2.5-97.5 % by default).

    Returns
    -------
    DataFrame
        ``position, facet, metric, nominal`` (draw -1), ``median, lower, upper, sd``,
        ``lower_pct, upper_pct`` (band ends as % change from nominal) and ``n_draws``.

    Examples
    --------
    >>> import pandas as pd
    >>> mc = pd.DataFrame({"position": "p", "facet": "total", "draw": [-1, 0, 1, 2],
    ...                    "area_mm2": 1.0, "mean_mpa": [1.0, 0.9, 1.0, 1.1], "peak_mpa": 2.0, "force_n": 3.0})
    >>> confidence_bands(mc).query("metric == 'mean_mpa'")[["nominal", "median", "lower_pct"]].round(3).values.tolist()
    [[1.0, 1.0, -9.5]]
    """
    if not 0 < level < 1:
        raise InputError(f"level: {level!r} must be in (0, 1)")
    need = {"position", "facet", "draw", *METRICS}
    if not need <= set(mc.columns):
        raise InputError(f"mc: missing columns {sorted(need - set(mc.columns))} (use kinematic_monte_carlo)")
    q = [(1 - level) / 2, 0.5, (1 + level) / 2]
    out = []
    for (position, facet), g in mc.groupby(["position", "facet"], sort=False):
        nominal = g[g.draw == -1]
        draws = g[g.draw >= 0]
        if nominal.empty or draws.empty:
            raise InputError(f"mc: position {position!r} needs the nominal row (draw -1) and at least one draw")
        for metric in METRICS:
            v = draws[metric].to_numpy(float)
            lo, med, hi = np.quantile(v, q)
            n0 = float(nominal[metric].iloc[0])
            pct = (lambda x: 100.0 * (x - n0) / n0) if n0 > 0 else (lambda x: np.nan)
            out.append({"position": position, "facet": facet, "metric": metric, "nominal": n0,
                        "median": med, "lower": lo, "upper": hi, "sd": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
                        "lower_pct": pct(lo), "upper_pct": pct(hi), "n_draws": len(v)})
    return pd.DataFrame(out)


def kinematic_uncertainty(model, poses: dict, n_draws: int = 200, seed: int = 0, methods=MC_METHODS,
                          precision=None, material: Material | None = None, progress: bool = True) -> pd.DataFrame:
    """:func:`kinematic_monte_carlo` for every DSX precision scenario and contact method.

    Parameters
    ----------
    precision : dict, optional
        ``{scenario: {"sd_mm": ..., "sd_deg": ...}}``; default :data:`DSX_PRECISION`.

    Returns
    -------
    DataFrame
        The Monte Carlo rows with leading ``scenario`` and ``method`` columns (the same seed, hence
        the same standard-normal draws, in every scenario and method).

    Examples
    --------
    >>> from pfdea.synth.specimens import specimen, pf_pose
    >>> m = specimen(1, edge_mm=2.0)
    >>> mc = kinematic_uncertainty(m, {"30_neutral": pf_pose(m.shape, 30)["T_femur_patella"]}, 2, progress=False)
    >>> sorted(set(zip(mc.scenario, mc.method)))
    [('lower', 'ray'), ('lower', 'seed'), ('upper', 'ray'), ('upper', 'seed')]
    """
    precision = DSX_PRECISION if precision is None else precision
    if isinstance(methods, str) or not len(methods):
        raise InputError(f"methods: expected a non-empty list such as ['ray', 'seed'], got {methods!r}")
    out = []
    for method in methods:
        for scenario, p in precision.items():
            mc = kinematic_monte_carlo(model, poses, p["sd_mm"], p["sd_deg"], n_draws, seed, material, method,
                                       progress)
            mc.insert(0, "scenario", scenario)
            mc.insert(1, "method", method)
            out.append(mc)
    return _tidy(out)


def uncertainty_bands(mc: pd.DataFrame, level: float = 0.95) -> pd.DataFrame:
    """:func:`confidence_bands` per ``scenario`` and ``method`` of :func:`kinematic_uncertainty` rows.

    Examples
    --------
    >>> import pandas as pd
    >>> mc = pd.DataFrame({"scenario": "upper", "method": "ray", "position": "p", "facet": "total",
    ...                    "draw": [-1, 0, 1], "area_mm2": 1.0, "mean_mpa": 1.0, "peak_mpa": 1.0, "force_n": 1.0})
    >>> uncertainty_bands(mc)[["scenario", "method", "metric"]].iloc[0].tolist()
    ['upper', 'ray', 'area_mm2']
    """
    if not {"scenario", "method"} <= set(mc.columns):
        raise InputError("mc: needs 'scenario' and 'method' columns (use kinematic_uncertainty)")
    out = []
    for (scenario, method), g in mc.groupby(["scenario", "method"], sort=False):
        b = confidence_bands(g.drop(columns=["scenario", "method"]), level)
        b.insert(0, "scenario", scenario)
        b.insert(1, "method", method)
        over = g[(g.draw >= 0)].groupby(["position", "facet"], sort=False).n_over_thickness \
            .apply(lambda v: float((v > 0).mean())) if "n_over_thickness" in g else None
        if over is not None:
            b["share_draws_over_thickness"] = [over.loc[(p, f)] for p, f in zip(b.position, b.facet)]
        out.append(b)
    return _tidy(out)


def ratio_bands(mc: pd.DataFrame, level: float = 0.95) -> pd.DataFrame:
    """Band of the lateral / medial mean-stress ratio (the outcome the seed validated) over the draws.

    Returns
    -------
    DataFrame
        ``scenario, method, position, nominal, median, lower, upper, lower_pct, upper_pct, n_draws``
        (draws where the medial facet carries no load are left out).

    Examples
    --------
    >>> import pandas as pd
    >>> mc = pd.DataFrame({"scenario": "upper", "method": "ray", "position": "p", "draw": [-1, -1, 0, 0],
    ...                    "facet": ["lateral", "medial"] * 2, "mean_mpa": [2.0, 1.0, 3.0, 1.0]})
    >>> ratio_bands(mc)[["nominal", "median"]].values.tolist()
    [[2.0, 3.0]]
    """
    if not 0 < level < 1:
        raise InputError(f"level: {level!r} must be in (0, 1)")
    need = {"scenario", "method", "position", "draw", "facet", "mean_mpa"}
    if not need <= set(mc.columns):
        raise InputError(f"mc: missing columns {sorted(need - set(mc.columns))} (use kinematic_uncertainty)")
    wide = mc[mc.facet != "total"].pivot_table(index=["scenario", "method", "position", "draw"], columns="facet",
                                               values="mean_mpa", sort=False)
    wide = wide[wide["medial"] > 0]
    ratio = (wide["lateral"] / wide["medial"]).rename("ratio").reset_index()
    q = [(1 - level) / 2, 0.5, (1 + level) / 2]
    out = []
    for (scenario, method, position), g in ratio.groupby(["scenario", "method", "position"], sort=False):
        n0 = g[g.draw == -1].ratio
        v = g[g.draw >= 0].ratio.to_numpy()
        if n0.empty or not len(v):
            raise InputError(f"mc: position {position!r} needs the nominal row (draw -1) and loaded draws")
        lo, med, hi = np.quantile(v, q)
        n0 = float(n0.iloc[0])
        out.append({"scenario": scenario, "method": method, "position": position, "nominal": n0, "median": med,
                    "lower": lo, "upper": hi, "lower_pct": 100 * (lo - n0) / n0, "upper_pct": 100 * (hi - n0) / n0,
                    "n_draws": len(v)})
    return pd.DataFrame(out)


def pose_sensitivity(model, poses: dict, step_mm: float = 0.5, step_deg: float = 0.5,
                     material: Material | None = None, method: str = "ray") -> pd.DataFrame:
    """% change of each facet outcome per mm and per degree of pose error, by central differences.

    For each of the six components, the pose is perturbed by ``+step`` and ``-step`` (alone) and
    ``pct_per_unit = 100 (f(+step) - f(-step)) / (2 step f(0))``.

    Returns
    -------
    DataFrame
        ``position, facet, metric, axis, unit ("mm" or "deg"), nominal, pct_per_unit``.

    Examples
    --------
    >>> from pfdea.synth.specimens import specimen, pf_pose
    >>> m = specimen(1, edge_mm=2.0)
    >>> s = pose_sensitivity(m, {"30_neutral": pf_pose(m.shape, 30)["T_femur_patella"]})
    >>> sorted(s.axis.unique())[:2], s.shape
    (['dx_mm', 'dy_mm'], (72, 7))
    """
    poses = _check_poses(poses)
    for name, v in (("step_mm", step_mm), ("step_deg", step_deg)):
        if not np.isfinite(v) or v <= 0:
            raise InputError(f"{name}: {v!r} must be a positive number")
    steps = np.diag([step_mm] * 3 + [step_deg] * 3)
    comps = np.vstack([np.zeros(6), steps, -steps])      # frame 0 nominal, 1 + k: +step k, 7 + k: -step k
    out = []
    for position, T in poses.items():
        frames = perturbed_summaries(model, T, comps, material, method).groupby("frame")
        f0 = frames.get_group(0).set_index("facet")
        for k, axis in enumerate(PERTURBATION_AXES):
            step = steps[k, k]
            fp = frames.get_group(1 + k).set_index("facet")
            fm = frames.get_group(7 + k).set_index("facet")
            for facet in f0.index:
                for metric in METRICS:
                    n0 = float(f0.loc[facet, metric])
                    slope = (fp.loc[facet, metric] - fm.loc[facet, metric]) / (2 * step)
                    out.append({"position": position, "facet": facet, "metric": metric, "axis": axis,
                                "unit": "mm" if k < 3 else "deg", "nominal": n0,
                                "pct_per_unit": 100.0 * slope / n0 if n0 > 0 else np.nan})
    return pd.DataFrame(out)


def displacement_sensitivity(sensitivity: pd.DataFrame, error_mm: float = 0.1) -> pd.DataFrame:
    """Largest absolute % change per mm and per degree over the axes, and the change at ``error_mm``.

    The seed (chapter 5 limitations, citing Fregly et al.) quotes changes of the contact of a
    displacement-driven model "by as much as 200 %" for +/- 0.1 mm of kinematic error; the column
    ``pct_at_error_mm`` is pfdea's first-order counterpart (largest translation slope x error_mm).

    Examples
    --------
    >>> import pandas as pd
    >>> s = pd.DataFrame({"position": "p", "facet": "total", "metric": "mean_mpa",
    ...                   "axis": ["dx_mm", "rx_deg"], "unit": ["mm", "deg"], "pct_per_unit": [-30.0, 5.0]})
    >>> displacement_sensitivity(s)[["max_pct_per_mm", "max_pct_per_deg", "pct_at_error_mm"]].values.tolist()
    [[30.0, 5.0, 3.0]]
    """
    need = {"position", "facet", "metric", "axis", "unit", "pct_per_unit"}
    if not need <= set(sensitivity.columns):
        raise InputError(f"sensitivity: missing columns {sorted(need - set(sensitivity.columns))} "
                         "(use pose_sensitivity)")
    if not np.isfinite(error_mm) or error_mm <= 0:
        raise InputError(f"error_mm: {error_mm!r} must be a positive number of mm")
    out = []
    for (position, facet, metric), g in sensitivity.groupby(["position", "facet", "metric"], sort=False):
        a = g.assign(absval=g.pct_per_unit.abs())
        mm, deg = a[a.unit == "mm"], a[a.unit == "deg"]
        row = {"position": position, "facet": facet, "metric": metric}
        row["max_pct_per_mm"] = float(mm.absval.max()) if len(mm) else np.nan
        row["worst_mm_axis"] = mm.loc[mm.absval.idxmax(), "axis"] if len(mm) and mm.absval.notna().any() else ""
        row["max_pct_per_deg"] = float(deg.absval.max()) if len(deg) else np.nan
        row["worst_deg_axis"] = deg.loc[deg.absval.idxmax(), "axis"] if len(deg) and deg.absval.notna().any() else ""
        row["pct_at_error_mm"] = row["max_pct_per_mm"] * error_mm
        out.append(row)
    return pd.DataFrame(out)


# --------------------------------------------------------------------------- the dissertation
def _at_precision(x: float, floor: float = 1e-12) -> str:
    """``"< 1e-12"`` for a difference at round-off level (its digits vary between machines), else its value."""
    return f"< {floor:.0e}" if abs(x) < floor else f"= {x:.1e}"


def published_comparison(linearity: pd.DataFrame, poisson: pd.DataFrame, displacement: pd.DataFrame,
                         bands: pd.DataFrame | None = None, ratios: pd.DataFrame | None = None) -> pd.DataFrame:
    """What Appendix C (and the chapter 5 limitations) state, beside pfdea's synthetic numbers.

    Appendix C prints no numbers for Figures C.1 and C.2 in its text, only their expected shape;
    the comparison is therefore of statements: ``claim, dissertation, pfdea, consistent``.

    Examples
    --------
    >>> import pandas as pd
    >>> lin = pd.DataFrame({"metric": ["mean_mpa"], "r2": [1.0], "ratio_rel_spread": [0.0]})
    >>> poi = pd.DataFrame({"metric": ["mean_mpa"], "nu": [0.3], "relative": [0.5], "rel_minus_K": [0.0],
    ...                     "position": "p", "facet": "total"})
    >>> dis = pd.DataFrame({"metric": ["area_mm2"], "facet": "total", "pct_at_error_mm": [3.0]})
    >>> published_comparison(lin, poi, dis).consistent.tolist()
    [True, True, True]
    """
    stress = linearity[linearity.metric != "area_mm2"]
    r2_min = float(stress.r2.min())
    spread = float(stress.ratio_rel_spread.abs().max())
    pn = poisson[poisson.metric != "area_mm2"]
    mono = all(np.all(np.diff(g.sort_values("nu").value.to_numpy()) >= 0)
               for _, g in pn.groupby(["position", "facet", "metric"])) if "value" in pn else True
    dk = float(pn.rel_minus_K.abs().max())
    rel_lo = float(pn.relative.min())
    contact = displacement[(displacement.metric == "area_mm2") & (displacement.facet == "total")]
    worst = float(displacement[displacement.facet == "total"].pct_at_error_mm.max())
    rows = [
        {"claim": "stress linear in E (C.1.1; 4.3: 'increased by 2-fold, the stress will increase by 2-fold')",
         "dissertation": "expected linear, Figure C.1 (0.5-4 MPa)",
         "pfdea": f"min R^2 = {r2_min:.12f}; max spread of stress/E {_at_precision(spread)}",
         "consistent": bool(r2_min > 1 - 1e-9 and spread < 1e-9)},
        {"claim": "stress rises non-linearly with Poisson's ratio (C.1.2)",
         "dissertation": "expected non-linear, increasing, Figure C.2",
         "pfdea": f"monotone increasing: {mono}; stress/stress(0.42) - K/K(0.42) max {_at_precision(dk)}; "
                  f"lowest ratio {rel_lo:.3f} at the smallest v",
         "consistent": bool(mono and dk < 1e-9)},
        {"claim": "contact of displacement-driven models changes up to 200 % for +/- 0.1 mm (Fregly, ch. 5)",
         "dissertation": "up to 200 % (tibiofemoral, cited)",
         "pfdea": f"total contact area {float(contact.pct_at_error_mm.max()):.1f} %, "
                  f"any total outcome {worst:.1f} % per 0.1 mm (first order, patellofemoral phantom)",
         "consistent": bool(worst < 200)},
    ]
    if bands is not None and len(bands):
        t = bands[(bands.facet == "total") & (bands.metric == "mean_mpa")]
        text = f"total mean stress 95 % band {t.lower_pct.min():+.0f} % to {t.upper_pct.max():+.0f} % of nominal"
        if ratios is not None and len(ratios):
            text += (f"; lateral/medial mean-stress ratio {ratios.lower_pct.min():+.0f} % to "
                     f"{ratios.upper_pct.max():+.0f} %")
        rows.append({"claim": "sub-mm, sub-degree kinematics suffice for stress ratios (ch. 5 limitations)",
                     "dissertation": "DSX precision 0.1-0.7 mm, 0.4-0.9 deg (5.1.2.4); no band reported",
                     "pfdea": text + " (upper precision)", "consistent": None})
    return pd.DataFrame(rows)


def table_c(raw_dir=RAW, specimens=(1, 2), method: str = "ray", positions=None, progress: bool = True) -> pd.DataFrame:
    """pfdea's counterpart of the Appendix C table: Pearson r of the lateral / medial ratio of contact
    area, mean and peak stress between film and DEA, per specimen and pooled.

    Model and film rows come from :func:`pfdea.aims.validation.validation_table` (first trial of each
    validation position); r and p from :func:`pfdea.stats.pearson`.

    Returns
    -------
    DataFrame
        ``data_set, specimen, n, ratio_of, r, p`` (the columns of ``dissertation_table("C")``).

    Examples
    --------
    >>> from pfdea.synth.example import example_raw_dir
    >>> raw = example_raw_dir()
    >>> t = table_c(raw, specimens=(1,), positions=["0_neutral", "15_ir5", "0_er5"], progress=False)
    >>> t.ratio_of.tolist(), t.n.tolist()
    (['contact_area', 'mean_stress', 'peak_stress'], [3, 3, 3])
    """
    from pfdea.stats import pearson
    from pfdea.aims.validation import validation_table

    rows = validation_table(raw_dir, specimens=specimens, methods=(method,), positions=positions, progress=progress)
    facets = rows[rows.facet != "total"]
    wide = facets.pivot_table(index=["specimen", "position", "source"], columns="facet",
                              values=["area_mm2", "mean_mpa", "peak_mpa"], aggfunc="first")
    out = []
    names = {"area_mm2": "contact_area", "mean_mpa": "mean_stress", "peak_mpa": "peak_stress"}
    groups = [("total", "all", wide)] if len(specimens) > 1 else []
    groups += [(str(s), str(s).replace("specimen_", ""), wide.xs(s, level="specimen", drop_level=False))
               for s in dict.fromkeys(wide.index.get_level_values("specimen"))]
    for data_set, spec, g in groups:
        for metric, label in names.items():
            ratio = (g[(metric, "lateral")] / g[(metric, "medial")]).unstack("source")
            ratio = ratio.replace([np.inf, -np.inf], np.nan).dropna()
            r, p = pearson(ratio["model"], ratio["film"]) if len(ratio) > 2 else (np.nan, np.nan)
            out.append({"data_set": data_set, "specimen": spec, "n": len(ratio), "ratio_of": label,
                        "r": float(r), "p": float(p)})
    return pd.DataFrame(out)


# ---------------------------------------------------------------------------------- figures
def plot_material_sweep(axes, sweep: pd.DataFrame, parameter: str = "E", metric: str = "mean_mpa"):
    """Figure C.1 (``parameter="E"``) or C.2 (``"nu"``): one line per position, one panel per facet.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt, pandas as pd
    >>> sw = pd.DataFrame({"position": "p", "parameter": "E", "facet": ["lateral", "medial"] * 2,
    ...                    "E_mpa": [1, 1, 2, 2], "nu": 0.42, "mean_mpa": [1, 2, 2, 4]})
    >>> _ = plot_material_sweep(plt.subplots(1, 2)[1], sw)
    """
    if parameter not in ("E", "nu"):
        raise InputError(f"parameter: {parameter!r} must be 'E' or 'nu'")
    x = "E_mpa" if parameter == "E" else "nu"
    rows = sweep[sweep.parameter == parameter]
    for ax, facet in zip(np.ravel(axes), ("lateral", "medial")):
        for position, g in rows[rows.facet == facet].groupby("position", sort=False):
            g = g.sort_values(x)
            ax.plot(g[x], g[metric], "o-", label=position)
        ax.set_title(f"{facet} facet")
        ax.set_xlabel("elastic modulus E (MPa)" if parameter == "E" else "Poisson's ratio v")
        ax.set_ylabel(metric.replace("_mpa", " stress (MPa)").replace("_", " "))
        ax.grid(alpha=0.3)
    np.ravel(axes)[0].legend(fontsize="small")
    return axes


def plot_bands(ax, bands: pd.DataFrame, metric: str = "mean_mpa"):
    """Nominal value and 2.5-97.5 % band per position and facet (kinematic Monte Carlo).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt, pandas as pd
    >>> b = pd.DataFrame({"position": "p", "facet": ["lateral", "medial"], "metric": "mean_mpa",
    ...                   "nominal": [1.0, 2.0], "lower": [0.8, 1.5], "upper": [1.2, 2.4], "median": [1.0, 2.0]})
    >>> _ = plot_bands(plt.subplots()[1], b)
    """
    b = bands[(bands.metric == metric) & (bands.facet != "total")].reset_index(drop=True)
    if "scenario" in b:
        labels = b.position + " " + b.facet + "\n" + b.scenario + (" / " + b.method if "method" in b else "")
    else:
        labels = b.position + "\n" + b.facet
    xpos = np.arange(len(b))
    ax.errorbar(xpos, b["median"], yerr=[b["median"] - b.lower, b.upper - b["median"]], fmt="o", capsize=4,
                label="median, 2.5-97.5 %")
    ax.plot(xpos, b.nominal, "kx", label="unperturbed")
    ax.set_xticks(xpos)
    ax.set_xticklabels(labels, fontsize="small", rotation=45, ha="right")
    ax.set_ylabel(metric.replace("_mpa", " stress (MPa)").replace("_", " "))
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
    return ax


# ---------------------------------------------------------------------------------- the study
DEFAULTS = {"specimen": SPECIMEN, "positions": list(POSITIONS), "mc_positions": list(MC_POSITIONS),
            "n_draws": 200, "seed": 0, "E_values": list(E_VALUES), "nu_values": list(NU_VALUES),
            "method": "ray", "mc_methods": list(MC_METHODS), "with_table_c": True}


def build(raw_dir=RAW, params=None) -> StudyTables:
    """Every table of notebook 05 (names prefixed ``05_``) as :class:`~pfdea.aims.tables.StudyTables`.

    Parameters
    ----------
    raw_dir : path
        Holds ``specimens/<specimen>/``.
    params : dict, optional
        Keys of :data:`DEFAULTS`: ``specimen, positions, mc_positions, n_draws, seed, E_values,
        nu_values, method, mc_methods, with_table_c``.

    Returns
    -------
    StudyTables
        ``05_material_sweep, 05_linearity_E, 05_poisson_effect, 05_model_variants,
        05_kinematic_mc, 05_kinematic_bands, 05_ratio_bands, 05_pose_sensitivity,
        05_displacement_sensitivity, 05_published_comparison, 05_table_c`` (pfdea's Appendix C
        correlation table on specimens 1 and 2; empty when ``with_table_c`` is False).

    Examples
    --------
    >>> from pfdea.synth.example import example_raw_dir
    >>> t = build(example_raw_dir(), {"positions": ["30_neutral"], "mc_positions": ["30_neutral"], "n_draws": 3,
    ...                               "E_values": [1, 2], "nu_values": [0.42], "with_table_c": False})
    >>> sorted(t)[:2]
    ['05_displacement_sensitivity', '05_kinematic_bands']
    """
    p = merge_parameters(DEFAULTS, params, "sensitivity.build")
    specimen, positions, mc_positions = p["specimen"], p["positions"], p["mc_positions"]
    n_draws, seed, E_values, nu_values = p["n_draws"], p["seed"], p["E_values"], p["nu_values"]
    method, mc_methods = p["method"], list(p["mc_methods"])
    model = load_specimen(raw_dir, specimen)
    poses = position_poses(model, positions)
    mc_poses = position_poses(model, mc_positions)
    tables = {}
    tables["05_material_sweep"] = sweep = material_sweep(model, poses, E_values, nu_values, method=method)
    tables["05_linearity_E"] = lin = linearity_in_E(sweep)
    tables["05_poisson_effect"] = poi = poisson_effect(sweep)
    tables["05_model_variants"] = model_variants(model, poses)
    tables["05_kinematic_mc"] = mc = kinematic_uncertainty(model, mc_poses, n_draws, seed, mc_methods)
    tables["05_kinematic_bands"] = band = uncertainty_bands(mc)
    tables["05_ratio_bands"] = ratios = ratio_bands(mc)
    tables["05_pose_sensitivity"] = sens = _tidy([
        pose_sensitivity(model, mc_poses, method=m).assign(method=m) for m in mc_methods])
    tables["05_displacement_sensitivity"] = disp = _tidy([
        displacement_sensitivity(g).assign(method=m) for m, g in sens.groupby("method", sort=False)])
    tables["05_published_comparison"] = published_comparison(
        lin, poi, disp[disp.method == mc_methods[0]],
        band[(band.scenario == "upper") & (band.method == mc_methods[0])],
        ratios[(ratios.scenario == "upper") & (ratios.method == mc_methods[0])])
    tables["05_table_c"] = table_c(raw_dir, method=method, progress=True) if p["with_table_c"] else pd.DataFrame()
    parameters = {"specimen": specimen, "positions": list(positions), "mc_positions": list(mc_positions),
                  "n_draws": n_draws, "seed": seed, "E_values": [float(e) for e in E_values],
                  "nu_values": [float(v) for v in nu_values], "method": method, "mc_methods": list(mc_methods)}
    return study_tables(tables, parameters, [model.path])


def run(raw_dir=RAW, out_dir=PROCESSED, **params) -> dict:
    """:func:`build` then :meth:`StudyTables.save` to ``out_dir``; returns the tables by name."""
    st = build(raw_dir, params)
    st.save(out_dir)
    return dict(st.tables)


def study_tables(tables: dict, parameters: dict, inputs) -> StudyTables:
    """Appendix C's tables with their parameters (the DSX precision and base material are added)
    and inputs; save them with :meth:`StudyTables.save`.

    Examples
    --------
    >>> import pandas as pd
    >>> "dsx_precision" in study_tables({"05_demo": pd.DataFrame({"a": [1]})}, {}, []).parameters
    True
    """
    params = {**parameters, "dsx_precision": DSX_PRECISION,
              "base_material": {"E": BASE_MATERIAL.E, "nu": BASE_MATERIAL.nu, "law": BASE_MATERIAL.law}}
    return StudyTables("05_sensitivity", as_dataframes(tables), params, list(inputs))
