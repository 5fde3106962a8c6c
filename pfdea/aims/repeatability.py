"""Aim 1: repeatability of the in-vitro rig (seed chapter 3: 3.1.2 methods, 3.1.3 results,
Tables 3.1-3.3, Figures 3.4-3.5).

One specimen is removed and remounted three times; at four positions (15 deg neutral, 15 deg with
5 deg internal femoral rotation, 45 and 75 deg neutral) the rig records the registration cubes
(digitiser) and the pressure film. This module turns those inputs into the dissertation's
repeatability outcomes:

1. **kinematics per trial** (:func:`trial_kinematics`): cube frames from the digitised faces
   (:func:`pfdea.frames.block_frame`), each body's MR-to-lab transform from its cube seen in MR and
   in the lab (seed Eq. 4.5, :func:`pfdea.model.posed_bodies`), the MR landmarks carried to the lab
   by that transform, anatomical frames (:func:`pfdea.frames.anatomical_frame`) and the Grood &
   Suntay angles and translations of the patellofemoral (PF) and tibiofemoral (TF) joints
   (:func:`pfdea.frames.joint_angles`);
2. **film facet metrics per trial** (:func:`trial_facet_metrics`): the I-Scan export read by
   :func:`pfdea.sensor.read_iscan`, divided into medial and lateral boxes with the specimen's
   caliper facet-width fraction (:func:`pfdea.sensor.facet_metrics`);
3. **tables in the dissertation's layout and columns** (so they merge with
   :func:`pfdea.datasets.dissertation_table`): SD over trials per position plus mean and SD of
   those SDs (:func:`translation_sd_table` = Table 3.1, :func:`rotation_sd_table` = Table 3.2),
   SD as % of the mean (:func:`contact_sd_percent_table` = Table 3.3);
4. ICC(1,1) per outcome and per outcome group (:func:`icc_table`), the seed's repeatability
   criteria (:func:`criteria_table`), the published numbers side by side
   (:func:`compare_with_dissertation`), and, for a phantom, the error of the recovered kinematics
   against the true poses it was made with (:func:`truth_kinematics`, :func:`truth_error_table`).

:func:`run` computes every table of notebook 01 and saves each with provenance.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from pfdea.aims.tables import StudyTables, as_dataframes, merge_parameters
from pfdea.errors import InputError
from pfdea.layout import read_points, read_specimen, trial_folders
from pfdea.paths import PROCESSED, RAW

__all__ = [
    "REPEAT_POSITIONS", "TRANSLATIONS", "ROTATIONS", "CONTACT_MEASURES", "POSITION_LABELS",
    "position_label", "trial_kinematics", "truth_kinematics",
    "truth_error_table", "truth_error_summary", "trial_facet_metrics", "translation_sd_table",
    "rotation_sd_table", "contact_sd_percent_table", "sd_layout", "wide_table",
    "compare_with_dissertation", "icc_table", "criteria_table", "flexion_facets", "pressure_maps",
    "plot_pressure_maps", "plot_facets_vs_flexion", "threshold_sensitivity", "trend_table",
    "FILM_THRESHOLD_MPA", "side_by_side", "study_tables", "build", "DEFAULTS", "run",
]

#: The four Aim 1 positions with three remounted trials (seed 3.1.2.3), in the tables' row order.
REPEAT_POSITIONS = ("15_neutral", "15_ir5", "45_neutral", "75_neutral")

#: Row labels of Tables 3.1-3.3 (as transcribed in pfdea.datasets).
POSITION_LABELS = {"15_neutral": "15, neutral", "15_ir5": "15, internal rotation 5°",
                   "45_neutral": "45, neutral", "75_neutral": "75, neutral"}

#: (joint, Table 3.1 direction) -> key of :func:`pfdea.frames.joint_angles`.
TRANSLATIONS = {
    ("patellofemoral", "lateral_medial"): "shift_mm",
    ("patellofemoral", "anterior_posterior"): "anterior_mm",
    ("patellofemoral", "superior_inferior"): "superior_mm",
    ("tibiofemoral", "lateral_medial"): "lateral_mm",
    ("tibiofemoral", "anterior_posterior"): "anterior_mm",
    ("tibiofemoral", "superior_inferior"): "distraction_mm",
}
#: (joint, Table 3.2 rotation) -> key of :func:`pfdea.frames.joint_angles`.
ROTATIONS = {
    ("patellofemoral", "flexion"): "flexion_deg",
    ("patellofemoral", "spin"): "spin_deg",
    ("patellofemoral", "tilt"): "tilt_deg",
    ("tibiofemoral", "flexion"): "flexion_deg",
    ("tibiofemoral", "varus_valgus"): "valgus_deg",
    ("tibiofemoral", "internal_external"): "external_rotation_deg",
}
#: Table 3.3 measure -> column of :func:`pfdea.sensor.facet_metrics`.
CONTACT_MEASURES = {"contact_area": "area_mm2", "average_pressure": "mean_mpa", "peak_pressure": "peak_mpa"}

#: Film noise threshold (MPa) of the study: 5 x the phantom film's per-sensel noise SD (0.01 MPa,
#: specimen.json film_model). Without it, stray single noise sensels far from the imprint stretch the
#: loaded bounding box that places the boxed medial/lateral line (seed 3.1.2.4), and the facet
#: areas swing by ~20 % between trials (see :func:`threshold_sensitivity`).
FILM_THRESHOLD_MPA = 0.05

_JOINTS = {"patellofemoral": ("PF", "patella"), "tibiofemoral": ("TF", "tibia")}
_ALIGNMENT_WORDS = {"neutral": "neutral", "ir5": "internal rotation 5°", "er5": "external rotation 5°",
                    "varus5": "varus 5°", "valgus5": "valgus 5°"}


# ------------------------------------------------------------------------------------ inputs
def position_label(position: str) -> str:
    """Row label of a position in the dissertation's tables, e.g. ``"15, internal rotation 5°"``.

    Examples
    --------
    >>> position_label("15_ir5"), position_label("0_er5")
    ('15, internal rotation 5°', '0, external rotation 5°')
    """
    if position in POSITION_LABELS:
        return POSITION_LABELS[position]
    flexion, _, alignment = str(position).partition("_")
    if alignment not in _ALIGNMENT_WORDS or not flexion.lstrip("-").isdigit():
        raise InputError(f"position {position!r}: expected <flexion>_<alignment> with alignment in "
                         f"{sorted(_ALIGNMENT_WORDS)}")
    return f"{flexion}, {_ALIGNMENT_WORDS[alignment]}"


def _specimen(specimen_dir):
    """The specimen's small inputs (:func:`pfdea.layout.read_specimen`), with the MR cubes required."""
    spec = read_specimen(specimen_dir, require_meshes=False)
    if spec.blocks_mr is None:
        raise InputError(f"{spec.path / 'blocks_mr.csv'}: required file is missing (the MR registration cubes)")
    return spec


