"""Aim 3: patellofemoral contact stress of a gait cohort (seed chapter 5 and Appendix D).

For each subject of ``data/raw/cohort`` (the data layout of docs/architecture.md; the phantom writes the same):

1. **MR-to-CT shape matching** of femur and patella (App. D.1.1-D.1.2): paired anatomical
   landmarks, then ICP of the MR bone onto the CT bone
   (:func:`pfdea.registration.match_mr_to_ct`), giving ``T_ct_mr`` with the average and RMS
   closest-point error of Table D.1 (summarised as Table 5.1).
2. **MR-to-lab chain per frame** (App. D.1.3): ``T_lab_mr = T_lab_ct @ T_ct_mr``
   (:func:`pfdea.frames.chain`), ``T_lab_ct`` from the biplane (DSX) tracking.
3. **DEA** (:func:`pfdea.contact.solve`) at 0, 25, 50, 75 and 100 % of the loading response
   (heel contact to the end of the loading response, ``dsx/events.json``) of each trial, with
   chapter 5's material (linear springs, E = 2 MPa, v = 0.45, seed 5.1.2.6); facet mean and peak
   stress (:mod:`pfdea.facets`) averaged over the trials.
4. **Statistics** (seed 5.1.2.7): Shapiro-Wilk normality, log transform, the 2 (group) x 5 (time)
   mixed ANOVA with post hoc tests, Cohen's d (Table 5.4), group tests of the demographics and
   clinical scores (Tables 5.2, 5.3).
5. **Kinematics**: patellofemoral Grood-Suntay angles (flexion, tilt, spin, shift) from the MR
   anatomical frames posed in the lab. The cohort holds no tibia (the DSX data track femur and
   patella only), so the seed's tibiofemoral rotation (Figure 5.6) cannot be computed here.

:func:`analyze_cohort` does steps 1-3 and 5 (the slow part: 22 ICP registrations and 165 contact
solves) once; :func:`cohort_tables` turns its result into every table; :func:`run` does both and
saves the tables with provenance (``04_*``).  The notebook ``04_aim3_cohort_gait`` calls the same
functions.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pfdea import frames as _frames
from pfdea import stats as _stats
from pfdea.aims.tables import StudyTables, as_dataframes, merge_parameters
from pfdea.errors import InputError
from pfdea.layout import (BODIES, GROUPS, read_dsx_trial, read_events, read_landmarks, read_subjects, read_truth,
                          select_subjects, trial_number)
from pfdea.layout import cohort_dir as layout_cohort_dir
from pfdea.paths import PROCESSED, RAW

__all__ = [
    "TIME_POINTS_PCT", "GROUPS", "BODIES", "CHAPTER5_MATERIAL", "ICP_OPTIONS", "OUTCOMES",
    "DEMOGRAPHIC_MEASURES", "CLINICAL_MEASURES", "KINEMATIC_MEASURES",
    "CohortSubject", "CohortAnalysis",
    "read_subjects", "read_trial", "read_events", "read_phantom_truth", "loading_response_frames",
    "load_subject", "registration_landmarks", "match_subject", "lab_poses", "pose_trajectory", "subject_contact",
    "subject_kinematics", "analyze_cohort",
    "registration_table", "registration_summary", "registration_truth_errors",
    "average_trials", "outcome_table", "normality_table", "anova_table", "posthoc_table",
    "effect_size_table", "group_curves", "group_comparison", "demographics_table",
    "clinical_table", "kinematics_summary", "cohort_tables", "dissertation_comparison", "study_tables", "build", "DEFAULTS",
    "run",
    "plot_stress_grid", "plot_group_curves", "plot_kinematics",
]

#: Loading-response time points analysed (percent from heel contact to end of loading response).
TIME_POINTS_PCT = (0, 25, 50, 75, 100)
#: Group labels of ``subjects.csv`` (control first, as in the seed's tables).
#: Spring material of chapter 5 (seed 5.1.2.6: "E = 2 MPa, v = 0.45"), linear law.
CHAPTER5_MATERIAL = {"E": 2.0, "nu": 0.45, "law": "linear"}
#: ICP settings tuned on the phantom cohort (22 bones): 5000 samples / 50 iterations give the
#: closest-point errors of 20000 / 200 (cohort mean 0.376 vs 0.377 mm, each bone within 0.007 mm)
#: and the same accuracy against the true pose (mean target error femur 0.12 vs 0.12 mm, patella
#: 0.44 vs 0.48 mm) in about an eighth of the time (0.35 vs 3.0 s per bone).
ICP_OPTIONS = {"n_samples": 5000, "max_iter": 50, "max_dist_mm": 2.0, "seed": 0}
#: Outcome measures of Table 5.4, in its order: (measure, facet, metric, unit).
OUTCOMES = (
    ("lateral_mean_stress", "lateral", "mean_stress", "MPa"),
    ("lateral_peak_stress", "lateral", "peak_stress", "MPa"),
    ("medial_mean_stress", "medial", "mean_stress", "MPa"),
    ("medial_peak_stress", "medial", "peak_stress", "MPa"),
    ("ratio_mean_stress", "lateral_to_medial", "mean_stress_ratio", "1"),
    ("ratio_peak_stress", "lateral_to_medial", "peak_stress_ratio", "1"),
)
#: Table 5.2 rows: (measure, unit); "female" is a count (chi-square), the rest mean (SD).
DEMOGRAPHIC_MEASURES = (("age", "years"), ("female", "count"), ("height", "cm"), ("weight", "kg"),
                        ("bmi", "kg/m2"))
#: Table 5.3 rows: (measure, unit).
CLINICAL_MEASURES = (("womac_total", "score"), ("womac_physical_function", "score"),
                     ("womac_pain", "score"), ("womac_stiffness", "score"), ("adls", "score"),
                     ("knee_extension_strength", "Nm/kg"), ("flexion_rom", "deg"),
                     ("extension_rom", "deg"), ("total_rom", "deg"))
#: Patellofemoral kinematics summarised per group (keys of :func:`pfdea.frames.joint_angles`).
KINEMATIC_MEASURES = ("flexion_deg", "tilt_deg", "spin_deg", "shift_mm")
_MR_MESHES = ("femur_bone", "femur_cartilage", "patella_bone", "patella_cartilage")


# --------------------------------------------------------------------------------------- reading
# The cohort's files are read by pfdea.layout (the one owner of the data layout); the names are
# re-exported here because the notebooks and users' scripts know them as pfdea.aims.gait.*.
read_trial = read_dsx_trial
read_phantom_truth = read_truth


def loading_response_frames(heel_contact: int, end_loading_response: int,
                            percents=TIME_POINTS_PCT) -> np.ndarray:
    """Frames at given percentages of the loading response: the frame nearest to
    ``heel_contact + p / 100 * (end - heel_contact)`` (halves round up).

    Examples
    --------
    >>> loading_response_frames(5, 22).tolist()
    [5, 9, 14, 18, 22]
    """
    hc, end = int(heel_contact), int(end_loading_response)
    if end <= hc:
        raise InputError(f"loading_response_frames: end_loading_response ({end}) must come after "
                         f"heel_contact ({hc})")
    p = np.asarray(percents, dtype=float)
    if p.ndim != 1 or p.size == 0 or (p < 0).any() or (p > 100).any():
        raise InputError(f"loading_response_frames(percents): {percents!r} must be values in [0, 100]")
    return np.floor(hc + p / 100.0 * (end - hc) + 0.5).astype(int)


# ---------------------------------------------------------------------------------------- subject
@dataclass
class CohortSubject:
    """One subject read from the cohort folder.

    Attributes
    ----------
    id, group, side : str
    model : pfdea.model.JointModel
        MR model (femur and patella bone, articular cartilage with thickness, facet labels).
    ct : dict
        ``femur_bone``, ``patella_bone`` CT meshes (the DSX tracking's frame).
    landmarks_mr, landmarks_ct : dict
        {body: {name: (3,) array}}.
    trials : dict
        trial name (``trial_<k>``) -> :func:`read_trial` output.
    events : dict
        trial name -> (heel contact, end of loading response) frames.
    """

    id: str
    group: str
    side: str
    model: object
    ct: dict
    landmarks_mr: dict
    landmarks_ct: dict
    trials: dict
    events: dict
    path: Path | None = None


def load_subject(cohort_dir, subject_id: str, group: str, side: str) -> CohortSubject:
    """Read one subject's MR model, CT bones, landmarks, DSX trials and events.

    Parameters
    ----------
    cohort_dir : str or Path
        The ``cohort`` folder.
    subject_id, group, side : str
        As in ``subjects.csv``.

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> d = example_cohort_dir()
    >>> s = load_subject(d, "s04", "control", "R")
    >>> sorted(s.trials), sorted(s.model.patella.facet_labels.tolist())[0]
    (['trial_1', 'trial_2', 'trial_3'], 'lateral')
    """
    from pfdea import mesh as pmesh
    from pfdea.model import JointModel

    folder = layout_cohort_dir(cohort_dir) / subject_id
    if not folder.is_dir():
        raise InputError(f"{folder}: subject folder not found")
    mr = {}
    for name in _MR_MESHES:
        f = folder / "mr" / f"{name}.stl"
        if not f.exists():
            raise InputError(f"{f}: MR mesh missing")
        mr[name] = pmesh.load(f)
    ct = {}
    for body in BODIES:
        f = folder / "ct" / f"{body}_bone.stl"
        if not f.exists():
            raise InputError(f"{f}: CT mesh missing")
        ct[f"{body}_bone"] = pmesh.load(f)
    lm_mr, lm_ct = read_landmarks(folder / "landmarks_mr.json"), read_landmarks(folder / "landmarks_ct.json")
    model = JointModel.from_meshes(mr, lm_mr, side=side, name=subject_id)
    events = read_events(folder / "dsx" / "events.json")
    trials = {}
    for name in sorted(events, key=trial_number):
        trial = read_trial(folder / "dsx" / f"{name}.csv")
        hc, end = events[name]
        if hc < trial["frame"].min() or end > trial["frame"].max():
            raise InputError(f"{folder / 'dsx' / 'events.json'}: {name} loading response frames "
                             f"{hc}-{end} fall outside the trial's frames "
                             f"{trial['frame'].min()}-{trial['frame'].max()}")
        trials[name] = trial
    return CohortSubject(id=subject_id, group=group, side=side, model=model, ct=ct,
                         landmarks_mr=lm_mr, landmarks_ct=lm_ct, trials=trials, events=events,
                         path=folder)


def registration_landmarks(subject: CohortSubject, body: str) -> tuple[dict, dict]:
    """The paired surface landmarks of one bone used for the initial alignment: names shared by
    the MR and CT sets, less the femoral shaft axis points (``shaft_*``, not on the bone surface
    near the knee and not part of App. D's 7 femur / 6 patella landmarks).

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> d = example_cohort_dir()
    >>> s = load_subject(d, "s04", "control", "R")
    >>> [len(registration_landmarks(s, b)[0]) for b in ("femur", "patella")]
    [7, 6]
    """
    if body not in BODIES:
        raise InputError(f"registration_landmarks(body): {body!r} must be one of {BODIES}")
    names = sorted((set(subject.landmarks_mr[body]) & set(subject.landmarks_ct[body]))
                   - {k for k in subject.landmarks_mr[body] if k.startswith("shaft_")})
    if len(names) < 3:
        raise InputError(f"subject {subject.id}: only {len(names)} {body} landmarks are shared by "
                         "the MR and CT sets; at least 3 are needed")
    return ({k: subject.landmarks_mr[body][k] for k in names},
            {k: subject.landmarks_ct[body][k] for k in names})


def match_subject(subject: CohortSubject, **icp_options) -> dict:
    """MR-to-CT shape matching of femur and patella (App. D): body -> Registration (``T_ct_mr``).

    ``icp_options`` override :data:`ICP_OPTIONS` (``n_samples``, ``max_iter``, ``max_dist_mm``,
    ``seed``) and go to :func:`pfdea.registration.match_mr_to_ct`.

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> d = example_cohort_dir()
    >>> regs = match_subject(load_subject(d, "s04", "control", "R"))
    >>> all(r.mean_error_mm < 1.5 for r in regs.values())
    True
    """
    from pfdea.registration import match_mr_to_ct

    options = {**ICP_OPTIONS, **icp_options}
    out = {}
    for body in BODIES:
        lm_mr, lm_ct = registration_landmarks(subject, body)
        out[body] = match_mr_to_ct(subject.model.meshes[f"{body}_bone"], subject.ct[f"{body}_bone"],
                                   lm_mr, lm_ct, **options)
    return out


def _transforms(T_ct_mr: dict) -> dict:
    out = {}
    for body in BODIES:
        if body not in T_ct_mr:
            raise InputError(f"T_ct_mr: missing the {body} transform")
        T = T_ct_mr[body]
        out[body] = _frames.check_rigid(getattr(T, "transform", T), f"T_ct_mr[{body!r}]")
    return out


def lab_poses(subject: CohortSubject, T_ct_mr: dict, percents=TIME_POINTS_PCT) -> list[dict]:
    """``T_lab_mr`` of femur and patella at the loading-response time points of every trial.

    Parameters
    ----------
    subject : CohortSubject
    T_ct_mr : dict
        body -> (4, 4) ``T_ct_mr`` (or a Registration).
    percents : sequence of float

    Returns
    -------
    list of dict
        One per (trial, time point): ``trial``, ``time_pct``, ``frame``, ``T_lab_mr``
        {body: (4, 4)}, in trial then time order.

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> d = example_cohort_dir()
    >>> s = load_subject(d, "s04", "control", "R")
    >>> poses = lab_poses(s, read_phantom_truth(d)["s04"])
    >>> len(poses), poses[0]["time_pct"], poses[-1]["time_pct"]
    (15, 0, 100)
    """
    T_ct_mr = _transforms(T_ct_mr)
    out = []
    for name, trial in subject.trials.items():
        frames_lr = loading_response_frames(*subject.events[name], percents)
        index = np.searchsorted(trial["frame"], frames_lr)
        if (index >= len(trial["frame"])).any() or not np.array_equal(trial["frame"][index], frames_lr):
            raise InputError(f"subject {subject.id}, {name}: loading-response frames {frames_lr.tolist()} "
                             "are not all in the trial file")
        chained = {b: _frames.chain(trial["T_lab_ct"][b][index], T_ct_mr[b]) for b in BODIES}
        for k, (pct, frame) in enumerate(zip(percents, frames_lr)):
            out.append({"trial": name, "time_pct": pct, "frame": int(frame),
                        "T_lab_mr": {b: chained[b][k] for b in BODIES}})
    return out


def pose_trajectory(subject: CohortSubject, poses: list[dict], material=None, method: str = "ray",
                    per_face: bool = False, surfaces=None):
    """DEA at every lab pose in one call: :func:`pfdea.contact.solve_trajectory` of both bodies posed
    by ``T_lab_mr`` (frame ``k`` is ``poses[k]``), with the patella's facet labels.

    Parameters
    ----------
    subject : CohortSubject
    poses : list of dict
        From :func:`lab_poses` (at least one).
    material : pfdea.contact.Material, optional
        Default: chapter 5's (:data:`CHAPTER5_MATERIAL`).
    method : {"ray", "seed"}
    per_face : bool
        Also keep the per-face arrays (``Trajectory.stress``, ``partner`` ...).
    surfaces : dict, optional
        ``{"patella": ..., "femur": ...}`` with ``cartilage`` (and, for the patella, ``labels``)
        attributes to solve instead of the subject's model (the lesion surfaces of
        :func:`pfdea.aims.lesions.subject_surfaces`).

    Returns
    -------
    pfdea.contact.Trajectory
        Frames in the femur's MR frame (centres of pressure included).

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> d = example_cohort_dir()
    >>> s = load_subject(d, "s04", "control", "R")
    >>> traj = pose_trajectory(s, lab_poses(s, read_phantom_truth(d)["s04"], percents=[0, 50]))
    >>> traj.n_frames, traj.facets.facet.tolist()[:3]
    (6, ['lateral', 'medial', 'total'])
    """
    from pfdea.contact import Material, solve_trajectory

    if not poses:
        raise InputError(f"subject {subject.id}: no poses to solve")
    material = Material(**CHAPTER5_MATERIAL) if material is None else material
    if surfaces is None:
        patella, femur = subject.model.patella, subject.model.femur
        labels = patella.facet_labels
    else:
        patella, femur = surfaces["patella"], surfaces["femur"]
        labels = np.asarray(patella.labels).astype(str)
    T_lab = {b: np.stack([pose["T_lab_mr"][b] for pose in poses]) for b in BODIES}
    return solve_trajectory(patella.cartilage, femur.cartilage, material, (T_lab["patella"], T_lab["femur"]),
                            labels=labels, per_face=per_face, progress=False, method=method)


def trajectory_facet_rows(subject: CohortSubject, poses: list[dict], trajectory) -> pd.DataFrame:
    """The facet rows of :func:`subject_contact` from a :func:`pose_trajectory` of ``poses``."""
    f = trajectory.facets
    at = pd.DataFrame([{"trial": p["trial"], "time_pct": p["time_pct"], "frame": p["frame"]} for p in poses])
    head = at.iloc[f.frame.to_numpy()].reset_index(drop=True)
    return pd.concat([head.assign(subject_id=subject.id, group=subject.group, side=subject.side)[
        ["subject_id", "group", "side", "trial", "time_pct", "frame"]],
        f[["facet", "area_mm2", "mean_mpa", "peak_mpa", "force_n", "n_faces", "n_over_thickness"]]
        .reset_index(drop=True)], axis=1)


def trajectory_maps(poses: list[dict], trajectory) -> dict:
    """time_pct -> per-face stress averaged over the trials, from a ``per_face`` :func:`pose_trajectory`."""
    maps = {}
    for key in dict.fromkeys(p["time_pct"] for p in poses):
        frames = [k for k, p in enumerate(poses) if p["time_pct"] == key]
        maps[key] = sum((trajectory.stress[k] for k in frames), 0.0) / len(frames)
    return maps


def subject_contact(subject: CohortSubject, poses: list[dict], material=None, method: str = "ray"):
    """DEA at each pose (``pose_trajectory``): facet rows and the per-face stress averaged over trials.

    Parameters
    ----------
    subject : CohortSubject
    poses : list of dict
        From :func:`lab_poses`.
    material : pfdea.contact.Material, optional
        Default: chapter 5's (:data:`CHAPTER5_MATERIAL`).
    method : {"ray", "seed"}

    Returns
    -------
    facets : pandas.DataFrame
        Per trial, time point and facet (lateral, medial, total): ``area_mm2``, ``mean_mpa``,
        ``peak_mpa``, ``force_n``, ``n_faces``, ``n_over_thickness``.
    maps : dict
        time_pct -> (n_patellar_faces,) stress (MPa) averaged over the trials (0 off contact).

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> d = example_cohort_dir()
    >>> s = load_subject(d, "s04", "control", "R")
    >>> facets, maps = subject_contact(s, lab_poses(s, read_phantom_truth(d)["s04"], percents=[50]))
    >>> sorted(maps), facets.facet.tolist()[:3]
    ([50], ['lateral', 'medial', 'total'])
    """
    if not poses:
        return pd.DataFrame(), {}
    traj = pose_trajectory(subject, poses, material, method, per_face=True)
    return trajectory_facet_rows(subject, poses, traj), trajectory_maps(poses, traj)


def subject_kinematics(subject: CohortSubject, poses: list[dict]) -> pd.DataFrame:
    """Patellofemoral Grood-Suntay angles at each pose (MR anatomical frames posed in the lab).

    Returns
    -------
    pandas.DataFrame
        subject_id, group, side, trial, time_pct, frame and the keys of
        :func:`pfdea.frames.joint_angles` for ``joint="PF"``.

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> d = example_cohort_dir()
    >>> s = load_subject(d, "s04", "control", "R")
    >>> kin = subject_kinematics(s, lab_poses(s, read_phantom_truth(d)["s04"]))
    >>> gained = kin[kin.time_pct == 100].flexion_deg.to_numpy() - kin[kin.time_pct == 0].flexion_deg.to_numpy()
    >>> bool((gained > 10).all())        # the patella flexes through the loading response
    True
    """
    T_mr_anat = {b: _frames.anatomical_frame(b, subject.landmarks_mr[b], side=subject.side) for b in BODIES}
    rows = []
    for pose in poses:
        T = {b: pose["T_lab_mr"][b] @ T_mr_anat[b] for b in BODIES}
        angles = _frames.joint_angles(T["femur"], T["patella"], joint="PF", side=subject.side)
        rows.append({"subject_id": subject.id, "group": subject.group, "side": subject.side,
                     "trial": pose["trial"], "time_pct": pose["time_pct"], "frame": pose["frame"],
                     **angles})
    return pd.DataFrame(rows)


@dataclass
class CohortAnalysis:
    """Everything :func:`analyze_cohort` computes (the slow part), for the tables and figures.

    Attributes
    ----------
    subjects : pandas.DataFrame
        subjects.csv.
    members : dict
        id -> CohortSubject.
    registrations : dict
        id -> {body: Registration}.
    facets : pandas.DataFrame
        :func:`subject_contact` rows of every subject (per trial).
    maps : dict
        id -> {time_pct: per-face stress averaged over trials}.
    kinematics : pandas.DataFrame
        :func:`subject_kinematics` rows of every subject (per trial).
    truth : dict or None
        :func:`read_phantom_truth`.
    parameters : dict
        The settings used (for provenance).
    """

    subjects: pd.DataFrame
    members: dict
    registrations: dict
    facets: pd.DataFrame
    maps: dict
    kinematics: pd.DataFrame
    truth: dict | None
    parameters: dict = field(default_factory=dict)
    cohort_dir: Path | None = None


def analyze_cohort(raw_dir=RAW, ids=None, icp_options=None, material=None, method: str = "ray",
                   percents=TIME_POINTS_PCT, progress: bool | None = None) -> CohortAnalysis:
    """Shape matching, MR-to-lab chain, DEA and kinematics of every subject of the cohort.

    Parameters
    ----------
    raw_dir : str or Path
        Folder holding ``cohort/`` (or the cohort folder itself).
    ids : sequence of str, optional
        Only these subjects (default: all of subjects.csv).
    icp_options : dict, optional
        Overrides of :data:`ICP_OPTIONS`.
    material : pfdea.contact.Material, optional
        Default chapter 5's :data:`CHAPTER5_MATERIAL`.
    method : {"ray", "seed"}
        Contact method.
    percents : sequence of float
        Loading-response time points.
    progress : bool or None
        tqdm progress bar (``None``: only on a terminal).

    Returns
    -------
    CohortAnalysis

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> d = example_cohort_dir()
    >>> a = analyze_cohort(d, percents=[0, 100], progress=False)
    >>> len(a.facets), sorted(a.registrations)
    (72, ['s03', 's04', 's06', 's07'])
    """
    from tqdm.auto import tqdm

    from pfdea.contact import Material

    cohort_dir = layout_cohort_dir(raw_dir)
    subjects = select_subjects(read_subjects(cohort_dir), ids, "analyze_cohort")
    material = Material(**CHAPTER5_MATERIAL) if material is None else material
    icp = {**ICP_OPTIONS, **(icp_options or {})}
    members, registrations, facets, maps, kinematics = {}, {}, [], {}, []
    disable = (not progress) if progress is not None else None
    for row in tqdm(list(subjects.itertuples(index=False)), desc="cohort subjects", disable=disable):
        s = load_subject(cohort_dir, row.id, row.group, row.side)
        regs = match_subject(s, **icp)
        poses = lab_poses(s, regs, percents)
        f, m = subject_contact(s, poses, material, method)
        members[s.id], registrations[s.id], maps[s.id] = s, regs, m
        facets.append(f)
        kinematics.append(subject_kinematics(s, poses))
    parameters = {"icp": icp, "material": {"E": material.E, "nu": material.nu, "law": material.law},
                  "method": method, "time_points_pct": [float(p) for p in percents]}
    return CohortAnalysis(subjects=subjects, members=members, registrations=registrations,
                          facets=pd.concat(facets, ignore_index=True), maps=maps,
                          kinematics=pd.concat(kinematics, ignore_index=True),
                          truth=read_phantom_truth(cohort_dir), parameters=parameters,
                          cohort_dir=cohort_dir)


# ----------------------------------------------------------------------------------- registration
def registration_table(analysis: CohortAnalysis) -> pd.DataFrame:
    """Table D.1 layout: per subject and bone the ICP average and RMS error (mm), plus the ICP
    fitness, the number of landmarks and the RMS landmark residual of the initial alignment.

    Rows are ordered as Table D.1: patella then femur, controls then OA, subjects in file order.
    """
    from pfdea.registration import landmark_transform

    rows = []
    for bone in ("patella", "femur"):
        for group in GROUPS:
            for sid in analysis.subjects.id[analysis.subjects.group == group]:
                reg = analysis.registrations[sid][bone]
                lm_mr, lm_ct = registration_landmarks(analysis.members[sid], bone)
                names = sorted(lm_mr)
                _, lm_rms = landmark_transform(np.array([lm_mr[k] for k in names]),
                                               np.array([lm_ct[k] for k in names]), return_rms=True)
                rows.append({"subject_id": sid, "group": group, "bone": bone,
                             "avg_error_mm": reg.mean_error_mm, "rms_error_mm": reg.rms_error_mm,
                             "fitness": reg.fitness, "n_landmarks": len(names),
                             "landmark_rms_mm": lm_rms})
    return pd.DataFrame(rows)


def registration_summary(d1: pd.DataFrame) -> pd.DataFrame:
    """Table 5.1 from a Table D.1-layout table: per bone the mean of the subjects' average errors
    and, as the seed's "RMSE" row (which reproduces as the SD across subjects), their SD
    (ddof=1); a ``both`` row gives the co-registration error of 5.1.2.5.

    On the dissertation's own Table D.1 this gives patella 0.75 (0.32), femur 0.74 (0.14), both
    0.74 (0.24) mm, where Table 5.1 prints 0.72 (0.30) and 0.74 (0.13) and the text 0.73 (0.21):
    the published summary does not follow exactly from the published rows.

    Examples
    --------
    >>> from pfdea.datasets import dissertation_table
    >>> registration_summary(dissertation_table("D.1")).round(2).values.tolist()
    [['patella', 0.75, 0.32, 11], ['femur', 0.74, 0.14, 11], ['both', 0.74, 0.24, 22]]
    """
    for c in ("bone", "avg_error_mm"):
        if c not in d1.columns:
            raise InputError(f"registration_summary: column {c!r} missing")
    rows = []
    for bone in ("patella", "femur", "both"):
        g = d1 if bone == "both" else d1[d1.bone == bone]
        if len(g) < 2:
            raise InputError(f"registration_summary: fewer than 2 {bone} rows")
        rows.append({"bone": bone, "avg_error_mm": float(g.avg_error_mm.mean()),
                     "rmse_mm": float(g.avg_error_mm.std(ddof=1)), "n": int(len(g))})
    return pd.DataFrame(rows)


def _pose_error(T_est, T_true, points) -> tuple[float, float, float]:
    dT = _frames.invert(T_true) @ T_est
    moved = points @ dT[:3, :3].T + dT[:3, 3]
    tre = float(np.sqrt(np.mean(np.sum((moved - points) ** 2, axis=1))))
    centre = points.mean(axis=0)
    return _frames.rotation_angle_deg(dT), float(np.linalg.norm(_frames.apply(dT, centre) - centre)), tre


def registration_truth_errors(analysis: CohortAnalysis) -> pd.DataFrame:
    """Phantom only: estimated vs the generator's true ``T_ct_mr`` per subject and bone.

    Columns ``rotation_error_deg``, ``centroid_error_mm`` (displacement of the bone's centroid)
    and ``tre_mm`` (RMS displacement of the MR bone's vertices, a target registration error).
    Empty when the cohort carries no truth.
    """
    cols = ["subject_id", "group", "bone", "rotation_error_deg", "centroid_error_mm", "tre_mm"]
    if not analysis.truth:
        return pd.DataFrame(columns=cols)
    rows = []
    for sid in analysis.subjects.id:
        if sid not in analysis.truth:
            continue
        s = analysis.members[sid]
        for bone in BODIES:
            pts = np.asarray(s.model.meshes[f"{bone}_bone"].vertices)
            rot, cen, tre = _pose_error(analysis.registrations[sid][bone].transform, analysis.truth[sid][bone], pts)
            rows.append(dict(zip(cols, (sid, s.group, bone, rot, cen, tre))))
    return pd.DataFrame(rows, columns=cols)


# ----------------------------------------------------------------------------------------- stress
def average_trials(facets: pd.DataFrame) -> pd.DataFrame:
    """Facet rows averaged over trials: one row per subject, time point and facet.

    ``mean_mpa``, ``peak_mpa``, ``area_mm2``, ``force_n`` are trial means; ``n_trials`` counts the
    trials; ``n_over_thickness`` is summed.

    Examples
    --------
    >>> import pandas as pd
    >>> rows = pd.DataFrame({"subject_id": "a", "group": "control", "side": "R", "trial": ["t1", "t2"],
    ...                      "time_pct": 0, "facet": "lateral", "area_mm2": [1.0, 3.0], "mean_mpa": [1.0, 2.0],
    ...                      "peak_mpa": [2.0, 4.0], "force_n": [1.0, 1.0], "n_over_thickness": [0, 1]})
    >>> average_trials(rows)[["mean_mpa", "peak_mpa", "n_trials"]].values.tolist()
    [[1.5, 3.0, 2.0]]
    """
    keys = ["subject_id", "group", "side", "time_pct", "facet"]
    missing = [c for c in keys + ["trial", "mean_mpa", "peak_mpa"] if c not in facets.columns]
    if missing:
        raise InputError(f"average_trials: columns {missing} missing")
    agg = {c: "mean" for c in ("area_mm2", "mean_mpa", "peak_mpa", "force_n") if c in facets}
    if "n_over_thickness" in facets:
        agg["n_over_thickness"] = "sum"
    out = facets.groupby(keys, sort=False).agg(agg).reset_index()
    out["n_trials"] = facets.groupby(keys, sort=False)["trial"].nunique().to_numpy().astype(float)
    return out


def outcome_table(averaged: pd.DataFrame) -> pd.DataFrame:
    """Wide outcome table: one row per subject and time point, the six Table 5.4 measures
    (lateral/medial mean and peak stress, MPa; lateral-to-medial ratios of mean and peak).

    Raises
    ------
    InputError
        A subject and time point without medial contact (the ratio is undefined); the message
        names them.

    Examples
    --------
    >>> import pandas as pd
    >>> avg = pd.DataFrame({"subject_id": "a", "group": "oa", "side": "R", "time_pct": 0,
    ...                     "facet": ["lateral", "medial"], "mean_mpa": [2.0, 1.0], "peak_mpa": [6.0, 2.0]})
    >>> outcome_table(avg)[["lateral_mean_stress", "ratio_peak_stress"]].values.tolist()
    [[2.0, 3.0]]
    """
    keys = ["subject_id", "group", "side", "time_pct"]
    wide = averaged[averaged.facet.isin(["lateral", "medial"])].pivot_table(
        index=keys, columns="facet", values=["mean_mpa", "peak_mpa"], sort=False)
    out = wide.index.to_frame(index=False)
    for facet in ("lateral", "medial"):
        out[f"{facet}_mean_stress"] = wide[("mean_mpa", facet)].to_numpy()
        out[f"{facet}_peak_stress"] = wide[("peak_mpa", facet)].to_numpy()
    no_medial = out.medial_mean_stress <= 0
    if no_medial.any():
        bad = out.loc[no_medial, ["subject_id", "time_pct"]].values.tolist()
        raise InputError(f"outcome_table: no medial contact at {bad}; the lateral-to-medial ratio is undefined")
    out["ratio_mean_stress"] = out.lateral_mean_stress / out.medial_mean_stress
    out["ratio_peak_stress"] = out.lateral_peak_stress / out.medial_peak_stress
    return out


def _measures(outcomes: pd.DataFrame) -> list[str]:
    names = [m[0] for m in OUTCOMES]
    missing = [m for m in names if m not in outcomes.columns]
    if missing:
        raise InputError(f"outcome columns {missing} missing (use outcome_table)")
    return names


def normality_table(outcomes: pd.DataFrame) -> pd.DataFrame:
    """Shapiro-Wilk per outcome and time point (all subjects), on the raw and log values.

    Columns: measure, time_pct, n, W, p, W_log, p_log, normal (p > 0.05), normal_log.
    """
    rows = []
    for measure in _measures(outcomes):
        for t, g in outcomes.groupby("time_pct", sort=True):
            raw = _stats.shapiro(g[measure])
            log = _stats.shapiro(_stats.log_transform(g[measure]))
            rows.append({"measure": measure, "time_pct": t, "n": len(g), "W": raw.W, "p": raw.p,
                         "W_log": log.W, "p_log": log.p, "normal": raw.p > 0.05, "normal_log": log.p > 0.05})
    return pd.DataFrame(rows)


def _long(outcomes: pd.DataFrame, measure: str, log: bool) -> pd.DataFrame:
    df = outcomes[["subject_id", "group", "time_pct", measure]].copy()
    if log:
        df[measure] = _stats.log_transform(df[measure])
    return df


def anova_table(outcomes: pd.DataFrame, log: bool = True) -> pd.DataFrame:
    """The 2 (group) x 5 (time) mixed ANOVA of every outcome (time = repeated measure), on log
    values by default (the seed log-transformed because several outcomes were not normal).

    Columns: measure, Source (group, time_pct, Interaction), DF1, DF2, F, p_unc, np2, and the
    sphericity columns pingouin gives.
    """
    parts = []
    for measure in _measures(outcomes):
        table = _stats.mixed_anova(_long(outcomes, measure, log), dv=measure, within="time_pct",
                                   between="group", subject="subject_id")
        parts.append(table.assign(measure=measure, log=log))
    out = pd.concat(parts, ignore_index=True)
    return out[["measure", "log"] + [c for c in out.columns if c not in ("measure", "log")]]


def posthoc_table(outcomes: pd.DataFrame, log: bool = True, padjust: str = "bonf") -> pd.DataFrame:
    """Post hoc pairwise tests (:func:`pfdea.stats.posthoc`, Bonferroni by default) of every
    outcome: time points pairwise, groups, and groups at each time point."""
    parts = []
    for measure in _measures(outcomes):
        table = _stats.posthoc(_long(outcomes, measure, log), dv=measure, within="time_pct",
                               between="group", subject="subject_id", padjust=padjust)
        parts.append(table.assign(measure=measure, log=log))
    out = pd.concat(parts, ignore_index=True)
    return out[["measure", "log"] + [c for c in out.columns if c not in ("measure", "log")]]


def group_curves(outcomes: pd.DataFrame) -> pd.DataFrame:
    """Group mean, SD (ddof=1) and n of every outcome at every time point (Figures 5.4, 5.5)."""
    measures = _measures(outcomes)
    long = outcomes.melt(id_vars=["subject_id", "group", "time_pct"], value_vars=measures, var_name="measure")
    out = long.groupby(["measure", "group", "time_pct"], sort=False)["value"].agg(
        mean="mean", sd=lambda v: float(np.std(v, ddof=1)), n="count").reset_index()
    order = {m: i for i, m in enumerate(measures)}
    return out.sort_values(["measure", "group", "time_pct"], key=lambda s: s.map(order) if s.name == "measure"
                           else s).reset_index(drop=True)


def effect_size_table(outcomes: pd.DataFrame) -> pd.DataFrame:
    """Table 5.4 layout: group mean and SD of each outcome "averaged across the time points"
    (the mean of the five per-time group means and of the five per-time SDs, seed 5.1.4), and
    Cohen's d without n (RMS of the two SDs, as the seed) and with n (pooled SD).

    Columns: measure, facet, metric, unit, control_n, control_mean, control_sd, oa_n, oa_mean,
    oa_sd, cohens_d, cohens_d_pooled.
    """
    curves = group_curves(outcomes)
    rows = []
    for measure, facet, metric, unit in OUTCOMES:
        c = curves[curves.measure == measure]
        r = {"measure": measure, "facet": facet, "metric": metric, "unit": unit}
        for group in GROUPS:
            g = c[c.group == group]
            r[f"{group}_n"] = int(g.n.max())
            r[f"{group}_mean"] = float(g["mean"].mean())
            r[f"{group}_sd"] = float(g.sd.mean())
        r["cohens_d"] = _stats.cohens_d(r["control_mean"], r["control_sd"], r["oa_mean"], r["oa_sd"])
        r["cohens_d_pooled"] = _stats.cohens_d(r["control_mean"], r["control_sd"], r["oa_mean"], r["oa_sd"],
                                               n1=r["control_n"], n2=r["oa_n"])
        rows.append(r)
    return pd.DataFrame(rows)


# ------------------------------------------------------------------------------ subjects' tables
def group_comparison(subjects: pd.DataFrame, measures) -> pd.DataFrame:
    """Group summaries and tests of subject characteristics (Tables 5.2, 5.3 layout).

    A measure named ``female`` (0/1) is a count: N (%) per group and the uncorrected Pearson
    chi-square (:func:`pfdea.stats.chi2_from_counts`, as SPSS); every other measure is mean (SD)
    with the pooled two-sample t test (:func:`pfdea.stats.ttest_from_summary`, = one-way ANOVA).

    Parameters
    ----------
    subjects : pandas.DataFrame
        subjects.csv (columns ``group`` and the measures).
    measures : sequence of (name, unit)

    Examples
    --------
    >>> import pandas as pd
    >>> df = pd.DataFrame({"group": ["control"] * 3 + ["oa"] * 3, "age": [60, 62, 64, 70, 72, 74]})
    >>> group_comparison(df, [("age", "years")])[["control_mean", "oa_mean", "p_value"]].round(4).values.tolist()
    [[62.0, 72.0, 0.0036]]
    """
    rows = []
    for name, unit in measures:
        if name not in subjects.columns:
            raise InputError(f"group_comparison: subjects have no column {name!r}")
        g = {k: subjects.loc[subjects.group == k, name].to_numpy(float) for k in GROUPS}
        if any(np.isnan(v).any() for v in g.values()):
            raise InputError(f"group_comparison: column {name!r} has missing values")
        r = {"measure": name, "unit": unit}
        if name == "female":
            r["summary"] = "count_percent"
            counts = []
            for k in GROUPS:
                n, c = len(g[k]), int(g[k].sum())
                r.update({f"{k}_n": n, f"{k}_mean": np.nan, f"{k}_sd": np.nan, f"{k}_count": c,
                          f"{k}_percent": 100.0 * c / n})
                counts.append([c, n - c])
            r["p_value"] = _stats.chi2_from_counts(counts).p
        else:
            r["summary"] = "mean_sd"
            for k in GROUPS:
                r.update({f"{k}_n": len(g[k]), f"{k}_mean": float(g[k].mean()),
                          f"{k}_sd": float(g[k].std(ddof=1)), f"{k}_count": np.nan, f"{k}_percent": np.nan})
            r["p_value"] = _stats.ttest_from_summary(r["control_mean"], r["control_sd"], r["control_n"],
                                                     r["oa_mean"], r["oa_sd"], r["oa_n"])
        rows.append(r)
    return pd.DataFrame(rows)


def demographics_table(subjects: pd.DataFrame) -> pd.DataFrame:
    """Table 5.2 layout (age, female, height, weight, BMI) with group tests."""
    return group_comparison(subjects, DEMOGRAPHIC_MEASURES)


def clinical_table(subjects: pd.DataFrame) -> pd.DataFrame:
    """Table 5.3 layout (WOMAC, ADLS, strength, range of motion) with group tests."""
    t = group_comparison(subjects, CLINICAL_MEASURES)
    return t[["measure", "unit", "control_n", "control_mean", "control_sd", "oa_n", "oa_mean", "oa_sd", "p_value"]]


def kinematics_summary(kinematics: pd.DataFrame) -> pd.DataFrame:
    """PF kinematics per group and time point: mean and SD (ddof=1) over subjects of the
    trial-averaged angles (:data:`KINEMATIC_MEASURES`)."""
    per_subject = kinematics.groupby(["subject_id", "group", "time_pct"], sort=False)[
        list(KINEMATIC_MEASURES)].mean().reset_index()
    long = per_subject.melt(id_vars=["subject_id", "group", "time_pct"], var_name="measure")
    out = long.groupby(["measure", "group", "time_pct"], sort=False)["value"].agg(
        mean="mean", sd=lambda v: float(np.std(v, ddof=1)), n="count").reset_index()
    return out


# ------------------------------------------------------------------------------------ all tables
def cohort_tables(analysis: CohortAnalysis) -> dict[str, pd.DataFrame]:
    """Every table of notebook 04 from an analysis, keyed by their saved names (``04_*``)."""
    d1 = registration_table(analysis)
    averaged = average_trials(analysis.facets)
    outcomes = outcome_table(averaged)
    tables = {
        "04_registration": d1,
        "04_registration_summary": registration_summary(d1),
        "04_registration_truth": registration_truth_errors(analysis),
        "04_facet_stress": averaged,
        "04_outcomes": outcomes,
        "04_normality": normality_table(outcomes),
        "04_anova": anova_table(outcomes, log=True),
        "04_posthoc": posthoc_table(outcomes, log=True),
        "04_effect_sizes": effect_size_table(outcomes),
        "04_group_curves": group_curves(outcomes),
        "04_demographics": demographics_table(analysis.subjects),
        "04_clinical": clinical_table(analysis.subjects),
        "04_kinematics_summary": kinematics_summary(analysis.kinematics),
    }
    return tables


def dissertation_comparison(tables: dict[str, pd.DataFrame]) -> dict[str, pd.DataFrame]:
    """The dissertation's own numbers beside pfdea's (Tables D.1, 5.1, 5.4 and the ANOVA results
    quoted in 5.1.3.2), from :func:`cohort_tables` output.

    Returns
    -------
    dict
        ``"D.1"``: per subject and bone, seed and pfdea average / RMS error; ``"5.1"``: per bone,
        the seed's printed summary, the same recomputed from the seed's D.1 rows, and pfdea's;
        ``"5.4"``: per outcome, seed and pfdea group mean (SD) and Cohen's d (the seed's d also
        recomputed from its printed summaries); ``"anova"``: the quoted F, p and group peak
        stresses beside pfdea's.
    """
    from pfdea.datasets import dissertation_table

    seed_d1 = dissertation_table("D.1").assign(subject_id=lambda d: "s" + d.subject_id)
    ours = tables["04_registration"][["subject_id", "bone", "avg_error_mm", "rms_error_mm"]]
    d1 = seed_d1.merge(ours, on=["subject_id", "bone"], how="left", suffixes=("_seed", "_pfdea"))
    seed_51 = dissertation_table("5.1").rename(columns={"avg_error_mm": "seed_avg_error_mm",
                                                        "rmse_mm": "seed_rmse_mm"})
    from_d1 = registration_summary(dissertation_table("D.1")).rename(
        columns={"avg_error_mm": "seed_D1_avg_error_mm", "rmse_mm": "seed_D1_sd_mm"}).drop(columns="n")
    ours51 = tables["04_registration_summary"].rename(
        columns={"avg_error_mm": "pfdea_avg_error_mm", "rmse_mm": "pfdea_sd_mm"}).drop(columns="n")
    t51 = from_d1.merge(seed_51, on="bone", how="left").merge(ours51, on="bone")
    seed_54 = dissertation_table("5.4")
    t54 = pd.DataFrame({"measure": seed_54.measure})
    for g in GROUPS:
        t54[f"seed_{g}"] = [f"{m:.2f} ({sd:.2f})" for m, sd in zip(seed_54[f"{g}_mean"], seed_54[f"{g}_sd"])]
    t54["seed_d"] = seed_54.cohens_d
    t54["seed_d_recomputed"] = [_stats.cohens_d(r.control_mean, r.control_sd, r.oa_mean, r.oa_sd)
                                for r in seed_54.itertuples()]
    es = tables["04_effect_sizes"].set_index("measure").loc[t54.measure]
    for g in GROUPS:
        t54[f"pfdea_{g}"] = [f"{m:.2f} ({sd:.2f})" for m, sd in zip(es[f"{g}_mean"], es[f"{g}_sd"])]
    t54["pfdea_d"] = es.cohens_d.to_numpy()
    t54["pfdea_d_pooled"] = es.cohens_d_pooled.to_numpy()
    rep = dissertation_table("reported").set_index("quantity")
    anova = tables["04_anova"].set_index(["measure", "Source"])
    curves = tables["04_group_curves"].set_index(["measure", "group", "time_pct"])["mean"]
    lp = "lateral_peak_stress"
    rows = [("lat_peak_interaction_F", anova.loc[(lp, "Interaction"), "F"]),
            ("lat_peak_interaction_p", anova.loc[(lp, "Interaction"), "p_unc"]),
            ("lat_mean_time_effect_F", anova.loc[("lateral_mean_stress", "time_pct"), "F"]),
            ("control_lat_peak_hc_mpa", curves[(lp, "control", 0)]),
            ("control_lat_peak_50lr_mpa", curves[(lp, "control", 50)]),
            ("control_lat_peak_100lr_mpa", curves[(lp, "control", 100)]),
            ("oa_lat_peak_hc_mpa", curves[(lp, "oa", 0)]),
            ("oa_lat_peak_25lr_mpa", curves[(lp, "oa", 25)]),
            ("oa_lat_peak_100lr_mpa", curves[(lp, "oa", 100)])]
    t_anova = pd.DataFrame([{"quantity": q, "seed": float(rep.loc[q, "value"]) if q in rep.index else np.nan,
                             "pfdea": float(v)} for q, v in rows])
    return {"D.1": d1, "5.1": t51, "5.4": t54, "anova": t_anova}


def study_tables(tables: dict, analysis: CohortAnalysis) -> StudyTables:
    """Aim 3's tables with the analysis' parameters and the cohort folder as input; save them with
    :meth:`StudyTables.save`.

    Examples
    --------
    >>> import types, pandas as pd
    >>> analysis = types.SimpleNamespace(cohort_dir=None, parameters={"method": "ray"})
    >>> st = study_tables({"04_demo": pd.DataFrame({"a": [1]})}, analysis)
    >>> st.name
    '04_cohort_gait'
    """
    inputs = [analysis.cohort_dir] if analysis.cohort_dir is not None else []
    return StudyTables("04_cohort_gait", as_dataframes(tables), dict(analysis.parameters), inputs)


#: Parameters of :func:`build` (the keywords of :func:`analyze_cohort`).
DEFAULTS = {"ids": None, "icp_options": None, "method": "ray", "percents": list(TIME_POINTS_PCT)}


def build(raw_dir=RAW, params=None) -> StudyTables:
    """Aim 3 end to end: analyse the cohort in ``raw_dir/cohort`` (:func:`analyze_cohort`) and return
    every ``04_*`` table as :class:`~pfdea.aims.tables.StudyTables`.

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> st = build(example_cohort_dir().parent, {"percents": [0, 100]})
    >>> sorted(st)[:2]
    ['04_anova', '04_clinical']
    """
    p = merge_parameters(DEFAULTS, params, "gait.build")
    analysis = analyze_cohort(raw_dir, ids=p["ids"], icp_options=p["icp_options"], method=p["method"],
                              percents=tuple(p["percents"]))
    return study_tables(cohort_tables(analysis), analysis)


def run(raw_dir=RAW, out_dir=PROCESSED, **params) -> dict[str, pd.DataFrame]:
    """:func:`build` then :meth:`StudyTables.save` to ``out_dir``; returns the tables by name."""
    st = build(raw_dir, params)
    st.save(out_dir)
    return dict(st.tables)


# ---------------------------------------------------------------------------------------- figures
def _map_frame(subject: CohortSubject) -> np.ndarray:
    """T_frame_mr of the patellar facet frame, mirrored for left knees so lateral is on +x."""
    T = _frames.invert(subject.model.patella.frame)
    return np.diag([-1.0, 1.0, 1.0, 1.0]) @ T if subject.side == "L" else T


def plot_stress_grid(analysis: CohortAnalysis, ids=None, vmax: float | None = None, cmap="viridis",
                     percentile: float = 99.5):
    """Figure 5.3: trial-averaged patellar stress maps, one row per subject (controls first),
    one column per loading-response time point; articular surface seen from posterior in the
    patellar facet frame, lateral to the right for every knee (left knees mirrored), superior up,
    medial / lateral written on every map.

    One colour scale for all panels, from 0 to ``vmax`` or, by default, to the ``percentile`` of
    all loaded face values shown (the cap is written on the colour bar).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    from pfdea.viz import style
    from pfdea.viz.plots import face_map

    ids = list(analysis.subjects.sort_values("group", key=lambda s: s.map(GROUPS.index), kind="stable").id
               if ids is None else ids)
    times = sorted(next(iter(analysis.maps.values())))
    scale = style.color_scale([v for sid in ids for v in analysis.maps[sid].values()], percentile=percentile,
                              vmax=vmax)
    fig, axes = plt.subplots(len(ids), len(times), figsize=(1.3 * len(times) + 1.4, 1.05 * len(ids) + 0.4),
                             squeeze=False, layout="constrained")
    mappable = None
    for i, sid in enumerate(ids):
        s = analysis.members[sid]
        surface, T = s.model.patella.cartilage.surface, _map_frame(s)
        for j, t in enumerate(times):
            ax = face_map(axes[i, j], surface, analysis.maps[sid][t], T_frame_world=T, axes=(0, 2),
                          cmap=cmap, colorbar=False, scale=scale)
            for coll in ax.collections:      # no hairline seams between faces (and a smaller PNG)
                coll.set_antialiased(False)
            mappable = ax.collections[-1]
            ax.set_xticks([]), ax.set_yticks([])
            ax.set_xlabel("")
            ax.set_ylabel("")
            style.orient(ax, *style.side_words(s.side, "lateral"), fontsize=5)
            if i == 0:
                ax.set_title("HC" if t == 0 else f"{t:g} % LR", fontsize=9)
            if j == 0:
                ax.set_ylabel(f"{sid} ({s.group.upper() if s.group == 'oa' else s.group}, {s.side})", fontsize=8)
    style.colorbar(fig, mappable, axes, scale, "contact stress", "MPa", shrink=0.4)
    fig.supxlabel("patellar facet frame seen from posterior, superior up (mm; each panel fitted to its knee)",
                  fontsize=7)
    return fig


def plot_group_curves(curves: pd.DataFrame, measures, titles=None, ylabel="MPa"):
    """Group mean +/- SD of outcomes across the loading response (Figures 5.4, 5.5).

    Parameters
    ----------
    curves : pandas.DataFrame
        :func:`group_curves`.
    measures : sequence of str
        One panel each.
    """
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(measures), figsize=(4.2 * len(measures), 3.3), squeeze=False,
                             layout="constrained")
    for ax, measure, title in zip(axes[0], measures, titles or measures):
        for k, (group, colour) in enumerate(zip(GROUPS, ("tab:blue", "tab:red"))):
            g = curves[(curves.measure == measure) & (curves.group == group)].sort_values("time_pct")
            x = g.time_pct.to_numpy(float) + (k - 0.5) * 2.0
            ax.errorbar(x, g["mean"], yerr=g.sd, marker="o", capsize=3, color=colour,
                        label="OA" if group == "oa" else "control")
        ax.set_xticks(list(TIME_POINTS_PCT), ["HC", "25", "50", "75", "100"])
        ax.set_xlabel("% loading response")
        ax.set_ylabel(ylabel)
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=8)
    return fig


def plot_kinematics(summary: pd.DataFrame, measures=KINEMATIC_MEASURES):
    """PF kinematics per group across the loading response (mean +/- SD; Figure 5.6 idea)."""
    units = {"flexion_deg": "deg", "tilt_deg": "deg (+ lateral)", "spin_deg": "deg (+ lateral)",
             "shift_mm": "mm (+ lateral)"}
    fig = plot_group_curves(summary, list(measures), titles=[f"PF {m.split('_')[0]}" for m in measures], ylabel="")
    for ax, m in zip(fig.axes, measures):
        ax.set_ylabel(units.get(m, ""))
    return fig
