"""Load-driven mode of the study: the patella seated under the rig loads (issue 12, item 2).

The dissertation's model is displacement-driven: the pose measured with the registration cubes
poses the patella and the overlap is the spring deformation, so its first limitation (seed 5.1.4)
is the sensitivity to kinematic error. The in-vitro rig applied known quadriceps loads (seed
3.1.2.3), so the patella must be in equilibrium under them. This module runs two parts of the
study in both modes, with the same functions, side by side:

* **Aim 2, load-driven** (:func:`load_driven_table`): every specimen position (first trial) is
  posed from its cube frames as in :func:`pfdea.aims.validation.solve_position` (the
  *kinematic* mode), then seated under the rig loads by :func:`pfdea.equilibrium.seat_joint`
  with the translations free (``seated_translation``: rotation kept as measured) or all six
  degrees of freedom free (``seated_all``). The model-vs-film statistics of
  :func:`pfdea.aims.validation.agreement` (Pearson r per facet and metric, lateral/medial
  ratio r and Bland-Altman) and :func:`pfdea.aims.validation.map_comparison` (map correlation,
  Dice) are computed for each mode by the same calls (:func:`agreement_by_mode`,
  :func:`map_summary`); :func:`seating_poses` says how far each pose moved.
* **Appendix C, load-driven** (:func:`seated_monte_carlo`): the kinematic Monte Carlo of
  :func:`pfdea.aims.sensitivity.kinematic_monte_carlo` (same draws, same seed, same perturbation
  about the posed patellar-frame origin in the femoral anatomical axes), each perturbed pose then
  seated with the patellar tendon at its *nominal* length (its length at the unperturbed pose, so
  that a pose error does not become a tendon length error). The bands are those of
  :func:`pfdea.aims.sensitivity.confidence_bands` and :func:`~pfdea.aims.sensitivity.ratio_bands`,
  relative to each mode's own unperturbed (draw -1) value (:func:`band_summary`).

Seatings that fail (:class:`pfdea.equilibrium.SeatingError`) are kept as rows with
``converged = False`` and the message, left out of the statistics, and announced with a warning.
Everything here runs on whatever ``raw_dir`` holds; with the phantom it is SYNTHETIC.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from pfdea.aims import sensitivity as _sens
from pfdea.aims import validation as _val
from pfdea.aims.tables import StudyTables, as_dataframes, merge_parameters
from pfdea.errors import InputError
from pfdea.layout import specimen_dir
from pfdea.paths import PROCESSED, RAW

__all__ = ["DOFS", "KINEMATIC", "mode_name", "DEFAULTS", "tendon_geometry", "seat_pose", "seating_poses",
           "load_driven_table", "agreement_by_mode", "AGREEMENT_KEYS", "agreement_summary", "map_summary",
           "seated_monte_carlo", "monte_carlo", "mode_bands", "mode_ratio_bands", "band_summary",
           "plot_pose_change", "plot_band_comparison", "plot_agreement", "study_tables", "build", "run"]

#: Seated modes run by default: translations free, and all six degrees of freedom free.
DOFS = ("translation", "all")
#: Name of the displacement-driven mode (the dissertation's).
KINEMATIC = "kinematic"
#: The agreement statistics :func:`agreement_summary` lists (keys of
#: :func:`pfdea.datasets.recompute_validation`), per specimen.
AGREEMENT_KEYS = tuple(
    [f"spec{s}_{f}_{m}_pearson_r" for s in (1, 2) for f in ("lateral", "medial") for m in ("mean", "peak")]
    + [f"spec{s}_ratio_{m}_{k}" for s in (1, 2) for m in ("mean", "peak")
       for k in ("pearson_r", "ba_bias", "ba_lower", "ba_upper")]
    + ["C_r_total_mean_stress", "C_r_total_peak_stress", "ba_bias_mean_of_four"])


def mode_name(dofs: str | None) -> str:
    """Mode label of a seating choice: ``"kinematic"`` for None, else ``"seated_<dofs>"``.

    Examples
    --------
    >>> mode_name(None), mode_name("all")
    ('kinematic', 'seated_all')
    """
    if dofs is None:
        return KINEMATIC
    from pfdea.equilibrium import DOFS as _ALL

    if dofs not in _ALL:
        raise InputError(f"dofs={dofs!r}: use one of {_ALL}")
    return f"seated_{dofs}"


def _dofs_list(dofs):
    if isinstance(dofs, str):
        dofs = [dofs]
    dofs = list(dofs)
    if not dofs:
        raise InputError("dofs: give at least one of 'translation', 'all'")
    for d in dofs:
        mode_name(d)
    return dofs


# ---------------------------------------------------------------------------- one seating
def tendon_geometry(model, T_femur_patella, T_femur_tibia) -> dict:
    """Patellar tendon of a posed joint as :func:`pfdea.equilibrium.seat_joint` builds it.

    The tibial end is the :func:`~pfdea.equilibrium.tibial_tuberosity` of the tibia posed by
    ``T_femur_tibia``; the patellar end the inferior pole (:func:`~pfdea.equilibrium.patellar_poles`).

    Returns
    -------
    dict
        ``tibial_point`` (femoral frame, mm) and ``length_mm`` (its length at ``T_femur_patella``):
        pass both to ``seat_joint`` to keep the tendon of the nominal pose when the patella's
        starting pose is perturbed.

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.synth.example import example_model
    >>> m = example_model()
    >>> truth = m.info["true_poses"]["45_neutral/trial_1"]
    >>> g = tendon_geometry(m, *(np.reshape(truth[k], (4, 4)) for k in ("T_femur_patella", "T_femur_tibia")))
    >>> bool(30 < g["length_mm"] < 80), g["tibial_point"].shape
    (True, (3,))
    """
    from pfdea.equilibrium import patellar_poles, tibial_tuberosity
    from pfdea.frames import anatomical_frame, check_rigid

    T_fp = check_rigid(T_femur_patella, name="T_femur_patella")
    if T_femur_tibia is None:
        raise InputError(f"{getattr(model, 'name', 'model')}: the position has no tibia pose (tibia cube "
                         f"points in digitizer.csv); the patellar tendon needs a tibial point")
    T_ft = check_rigid(T_femur_tibia, name="T_femur_tibia")
    lm = model.landmarks
    side = getattr(model, "side", "R")
    frame = anatomical_frame("patella", lm["patella"], side=side)
    bone = getattr(model.patella, "bone", None)
    inferior = patellar_poles(bone, frame)[1] if bone is not None else np.asarray(lm["patella"]["inferior"], float)
    tub = tibial_tuberosity(model.tibia.bone, lm["tibia"], side)
    tibial_point = T_ft[:3, :3] @ tub + T_ft[:3, 3]
    P = T_fp[:3, :3] @ inferior + T_fp[:3, 3]
    return {"tibial_point": tibial_point, "length_mm": float(np.linalg.norm(tibial_point - P))}


def seat_pose(model, T_femur_patella, T_femur_tibia, dofs: str = "all", material=None, method: str = "ray",
              tendon: dict | None = None, max_depth_mm: float = 10.0):
    """Seat one pose under the rig loads; failures become a row instead of an exception.

    Parameters
    ----------
    model : pfdea.model.JointModel
    T_femur_patella, T_femur_tibia : (4, 4) array_like
        Starting (measured or perturbed) patellar pose and the tibia's pose, femoral MR frame.
    dofs : {"translation", "all"}
    material : pfdea.contact.Material, optional
        Default :data:`pfdea.aims.validation.BASE_MATERIAL`.
    method : {"ray", "seed"}
    tendon : dict, optional
        ``tibial_point`` and ``length_mm`` (:func:`tendon_geometry` of the nominal pose); default:
        the tendon of this pose.

    Returns
    -------
    seating : pfdea.equilibrium.Seating or None
        None when the seating failed.
    info : dict
        ``converged``, ``error``, ``warnings`` (text), ``moved_mm``, ``moved_deg`` (moment centre
        and rotation of ``T_delta``), the Grood & Suntay changes ``d_*`` and ``frame_moved_mm`` /
        ``frame_moved_deg`` (patellar frame origin, :func:`pfdea.equilibrium.pose_change`),
        ``tension_n``, ``residual_n``, ``residual_pct`` (of the net load), ``iterations``,
        ``evaluations``, ``force_n`` (seated contact force) and ``T_seated`` (4x4 list, the seated
        ``T_femur_patella``).

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.synth.example import example_model
    >>> m = example_model()
    >>> truth = m.info["true_poses"]["45_neutral/trial_1"]
    >>> s, info = seat_pose(m, *(np.reshape(truth[k], (4, 4)) for k in ("T_femur_patella", "T_femur_tibia")),
    ...                     dofs="translation")
    >>> info["converged"], bool(info["residual_pct"] <= 0.1), info["d_flexion_deg"]
    (True, True, 0.0)
    """
    from pfdea.equilibrium import SeatingError, seat_joint

    material = _val.BASE_MATERIAL if material is None else material
    kw = {}
    if tendon is not None:
        kw = {"tibial_point": tendon["tibial_point"], "tendon_length_mm": tendon["length_mm"]}
    info = {"converged": False, "error": "", "warnings": ""}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            s = seat_joint(model, T_femur_patella, T_femur_tibia, dofs=dofs, material=material, method=method,
                           max_depth_mm=max_depth_mm, **kw)
        except SeatingError as e:
            info["error"] = str(e)
            info["residual_n"] = e.residual_n
            return None, info
    info["warnings"] = " | ".join(dict.fromkeys(str(w.message) for w in caught))
    load = float(np.linalg.norm(s.load_n))
    info.update({"converged": True, "moved_mm": s.moved_mm, "moved_deg": s.moved_deg,
                 **{k: v for k, v in s.pose_change.items() if k.startswith("d_")},
                 "frame_moved_mm": s.pose_change["moved_mm"], "frame_moved_deg": s.pose_change["moved_deg"],
                 "tension_n": s.tension_n, "residual_n": s.residual_n,
                 "residual_pct": 100.0 * s.residual_n / load if load > 0 else np.nan,
                 "iterations": s.iterations, "evaluations": s.evaluations, "force_n": s.result.force_n,
                 "T_seated": s.patella.T_pose.round(9).tolist()})
    return s, info


def _to_truth(model, position, trial, T):
    """Distance (mm, deg) of the patellar frame at ``T`` from the specimen's true pose, when the
    specimen states one (synthetic specimens: ``specimen.json`` ``true_poses``); NaN otherwise."""
    from pfdea.frames import invert, rotation_angle_deg

    truth = ((model.info or {}).get("true_poses") or {}).get(f"{position}/trial_{trial}")
    if truth is None or "T_femur_patella" not in truth:
        return np.nan, np.nan
    Tt = np.reshape(np.asarray(truth["T_femur_patella"], float), (4, 4))
    F = np.asarray(model.patella.frame, float)
    a, b = Tt @ F, np.asarray(T, float) @ F
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3])), float(rotation_angle_deg(invert(a) @ b))


# ------------------------------------------------------------------------------ Aim 2, both modes
def load_driven_table(raw_dir=RAW, specimens=(1, 2), positions=None, dofs=DOFS, material=None,
                      method: str = "ray", max_depth_mm: float = 10.0, progress: bool = True):
    """Model and film facet rows of every specimen position in the kinematic and the seated modes.

    The kinematic rows are :func:`pfdea.aims.validation.solve_position`'s; the seated rows are
    :func:`pfdea.aims.validation.model_rows` of the seated contact, with the same film rows. The
    ``method`` column holds the *mode* (``kinematic``, ``seated_translation``, ``seated_all``) so
    that :func:`pfdea.aims.validation.facet_comparison`, ``lateral_medial``, ``agreement`` and
    ``map_comparison`` compare the modes as they compare contact methods; ``contact_method``
    holds the contact method used by all modes.

    Returns
    -------
    table : DataFrame
        Tidy facet rows (:func:`pfdea.aims.validation.solve_position` columns + ``contact_method``).
    results : dict
        ``(specimen, position, mode) -> ContactResult`` (for ``map_comparison``).
    models : dict
        ``specimen -> JointModel``.
    seatings : DataFrame
        One row per (specimen, position, mode != kinematic): :func:`seat_pose`'s info, the kinematic
        contact force, and the distance of each pose from the true pose where the specimen states
        one (``kinematic_to_truth_mm/deg``, ``seated_to_truth_mm/deg``).

    Examples
    --------
    >>> from pfdea.synth.example import example_raw_dir
    >>> t, res, mods, s = load_driven_table(example_raw_dir(), (1,), ["30_neutral"], ["translation"],
    ...                                     progress=False)
    >>> sorted(t.method.unique()), s.converged.tolist()
    (['kinematic', 'seated_translation'], [True])
    """
    dofs = _dofs_list(dofs)
    positions = _val.validation_positions() if positions is None else list(positions)
    if not positions:
        raise InputError("positions: give at least one position")
    material = _val.BASE_MATERIAL if material is None else material
    parts, results, models, seat_rows = [], {}, {}, []
    jobs = [(s, p) for s in specimens for p in positions]
    iterator = jobs
    if progress:
        from tqdm.auto import tqdm
        iterator = tqdm(jobs, desc="seating positions", disable=None, leave=False)
    for spec, pos in iterator:
        if spec not in models:
            models[spec] = _val.load_specimen(specimen_dir(raw_dir, spec))
        model = models[spec]
        folder = specimen_dir(raw_dir, spec) / "positions" / pos
        res, rows = _val.solve_position(model, folder, material, method, max_depth_mm)
        rows = rows.assign(method=KINEMATIC, contact_method=method)
        parts.append(rows)
        results[(spec, pos, KINEMATIC)] = res
        pose = _val.position_pose(model, folder)
        film = rows[rows.source == "film"]
        k_mm, k_deg = _to_truth(model, pose["position"], pose["trial"], pose["T_femur_patella"])
        for d in dofs:
            mode = mode_name(d)
            s, info = seat_pose(model, pose["T_femur_patella"], pose.get("T_femur_tibia"), d, material, method,
                                max_depth_mm=max_depth_mm)
            row = {"specimen": model.name, "position": pose["position"], "trial": pose["trial"], "mode": mode,
                   "dofs": d, "kinematic_force_n": res.force_n, **info,
                   "kinematic_to_truth_mm": k_mm, "kinematic_to_truth_deg": k_deg}
            if s is not None:
                row["seated_to_truth_mm"], row["seated_to_truth_deg"] = _to_truth(
                    model, pose["position"], pose["trial"], s.patella.T_pose)
                m_rows = _val.model_rows(s.result, model).assign(source="model")
                m_rows.insert(0, "specimen", model.name)
                m_rows.insert(1, "position", pose["position"])
                m_rows.insert(2, "trial", pose["trial"])
                m_rows.insert(3, "method", mode)
                parts.append(pd.concat([m_rows, film.assign(method=mode)], ignore_index=True)
                             .assign(contact_method=method))
                results[(spec, pos, mode)] = s.result
            seat_rows.append(row)
    seatings = pd.DataFrame(seat_rows)
    failed = seatings[~seatings.converged]
    if len(failed):
        warnings.warn(f"load_driven_table: {len(failed)} of {len(seatings)} seatings failed and are left out of "
                      f"the statistics: " + "; ".join(f"{r.specimen} {r.position} {r.mode}: {r.error[:120]}"
                                                      for r in failed.itertuples()), UserWarning, stacklevel=2)
    return pd.concat(parts, ignore_index=True), results, models, seatings


def seating_poses(seatings: pd.DataFrame) -> pd.DataFrame:
    """How far the seated poses moved: per mode, median / max over positions of the motion and
    the Grood & Suntay changes, the share of seatings that converged, and the distance from the
    true pose (synthetic specimens) before and after seating.

    Examples
    --------
    >>> s = pd.DataFrame({"mode": "seated_all", "converged": [True, True], "frame_moved_mm": [1.0, 3.0],
    ...                   "frame_moved_deg": [2.0, 4.0]})
    >>> seating_poses(s)[["mode", "n", "n_converged", "frame_moved_mm_median"]].values.tolist()
    [['seated_all', 2, 2, 2.0]]
    """
    cols = [c for c in ("frame_moved_mm", "frame_moved_deg", "d_flexion_deg", "d_spin_deg", "d_tilt_deg",
                        "d_shift_mm", "d_anterior_mm", "d_superior_mm", "tension_n", "force_n",
                        "kinematic_force_n", "kinematic_to_truth_mm", "seated_to_truth_mm",
                        "kinematic_to_truth_deg", "seated_to_truth_deg", "residual_pct")
            if c in seatings]
    out = []
    for mode, g in seatings.groupby("mode", sort=False):
        ok = g[g.converged]
        row = {"mode": mode, "n": len(g), "n_converged": len(ok)}
        for c in cols:
            v = ok[c].to_numpy(float)
            row[f"{c}_median"] = float(np.median(v)) if len(v) else np.nan
            row[f"{c}_max_abs"] = float(np.abs(v).max()) if len(v) else np.nan
        out.append(row)
    return pd.DataFrame(out)


def _complete(comparison: pd.DataFrame) -> pd.DataFrame:
    """Keep, per mode, only the (specimen, position) pairs every mode has (failed seatings drop a
    position from all modes, so that the modes are compared on the same positions)."""
    keys = comparison.groupby(["specimen", "position"]).method.nunique()
    full = keys[keys == comparison.method.nunique()].index
    idx = pd.MultiIndex.from_frame(comparison[["specimen", "position"]])
    return comparison[idx.isin(full)].reset_index(drop=True)


def agreement_by_mode(table: pd.DataFrame):
    """Tables 4.1/4.2 layout, lateral/medial ratios and the seed's agreement statistics per mode,
    by :func:`pfdea.aims.validation.facet_comparison`, ``lateral_medial`` and ``agreement`` (the
    functions of the kinematic-only study), on the positions every mode has.

    Returns
    -------
    comparison, ratios, agreement : DataFrame
        ``agreement`` has ``method`` (= mode), ``key``, ``value``.

    Examples
    --------
    >>> from pfdea.datasets import dissertation_table
    >>> t = pd.concat([dissertation_table("4.1"), dissertation_table("4.2")])
    >>> rows = []
    >>> for mode in ("kinematic", "seated_all"):
    ...     for src, col in (("film", "exp"), ("model", "dea")):
    ...         rows.append(t.assign(method=mode, source=src, trial=1,
    ...                              mean_mpa=t[f"{col}_mean_mpa"], peak_mpa=t[f"{col}_peak_mpa"]))
    >>> c, r, a = agreement_by_mode(pd.concat(rows))
    >>> a.pivot(index="key", columns="method", values="value").loc["spec2_lateral_peak_pearson_r"].round(3).tolist()
    [0.898, 0.898]
    """
    comparison = _complete(_val.facet_comparison(table))
    return comparison, _val.lateral_medial(comparison), _val.agreement(comparison)


def agreement_summary(agreement: pd.DataFrame, keys=AGREEMENT_KEYS) -> pd.DataFrame:
    """The agreement statistics side by side: one row per key, one column per mode, and for each
    seated mode the change from kinematic and whether it is an improvement (``better_<mode>``:
    larger r; smaller absolute bias; narrower limits of agreement).

    Examples
    --------
    >>> a = pd.DataFrame({"method": ["kinematic", "seated_all"] * 2,
    ...                   "key": ["spec1_ratio_mean_pearson_r"] * 2 + ["spec1_ratio_mean_ba_bias"] * 2,
    ...                   "value": [0.5, 0.7, -0.3, 0.1]})
    >>> agreement_summary(a, keys=["spec1_ratio_mean_pearson_r", "spec1_ratio_mean_ba_bias"])["better_seated_all"].tolist()
    [True, True]
    """
    wide = agreement.pivot_table(index="key", columns="method", values="value", aggfunc="first", sort=False)
    modes = list(dict.fromkeys(agreement.method))
    if KINEMATIC not in modes:
        raise InputError("agreement_summary: needs the kinematic mode's rows")
    keys = [k for k in keys if k in wide.index]
    out = wide.loc[keys, modes].reset_index().rename_axis(columns=None)
    for mode in modes:
        if mode == KINEMATIC:
            continue
        out[f"change_{mode}"] = out[mode] - out[KINEMATIC]
        better = []
        for k, kin, sea in zip(out.key, out[KINEMATIC], out[mode]):
            if k.endswith("pearson_r") or k.startswith("C_r_"):
                better.append(bool(sea > kin))
            elif k.endswith("ba_bias") or k == "ba_bias_mean_of_four":
                better.append(bool(abs(sea) < abs(kin)))
            elif k.endswith(("_ba_lower", "_ba_upper")):
                lo, hi = (k.rsplit("_", 1)[0] + s for s in ("_lower", "_upper"))
                widths = [float(wide.loc[hi, m] - wide.loc[lo, m]) for m in (mode, KINEMATIC)]
                better.append(bool(widths[0] < widths[1]))
            else:
                better.append(None)
        out[f"better_{mode}"] = better
    return out


def map_summary(maps: pd.DataFrame) -> pd.DataFrame:
    """Map correlation and Dice per mode (:func:`pfdea.aims.validation.map_comparison` rows): mean
    and median over positions, and for each seated mode the paired change from kinematic (mean)
    and the number of positions where it is higher.

    Examples
    --------
    >>> m = pd.DataFrame({"specimen": "s", "position": ["a", "b"] * 2, "method": ["kinematic"] * 2 + ["seated_all"] * 2,
    ...                   "map_r": [0.5, 0.6, 0.7, 0.5], "dice": [0.8, 0.8, 0.9, 0.9]})
    >>> map_summary(m)[["mode", "map_r_mean", "map_r_n_higher"]].values.tolist()
    [['kinematic', 0.55, nan], ['seated_all', 0.6, 1.0]]
    """
    key = ["specimen", "position"]
    base = maps[maps.method == KINEMATIC].set_index(key)
    out = []
    for mode, g in maps.groupby("method", sort=False):
        g = g.set_index(key)
        row = {"mode": mode, "n": len(g)}
        for c in ("map_r", "dice"):
            row[f"{c}_mean"] = float(g[c].mean())
            row[f"{c}_median"] = float(g[c].median())
            if mode == KINEMATIC:
                row[f"{c}_change_mean"] = row[f"{c}_n_higher"] = np.nan
            else:
                d = (g[c] - base[c].reindex(g.index)).dropna()
                row[f"{c}_change_mean"] = float(d.mean())
                row[f"{c}_n_higher"] = float((d > 0).sum())
        out.append(row)
    return pd.DataFrame(out)


# ------------------------------------------------------------------------ Appendix C, both modes
def seated_monte_carlo(model, poses: dict, tibia_poses: dict, sd_mm=0.7, sd_deg=0.9, n_draws: int = 200,
                       seed: int = 0, dofs: str = "all", material=None, method: str = "ray",
                       progress: bool = False) -> pd.DataFrame:
    """:func:`pfdea.aims.sensitivity.kinematic_monte_carlo` in load-driven mode.

    The same draws (:func:`pfdea.aims.sensitivity.draw_perturbations` with ``n_draws`` and
    ``seed``) perturb the patella as there (:func:`pfdea.aims.sensitivity.perturbation` about the
    posed patellar-frame origin, femoral anatomical axes); each perturbed pose is then seated
    (:func:`seat_pose`) with the patellar tendon of the *unperturbed* pose (tibial point and
    length, :func:`tendon_geometry`). Draw -1 is the unperturbed pose, seated.

    Parameters
    ----------
    poses, tibia_poses : dict
        ``position -> T_femur_patella`` and ``position -> T_femur_tibia``.

    Returns
    -------
    DataFrame
        ``position, draw, dx_mm ... rz_deg, converged, moved_mm, moved_deg, to_nominal_mm,
        to_nominal_deg`` (patellar frame of the seated draw vs the seated nominal), then the facet
        rows of :func:`pfdea.aims.sensitivity.facet_summary` (NaN when the seating failed),
        ``error`` and ``warnings`` (the seating's, as :func:`seat_pose`; e.g. a draw seated by
        continuation after a floating equilibrium).

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.synth.example import example_model
    >>> m = example_model()
    >>> truth = m.info["true_poses"]["45_neutral/trial_1"]
    >>> T_fp, T_ft = (np.reshape(truth[k], (4, 4)) for k in ("T_femur_patella", "T_femur_tibia"))
    >>> mc = seated_monte_carlo(m, {"45": T_fp}, {"45": T_ft}, 0.0, 0.0, n_draws=2, dofs="translation")
    >>> t = mc[mc.facet == "total"]
    >>> bool(np.allclose(t.mean_mpa, t.mean_mpa.iloc[0])), bool(t.to_nominal_mm.max() < 1e-6)
    (True, True)
    """
    from tqdm.auto import tqdm

    from pfdea.frames import invert, rotation_angle_deg

    if not isinstance(poses, dict) or not poses:
        raise InputError("poses: expected a non-empty dict {position: T_femur_patella}")
    missing = sorted(set(poses) - set(tibia_poses or {}))
    if missing:
        raise InputError(f"tibia_poses: no T_femur_tibia for positions {missing} (the patellar tendon needs it)")
    draws = _sens.draw_perturbations(n_draws, sd_mm, sd_deg, seed)
    nominal = pd.DataFrame([[-1] + [0.0] * 6], columns=draws.columns)
    table = pd.concat([nominal, draws], ignore_index=True)
    comps = table[list(_sens.PERTURBATION_AXES)].to_numpy()
    axes = _sens.femoral_axes(model)
    material = _val.BASE_MATERIAL if material is None else material
    F = np.asarray(model.patella.frame, float)
    rows = []
    bar = tqdm(total=len(poses) * len(table), desc="seated Monte Carlo", disable=None if progress else True)
    for position, T in poses.items():
        T = np.asarray(T, float)
        tendon = tendon_geometry(model, T, tibia_poses[position])
        centre = _sens.patella_centre(model, T)
        P_nominal = None
        for draw, c in zip(table.draw, comps):
            delta = _sens.perturbation(c[:3], c[3:], centre, axes)
            s, info = seat_pose(model, delta @ T, tibia_poses[position], dofs, material, method, tendon)
            head = {"position": position, "draw": int(draw), **dict(zip(_sens.PERTURBATION_AXES, c)),
                    "converged": info["converged"], "moved_mm": info.get("moved_mm", np.nan),
                    "moved_deg": info.get("moved_deg", np.nan)}
            if s is None:
                summ = pd.DataFrame({"facet": ["lateral", "medial", "total"]})
                head.update(to_nominal_mm=np.nan, to_nominal_deg=np.nan)
            else:
                P = s.patella.T_pose @ F
                if draw == -1:
                    P_nominal = P
                if P_nominal is None:
                    head.update(to_nominal_mm=np.nan, to_nominal_deg=np.nan)
                else:
                    head.update(to_nominal_mm=float(np.linalg.norm(P[:3, 3] - P_nominal[:3, 3])),
                                to_nominal_deg=float(rotation_angle_deg(invert(P_nominal) @ P)))
                summ = _sens.facet_summary(model, s.result)
            for k, (name, v) in enumerate(head.items()):
                summ.insert(k, name, v)
            summ["error"] = info["error"]
            summ["warnings"] = info["warnings"]
            rows.append(summ)
            bar.update()
    bar.close()
    return pd.concat(rows, ignore_index=True)


def monte_carlo(model, poses: dict, tibia_poses: dict, sd_mm=0.7, sd_deg=0.9, n_draws: int = 200, seed: int = 0,
                dofs=DOFS, material=None, method: str = "ray", progress: bool = False) -> pd.DataFrame:
    """The kinematic Monte Carlo (:func:`pfdea.aims.sensitivity.kinematic_monte_carlo`, unchanged) and
    :func:`seated_monte_carlo` for each of ``dofs``, on the same draws; a leading ``mode`` column.

    Seated draws that failed are kept (``converged`` False) and announced with a warning.

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.synth.example import example_model
    >>> m = example_model()
    >>> truth = m.info["true_poses"]["45_neutral/trial_1"]
    >>> T_fp, T_ft = (np.reshape(truth[k], (4, 4)) for k in ("T_femur_patella", "T_femur_tibia"))
    >>> mc = monte_carlo(m, {"45": T_fp}, {"45": T_ft}, n_draws=2, dofs=["translation"])
    >>> mc.groupby("mode").draw.nunique().to_dict()
    {'kinematic': 3, 'seated_translation': 3}
    """
    dofs = _dofs_list(dofs)
    kin = _sens.kinematic_monte_carlo(model, poses, sd_mm, sd_deg, n_draws, seed, material, method, progress)
    kin.insert(0, "mode", KINEMATIC)
    kin["converged"] = True
    parts = [kin]
    for d in dofs:
        s = seated_monte_carlo(model, poses, tibia_poses, sd_mm, sd_deg, n_draws, seed, d, material, method,
                               progress)
        s.insert(0, "mode", mode_name(d))
        parts.append(s)
    out = pd.concat(parts, ignore_index=True)
    failed = out[(out.facet == "total") & ~out.converged.astype(bool)]
    if len(failed):
        warnings.warn(f"monte_carlo: {len(failed)} seated draws failed and are left out of the bands "
                      f"({failed.groupby(['mode', 'position']).size().to_dict()})", UserWarning, stacklevel=2)
    return out


def mode_bands(mc: pd.DataFrame, level: float = 0.95) -> pd.DataFrame:
    """:func:`pfdea.aims.sensitivity.confidence_bands` per mode, over the converged draws, relative
    to the mode's own unperturbed value; ``n_failed`` counts the draws left out.

    Examples
    --------
    >>> mc = pd.DataFrame({"mode": "kinematic", "position": "p", "facet": "total", "draw": [-1, 0, 1, 2],
    ...                    "converged": True, "area_mm2": 1.0, "mean_mpa": [1.0, 0.9, 1.0, 1.1],
    ...                    "peak_mpa": 2.0, "force_n": 3.0})
    >>> mode_bands(mc).query("metric == 'mean_mpa'")[["mode", "lower_pct", "n_failed"]].round(2).values.tolist()
    [['kinematic', -9.5, 0]]
    """
    out = []
    for mode, g in mc.groupby("mode", sort=False):
        ok = g[g.converged.astype(bool)]
        if ok[ok.draw == -1].empty:
            raise InputError(f"mode_bands: the unperturbed pose (draw -1) of mode {mode!r} has no result")
        b = _sens.confidence_bands(ok.drop(columns=["mode"]), level)
        n_all = g[g.draw >= 0].groupby(["position", "facet"]).draw.nunique()
        b["n_failed"] = [int(n_all.loc[(p, f)]) - int(n) for p, f, n in zip(b.position, b.facet, b.n_draws)]
        b.insert(0, "mode", mode)
        out.append(b)
    return pd.concat(out, ignore_index=True)


def mode_ratio_bands(mc: pd.DataFrame, level: float = 0.95) -> pd.DataFrame:
    """Band of the lateral / medial mean-stress ratio per mode
    (:func:`pfdea.aims.sensitivity.ratio_bands`, converged draws).

    Examples
    --------
    >>> mc = pd.DataFrame({"mode": "kinematic", "position": "p", "draw": [-1, -1, 0, 0], "converged": True,
    ...                    "facet": ["lateral", "medial"] * 2, "mean_mpa": [2.0, 1.0, 3.0, 1.0]})
    >>> mode_ratio_bands(mc)[["mode", "nominal", "median"]].values.tolist()
    [['kinematic', 2.0, 3.0]]
    """
    ok = mc[mc.converged.astype(bool)]
    r = _sens.ratio_bands(ok.assign(scenario="-", method=ok["mode"]), level)
    return r.drop(columns=["scenario"]).rename(columns={"method": "mode"})


def band_summary(bands: pd.DataFrame, metric: str = "mean_mpa", facet: str = "total") -> pd.DataFrame:
    """The headline: per mode, the band of ``facet`` ``metric`` over the positions (lowest
    ``lower_pct``, highest ``upper_pct``), its width and the width relative to kinematic.

    Examples
    --------
    >>> b = pd.DataFrame({"mode": ["kinematic", "seated_all"], "position": "p", "facet": "total",
    ...                   "metric": "mean_mpa", "lower_pct": [-60.0, -6.0], "upper_pct": [70.0, 7.0],
    ...                   "nominal": [1.0, 0.9], "n_draws": 10, "n_failed": 0})
    >>> band_summary(b)[["mode", "width_pct", "width_vs_kinematic"]].values.tolist()
    [['kinematic', 130.0, 1.0], ['seated_all', 13.0, 0.1]]
    """
    b = bands[(bands.metric == metric) & (bands.facet == facet)]
    out = []
    for mode, g in b.groupby("mode", sort=False):
        out.append({"mode": mode, "facet": facet, "metric": metric, "positions": ", ".join(g.position),
                    "nominal_min": float(g.nominal.min()), "nominal_max": float(g.nominal.max()),
                    "lower_pct": float(g.lower_pct.min()), "upper_pct": float(g.upper_pct.max()),
                    "n_draws": int(g.n_draws.min()), "n_failed": int(g.n_failed.max()) if "n_failed" in g else 0})
    out = pd.DataFrame(out)
    out["width_pct"] = out.upper_pct - out.lower_pct
    if (out["mode"] == KINEMATIC).any():
        out["width_vs_kinematic"] = out.width_pct / float(out.loc[out["mode"] == KINEMATIC, "width_pct"].iloc[0])
    return out


# ---------------------------------------------------------------------------------- figures
def plot_pose_change(axes, seatings: pd.DataFrame):
    """How far the seated poses moved: patellar-frame translation (mm) and rotation (deg) per
    position, one bar group per seated mode (two axes).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> s = pd.DataFrame({"specimen": "s", "position": ["a", "a"], "mode": ["seated_translation", "seated_all"],
    ...                   "converged": True, "frame_moved_mm": [1.0, 2.0], "frame_moved_deg": [0.0, 5.0]})
    >>> axes = plot_pose_change(plt.subplots(1, 2)[1], s)
    """
    ok = seatings[seatings.converged.astype(bool)]
    labels = list(dict.fromkeys(ok.specimen.str.replace("specimen_", "spec ") + " " + ok.position))
    modes = list(dict.fromkeys(ok["mode"]))
    x = np.arange(len(labels))
    width = 0.8 / max(len(modes), 1)
    for ax, col, unit in zip(axes, ("frame_moved_mm", "frame_moved_deg"), ("mm", "deg")):
        for k, mode in enumerate(modes):
            g = ok[ok["mode"] == mode]
            lab = g.specimen.str.replace("specimen_", "spec ") + " " + g.position
            v = pd.Series(g[col].to_numpy(), index=lab).reindex(labels)
            ax.bar(x + k * width, v, width, label=mode)
        ax.set_xticks(x + 0.5 * (len(modes) - 1) * width, labels, rotation=60, ha="right", fontsize=7)
        ax.set_ylabel(f"seated - measured pose ({unit})")
        ax.legend(fontsize=8)
    axes[0].set_title("translation of the patellar frame origin")
    axes[1].set_title("rotation of the patella")
    return axes


def plot_band_comparison(ax, bands: pd.DataFrame, metric: str = "mean_mpa", facet: str = "total"):
    """The Monte Carlo band of ``facet`` ``metric`` per position, one error bar per mode, as % of
    the mode's unperturbed value (2.5-97.5 %).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> b = pd.DataFrame({"mode": ["kinematic", "seated_all"], "position": "p", "facet": "total",
    ...                   "metric": "mean_mpa", "lower_pct": [-60.0, -6.0], "upper_pct": [70.0, 7.0],
    ...                   "median": [1.0, 0.9], "nominal": [1.0, 0.9]})
    >>> ax = plot_band_comparison(plt.subplots()[1], b)
    """
    b = bands[(bands.metric == metric) & (bands.facet == facet)]
    positions = list(dict.fromkeys(b.position))
    modes = list(dict.fromkeys(b["mode"]))
    width = 0.8 / max(len(modes), 1)
    for k, mode in enumerate(modes):
        g = b[b["mode"] == mode].set_index("position").reindex(positions)
        med = 100.0 * (g["median"] - g.nominal) / g.nominal
        x = np.arange(len(positions)) + k * width
        ax.errorbar(x, med, yerr=[med - g.lower_pct, g.upper_pct - med], fmt="o", capsize=4, label=mode)
    ax.axhline(0.0, color="k", linewidth=0.8)
    ax.set_xticks(np.arange(len(positions)) + 0.5 * (len(modes) - 1) * width, positions)
    ax.set_xlabel("knee position (flexion ° _ alignment)")
    names = {"mean_mpa": "mean stress", "peak_mpa": "peak stress", "force_n": "contact force",
             "area_mm2": "contact area"}
    ax.set_ylabel(f"{facet} {names.get(metric, metric)}: % of unperturbed")
    ax.legend(fontsize=8, title="median, 2.5-97.5 %", title_fontsize=8)
    return ax


def plot_agreement(ax, ratios: pd.DataFrame, metric: str = "mean"):
    """Film vs model lateral/medial ``metric`` stress ratio, one marker set per mode, identity line.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> r = pd.DataFrame({"method": ["kinematic", "seated_all"], "exp_mean_ratio": [1.0, 1.0],
    ...                   "dea_mean_ratio": [1.2, 0.9]})
    >>> ax = plot_agreement(plt.subplots()[1], r)
    """
    lo = hi = None
    for mode, g in ratios.groupby("method", sort=False):
        x, y = g[f"exp_{metric}_ratio"], g[f"dea_{metric}_ratio"]
        ax.plot(x, y, "o", label=mode, alpha=0.8)
        lo = min(x.min(), y.min()) if lo is None else min(lo, x.min(), y.min())
        hi = max(x.max(), y.max()) if hi is None else max(hi, x.max(), y.max())
    ax.plot([lo, hi], [lo, hi], "k--", linewidth=0.8, label="identity")
    ax.set_xlabel(f"film lateral / medial {metric} stress (ratio, no unit)")
    ax.set_ylabel(f"DEA lateral / medial {metric} stress (ratio, no unit)")
    ax.legend(fontsize=8)
    return ax


# ---------------------------------------------------------------------------------- the study
#: Parameters of the load-driven study (:func:`build`, :func:`study_tables`).
DEFAULTS = {"specimens": [1, 2], "positions": None, "dofs": list(DOFS), "method": "ray", "max_depth_mm": 10.0,
            "mc_specimen": _sens.SPECIMEN, "mc_positions": list(_sens.MC_POSITIONS), "n_draws": 200, "seed": 0,
            "scenario": "upper"}


def study_tables(tables: dict, raw_dir=RAW, params=None) -> StudyTables:
    """The load-driven tables (``07_*``) with the parameters that made them (the rig loads, the
    DSX precision of the scenario and the material added) and the specimen folders as inputs.

    Examples
    --------
    >>> from pfdea.synth.example import example_raw_dir
    >>> st = study_tables({"07_demo": pd.DataFrame({"a": [1.0]})}, example_raw_dir(),
    ...                   {"specimens": [1], "positions": ["0_neutral"]})
    >>> st.name, st.parameters["sd_mm"], st.parameters["rig_loads_n"]
    ('07_load_driven', 0.7, [51.0, 87.0, 77.0])
    """
    from pfdea.equilibrium import FORCE_TOL, RIG_MUSCLES

    p = merge_parameters(DEFAULTS, params, "seating.study_tables")
    if p["positions"] is None:
        p["positions"] = _val.validation_positions()
    if p["scenario"] not in _sens.DSX_PRECISION:
        raise InputError(f"scenario={p['scenario']!r}: use one of {sorted(_sens.DSX_PRECISION)}")
    prec = _sens.DSX_PRECISION[p["scenario"]]
    m = _val.BASE_MATERIAL
    p = {**p, "dofs": list(p["dofs"]), "sd_mm": prec["sd_mm"], "sd_deg": prec["sd_deg"],
         "rig_loads_n": [mu.force_n for mu in RIG_MUSCLES],
         "rig_angles_deg": [mu.coronal_angle_deg for mu in RIG_MUSCLES], "force_tol": FORCE_TOL,
         "material": {"E": m.E, "nu": m.nu, "law": m.law}}
    specs = list(dict.fromkeys([*p["specimens"], p["mc_specimen"]]))
    inputs = list(dict.fromkeys(specimen_dir(raw_dir, s) for s in specs))
    return StudyTables("07_load_driven", as_dataframes(tables), p, inputs, decimals=6)


def build(raw_dir=RAW, params=None, progress: bool = True) -> StudyTables:
    """Every table of notebook 07 (``07_*``) as :class:`~pfdea.aims.tables.StudyTables`.

    Aim 2 (needs two specimens for the agreement statistics): ``07_seatings, 07_seating_poses,
    07_facet_stress, 07_facet_comparison, 07_lateral_medial, 07_agreement, 07_agreement_summary,
    07_published_agreement, 07_map_comparison, 07_map_summary``; Appendix C (``n_draws`` > 0):
    ``07_mc, 07_mc_bands, 07_mc_ratio_bands, 07_band_summary``.

    Examples
    --------
    >>> from pfdea.synth.example import example_raw_dir
    >>> st = build(example_raw_dir(), {"specimens": [1], "positions": ["30_neutral", "15_ir5", "0_neutral"],
    ...                                "dofs": ["translation"], "mc_positions": ["30_neutral"], "n_draws": 2},
    ...            progress=False)
    >>> "07_band_summary" in st, "07_agreement" in st      # one specimen: no agreement statistics
    (True, False)
    """
    p = merge_parameters(DEFAULTS, params, "seating.build")
    raw_dir = Path(raw_dir)
    dofs = _dofs_list(p["dofs"])
    t = {}
    table, results, models, seatings = load_driven_table(raw_dir, p["specimens"], p["positions"], dofs,
                                                         method=p["method"], max_depth_mm=p["max_depth_mm"],
                                                         progress=progress)
    t["07_seatings"] = seatings.drop(columns=["T_seated"], errors="ignore")
    t["07_seating_poses"] = seating_poses(seatings)
    t["07_facet_stress"] = table
    maps = _val.map_comparison(results, models, raw_dir)[0]
    t["07_map_comparison"] = maps
    t["07_map_summary"] = map_summary(maps)
    if len(p["specimens"]) == 2:
        comp, ratios, agree = agreement_by_mode(table)
        t["07_facet_comparison"], t["07_lateral_medial"], t["07_agreement"] = comp, ratios, agree
        t["07_agreement_summary"] = agreement_summary(agree)
        t["07_published_agreement"] = _val.published_agreement(agree)
    if p["n_draws"]:
        prec = _sens.DSX_PRECISION[p["scenario"]]
        model = _val.load_specimen(specimen_dir(raw_dir, p["mc_specimen"]))
        poses, tibias = {}, {}
        for pos in p["mc_positions"]:
            pose = _val.position_pose(model, specimen_dir(raw_dir, p["mc_specimen"]) / "positions" / pos)
            poses[pos], tibias[pos] = pose["T_femur_patella"], pose.get("T_femur_tibia")
        mc = monte_carlo(model, poses, tibias, prec["sd_mm"], prec["sd_deg"], int(p["n_draws"]), p["seed"], dofs,
                         method=p["method"], progress=progress)
        t["07_mc"] = mc
        t["07_mc_bands"] = bands = mode_bands(mc)
        t["07_mc_ratio_bands"] = mode_ratio_bands(mc)
        t["07_band_summary"] = band_summary(bands)
    return study_tables(t, raw_dir, p)


def run(raw_dir=RAW, out_dir=PROCESSED, **params) -> dict:
    """:func:`build` then :meth:`StudyTables.save` to ``out_dir``; returns the tables by name."""
    st = build(raw_dir, params)
    st.save(out_dir)
    return dict(st.tables)