def _landmarks_in(T, landmarks: dict) -> dict:
    from pfdea.frames import apply

    return {k: apply(T, v) for k, v in landmarks.items()}


def _joint_rows(T_world_body: dict, landmarks: dict, side: str) -> list[dict]:
    """Grood-Suntay rows of both joints from each body's MR->world transform and MR landmarks."""
    from pfdea.frames import anatomical_frame, joint_angles

    frames = {body: anatomical_frame(body, _landmarks_in(T_world_body[body], landmarks[body]), side=side)
              for body in ("femur", "patella", "tibia") if body in T_world_body and body in landmarks}
    rows = []
    for joint, (code, distal) in _JOINTS.items():
        if distal not in frames:
            continue
        angles = joint_angles(frames["femur"], frames[distal], joint=code, side=side)
        for table, kind, unit in ((TRANSLATIONS, "translation", "mm"), (ROTATIONS, "rotation", "deg")):
            for (j, component), key in table.items():
                if j == joint:
                    rows.append({"joint": joint, "kind": kind, "component": component, "jcs_key": key,
                                 "value": angles[key], "unit": unit})
    return rows


def trial_kinematics(specimen_dir, positions=REPEAT_POSITIONS) -> pd.DataFrame:
    """PF and TF Grood-Suntay angles and translations of every trial, from the digitised cubes.

    For each trial: ``T_lab_<body>`` (MR -> lab) from the cube frames in MR and in the lab (seed
    Eq. 4.5), the MR landmarks of each body carried to the lab by its transform, anatomical frames,
    then :func:`pfdea.frames.joint_angles` (femur proximal; patella or tibia distal).

    Parameters
    ----------
    specimen_dir : path
        A specimen folder of the data layout (docs/architecture.md).
    positions : sequence of str or None
        Position folder names (default the four repeat positions); None for all.

    Returns
    -------
    DataFrame
        Tidy rows ``specimen, position, trial, joint, kind, component, jcs_key, value, unit``:
        ``joint`` patellofemoral/tibiofemoral, ``kind`` translation/rotation, ``component`` as in
        Tables 3.1/3.2 (lateral_medial ... / flexion, spin, tilt, varus_valgus, internal_external).

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir; d = example_specimen_dir()
    >>> kin = trial_kinematics(d)
    >>> kin.groupby(["joint", "kind"]).component.nunique().tolist()
    [3, 3, 3, 3]
    """
    from pfdea.model import posed_bodies

    spec = _specimen(specimen_dir)
    rows = []
    for pos, k, folder in trial_folders(specimen_dir, positions):
        poses = posed_bodies(read_points(folder / "digitizer.csv"), spec.blocks_mr,
                             where=str(folder / "digitizer.csv"))
        T_lab = {b: poses[f"T_lab_{b}"] for b in ("femur", "patella", "tibia") if f"T_lab_{b}" in poses}
        if "femur" not in T_lab or "patella" not in T_lab:
            raise InputError(f"{folder / 'digitizer.csv'}: needs the femur and patella cubes (has "
                             f"{sorted(T_lab)})")
        for r in _joint_rows(T_lab, spec.landmarks, spec.side):
            rows.append({"specimen": spec.info.get("id", Path(specimen_dir).name), "position": pos,
                         "trial": k, **r})
    return pd.DataFrame(rows)


def truth_kinematics(specimen_dir, positions=REPEAT_POSITIONS) -> pd.DataFrame | None:
    """The same rows as :func:`trial_kinematics` from the true poses a phantom was made with
    (``true_poses`` of specimen.json: ``T_femur_patella``, ``T_femur_tibia``), or None when the
    specimen (real data) has no truth.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir; d = example_specimen_dir()
    >>> truth_kinematics(d).shape[1] == trial_kinematics(d).shape[1]
    True
    """
    from pfdea.frames import from_row_major

    spec = _specimen(specimen_dir)
    truth = spec.info.get("true_poses")
    if not truth:
        return None
    rows = []
    for pos, k, _ in trial_folders(specimen_dir, positions):
        key = f"{pos}/trial_{k}"
        if key not in truth:
            raise InputError(f"{spec.path / 'specimen.json'}: true_poses has no entry {key!r}")
        T = {"femur": np.eye(4)}
        for body in ("patella", "tibia"):
            name = f"T_femur_{body}"
            if name in truth[key]:
                T[body] = from_row_major(truth[key][name], name=f"true_poses[{key}].{name}")
        for r in _joint_rows(T, spec.landmarks, spec.side):
            rows.append({"specimen": spec.info.get("id", Path(specimen_dir).name), "position": pos,
                         "trial": k, **r})
    return pd.DataFrame(rows)


