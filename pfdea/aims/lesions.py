"""Beyond the dissertation: Aim 3 with lesion-aware contact (issue 15, item 4).

The seed's DEA needs cartilage on both sides of a spring, so it cannot load bone that a
full-thickness lesion leaves bare (seed 5.4).  This study runs Aim 3's loading response three
ways on the same subjects, registrations and poses (the per-subject steps of :mod:`pfdea.aims.gait`):

``cartilage_only``
    the seed's model, exactly :func:`pfdea.aims.gait.subject_contact`: no springs where a lesion
    removed the cartilage;
``exposed_bone``
    each body's contact surface is its articular surface plus the bone exposed by its lesions
    (:func:`pfdea.lesions.contact_surface`); a spring from bare bone to cartilage has ``h`` = the
    opposing thickness; the seed's cartilage law everywhere (bone on bone, ``h = 0``, would carry
    nothing and be warned about).  It isolates what loading the bare bone changes;
``lesion_aware``
    the same surfaces, and beyond full compression (``d > h``, and bone on bone) the stiff bone
    layer of :func:`pfdea.contact.stiffened_stress` takes over (``Material(bone=BoneLayer(...))``,
    its modulus and thickness in the parameters).  The layer acts on every over-compressed spring,
    on intact thin cartilage too.

Both use chapter 5's linear material (:data:`pfdea.aims.gait.CHAPTER5_MATERIAL`).  Tables
(``04_lesion_*``): lesions per subject, body and facet as :func:`pfdea.lesions.find_lesions`
measures them (and, for a phantom cohort, beside the sizes ``phantom.json`` states); the facet
stress of every model; the Table 5.4 group comparison (group means, Cohen's d without and with n)
of every model and the changes from the cartilage-only one; the mixed ANOVA of every model; and the
load the exposed bone carries.

Examples
--------
>>> from pfdea.synth.example import example_cohort_dir
>>> st = build(example_cohort_dir().parent, {"percents": [50]})
>>> sorted(st)[:3]
['04_lesion_anova', '04_lesion_area_check', '04_lesion_areas']
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pfdea.aims import gait as _gait
from pfdea.aims.tables import (
    StudyTables,
    as_dataframes,
    collect_warnings,
    merge_parameters,
)
from pfdea.errors import InputError
from pfdea.layout import cohort_dir as layout_cohort_dir
from pfdea.layout import read_json, read_subjects, select_subjects
from pfdea.paths import RAW

__all__ = ["BONE_LAYER", "DEFAULTS", "MODELS", "LesionAnalysis", "analyze_lesions", "build", "comparison_table",
           "lesion_contact", "lesion_rows", "lesion_tables", "plot_lesion_maps", "stated_lesions", "study_tables",
           "subject_surfaces"]

#: The two contact models compared.
MODELS = ("cartilage_only", "exposed_bone", "lesion_aware")
#: Bone layer of the lesion-aware model (pfdea.contact.BoneLayer defaults: E ~ subchondral bone
#: tissue, an assumed 1 mm plate per body).
BONE_LAYER = {"E": 1150.0, "nu": 0.3, "thickness_mm": 1.0}
#: Parameters of :func:`build`.
DEFAULTS = {"ids": None, "icp_options": None, "method": "ray", "percents": list(_gait.TIME_POINTS_PCT),
            "bone_layer": dict(BONE_LAYER)}


def _materials(bone_layer: dict):
    from pfdea.contact import BoneLayer, Material

    base = Material(**_gait.CHAPTER5_MATERIAL)
    return base, Material(**_gait.CHAPTER5_MATERIAL, bone=BoneLayer(**bone_layer))


def subject_surfaces(subject) -> dict:
    """Lesion-aware contact surfaces of a subject: body -> :class:`pfdea.lesions.LesionSurface`.

    The patella carries its facet labels (lateral / medial; exposed bone faces take the label of
    the nearest articular face); the femur has a single ``total`` region.

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> s = _gait.load_subject(example_cohort_dir(), "s03", "oa", "L")
    >>> sf = subject_surfaces(s)
    >>> sf["patella"].lesion_area_mm2 > 10, sf["patella"].n_articular == s.model.patella.cartilage.n_faces
    (True, True)
    """
    from pfdea.lesions import contact_surface

    out = {}
    for body in _gait.BODIES:
        b = getattr(subject.model, body)
        labels = b.facet_labels if body == "patella" else None
        out[body] = contact_surface(b.cartilage.surface, b.bone, b.cartilage.thickness, facets=labels, name=body,
                                    subchondral=b.subchondral)
    return out


def lesion_rows(subject, surfaces: dict) -> pd.DataFrame:
    """Per body and facet (and total) the lesion table of :func:`pfdea.lesions.find_lesions`
    (``region_area_mm2``, ``lesion_area_mm2``, ``lesion_fraction``, ``n_lesions``, thinning ...),
    with ``subject_id``, ``group``, ``side`` and ``body`` first."""
    from pfdea.lesions import lesion_table

    table = lesion_table({(subject.id, body): surfaces[body].lesions for body in _gait.BODIES},
                         key=("subject_id", "body"))
    table.insert(1, "group", subject.group)
    table.insert(2, "side", subject.side)
    return table


def lesion_contact(subject, poses: list[dict], surfaces: dict, material=None, method: str = "ray"):
    """Lesion-aware DEA at each pose, all poses solved as one trajectory (``pfdea.aims.gait.pose_trajectory``).

    Parameters
    ----------
    subject : pfdea.aims.gait.CohortSubject
    poses : list of dict
        :func:`pfdea.aims.gait.lab_poses`.
    surfaces : dict
        :func:`subject_surfaces`.
    material : pfdea.contact.Material, optional
        Default chapter 5's with the bone layer :data:`BONE_LAYER`.
    method : {"ray", "seed"}

    Returns
    -------
    facets : pandas.DataFrame
        As :func:`pfdea.aims.gait.subject_contact` (per trial, time point, facet).
    exposed : pandas.DataFrame
        Per trial, time point and facet: :func:`pfdea.lesions.exposed_load`.
    maps : dict
        time_pct -> stress per face of the patellar lesion-aware surface, averaged over trials.
    """
    from pfdea.lesions import exposed_load

    material = _materials(BONE_LAYER)[1] if material is None else material
    p_surf, f_surf = surfaces["patella"], surfaces["femur"]
    labels = np.asarray(p_surf.labels).astype(str)
    ids = {"subject_id": subject.id, "group": subject.group, "side": subject.side}
    traj = _gait.pose_trajectory(subject, poses, material, method, per_face=True, surfaces=surfaces)
    exposed = []
    for k, pose in enumerate(poses):
        at = {"trial": pose["trial"], "time_pct": pose["time_pct"], "frame": pose["frame"]}
        exposed.append(exposed_load(traj, p_surf, f_surf, labels=labels, frame=k).assign(**ids, **at))
    exposed = pd.concat(exposed, ignore_index=True)
    exposed = exposed[list(ids) + ["trial", "time_pct", "frame"]
                      + [c for c in exposed.columns if c not in (*ids, "trial", "time_pct", "frame")]]
    return _gait.trajectory_facet_rows(subject, poses, traj), exposed, _gait.trajectory_maps(poses, traj)


@dataclass
class LesionAnalysis:
    """What :func:`analyze_lesions` computes.

    Attributes
    ----------
    subjects : pandas.DataFrame
        subjects.csv (the subjects analysed).
    members : dict
        id -> :class:`pfdea.aims.gait.CohortSubject`.
    surfaces : dict
        id -> :func:`subject_surfaces`.
    lesions : pandas.DataFrame
        :func:`lesion_rows` of every subject.
    facets : dict
        model -> facet rows (per trial) of every subject.
    exposed : pandas.DataFrame
        :func:`lesion_contact` exposed-load rows of every subject, for ``exposed_bone`` and
        ``lesion_aware`` (column ``model``).
    maps : dict
        model -> id -> {time_pct: per-face stress}; ``cartilage_only`` on the articular surface,
        the others on the lesion-aware surface (articular faces first).
    stated : pandas.DataFrame
        :func:`stated_lesions` (empty for a cohort without ``phantom.json`` lesions).
    parameters : dict
    cohort_dir : Path or None
    """

    subjects: pd.DataFrame
    members: dict
    surfaces: dict
    lesions: pd.DataFrame
    facets: dict
    exposed: pd.DataFrame
    maps: dict
    stated: pd.DataFrame
    parameters: dict = field(default_factory=dict)
    cohort_dir: Path | None = None


def stated_lesions(cohort_dir) -> pd.DataFrame:
    """The lesions a synthetic cohort's ``phantom.json`` states (:mod:`pfdea.synth.lesions`), one row
    each: ``subject_id``, ``name``, ``body``, ``facet``, ``major_mm``, ``minor_mm`` and ``area_mm2``
    of the bare-bone ellipse, ``opening_area_mm2`` (as meshed), ``thickness_mm``; empty for real
    data or a cohort without lesions.

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> sorted(set(stated_lesions(example_cohort_dir()).subject_id))
    ['s03', 's06']
    """
    path = Path(cohort_dir) / "phantom.json"
    truth = read_json(path).get("truth", {}) if path.exists() else {}
    columns = ["subject_id", "name", "body", "facet", "major_mm", "minor_mm", "area_mm2", "opening_area_mm2",
               "thickness_mm"]
    rows = []
    for sid, entry in truth.items():
        for x in entry.get("lesions", []) if isinstance(entry, dict) else []:
            try:
                rows.append({"subject_id": sid, "name": x["name"], "body": x["body"], "facet": x["facet"],
                             "major_mm": float(x["semi_axes_mm"][0]), "minor_mm": float(x["semi_axes_mm"][1]),
                             "area_mm2": float(x["area_mm2"]), "opening_area_mm2": float(x.get("opening_area_mm2", np.nan)),
                             "thickness_mm": float(x["thickness_mm"])})
            except (KeyError, TypeError, IndexError, ValueError) as err:
                raise InputError(f"{path}: truth[{sid!r}]['lesions'] has an entry without a valid {err}") from None
    return pd.DataFrame(rows, columns=columns)


def analyze_lesions(raw_dir=RAW, ids=None, icp_options=None, method: str = "ray",
                    percents=_gait.TIME_POINTS_PCT, bone_layer=None, analysis=None,
                    progress: bool | None = None) -> LesionAnalysis:
    """Both contact models over the loading response of every subject.

    Parameters
    ----------
    raw_dir : str or Path
        Folder holding ``cohort/`` (or the cohort folder); ignored when ``analysis`` is given.
    ids, icp_options, method, percents
        As :func:`pfdea.aims.gait.analyze_cohort`.
    bone_layer : dict, optional
        :class:`pfdea.contact.BoneLayer` keywords (default :data:`BONE_LAYER`).
    analysis : pfdea.aims.gait.CohortAnalysis, optional
        Reuse its subjects, registrations and cartilage-only results (notebook 04 computes them
        already); it must have been made with chapter 5's material.
    progress : bool or None
        tqdm progress bar.

    Returns
    -------
    LesionAnalysis
    """
    from tqdm.auto import tqdm

    bone_layer = {**BONE_LAYER, **(bone_layer or {})}
    base, aware = _materials(bone_layer)
    if analysis is not None:
        if analysis.parameters.get("material", {}).get("E") != base.E:
            raise InputError("analyze_lesions(analysis): it was not made with chapter 5's material")
        cohort_dir, subjects = analysis.cohort_dir, analysis.subjects
        if ids is not None:
            subjects = subjects[subjects.id.isin(list(ids))].reset_index(drop=True)
        method = analysis.parameters.get("method", method)
        percents = tuple(analysis.parameters.get("time_points_pct", percents))
        icp = analysis.parameters.get("icp", {})
    else:
        cohort_dir = layout_cohort_dir(raw_dir)
        subjects = select_subjects(read_subjects(cohort_dir), ids, "analyze_lesions")
        icp = {**_gait.ICP_OPTIONS, **(icp_options or {})}
    members, surfaces, lesions, exposed = {}, {}, [], []
    facets = {m: [] for m in MODELS}
    maps = {m: {} for m in MODELS}
    disable = (not progress) if progress is not None else None
    for row in tqdm(list(subjects.itertuples(index=False)), desc="lesion-aware subjects", disable=disable):
        if analysis is not None:
            s = analysis.members[row.id]
            poses = _gait.lab_poses(s, analysis.registrations[row.id], percents)
            facets["cartilage_only"].append(analysis.facets[analysis.facets.subject_id == row.id])
            maps["cartilage_only"][row.id] = analysis.maps[row.id]
        else:
            s = _gait.load_subject(cohort_dir, row.id, row.group, row.side)
            poses = _gait.lab_poses(s, _gait.match_subject(s, **icp), percents)
            f0, m0 = _gait.subject_contact(s, poses, base, method)
            facets["cartilage_only"].append(f0)
            maps["cartilage_only"][row.id] = m0
        sf = subject_surfaces(s)
        members[s.id], surfaces[s.id] = s, sf
        lesions.append(lesion_rows(s, sf))
        for model, mat in (("exposed_bone", base), ("lesion_aware", aware)):
            f1, e1, m1 = lesion_contact(s, poses, sf, mat, method)
            facets[model].append(f1)
            exposed.append(e1.assign(model=model))
            maps[model][s.id] = m1
    parameters = {"icp": icp, "material": dict(_gait.CHAPTER5_MATERIAL), "bone_layer": bone_layer,
                  "method": method, "time_points_pct": [float(p) for p in percents], "models": list(MODELS)}
    return LesionAnalysis(subjects=subjects, members=members, surfaces=surfaces,
                          lesions=pd.concat(lesions, ignore_index=True),
                          facets={m: pd.concat(v, ignore_index=True) for m, v in facets.items()},
                          exposed=pd.concat(exposed, ignore_index=True), maps=maps,
                          stated=stated_lesions(cohort_dir), parameters=parameters, cohort_dir=cohort_dir)


# ------------------------------------------------------------------------------------------ tables
def _area_check(analysis: LesionAnalysis) -> pd.DataFrame:
    """Measured lesion area per subject and body beside the area phantom.json states."""
    measured = analysis.lesions[analysis.lesions.facet == "total"][
        ["subject_id", "group", "body", "n_lesions", "lesion_area_mm2", "region_area_mm2", "lesion_fraction"]]
    if analysis.stated.empty:
        return measured.assign(stated_area_mm2=np.nan, stated_n=0)
    stated = analysis.stated.groupby(["subject_id", "body"]).agg(stated_area_mm2=("area_mm2", "sum"),
                                                                 stated_n=("area_mm2", "size")).reset_index()
    out = measured.merge(stated, on=["subject_id", "body"], how="left")
    out["stated_area_mm2"] = out.stated_area_mm2.fillna(0.0)
    out["stated_n"] = out.stated_n.fillna(0).astype(int)
    return out


def comparison_table(effect_sizes: pd.DataFrame) -> pd.DataFrame:
    """Per outcome: group means and Cohen's d of both models side by side and the change.

    ``effect_sizes`` is the stacked ``04_lesion_effect_sizes`` table (a ``model`` column and the
    columns of :func:`pfdea.aims.gait.effect_size_table`).
    """
    wide = effect_sizes.pivot(index="measure", columns="model",
                              values=["control_mean", "oa_mean", "cohens_d", "cohens_d_pooled"])
    order = [m[0] for m in _gait.OUTCOMES]
    out = pd.DataFrame({"measure": order})
    for value in ("control_mean", "oa_mean", "cohens_d", "cohens_d_pooled"):
        for model in MODELS:
            out[f"{value}_{model}"] = wide[(value, model)].loc[order].to_numpy()
    for model in MODELS[1:]:
        out[f"oa_mean_change_pct_{model}"] = 100.0 * (out[f"oa_mean_{model}"] / out.oa_mean_cartilage_only - 1.0)
        out[f"cohens_d_change_{model}"] = out[f"cohens_d_{model}"] - out.cohens_d_cartilage_only
    return out


def lesion_tables(analysis: LesionAnalysis) -> dict[str, pd.DataFrame]:
    """Every ``04_lesion_*`` table of an analysis."""
    averaged, outcomes, effects, anova, curves = [], [], [], [], []
    for model in MODELS:
        avg = _gait.average_trials(analysis.facets[model])
        out = _gait.outcome_table(avg)
        averaged.append(avg.assign(model=model))
        outcomes.append(out.assign(model=model))
        effects.append(_gait.effect_size_table(out).assign(model=model))
        if out.time_pct.nunique() >= 2:   # the mixed ANOVA needs two time points at least
            anova.append(_gait.anova_table(out, log=True).assign(model=model))
        else:
            anova.append(pd.DataFrame({"measure": [], "log": [], "Source": []}).assign(model=model))
        curves.append(_gait.group_curves(out).assign(model=model))

    def stack(parts):
        df = pd.concat(parts, ignore_index=True)
        return df[["model"] + [c for c in df.columns if c != "model"]]

    effect_sizes = stack(effects)
    keys = ["subject_id", "group", "side", "time_pct", "facet"]
    keys = ["model"] + keys
    num = [c for c in analysis.exposed.columns if c not in keys + ["trial", "frame"]]
    exposed = analysis.exposed.groupby(keys, sort=False)[num].mean().reset_index()
    return {
        "04_lesion_areas": analysis.lesions,
        "04_lesion_area_check": _area_check(analysis),
        "04_lesion_stated": analysis.stated,
        "04_lesion_facet_stress": stack(averaged),
        "04_lesion_outcomes": stack(outcomes),
        "04_lesion_effect_sizes": effect_sizes,
        "04_lesion_comparison": comparison_table(effect_sizes),
        "04_lesion_anova": stack(anova),
        "04_lesion_group_curves": stack(curves),
        "04_lesion_exposed_load": exposed,
    }


def study_tables(tables: dict, analysis: LesionAnalysis, notes=()) -> StudyTables:
    """The tables as :class:`~pfdea.aims.tables.StudyTables` (study ``04_lesion_contact``), with
    the analysis' parameters and the cohort folder as input.

    Examples
    --------
    >>> import types, pandas as pd
    >>> a = types.SimpleNamespace(cohort_dir=None, parameters={"method": "ray"})
    >>> study_tables({"04_lesion_demo": pd.DataFrame({"a": [1]})}, a).name
    '04_lesion_contact'
    """
    inputs = [analysis.cohort_dir] if analysis.cohort_dir is not None else []
    return StudyTables("04_lesion_contact", as_dataframes(tables), dict(analysis.parameters), inputs,
                       notes=list(notes))


def build(raw_dir=RAW, params=None) -> StudyTables:
    """The lesion-aware Aim 3 study end to end (:func:`analyze_lesions`, :func:`lesion_tables`)."""
    p = merge_parameters(DEFAULTS, params, "lesions.build")
    with collect_warnings() as notes:
        analysis = analyze_lesions(raw_dir, ids=p["ids"], icp_options=p["icp_options"], method=p["method"],
                                   percents=tuple(p["percents"]), bone_layer=p["bone_layer"], progress=False)
        tables = lesion_tables(analysis)
    return study_tables(tables, analysis, notes)


# ------------------------------------------------------------------------------------------ figures
def plot_lesion_maps(analysis: LesionAnalysis, time_pct=25, ids=None, vmax: float | None = None,
                     percentile: float = 99.5, cmap="viridis", models=("cartilage_only", "lesion_aware")):
    """Patellar stress maps of the lesioned knees side by side, one column per model (default
    cartilage-only | lesion-aware).

    One row per subject (default the subjects with a patellar or femoral lesion), at one
    loading-response time point (trial-averaged); the facet frame of
    :func:`pfdea.aims.gait.plot_stress_grid` (lateral to the right, superior up).  The exposed
    patellar bone is outlined in red in both columns (grey, unloaded, in the cartilage-only one:
    there is no surface there).  One colour scale for every panel.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    from pfdea import frames as _frames
    from pfdea.viz import style
    from pfdea.viz.plots import face_map

    if ids is None:
        tot = analysis.lesions[analysis.lesions.facet == "total"]
        ids = [sid for sid in analysis.subjects.id if (tot[tot.subject_id == sid].lesion_area_mm2 > 0).any()]
    if not ids:
        raise InputError("plot_lesion_maps: no subject has a lesion")
    unknown = sorted(set(models) - set(MODELS))
    if unknown:
        raise InputError(f"plot_lesion_maps(models): unknown {unknown}; models are {MODELS}")
    values = [analysis.maps[m][sid][time_pct] for m in models for sid in ids]
    scale = style.color_scale(values, percentile=percentile, vmax=vmax)
    fig, axes = plt.subplots(len(ids), len(models), figsize=(2.5 * len(models), 2.0 * len(ids) + 0.5), squeeze=False,
                             layout="constrained")
    mappable = None
    for i, sid in enumerate(ids):
        s = analysis.members[sid]
        T = _frames.invert(s.model.patella.frame)
        if s.side == "L":
            T = np.diag([-1.0, 1.0, 1.0, 1.0]) @ T
        surf = analysis.surfaces[sid]["patella"]
        for j, model in enumerate(models):
            mesh = s.model.patella.cartilage.surface if model == "cartilage_only" else surf.cartilage.surface
            ax = face_map(axes[i, j], mesh, analysis.maps[model][sid][time_pct], T_frame_world=T, axes=(0, 2),
                          cmap=cmap, colorbar=False, scale=scale)
            for coll in ax.collections:
                coll.set_antialiased(False)
            mappable = ax.collections[-1]
            if surf.n_exposed:
                tri = np.asarray(surf.cartilage.surface.triangles)[surf.exposed]
                local = (tri.reshape(-1, 3) @ T[:3, :3].T + T[:3, 3]).reshape(-1, 3, 3)[:, :, [0, 2]]
                ax.add_collection(PolyCollection(local, facecolors="none", edgecolors="tab:red", linewidths=0.15))
            ax.set_xticks([]), ax.set_yticks([])
            ax.set_xlabel("")
            ax.set_ylabel(f"{sid} ({s.side})" if j == 0 else "", fontsize=8)
            style.orient(ax, *style.side_words(s.side, "lateral"), fontsize=5)
            if i == 0:
                ax.set_title(model.replace("_", " "), fontsize=9)
    style.colorbar(fig, mappable, axes, scale, "contact stress", "MPa", shrink=0.4)
    fig.suptitle(f"{'HC' if time_pct == 0 else f'{time_pct:g} % LR'}: exposed patellar bone outlined red",
                 fontsize=8)
    return fig