def truth_error_table(recovered: pd.DataFrame, truth: pd.DataFrame) -> pd.DataFrame:
    """Per trial and component: recovered, true and ``error = recovered - true``.

    Examples
    --------
    >>> rec = pd.DataFrame({"position": ["a"], "trial": [1], "joint": ["patellofemoral"],
    ...                     "kind": ["rotation"], "component": ["tilt"], "unit": ["deg"], "value": [5.1]})
    >>> truth_error_table(rec, rec.assign(value=5.0)).error.round(3).tolist()
    [0.1]
    """
    keys = ["position", "trial", "joint", "kind", "component", "unit"]
    for name, df in (("recovered", recovered), ("truth", truth)):
        missing = [c for c in keys + ["value"] if c not in df.columns]
        if missing:
            raise InputError(f"truth_error_table({name}): missing columns {missing}")
    merged = recovered[keys + ["value"]].merge(truth[keys + ["value"]], on=keys, how="outer",
                                               suffixes=("_recovered", "_true"), indicator=True, sort=False)
    if (merged["_merge"] != "both").any():
        raise InputError("truth_error_table: recovered and true tables do not cover the same trials "
                         f"and components ({int((merged['_merge'] != 'both').sum())} rows unmatched)")
    merged = merged.drop(columns="_merge").rename(columns={"value_recovered": "recovered", "value_true": "true"})
    merged["error"] = merged["recovered"] - merged["true"]
    return merged


def truth_error_summary(errors: pd.DataFrame) -> pd.DataFrame:
    """Per joint and component: mean error (bias), RMS error and largest absolute error over all trials.

    Examples
    --------
    >>> e = pd.DataFrame({"joint": ["pf"] * 2, "kind": ["rotation"] * 2, "component": ["tilt"] * 2,
    ...                   "unit": ["deg"] * 2, "error": [0.1, -0.3]})
    >>> truth_error_summary(e)[["bias", "rms", "max_abs"]].round(3).values.tolist()
    [[-0.1, 0.224, 0.3]]
    """
    g = errors.groupby(["joint", "kind", "component", "unit"], sort=False)["error"]
    out = pd.DataFrame({"bias": g.mean(), "rms": g.apply(lambda e: float(np.sqrt(np.mean(e ** 2)))),
                        "max_abs": g.apply(lambda e: float(np.max(np.abs(e)))), "n": g.size()})
    return out.reset_index()


# ------------------------------------------------------------------------------------- film
def trial_facet_metrics(specimen_dir, positions=REPEAT_POSITIONS, threshold_mpa: float = 0.0) -> pd.DataFrame:
    """Film facet metrics of every trial (seed 3.1.2.4): contact area, mean and peak pressure per
    facet with the boxed medial/lateral division at the specimen's ``medial_facet_width_fraction``.

    Returns
    -------
    DataFrame
        Rows ``specimen, position, flexion_deg, alignment, trial, facet`` (lateral, medial, total)
        and the columns of :func:`pfdea.sensor.facet_metrics` (``area_mm2, mean_mpa, peak_mpa,
        force_n, cop_x, cop_y, cop_z``).

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir; d = example_specimen_dir()
    >>> trial_facet_metrics(d).facet.unique().tolist()
    ['lateral', 'medial', 'total']
    """
    from pfdea.sensor import facet_metrics, read_iscan

    spec = _specimen(specimen_dir)
    fraction = spec.info.get("medial_facet_width_fraction")
    if fraction is None:
        raise InputError(f"{spec.path / 'specimen.json'}: needs 'medial_facet_width_fraction' "
                         "(caliper medial facet width / patellar width, seed 3.1.2.4)")
    tables = []
    for pos, k, folder in trial_folders(specimen_dir, positions):
        film = folder / "pressure.csv"
        if not film.is_file():
            raise InputError(f"{film}: pressure film export not found")
        m = facet_metrics(read_iscan(film), fraction, side=spec.side, threshold_mpa=threshold_mpa)
        flexion, _, alignment = pos.partition("_")
        m.insert(0, "facet_order", range(len(m)))
        tables.append(m.assign(specimen=spec.info.get("id", Path(specimen_dir).name), position=pos,
                               flexion_deg=int(flexion), alignment=alignment, trial=k))
    df = pd.concat(tables, ignore_index=True)
    front = ["specimen", "position", "flexion_deg", "alignment", "trial", "facet"]
    return df[front + [c for c in df.columns if c not in front + ["facet_order"]]]


# ----------------------------------------------------------------------------------- tables
def sd_layout(df: pd.DataFrame, keys: list[str], value: str, out_name: str, percent: bool = False) -> pd.DataFrame:
    """Per-position SD over trials (or SD % of the mean) of ``value`` for each ``keys`` group, then
    the mean and SD of those over the positions: the layout of Tables 3.1-3.3.

    Parameters
    ----------
    df : DataFrame
        One row per trial, with ``position`` and the ``keys`` columns.
    keys : list of str
        Columns naming an outcome (e.g. ``["joint", "direction"]``).
    value : str
        Numeric column.
    out_name : str
        Name of the output column (``trial_sd_mm``, ``trial_sd_deg``, ``sd_percent_of_mean``).
    percent : bool
        SD as a percentage of the trial mean (:func:`pfdea.stats.sd_percent_of_mean`) instead of
        the SD (:func:`pfdea.stats.repeatability_sd`).

    Returns
    -------
    DataFrame
        ``row_type`` (position, mean, sd), ``position``, ``position_label``, the ``keys``, ``out_name``:
        exactly the columns of :func:`pfdea.datasets.dissertation_table` for Tables 3.1-3.3.

    Examples
    --------
    >>> df = pd.DataFrame({"position": ["15_neutral"] * 3 + ["45_neutral"] * 3, "joint": "pf",
    ...                    "value": [1.0, 1.5, 2.0, 4.0, 4.2, 4.4]})
    >>> sd_layout(df, ["joint"], "value", "trial_sd")[["row_type", "trial_sd"]].round(3).values.tolist()
    [['position', 0.5], ['position', 0.2], ['mean', 0.35], ['sd', 0.212]]
    """
    from pfdea import stats

    missing = [c for c in ["position", *keys, value] if c not in df.columns]
    if missing:
        raise InputError(f"sd_layout: df is missing columns {missing}")
    groups = ["position", *keys]
    if percent:
        per = stats.sd_percent_of_mean(df, groups, value).per_group
    else:
        per = stats.repeatability_sd(df, groups, value)
    per = per.rename(out_name).reset_index()
    wide = per.set_index(groups)[out_name].unstack(keys)
    summary = stats.repeatability_summary(wide)
    summary_rows = summary.stack(list(range(len(keys))), future_stack=True).rename(out_name).reset_index()
    summary_rows = summary_rows.rename(columns={summary_rows.columns[0]: "row_type"})
    summary_rows["position"] = ""
    summary_rows["position_label"] = summary_rows["row_type"].map({"mean": "Mean", "sd": "Standard Deviation"})
    per.insert(0, "row_type", "position")
    per.insert(2, "position_label", [position_label(p) for p in per["position"]])
    cols = ["row_type", "position", "position_label", *keys, out_name]
    return pd.concat([per[cols], summary_rows[cols]], ignore_index=True)


def _kinematics_of(kin: pd.DataFrame, kind: str) -> pd.DataFrame:
    missing = [c for c in ("position", "trial", "joint", "kind", "component", "value") if c not in kin.columns]
    if missing:
        raise InputError(f"kinematics table is missing columns {missing} (see trial_kinematics)")
    return kin[kin["kind"] == kind]


def translation_sd_table(kinematics: pd.DataFrame) -> pd.DataFrame:
    """Table 3.1 (translations, mm): SD over trials per position and joint direction, then mean and
    SD over positions; columns as ``dissertation_table("3.1")``.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir; d = example_specimen_dir()
    >>> translation_sd_table(trial_kinematics(d)).columns.tolist()
    ['row_type', 'position', 'position_label', 'joint', 'direction', 'trial_sd_mm']
    """
    df = _kinematics_of(kinematics, "translation").rename(columns={"component": "direction"})
    return sd_layout(df, ["joint", "direction"], "value", "trial_sd_mm")


def rotation_sd_table(kinematics: pd.DataFrame) -> pd.DataFrame:
    """Table 3.2 (rotations, degrees); columns as ``dissertation_table("3.2")``.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir; d = example_specimen_dir()
    >>> rotation_sd_table(trial_kinematics(d)).columns.tolist()
    ['row_type', 'position', 'position_label', 'joint', 'rotation', 'trial_sd_deg']
    """
    df = _kinematics_of(kinematics, "rotation").rename(columns={"component": "rotation"})
    return sd_layout(df, ["joint", "rotation"], "value", "trial_sd_deg")


def _contact_long(facets: pd.DataFrame) -> pd.DataFrame:
    missing = [c for c in ("position", "trial", "facet", *CONTACT_MEASURES.values()) if c not in facets.columns]
    if missing:
        raise InputError(f"facet table is missing columns {missing} (see trial_facet_metrics)")
    df = facets[facets["facet"].isin(["lateral", "medial"])]
    long = df.melt(id_vars=["position", "trial", "facet"], value_vars=list(CONTACT_MEASURES.values()),
                   var_name="metric", value_name="value")
    long["measure"] = long["metric"].map({v: k for k, v in CONTACT_MEASURES.items()})
    order = {m: i for i, m in enumerate(CONTACT_MEASURES)}
    long["_o"] = long["measure"].map(order)
    return long.sort_values(["facet", "_o"], kind="stable").drop(columns="_o")


def contact_sd_percent_table(facets: pd.DataFrame) -> pd.DataFrame:
    """Table 3.3: SD over trials as % of the mean, per position, facet and measure (contact area,
    average and peak pressure), then mean and SD over positions; columns as
    ``dissertation_table("3.3")``.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir; d = example_specimen_dir()
    >>> contact_sd_percent_table(trial_facet_metrics(d)).columns.tolist()
    ['row_type', 'position', 'position_label', 'facet', 'measure', 'sd_percent_of_mean']
    """
    long = _contact_long(facets)
    table = sd_layout(long, ["facet", "measure"], "value", "sd_percent_of_mean", percent=True)
    return table


def wide_table(table: pd.DataFrame) -> pd.DataFrame:
    """Display form of a Table 3.1-3.3 layout: one row per position (then Mean, Standard
    Deviation), one column per (joint or facet, component).

    Examples
    --------
    >>> from pfdea.datasets import dissertation_table
    >>> wide_table(dissertation_table("3.1")).shape
    (6, 6)
    """
    value = table.columns[-1]
    keys = [c for c in table.columns if c not in ("row_type", "position", "position_label", value)]
    order = list(dict.fromkeys(table["position_label"]))
    col_order = list(dict.fromkeys(map(tuple, table[keys].to_numpy())))
    wide = table.pivot_table(index="position_label", columns=keys, values=value, sort=False)
    wide = wide.reindex(index=order, columns=pd.MultiIndex.from_tuples(col_order, names=keys))
    wide.index.name = "position"
    return wide


def compare_with_dissertation(table: pd.DataFrame, name: str) -> pd.DataFrame:
    """Our Table 3.1/3.2/3.3 beside the dissertation's (``dissertation_table(name)``).

    Returns
    -------
    DataFrame
        The table's key columns, ``dissertation``, ``phantom`` and ``difference``
        (phantom - dissertation), in the dissertation's row order.

    Examples
    --------
    >>> from pfdea.datasets import dissertation_table
    >>> t = dissertation_table("3.1")
    >>> float(compare_with_dissertation(t, "3.1").difference.abs().max())
    0.0
    """
    from pfdea.datasets import dissertation_table

    if name not in ("3.1", "3.2", "3.3"):
        raise InputError(f"compare_with_dissertation(name): {name!r} must be '3.1', '3.2' or '3.3'")
    published = dissertation_table(name)
    value = published.columns[-1]
    if value not in table.columns:
        raise InputError(f"compare_with_dissertation: table has no column {value!r} (Table {name} layout)")
    keys = [c for c in published.columns if c not in ("position_label", value)]
    merged = published[keys + ["position_label", value]].merge(table[keys + [value]], on=keys, how="left",
                                                               suffixes=("_d", "_p"))
    out = merged[keys[:1] + ["position_label"] + keys[2:]].copy()
    out["dissertation"] = merged[f"{value}_d"].to_numpy(float)
    out["phantom"] = merged[f"{value}_p"].to_numpy(float)
    out["difference"] = out["phantom"] - out["dissertation"]
    return out.rename(columns={"position_label": "position"})


def side_by_side(comparison: pd.DataFrame, rows=("Mean", "Standard Deviation")) -> pd.DataFrame:
    """Display form of :func:`compare_with_dissertation`: one row per table row (default the Mean and
    SD rows), columns (joint or facet, component, dissertation | phantom).

    Examples
    --------
    >>> from pfdea.datasets import dissertation_table
    >>> side_by_side(compare_with_dissertation(dissertation_table("3.2"), "3.2")).shape
    (2, 12)
    """
    keys = [c for c in comparison.columns if c not in ("row_type", "position", "dissertation", "phantom",
                                                         "difference")]
    sub = comparison[comparison["position"].isin(rows)] if rows else comparison
    long = sub.melt(id_vars=["position", *keys], value_vars=["dissertation", "phantom"], var_name="source")
    col_order = [(*k, src) for k in dict.fromkeys(map(tuple, sub[keys].to_numpy())) for src in ("dissertation", "phantom")]
    wide = long.pivot_table(index="position", columns=[*keys, "source"], values="value", sort=False)
    return wide.reindex(index=list(dict.fromkeys(sub["position"])),
                        columns=pd.MultiIndex.from_tuples(col_order, names=[*keys, "source"]))


# ------------------------------------------------------------------------------------- ICC
#: ICCs the seed reports (3.1.3) per outcome group.
SEED_ICC = {("patellofemoral", "translation"): 0.98, ("tibiofemoral", "translation"): 0.83,
            ("patellofemoral", "rotation"): 0.90, ("tibiofemoral", "rotation"): 0.97}


def _icc_row(df, targets, group, outcome, target_label, seed_value=np.nan):
    from pfdea import stats

    res = stats.icc(df, targets, "trial", "value", kind="ICC(1,1)")
    return {"group": group, "outcome": outcome, "targets": target_label, "n_targets": int(df[targets].nunique()),
            "n_trials": int(df["trial"].nunique()), "icc": res.icc, "ci95_low": res.ci95[0],
            "ci95_high": res.ci95[1], "p": res.p, "seed_icc": seed_value}


def icc_table(kinematics: pd.DataFrame, facets: pd.DataFrame | None = None) -> pd.DataFrame:
    """ICC(1,1) (targets = test positions, raters = the remounted trials; seed 3.1.2.5) per
    outcome and per outcome group.

    For each group (PF/TF translations, PF/TF rotations, each facet's contact measures) two kinds
    of rows: one per outcome with the four positions as targets, and one ``outcome = "all"`` row
    pooling the group's outcomes (targets = position x outcome), which is how a single ICC "across
    the planes of motion" (the seed's 0.98, 0.83, 0.90, 0.97) can be formed. Outcomes that barely
    change between positions give low per-outcome ICCs even when their SD is tiny.

    Returns
    -------
    DataFrame
        ``group, outcome, targets, n_targets, n_trials, icc, ci95_low, ci95_high, p, seed_icc``.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir; d = example_specimen_dir()
    >>> icc_table(trial_kinematics(d)).group.unique().tolist()
    ['patellofemoral translations', 'tibiofemoral translations', 'patellofemoral rotations', ...]
    """
    rows = []
    for kind in ("translation", "rotation"):
        sub = _kinematics_of(kinematics, kind)
        for joint in sub["joint"].unique():
            g = sub[sub["joint"] == joint]
            group = f"{joint} {kind}s"
            for comp in g["component"].unique():
                rows.append(_icc_row(g[g["component"] == comp], "position", group, comp, "positions"))
            pooled = g.assign(target=g["position"] + "|" + g["component"])
            rows.append(_icc_row(pooled, "target", group, "all", "positions x components",
                                 SEED_ICC.get((joint, kind), np.nan)))
    if facets is not None:
        long = _contact_long(facets)
        for facet in ("lateral", "medial"):
            f = long[long["facet"] == facet]
            group = f"{facet} facet contact"
            for measure in CONTACT_MEASURES:
                rows.append(_icc_row(f[f["measure"] == measure], "position", group, measure, "positions"))
        for measure in CONTACT_MEASURES:
            m = long[long["measure"] == measure]
            rows.append(_icc_row(m.assign(target=m["position"] + "|" + m["facet"]), "target",
                                 "both facets contact", measure, "positions x facets"))
    # kinematic groups in the seed's reading order (translations, then rotations)
    return pd.DataFrame(rows)


# -------------------------------------------------------------------------------- criteria
def criteria_table(t31: pd.DataFrame, t32: pd.DataFrame, t33: pd.DataFrame,
                   published: dict | None = None) -> pd.DataFrame:
    """The seed's repeatability criteria (3.1.2.5) checked on Tables 3.1-3.3: mean SD of the
    translations sub-millimetre, of the rotations sub-degree (PF and TF; flexion listed apart, as
    the seed discusses it apart), and SD % of the mean within 10 % for the contact measures.

    Parameters
    ----------
    t31, t32, t33 : DataFrame
        Tables in the dissertation layout (ours, from :func:`translation_sd_table` and friends).
    published : dict of str -> DataFrame, optional
        The dissertation's own ``{"3.1": ..., "3.2": ..., "3.3": ...}`` to check beside ours
        (default: :func:`pfdea.datasets.dissertation_table`); pass ``{}`` to skip.

    Returns
    -------
    DataFrame
        ``criterion, threshold, unit, value, met`` and, when published tables are given,
        ``dissertation_value, dissertation_met``.

    Examples
    --------
    >>> from pfdea.datasets import dissertation_table as t
    >>> c = criteria_table(t("3.1"), t("3.2"), t("3.3"), published={})
    >>> c.loc[c.criterion.str.startswith("patellofemoral translations"), "met"].tolist()
    [True]
    """
    from pfdea.datasets import dissertation_table

    def checks(a, b, c):
        out = []
        for joint in ("patellofemoral", "tibiofemoral"):
            m = a[(a.row_type == "mean") & (a.joint == joint)]
            out.append((f"{joint} translations: largest mean SD (LM, AP, SI)", 1.0, "mm", m.trial_sd_mm.max()))
        for joint, others in (("patellofemoral", ["spin", "tilt"]), ("tibiofemoral", ["varus_valgus", "internal_external"])):
            m = b[(b.row_type == "mean") & (b.joint == joint)]
            out.append((f"{joint} rotations: largest mean SD ({', '.join(others)})", 1.0, "deg",
                        m[m.rotation.isin(others)].trial_sd_deg.max()))
            out.append((f"{joint} flexion: mean SD", 1.0, "deg", m[m.rotation == "flexion"].trial_sd_deg.max()))
        pos = c[c.row_type == "position"]
        for facet in ("lateral", "medial"):
            m = c[(c.row_type == "mean") & (c.facet == facet)]
            out.append((f"{facet} facet contact: largest mean SD % of mean", 10.0, "%", m.sd_percent_of_mean.max()))
        for measure in CONTACT_MEASURES:
            out.append((f"both facets {measure.replace('_', ' ')}: SD % of mean over facets and positions", 10.0,
                        "%", pos[pos.measure == measure].sd_percent_of_mean.mean()))
        return out

    ours = checks(t31, t32, t33)
    df = pd.DataFrame(ours, columns=["criterion", "threshold", "unit", "value"])
    df["met"] = df["value"] < df["threshold"]
    if published is None:
        published = {n: dissertation_table(n) for n in ("3.1", "3.2", "3.3")}
    if published:
        theirs = checks(published["3.1"], published["3.2"], published["3.3"])
        df["dissertation_value"] = [v for *_, v in theirs]
        df["dissertation_met"] = df["dissertation_value"] < df["threshold"]
    return df


# -------------------------------------------------------------------------------- figures
def flexion_facets(facets: pd.DataFrame, alignment: str = "neutral") -> pd.DataFrame:
    """Facet metrics across flexion at one alignment (Figure 3.5): mean and SD over the trials of
    each position (SD 0 where a position has one trial).

    Parameters
    ----------
    facets : DataFrame
        From :func:`trial_facet_metrics` (with ``positions=None`` for every position).

    Returns
    -------
    DataFrame
        ``flexion_deg, facet, n_trials`` and ``<metric>_mean``, ``<metric>_sd`` for area_mm2,
        mean_mpa, peak_mpa, force_n.

    Examples
    --------
    >>> f = pd.DataFrame({"flexion_deg": [0, 15, 15], "alignment": "neutral", "facet": "lateral",
    ...                   "trial": [1, 1, 2], "area_mm2": [10.0, 20, 22], "mean_mpa": 1.0,
    ...                   "peak_mpa": 2.0, "force_n": 10.0})
    >>> flexion_facets(f)[["flexion_deg", "n_trials", "area_mm2_mean"]].to_dict("list")
    {'flexion_deg': [0, 15], 'n_trials': [1, 2], 'area_mm2_mean': [10.0, 21.0]}
    """
    metrics = ["area_mm2", "mean_mpa", "peak_mpa", "force_n"]
    sub = facets[facets["alignment"] == alignment]
    if sub.empty:
        raise InputError(f"flexion_facets: no trials at alignment {alignment!r}")
    g = sub.groupby(["flexion_deg", "facet"], sort=True)[metrics]
    mean = g.mean().add_suffix("_mean")
    sd = g.std(ddof=1).fillna(0.0).add_suffix("_sd")
    out = pd.concat([g.size().rename("n_trials"), mean, sd], axis=1).reset_index()
    return out[["flexion_deg", "facet", "n_trials"] + [f"{m}_{s}" for m in metrics for s in ("mean", "sd")]]


def pressure_maps(specimen_dir, flexion: int = 15, alignments=("er5", "neutral", "ir5"), trial: int = 1) -> dict:
    """Film frames (MPa, rows x cols) of one trial at one flexion and several femoral rotations
    (Figure 3.4); alignments whose folder is absent are left out.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir; d = example_specimen_dir()
    >>> sorted(pressure_maps(d))
    ['er5', 'ir5', 'neutral']
    """
    from pfdea.sensor import read_iscan

    out = {}
    for alignment in alignments:
        film = Path(specimen_dir) / "positions" / f"{flexion}_{alignment}" / f"trial_{trial}" / "pressure.csv"
        if film.is_file():
            out[alignment] = read_iscan(film)
    if not out:
        raise InputError(f"{specimen_dir}: no pressure.csv at {flexion} deg for alignments {list(alignments)}")
    return out


def plot_pressure_maps(maps: dict, flexion: int = 15, side: str = "R", percentile: float | None = None):
    """Figure 3.4: film maps side by side on one colour scale (row 0 superior; film columns toward
    the subject's right, so medial at the left for a right knee; the words are on each map).

    The scale is chosen from these maps (the ``percentile`` of their loaded sensels, default
    :data:`pfdea.viz.style.CAP_PERCENTILE`) and its cap is written on the colour bar.

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> fig = plot_pressure_maps({"neutral": np.eye(44)})
    >>> fig.get_constrained_layout(), "← medial" in [t.get_text() for t in fig.axes[0].texts]
    (True, True)
    """
    import matplotlib.pyplot as plt

    from pfdea.viz import style
    from pfdea.viz.plots import sensor_map

    frames = {k: (v.pressure[0], v.spacing_mm) if hasattr(v, "pressure") else (np.asarray(v, float), (1.27, 1.27))
              for k, v in maps.items()}
    scale = style.color_scale([p for p, _ in frames.values()],
                              percentile=style.CAP_PERCENTILE if percentile is None else percentile)
    left, right = style.side_words(side, "right")
    fig, axes = plt.subplots(1, len(frames), figsize=(3.6 * len(frames) + 1.2, 3.6), squeeze=False,
                             layout="constrained")
    for k, (ax, (alignment, (p, spacing))) in enumerate(zip(axes[0], frames.items())):
        sensor_map(ax, p, spacing_mm=spacing, colorbar=False, scale=scale)
        ax.set_title(f"{flexion}° flexion, {_ALIGNMENT_WORDS.get(alignment, alignment)}")
        if k:
            ax.set_ylabel("")
        style.orient(ax, left, right)
    style.colorbar(fig, ax.images[0], axes[0], scale, "film pressure", "MPa")
    return fig


def plot_facets_vs_flexion(flex: pd.DataFrame):
    """Figure 3.5: contact area, mean and peak pressure of the lateral and medial facets across
    flexion (error bars: SD over trials where a position was repeated).

    Returns
    -------
    matplotlib Figure

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> f = pd.DataFrame({"flexion_deg": [0, 15], "facet": "lateral", "n_trials": 1,
    ...                   **{f"{m}_{s}": [1.0, 2.0] for m in ("area_mm2", "mean_mpa", "peak_mpa", "force_n")
    ...                      for s in ("mean", "sd")}})
    >>> fig = plot_facets_vs_flexion(f)
    """
    import matplotlib.pyplot as plt

    panels = (("area_mm2", "contact area (mm²)"), ("mean_mpa", "average pressure (MPa)"),
              ("peak_mpa", "peak pressure (MPa)"))
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), layout="constrained")
    for ax, (metric, label) in zip(axes, panels):
        for facet, style in (("lateral", "o-"), ("medial", "s--")):
            f = flex[flex["facet"] == facet]
            if f.empty:
                continue
            ax.errorbar(f["flexion_deg"], f[f"{metric}_mean"], yerr=f[f"{metric}_sd"], fmt=style,
                        capsize=3, label=f"{facet} facet")
        ax.set_xlabel("tibiofemoral flexion (°)")
        ax.set_ylabel(label)
        ax.set_xticks(sorted(flex["flexion_deg"].unique()))
        ax.grid(alpha=0.3)
    axes[0].legend()
    return fig


def threshold_sensitivity(specimen_dir, thresholds=(0.0, 0.035, FILM_THRESHOLD_MPA, 0.07),
                          positions=REPEAT_POSITIONS) -> pd.DataFrame:
    """Mean SD % of the mean (the "Mean" row of Table 3.3) per facet and measure for several film
    noise thresholds: how much the boxed division depends on stray noise sensels.

    Returns
    -------
    DataFrame
        ``threshold_mpa, facet, measure, sd_percent_of_mean``.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir; d = example_specimen_dir()
    >>> threshold_sensitivity(d, (0.0, 0.05)).threshold_mpa.unique().tolist()
    [0.0, 0.05]
    """
    rows = []
    for th in thresholds:
        t = contact_sd_percent_table(trial_facet_metrics(specimen_dir, positions, threshold_mpa=th))
        m = t[t["row_type"] == "mean"]
        rows.append(m[["facet", "measure", "sd_percent_of_mean"]].assign(threshold_mpa=float(th)))
    out = pd.concat(rows, ignore_index=True)
    return out[["threshold_mpa", "facet", "measure", "sd_percent_of_mean"]]


#: The seed's quantitative statements on the film trends (3.1.3, Figures 3.4-3.5), as ratios.
SEED_TRENDS = (
    # (statement, facet, metric, (flexion, alignment) numerator, denominator, seed ratio)
    ("lateral average pressure, IR5 / ER5 at 0°", "lateral", "mean_mpa", (0, "ir5"), (0, "er5"), 2.0),
    ("lateral peak pressure, IR5 / ER5 at 0°", "lateral", "peak_mpa", (0, "ir5"), (0, "er5"), 2.0),
    ("lateral average pressure, IR5 / ER5 at 15°", "lateral", "mean_mpa", (15, "ir5"), (15, "er5"), 1.5),
    ("lateral peak pressure, IR5 / ER5 at 15°", "lateral", "peak_mpa", (15, "ir5"), (15, "er5"), 1.5),
    ("medial average pressure, IR5 / ER5 at 0°", "medial", "mean_mpa", (0, "ir5"), (0, "er5"), 0.90),
    ("medial average pressure, IR5 / ER5 at 15°", "medial", "mean_mpa", (15, "ir5"), (15, "er5"), 0.68),
    ("medial peak pressure, IR5 / ER5 at 0°", "medial", "peak_mpa", (0, "ir5"), (0, "er5"), 0.83),
    ("medial peak pressure, IR5 / ER5 at 15°", "medial", "peak_mpa", (15, "ir5"), (15, "er5"), 0.59),
    ("lateral contact area, 75° / 0° neutral", "lateral", "area_mm2", (75, "neutral"), (0, "neutral"), 2.5),
    ("medial contact area, 75° / 0° neutral", "medial", "area_mm2", (75, "neutral"), (0, "neutral"), 2.5),
    ("lateral average pressure, 75° / 0° neutral", "lateral", "mean_mpa", (75, "neutral"), (0, "neutral"), np.nan),
    ("medial average pressure, 75° / 0° neutral", "medial", "mean_mpa", (75, "neutral"), (0, "neutral"), np.nan),
)


def trend_table(facets: pd.DataFrame) -> pd.DataFrame:
    """The seed's film trends (3.1.3) as ratios of trial-mean facet metrics between positions:
    2-fold lateral pressure from ER5 to IR5 at 0° and 50 % more at 15°, medial decreases of up to
    10 / 32 % (average) and 17 / 41 % (peak), about 2.5 x contact area from 0 to 75° and pressures
    that fall with flexion (``seed_ratio`` NaN: the seed gives only the direction, "< 1").

    Parameters
    ----------
    facets : DataFrame
        :func:`trial_facet_metrics` over all positions (``positions=None``).

    Returns
    -------
    DataFrame
        ``statement, seed_ratio, phantom_ratio, same_direction`` (both ratios on the same side
        of 1; for the NaN rows, the phantom's ratio below 1 as the seed says).

    Examples
    --------
    >>> rows = [{"flexion_deg": f, "alignment": a, "facet": fc, "trial": 1, "area_mm2": 100.0,
    ...          "mean_mpa": 1.0 + (a == "ir5") * (fc == "lateral"), "peak_mpa": 2.0}
    ...         for f, a in [(0, "ir5"), (0, "er5"), (15, "ir5"), (15, "er5"), (0, "neutral"),
    ...                      (75, "neutral")] for fc in ("lateral", "medial")]
    >>> trend_table(pd.DataFrame(rows)).phantom_ratio.tolist()[0]
    2.0
    """
    means = facets.groupby(["flexion_deg", "alignment", "facet"])[["area_mm2", "mean_mpa", "peak_mpa"]].mean()
    rows = []
    for statement, facet, metric, num, den, seed_ratio in SEED_TRENDS:
        try:
            a, b = means.loc[(*num, facet), metric], means.loc[(*den, facet), metric]
        except KeyError:
            continue
        ratio = float(a / b) if b > 0 else np.nan
        target = 1.0 - 1e-9 if np.isnan(seed_ratio) else seed_ratio
        same = bool(np.sign(ratio - 1.0) == np.sign(target - 1.0)) if np.isfinite(ratio) else False
        rows.append({"statement": statement, "seed_ratio": seed_ratio, "phantom_ratio": ratio,
                     "same_direction": same})
    if not rows:
        raise InputError("trend_table: facets holds none of the positions the seed's trends compare "
                         "(0/15 deg IR5/ER5, 0/75 deg neutral)")
    return pd.DataFrame(rows)


# ------------------------------------------------------------------------------------- run
DEFAULTS = {"specimen": "specimen_1", "threshold_mpa": FILM_THRESHOLD_MPA}


def study_tables(tables: dict, specimen_dir, threshold_mpa: float = FILM_THRESHOLD_MPA) -> StudyTables:
    """Aim 1's tables with their parameters and inputs (the specimen's non-mesh files: specimen.json,
    landmarks.json, blocks_mr.csv, positions/); save them with :meth:`StudyTables.save`.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir
    >>> st = study_tables({"01_x": pd.DataFrame({"a": [1]})}, example_specimen_dir())
    >>> st.parameters["icc"], len(st.inputs)
    ('ICC(1,1)', 4)
    """
    folder = Path(specimen_dir)
    params = {"specimen": folder.name, "positions": list(REPEAT_POSITIONS), "icc": "ICC(1,1)",
              "threshold_mpa": float(threshold_mpa)}
    inputs = [folder / "specimen.json", folder / "landmarks.json", folder / "blocks_mr.csv", folder / "positions"]
    return StudyTables("01_repeatability", as_dataframes(tables), params, inputs)


def build(raw_dir=RAW, params=None) -> StudyTables:
    """Every table of notebook 01 from the raw data (Aim 1), as :class:`~pfdea.aims.tables.StudyTables`.

    Parameters
    ----------
    raw_dir : path
        Holds ``specimens/<specimen>/`` (the data layout, :mod:`pfdea.layout`).
    params : dict, optional
        ``specimen`` (the remounted specimen; the seed's Aim 1 used one knee, default
        ``"specimen_1"``), ``threshold_mpa`` (film noise threshold, :data:`FILM_THRESHOLD_MPA`).

    Returns
    -------
    StudyTables
        ``01_kinematics_trials``, ``01_facets_trials``, ``01_table_3_1``, ``01_table_3_2``,
        ``01_table_3_3``, ``01_icc``, ``01_criteria``, ``01_compare_3_1``, ``01_compare_3_2``,
        ``01_compare_3_3``, ``01_flexion_facets``, ``01_trends``, ``01_threshold_sensitivity``, and
        for a phantom ``01_truth_error`` and ``01_truth_error_summary``.

    Examples
    --------
    >>> from pfdea.synth.example import example_raw_dir
    >>> st = build(example_raw_dir())
    >>> "01_table_3_1" in st, st.parameters["specimen"]
    (True, 'specimen_1')
    """
    from tqdm.auto import tqdm

    p = merge_parameters(DEFAULTS, params, "repeatability.build")
    threshold_mpa = p["threshold_mpa"]
    folder = Path(raw_dir) / "specimens" / p["specimen"]
    if not folder.is_dir():
        raise InputError(f"{folder}: specimen folder not found; write the synthetic one with "
                         f"`pfdea phantom --out {raw_dir}`")
    steps = ["kinematics", "film", "tables", "truth"]
    bar = tqdm(steps, desc="01 repeatability", disable=None)
    tables = {}
    kin = trial_kinematics(folder)
    bar.update()
    facets = trial_facet_metrics(folder, threshold_mpa=threshold_mpa)
    all_facets = trial_facet_metrics(folder, positions=None, threshold_mpa=threshold_mpa)
    bar.update()
    t31, t32, t33 = translation_sd_table(kin), rotation_sd_table(kin), contact_sd_percent_table(facets)
    tables.update({
        "01_kinematics_trials": kin, "01_facets_trials": facets,
        "01_table_3_1": t31, "01_table_3_2": t32, "01_table_3_3": t33,
        "01_icc": icc_table(kin, facets), "01_criteria": criteria_table(t31, t32, t33),
        "01_compare_3_1": compare_with_dissertation(t31, "3.1"),
        "01_compare_3_2": compare_with_dissertation(t32, "3.2"),
        "01_compare_3_3": compare_with_dissertation(t33, "3.3"),
        "01_flexion_facets": flexion_facets(all_facets),
        "01_trends": trend_table(all_facets),
        "01_threshold_sensitivity": threshold_sensitivity(folder),
    })
    bar.update()
    truth = truth_kinematics(folder)
    if truth is not None:
        errors = truth_error_table(kin, truth)
        tables["01_truth_error"] = errors
        tables["01_truth_error_summary"] = truth_error_summary(errors)
    bar.update()
    bar.close()
    return study_tables(tables, folder, threshold_mpa)


def run(raw_dir=RAW, out_dir=PROCESSED, **params) -> dict:
    """:func:`build` then :meth:`StudyTables.save` to ``out_dir``; returns the tables by name."""
    st = build(raw_dir, params)
    st.save(out_dir)
    return dict(st.tables)
