"""Phantom gait cohort of Aim 3: synthetic MR, CT and biplane (DSX) inputs of 6 controls and 5
patellofemoral OA subjects (seed chapter 5, Appendix D), written in the data layout (docs/architecture.md)::

    <out>/cohort/subjects.csv
    <out>/cohort/phantom.json                       generator parameters and the true T_ct_mr
    <out>/cohort/<id>/mr/{femur,patella}_{bone,cartilage}.stl   MR frame, mm, closed, binary
    <out>/cohort/<id>/ct/femur_bone.stl, patella_bone.stl       CT frame (arbitrary), bone only
    <out>/cohort/<id>/landmarks_mr.json, landmarks_ct.json      7 femur + 6 patella (App. D) + shaft
    <out>/cohort/<id>/dsx/trial_<k>.csv             frame,time_s,body,t00..t33 (T_lab_ct, row-major)
    <out>/cohort/<id>/dsx/events.json               heel contact / end of loading response frames

Everything is **synthetic** (``"synthetic": true`` in ``phantom.json``).

How it is made
--------------
* **Subjects**: ids, groups and sizes of Table D.1; demographics drawn per group to resemble
  Tables 5.2-5.3 (of many seeded candidate draws the one whose mean and SD are closest to the
  table is kept; total ROM = flexion + extension ROM, BMI from height and weight).
* **Symptoms follow a stated latent severity** (:data:`SYMPTOM_RULE`, issue 24): each subject has a
  severity ``s >= 0`` (gamma distributed per group: control mean 0.05, OA mean 1.0), which drives
  the clinical scores and shapes the knee. WOMAC pain, stiffness and physical function are
  Poisson counts with mean ``a + b s`` (so a WOMAC total, their sum, has mean
  ``sum(a) + sum(b) s``); ADLS is ``70 - D``, D gamma distributed with mean ``a + b s`` and
  variance ``6 (a + b s)``. The intercepts and slopes are solved from Table 5.3's group means at
  the two groups' mean severities, so the expected group means are the table's; for the 11 the
  candidate draw whose score means and SDs are closest to the table is kept (as above), extra
  subjects (``n_subjects`` > 11) take one draw each. The same ``s`` sets the superior-lateral
  patellar thinning (``0.85 (1 - exp(-s / 0.45))`` +/- 0.02) and adds ``2 deg x (s - group mean)``
  of lateral patellar tilt. The rule and every subject's ``s`` are written to ``phantom.json``
  (``parameters.symptom_rule``, ``truth[<id>].severity``); subjects.csv does not hold ``s`` (a
  real cohort has no such column): :func:`latent_severity` gives it.
* **Knees**: the parametric knee of :mod:`pfdea.synth.specimens` (``KneeShape`` varied per subject: size
  with height, facet heights, thickness). OA knees have thinner cartilage and a near
  full-thickness superior-lateral patellar lesion (``superolateral_thinning`` from the severity,
  about 0.5-0.85 in OA, under 0.3 in controls), i.e. thinner and partly missing lateral-facet
  cartilage. Left knees are mirror images (x -> -x).
* **CT**: the same bones meshed at another edge length (a different triangulation), displaced
  along their normals by smooth segmentation noise (RMS about 0.5 mm, scaled per subject and bone
  by the Table D.1 shape-matching error) plus 0.1 mm white noise, in an arbitrary CT frame (random
  rotation, translation up to 150 mm); the patella was scanned in extension, at another position
  relative to the femur than in MR, so each bone has its own ``T_ct_mr``.
* **Landmarks**: the App. D sets (femur: medial/lateral epicondyle, lateral/central/medial
  trochlear ridge, anterior/posterior notch; patella: inferior apex, medial and lateral border,
  posterior-superior base = ``superior``, anterior-superior base, inferior spine of the median
  ridge) plus the femoral ``shaft_proximal``/``shaft_distal`` needed by the anatomical frame; picked
  on each bone model with 0.8 mm (MR) / 0.6 mm (CT) isotropic noise and snapped to that surface
  (shaft points, being on the axis, are not snapped).
* **Kinematics** (downhill walking, 100 Hz, 3 trials): the femur moves through the lab; the patella
  follows the phantom's patellofemoral kinematics: flexion about the femoral flexion axis
  (``patellar_flexion_ratio`` x knee flexion), femoral internal rotation swinging it across the
  groove, a tilt about its long axis, and a seating depth along its posterior direction: the
  depth at which :func:`pfdea.synth.specimens.pf_pose` carries its target force, plus a compression profile
  that rises and falls through the loading response (quadriceps load). Groups differ only in these
  kinematics and in geometry: OA subjects flex less, are more internally rotated early, more
  medially tilted, and their compression peaks earlier (25 % vs 50 % of the loading response).
  Stresses are never written; they come out of the DEA. DSX tracking noise: 0.1 mm, 0.1 deg.

Transforms: ``T_lab_ct`` per bone and frame maps CT coordinates to the lab; the pipeline needs
``T_lab_mr = T_lab_ct @ T_ct_mr`` (App. D) with ``T_ct_mr`` from MR-CT shape matching.
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import trimesh
from scipy.spatial.transform import Rotation

from pfdea import frames as _frames
from pfdea.raycast import closest_point_on_surface
from pfdea.synth import specimens as _phantom
from pfdea.errors import InputError

__all__ = ["Cohort", "Subject", "Trial", "cohort", "write_cohort", "subjects_table", "cohort_table", "write_stl",
           "extra_subject_id", "latent_severity", "symptom_means", "severity_thinning", "SYMPTOM_RULE",
           "SYMPTOM_SCORES", "CONTROL_IDS", "OA_IDS", "FEMUR_LANDMARKS", "PATELLA_LANDMARKS", "MR_MESHES",
           "CT_MESHES", "GAIT"]

#: Subject ids of Table D.1 (dissertation ids, prefixed "s").
CONTROL_IDS = ("s04", "s07", "s19", "s24", "s28", "s30")
OA_IDS = ("s03", "s06", "s18", "s25", "s26")
#: Shape-matching average error (mm) of Table D.1, (patella, femur): scales the CT noise.
TABLE_D1_AVG_ERROR = {
    "s04": (1.08, 0.68), "s07": (0.45, 0.88), "s19": (0.53, 0.81), "s24": (0.50, 0.81),
    "s28": (0.68, 0.77), "s30": (0.50, 0.66), "s03": (0.88, 0.66), "s06": (0.57, 0.66),
    "s18": (0.54, 0.45), "s25": (1.36, 0.96), "s26": (1.17, 0.77),
}
#: Group (mean, SD) of Tables 5.2-5.3, as printed: measure -> ((control), (oa)).
TABLE_5_2_5_3 = {
    "age": ((67.7, 5.4), (69.8, 9.1)),
    "height": ((177.8, 13.0), (173.2, 2.2)),
    "weight": ((74.0, 9.4), (84.1, 16.6)),
    "bmi": ((23.4, 2.4), (28.0, 5.2)),
    "womac_total": ((0.7, 1.8), (6.6, 4.7)),
    "womac_physical_function": ((0.3, 0.7), (1.6, 1.2)),
    "womac_pain": ((0.3, 0.7), (1.6, 1.2)),
    "womac_stiffness": ((0.2, 0.4), (3.4, 2.5)),
    "adls": ((66.8, 7.2), (57.4, 7.5)),
    "knee_extension_strength": ((0.4, 0.1), (0.4, 0.1)),
    "flexion_rom": ((136.6, 4.9), (126.5, 15.6)),
    "extension_rom": ((5.1, 5.1), (-3.0, 5.9)),
    "total_rom": ((141.7, 7.9), (123.5, 14.2)),
}
#: The clinical scores that follow the latent severity (:data:`SYMPTOM_RULE`).
SYMPTOM_SCORES = ("womac_pain", "womac_stiffness", "womac_physical_function", "womac_total", "adls")


def _symptom_rule() -> dict:
    """The stated rule (JSON-serialisable): severity per group, and per score its law, intercept a
    and slope b, solved from Table 5.3's group means at the groups' mean severities."""
    sev = {"control": {"mean": 0.05, "sd": 0.05}, "oa": {"mean": 1.0, "sd": 0.35}}
    m_c, m_o = sev["control"]["mean"], sev["oa"]["mean"]
    scores = {}
    for k in ("womac_pain", "womac_stiffness", "womac_physical_function"):
        (c, _), (o, _) = TABLE_5_2_5_3[k]
        b = (o - c) / (m_o - m_c)
        scores[k] = {"law": "poisson", "intercept": round(c - b * m_c, 6), "slope": round(b, 6)}
    scores["womac_total"] = {"law": "sum of womac_pain, womac_stiffness, womac_physical_function",
                             "intercept": round(sum(scores[k]["intercept"] for k in scores), 6),
                             "slope": round(sum(scores[k]["slope"] for k in scores), 6)}
    (c, _), (o, _) = TABLE_5_2_5_3["adls"]
    b = ((70 - o) - (70 - c)) / (m_o - m_c)
    deficit = {"intercept": round((70 - c) - b * m_c, 6), "slope": round(b, 6), "variance_per_mean": 6.0}
    scores["adls"] = {"law": "70 - D, D ~ gamma(mean a_D + b_D s, variance 6 (a_D + b_D s)), rounded to 0.1",
                      "intercept": round(70 - deficit["intercept"], 6), "slope": -deficit["slope"],
                      "deficit": deficit}
    return {
        "latent": "severity s >= 0 per subject, gamma distributed with the group's mean and SD",
        "severity": sev,
        "scores": scores,
        "expected_score": "E[score | s] = intercept + slope * s (WOMAC counts rounded by their law, "
                          "ADLS to 0.1); intercept and slope solved from Table 5.3's control and OA "
                          "means at the two severity means",
        "selection": "the 11 of Table D.1: of 20000 seeded candidate draws per group (severities and "
                     "noise together) the one whose score means and SDs are closest to Table 5.3 "
                     "(preferring draws with every mean within 0.25 SD and every SD within 40 %); "
                     "extra subjects: one draw each",
        "knee": {"superolateral_thinning": "0.85 * (1 - exp(-s / 0.45)) + 0.04 * (u - 0.5), u ~ U(0, 1)",
                 "patellar_tilt_deg_per_severity": 2.0,
                 "tilt": "+ 2 deg (lateral) per unit of s - group mean severity, on the subject's tilt offset"},
    }


#: The stated rule that makes the symptoms: latent severity, scores, knee (written to phantom.json).
SYMPTOM_RULE = _symptom_rule()
#: Candidate draws of the 11's severities and scores (per group) of which the closest to Table 5.3 is kept.
SYMPTOM_CANDIDATES = 20000
#: Lateral patellar tilt (deg) per unit of severity above the group's mean severity.
TILT_PER_SEVERITY_DEG = SYMPTOM_RULE["knee"]["patellar_tilt_deg_per_severity"]


def symptom_means(severity) -> pd.DataFrame:
    """Expected clinical scores at given severities, by :data:`SYMPTOM_RULE`: one column per score
    of :data:`SYMPTOM_SCORES`.

    Examples
    --------
    >>> symptom_means([0.05, 1.0]).round(2).values.tolist()
    [[0.3, 0.2, 0.3, 0.8, 66.8], [1.6, 3.4, 1.6, 6.6, 57.4]]
    """
    s = np.asarray(severity, dtype=float)
    rule = SYMPTOM_RULE["scores"]
    return pd.DataFrame({k: rule[k]["intercept"] + rule[k]["slope"] * s for k in SYMPTOM_SCORES})


def severity_thinning(severity, u=0.5):
    """Superior-lateral patellar thinning of a knee of given severity (``u``: the subject's uniform
    jitter draw; 0.5 = none), by :data:`SYMPTOM_RULE`.

    Examples
    --------
    >>> [round(float(severity_thinning(s)), 2) for s in (0.05, 0.4, 1.0)]
    [0.09, 0.5, 0.76]
    """
    return 0.85 * (1.0 - np.exp(-np.asarray(severity, float) / 0.45)) + 0.04 * (np.asarray(u, float) - 0.5)


def _severity_draws(rng, group: str, size) -> np.ndarray:
    sev = SYMPTOM_RULE["severity"][group]
    shape, scale = (sev["mean"] / sev["sd"]) ** 2, sev["sd"] ** 2 / sev["mean"]
    return rng.gamma(shape, scale, size)


def _symptom_draws(rng, severity: np.ndarray) -> dict:
    """Scores of :data:`SYMPTOM_SCORES` drawn by the rule at the given severities (any shape)."""
    rule = SYMPTOM_RULE["scores"]
    out = {k: rng.poisson(rule[k]["intercept"] + rule[k]["slope"] * severity).astype(float)
           for k in ("womac_pain", "womac_stiffness", "womac_physical_function")}
    out["womac_total"] = out["womac_pain"] + out["womac_stiffness"] + out["womac_physical_function"]
    d = rule["adls"]["deficit"]
    mean = d["intercept"] + d["slope"] * severity
    deficit = rng.gamma(mean / d["variance_per_mean"], d["variance_per_mean"])
    out["adls"] = np.round(np.maximum(70.0 - deficit, 0.0), 1)
    return out


#: Number of women per group (Table 5.2: 2 of 6, 2 of 5).
FEMALES = {"control": 2, "oa": 2}
#: Landmark names (App. D: 7 femur, 6 patella); the femur also carries the two shaft points.
FEMUR_LANDMARKS = ("medial_epicondyle", "lateral_epicondyle", "lateral_trochlear_ridge",
                   "trochlear_groove", "medial_trochlear_ridge", "notch_anterior", "notch_posterior")
FEMUR_AXIS_LANDMARKS = ("shaft_proximal", "shaft_distal")
PATELLA_LANDMARKS = ("inferior", "medial", "lateral", "superior", "superior_anterior",
                     "ridge_inferior")
MR_MESHES = ("femur_bone", "femur_cartilage", "patella_bone", "patella_cartilage")
CT_MESHES = ("femur_bone", "patella_bone")
BODIES = ("femur", "patella")

#: Group kinematics of downhill walking (right-knee values; s = fraction of the loading response).
#: flexion: knee flexion at heel contact and at its peak (end of LR), deg; ir: femoral internal
#: rotation offset and early bump (amplitude, centre s), deg; tilt: patellar tilt (+ lateral), deg;
#: compression: extra seating depth (base, amplitude, centre s, width), mm; lr_s: LR duration, s.
GAIT = {
    "control": {"flexion": (7.0, 36.0), "ir": (0.5, 2.0, 0.15), "tilt": 1.0,
                "compression": (-0.3, 1.5, 0.50, 0.28), "lr_s": 0.17},
    "oa": {"flexion": (5.0, 29.0), "ir": (1.0, 6.0, 0.15), "tilt": -6.5,
           "compression": (-0.4, 1.2, 0.25, 0.16), "lr_s": 0.15},
}
FRAME_RATE_HZ = 100.0
MR_EDGE_MM = 1.0          # cartilage
BONE_EDGE_MM = 1.5        # MR bones
CT_BONE_EDGE_MM = 1.35    # CT bones: another triangulation
CT_NOISE_MM = 0.5         # RMS of the smooth segmentation noise (scaled by Table D.1)
CT_WHITE_NOISE_MM = 0.1
PICK_NOISE_MM = {"mr": 0.8, "ct": 0.6}
DSX_NOISE = (0.1, 0.1)    # mm, deg per frame
MIRROR = np.diag([-1.0, 1.0, 1.0, 1.0])


@dataclass
class Trial:
    """One downhill-walking trial of one subject.

    Attributes
    ----------
    number : int
        Trial number k (file ``dsx/trial_<k>.csv``).
    frame : ndarray of int
        Frame numbers (0-based), 100 Hz.
    T_lab_ct : dict
        Body ("femur", "patella") -> (n_frames, 4, 4) rigid transforms (CT -> lab).
    heel_contact, end_loading_response : int
        Event frames (values of ``frame``).
    truth : dict
        Per-frame generating kinematics (right-knee sign convention): ``knee_flexion_deg``,
        ``femoral_internal_rotation_deg``, ``patellar_tilt_deg`` (+ lateral, offset from the
        phantom pose), ``seating_depth_mm``, and ``T_lab_mr`` per body.
    """

    number: int
    frame: np.ndarray
    T_lab_ct: dict
    heel_contact: int
    end_loading_response: int
    truth: dict = field(default_factory=dict)

    @property
    def time_s(self) -> np.ndarray:
        """Time of each frame (s)."""
        return self.frame / FRAME_RATE_HZ


@dataclass
class Subject:
    """One phantom subject: geometry (MR and CT), landmarks, true MR->CT transforms, trials and the
    latent severity that drove its symptoms and shaped its knee (:data:`SYMPTOM_RULE`)."""

    id: str
    group: str
    side: str
    shape: object
    mr: dict
    ct: dict
    landmarks_mr: dict
    landmarks_ct: dict
    T_ct_mr: dict
    trials: list
    severity: float = float("nan")


@dataclass
class Cohort:
    """The phantom cohort: ``subjects`` (the subjects.csv table) and ``members`` (Subject objects)."""

    seed: int
    subjects: pd.DataFrame
    members: list

    def __getitem__(self, subject_id: str) -> Subject:
        for m in self.members:
            if m.id == subject_id:
                return m
        raise InputError(f"Cohort: no subject {subject_id!r}; subjects are {[m.id for m in self.members]}")

    def __len__(self) -> int:
        return len(self.members)


# ------------------------------------------------------------------------------ demographics
def _candidates(rng, n_cand, n, mean, sd, lo=None, hi=None):
    """(n_cand, n) draws: normal, or a gamma distribution shifted from a bound."""
    if lo is None and hi is None:
        return rng.normal(mean, sd, (n_cand, n))
    bound, sign = (lo, 1.0) if lo is not None else (hi, -1.0)
    gap = sign * (mean - bound)
    return bound + sign * rng.gamma((gap / sd) ** 2, sd ** 2 / gap, (n_cand, n))


def _moment_error(x, mean, sd):
    return (np.abs(x.mean(-1) - mean) + np.abs(x.std(-1, ddof=1) - sd)) / sd


def _outside(x, mean, sd):
    """10 for each candidate whose mean is more than 0.25 SD off or whose SD is off by more than 40 %."""
    return 10.0 * ((np.abs(x.mean(-1) - mean) > 0.25 * sd) | (np.abs(x.std(-1, ddof=1) / sd - 1) > 0.4))


def _group_table(rng, group: str, ids, n_cand: int = 3000, seed: int = 0) -> pd.DataFrame:
    n, g = len(ids), (0 if group == "control" else 1)
    stats = {k: v[g] for k, v in TABLE_5_2_5_3.items()}
    # blocks of measures drawn with one candidate index, so derived columns match too
    height = np.round(_candidates(rng, n_cand, n, *stats["height"]), 1)
    weight = np.round(_candidates(rng, n_cand, n, *stats["weight"], lo=40.0), 1)
    bmi = np.round(weight / (height / 100) ** 2, 1)
    i = np.argmin(sum(_moment_error(x, *stats[k]) for k, x in
                      (("height", height), ("weight", weight), ("bmi", bmi))))
    out = {"height": height[i], "weight": weight[i], "bmi": bmi[i]}
    age = np.round(_candidates(rng, n_cand, n, *stats["age"]))
    out["age"] = age[np.argmin(_moment_error(age, *stats["age"]))]
    # The clinical scores come from the latent severity (SYMPTOM_RULE), drawn from their own stream.
    # This stream still makes the per-group score draws of the generator before issue 24 (unused),
    # so that every measure drawn after them (strength, ROM, sex, side) keeps its value.
    for k in ("womac_physical_function", "womac_pain", "womac_stiffness"):
        _candidates(rng, n_cand, n, *stats[k], lo=0.0)
    _candidates(rng, n_cand, n, *stats["adls"], hi=70.0)
    sym_rng = np.random.default_rng([int(seed), 4, g])
    sev = _severity_draws(sym_rng, group, (SYMPTOM_CANDIDATES, n))
    scores = _symptom_draws(sym_rng, sev)
    i = np.argmin(sum(_moment_error(scores[k], *stats[k]) + _outside(scores[k], *stats[k]) for k in SYMPTOM_SCORES))
    out.update({k: scores[k][i] for k in SYMPTOM_SCORES}, severity=sev[i])
    strength = np.round(_candidates(rng, n_cand, n, *stats["knee_extension_strength"], lo=0.05), 2)
    out["knee_extension_strength"] = strength[np.argmin(_moment_error(strength, *stats["knee_extension_strength"]))]
    flex = np.round(_candidates(rng, n_cand, n, *stats["flexion_rom"], hi=155.0), 1)
    ext = np.round(_candidates(rng, n_cand, n, *stats["extension_rom"]), 1)
    tot = np.round(flex + ext, 1)
    i = np.argmin(_moment_error(flex, *stats["flexion_rom"]) + _moment_error(ext, *stats["extension_rom"])
                  + _moment_error(tot, *stats["total_rom"]))
    out.update(flexion_rom=flex[i], extension_rom=ext[i], total_rom=tot[i])
    female = np.zeros(n, dtype=int)
    female[rng.permutation(n)[:FEMALES[group]]] = 1
    sides = np.array((["R", "R", "R", "R", "L", "L"] if group == "control" else ["R", "R", "R", "L", "L"])[:n])
    sides = sides[rng.permutation(n)]
    table = pd.DataFrame({"id": list(ids), "group": group, "side": sides, "age": out["age"].astype(int),
                          "female": female})
    for k in ("height", "weight", "bmi", "womac_total", "womac_physical_function", "womac_pain",
              "womac_stiffness", "adls", "knee_extension_strength", "flexion_rom", "extension_rom",
              "total_rom", "severity"):
        table[k] = out[k]
    for k in ("womac_total", "womac_physical_function", "womac_pain", "womac_stiffness"):
        table[k] = table[k].astype(int)
    return table


def subjects_table(seed: int = 0) -> pd.DataFrame:
    """The subjects.csv table of all 11 subjects (ids of Table D.1; Tables 5.2-5.3 look-alikes).

    Columns: id, group ("control"/"oa"), side, then the measures of Tables 5.2-5.3 under the names
    of the transcribed tables: age (years), female (0/1), height (cm), weight (kg), bmi (kg/m2),
    womac_total, womac_physical_function, womac_pain, womac_stiffness, adls (scores),
    knee_extension_strength (Nm/kg), flexion_rom, extension_rom, total_rom (deg).

    Examples
    --------
    >>> t = subjects_table(0)
    >>> t.group.value_counts().to_dict()
    {'control': 6, 'oa': 5}
    """
    return _table_with_severity(seed).drop(columns="severity")


def _table_with_severity(seed: int = 0, n_subjects: int | None = None) -> pd.DataFrame:
    """The subjects table with the latent ``severity`` column (:func:`cohort_table` without ``n``
    checks repeated; the index as there)."""
    rng = np.random.default_rng([int(seed), 0])
    table = pd.concat([_group_table(rng, "control", CONTROL_IDS, seed=int(seed)),
                       _group_table(rng, "oa", OA_IDS, seed=int(seed))], ignore_index=True)
    if n_subjects is None:
        return table
    if isinstance(n_subjects, bool) or not isinstance(n_subjects, (int, np.integer)) or n_subjects < 4:
        raise InputError(f"n_subjects: {n_subjects!r} must be an integer >= 4 (two per group at least)")
    n = int(n_subjects)
    if n <= len(table):
        order = [x for pair in zip(CONTROL_IDS, OA_IDS) for x in pair] + list(CONTROL_IDS[len(OA_IDS):])
        return table[table.id.isin(order[:n])]
    extra = pd.DataFrame([_extra_row(int(seed), k) for k in range(len(table) + 1, n + 1)],
                         index=range(len(table) + 1, n + 1))[list(table.columns)]
    return pd.concat([table, extra])


def latent_severity(seed: int = 0, n_subjects: int | None = None) -> pd.Series:
    """The latent severity ``s`` of every subject of a cohort (index: subject id), by
    :data:`SYMPTOM_RULE`: the generator's own variable, written to ``phantom.json``
    (``truth[<id>].severity``), not to subjects.csv.

    Examples
    --------
    >>> s = latent_severity(0)
    >>> len(s), bool((s >= 0).all()), s.index[0]
    (11, True, 's04')
    """
    table = _table_with_severity(int(seed), n_subjects)
    return pd.Series(table.severity.to_numpy(), index=table.id.to_numpy(), name="severity")


#: Prefix of the ids of subjects past the 11 of Table D.1 (``n_subjects`` > 11): p0012, p0013, ...
EXTRA_PREFIX = "p"


def extra_subject_id(k: int) -> str:
    """Id of the ``k``-th subject (k >= 12) of a cohort larger than Table D.1's.

    Examples
    --------
    >>> extra_subject_id(12)
    'p0012'
    """
    return f"{EXTRA_PREFIX}{int(k):04d}"


def _extra_number(sid: str) -> int | None:
    if sid.startswith(EXTRA_PREFIX) and sid[len(EXTRA_PREFIX):].isdigit():
        return int(sid[len(EXTRA_PREFIX):])
    return None


def _extra_row(seed: int, k: int) -> dict:
    """subjects.csv row of extra subject ``k``: drawn from its own random stream (deterministic per
    id, whatever the cohort size); controls for even ``k``, OA for odd ``k``; each measure drawn
    from the group's Table 5.2-5.3 distribution (derived columns computed as in the 11)."""
    rng = np.random.default_rng([int(seed), 2, int(k)])
    group = "control" if k % 2 == 0 else "oa"
    g = 0 if group == "control" else 1
    st = {m: v[g] for m, v in TABLE_5_2_5_3.items()}
    one = lambda m, **b: float(_candidates(rng, 1, 1, *st[m], **b)[0, 0])   # noqa: E731
    height, weight = round(one("height"), 1), round(one("weight", lo=40.0), 1)
    for m in ("womac_physical_function", "womac_pain", "womac_stiffness"):   # pre-issue-24 draws, unused:
        one(m, lo=0.0)                                                      # later measures keep their values
    flex, ext = round(one("flexion_rom", hi=155.0), 1), round(one("extension_rom"), 1)
    n_group = len(CONTROL_IDS) if group == "control" else len(OA_IDS)
    row = {"id": extra_subject_id(k), "group": group,
           "side": "L" if rng.random() < 5 / 11 else "R", "age": round(one("age")),
           "female": int(rng.random() < FEMALES[group] / n_group), "height": height, "weight": weight,
           "bmi": round(weight / (height / 100) ** 2, 1)}
    one("adls", hi=70.0)                                                    # pre-issue-24 draw, unused
    row.update(knee_extension_strength=round(one("knee_extension_strength", lo=0.05), 2),
               flexion_rom=flex, extension_rom=ext, total_rom=round(flex + ext, 1))
    sym_rng = np.random.default_rng([int(seed), 5, int(k)])
    severity = _severity_draws(sym_rng, group, 1)
    scores = _symptom_draws(sym_rng, severity)
    row.update({m: float(scores[m][0]) for m in SYMPTOM_SCORES}, severity=float(severity[0]))
    for m in ("womac_total", "womac_physical_function", "womac_pain", "womac_stiffness"):
        row[m] = int(row[m])
    return row


def cohort_table(seed: int = 0, n_subjects: int | None = None, severity: bool = False) -> pd.DataFrame:
    """subjects.csv of a cohort of ``n_subjects`` (default: the 11 of Table D.1).

    ``severity=True`` adds the generator's latent ``severity`` column (:data:`SYMPTOM_RULE`; it is
    not written to subjects.csv).

    Up to 11 subjects are taken from the 11 of Table D.1, controls and OA alternately
    (s04, s03, s07, s06, ...; same rows as :func:`subjects_table`); past 11, subjects
    ``p0012 ... p<N>`` are added, each drawn from its own random stream
    (:func:`extra_subject_id`), so subject ``p0123`` is the same in a cohort of 200 or of 2,000.
    The index holds each subject's random-stream number (the row index of the 11, ``k`` for p<k>).

    Examples
    --------
    >>> t = cohort_table(0, 14)
    >>> t.id.tolist()[-3:], t.group.value_counts().to_dict()
    (['p0012', 'p0013', 'p0014'], {'control': 8, 'oa': 6})
    >>> cohort_table(0, 4).id.tolist()
    ['s04', 's07', 's03', 's06']
    """
    table = _table_with_severity(int(seed), n_subjects)
    return table if severity else table.drop(columns="severity")


def _d1_error(sid: str, seed: int) -> tuple:
    """Table D.1 (patella, femur) shape-matching error of a subject; an extra subject borrows the
    row of a Table D.1 subject picked from its own stream."""
    if sid in TABLE_D1_AVG_ERROR:
        return TABLE_D1_AVG_ERROR[sid]
    k = _extra_number(sid)
    rows = list(TABLE_D1_AVG_ERROR.values())
    return rows[int(np.random.default_rng([int(seed), 3, int(k or 0)]).integers(len(rows)))]


# ------------------------------------------------------------------------------------ shapes
def _subject_shape(row, rng):
    """A right-knee KneeShape varied for one subject (size with height; OA: thin lateral cartilage;
    superior-lateral thinning from the latent severity, :data:`SYMPTOM_RULE`)."""
    base = _phantom.KneeShape()
    k = float(np.clip(row["height"] / 175.0, 0.92, 1.08)) * rng.normal(1.0, 0.02)
    jitter = lambda sd: float(rng.normal(1.0, sd))  # noqa: E731
    oa = row["group"] == "oa"
    return dataclasses.replace(
        base,
        femur_radius_mm=base.femur_radius_mm * k,
        femur_half_width_mm=base.femur_half_width_mm * k,
        shaft_half_width_mm=base.shaft_half_width_mm * k,
        lateral_facet_height_mm=base.lateral_facet_height_mm * jitter(0.06),
        medial_facet_height_mm=base.medial_facet_height_mm * jitter(0.06),
        patella_half_width_mm=base.patella_half_width_mm * k,
        patella_half_height_mm=base.patella_half_height_mm * k * jitter(0.03),
        patella_ridge_u_mm=base.patella_ridge_u_mm + float(rng.normal(0, 0.4)),
        femur_thickness_mm=base.femur_thickness_mm * jitter(0.05) * (0.88 if oa else 1.0),
        patella_thickness_mm=base.patella_thickness_mm * jitter(0.05) * (0.85 if oa else 1.0),
        superolateral_thinning=float(severity_thinning(row["severity"], rng.uniform())),
    )


# ------------------------------------------------------------------------------- geometry ops
def _mirror(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    m = trimesh.Trimesh(mesh.vertices * [-1.0, 1.0, 1.0], mesh.faces[:, ::-1], process=False)
    return m


def _transform(mesh: trimesh.Trimesh, T) -> trimesh.Trimesh:
    return trimesh.Trimesh(mesh.vertices @ T[:3, :3].T + T[:3, 3], mesh.faces.copy(), process=False)


def _segmentation_noise(mesh: trimesh.Trimesh, rms_mm: float, rng) -> trimesh.Trimesh:
    """Displace vertices along their normals by a smooth random field (RMS ``rms_mm``) plus white noise."""
    v = mesh.vertices
    n_waves = 8
    direction = rng.normal(size=(n_waves, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    wavelength = rng.uniform(12.0, 35.0, n_waves)
    phase = rng.uniform(0, 2 * np.pi, n_waves)
    amp = rng.normal(size=n_waves)
    field_ = np.sin((v @ direction.T) * (2 * np.pi / wavelength) + phase) @ amp
    field_ = field_ / np.sqrt(np.mean(field_ ** 2)) * rms_mm
    field_ += rng.normal(0.0, CT_WHITE_NOISE_MM, len(v))
    return trimesh.Trimesh(v + field_[:, None] * mesh.vertex_normals, mesh.faces.copy(), process=False)


def _closest(mesh: trimesh.Trimesh, points) -> np.ndarray:
    return closest_point_on_surface(mesh, np.asarray(points, float))[0]


def _ray_surface(mesh: trimesh.Trimesh, origin, direction) -> np.ndarray:
    """Farthest intersection of a ray from inside the bone with its surface."""
    loc, _, _ = mesh.ray.intersects_location([origin], [direction])
    if len(loc) == 0:
        raise InputError("phantom_cohort: landmark ray missed the bone (shape out of range?)")
    return loc[np.argmax((loc - origin) @ direction)]


def _true_landmarks(shape, mr: dict) -> dict:
    """Right-knee MR landmarks on the bone surfaces (App. D sets plus the femoral shaft points)."""
    ref = _phantom.landmarks(shape)
    fb, pb = mr["femur_bone"], mr["patella_bone"]
    femur = {k: _closest(fb, [ref["femur"][k]])[0] for k in ("medial_epicondyle", "lateral_epicondyle")}

    def sagittal(theta_deg):
        t = np.radians(theta_deg)
        return np.array([0.0, np.cos(t), -np.sin(t)])   # 0 anterior, 90 distal, 180 posterior

    gx = shape.groove_x_mm
    femur["lateral_trochlear_ridge"] = _ray_surface(fb, [gx + 0.6 * shape.lateral_facet_width_mm, 0, 0], sagittal(-30))
    femur["trochlear_groove"] = _ray_surface(fb, [gx, 0, 0], sagittal(-30))
    femur["medial_trochlear_ridge"] = _ray_surface(fb, [gx - 0.6 * shape.medial_facet_width_mm, 0, 0], sagittal(-30))
    femur["notch_anterior"] = _ray_surface(fb, [gx, 0, 0], sagittal(75))
    femur["notch_posterior"] = _ray_surface(fb, [gx, 0, 0], sagittal(150))
    femur.update({k: np.asarray(ref["femur"][k], float) for k in FEMUR_AXIS_LANDMARKS})

    pat = {k: _closest(pb, [ref["patella"][k]])[0] for k in ("inferior", "medial", "lateral", "superior")}
    T_pat = _frames.anatomical_frame("patella", pat, side="R")
    local = (pb.vertices - T_pat[:3, 3]) @ T_pat[:3, :3]        # patella frame: x lat, y ant, z sup
    top = local[:, 2] > 0.75 * local[:, 2].max()
    pat["superior_anterior"] = pb.vertices[np.flatnonzero(top)[np.argmax(local[top, 1])]]
    ridge_x = (np.asarray(pat["medial"]) + np.asarray(pat["lateral"])) / 2  # near the ridge line
    ridge_local = (ridge_x - T_pat[:3, 3]) @ T_pat[:3, :3]
    zmin = local[:, 2].min()
    low = ((local[:, 2] < 0.3 * zmin) & (local[:, 2] > 0.6 * zmin)
           & (np.abs(local[:, 0] - ridge_local[0]) < 3.0))
    if not low.any():     # very small patella: fall back to the whole inferior half of the ridge
        low = (local[:, 2] < 0) & (np.abs(local[:, 0] - ridge_local[0]) < 3.0)
    pat["ridge_inferior"] = pb.vertices[np.flatnonzero(low)[np.argmin(local[low, 1])]]
    return {"femur": {k: np.asarray(femur[k], float) for k in FEMUR_LANDMARKS + FEMUR_AXIS_LANDMARKS},
            "patella": {k: np.asarray(pat[k], float) for k in PATELLA_LANDMARKS}}


def _picked(landmarks: dict, meshes: dict, sigma: float, rng) -> dict:
    """Landmarks as a user picks them: isotropic noise, then snapped to the bone surface."""
    out = {}
    for body, points in landmarks.items():
        names = list(points)
        p = np.array([points[k] for k in names]) + rng.normal(0.0, sigma, (len(names), 3))
        snap = [i for i, k in enumerate(names) if k not in FEMUR_AXIS_LANDMARKS]
        p[snap] = _closest(meshes[f"{body}_bone"], p[snap])
        out[body] = dict(zip(names, p))
    return out


def _random_rigid(rng, max_translation_mm: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng).as_matrix()
    T[:3, 3] = rng.uniform(-max_translation_mm, max_translation_mm, 3)
    return T


def _small_rigid(rng, sigma_mm: float, sigma_deg: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(np.radians(rng.normal(0.0, sigma_deg, 3))).as_matrix()
    T[:3, 3] = rng.normal(0.0, sigma_mm, 3)
    return T


# -------------------------------------------------------------------------------- kinematics
def patella_pose(shape, seat_axis, centre, long_axis, flexion_deg, internal_rotation_deg,
                  tilt_deg, depth_mm):
    """T_femur_patella (right knee) with the kinematic model of :func:`pfdea.synth.specimens.pf_pose`
    (femoral rotation Rz(-rot) after patellar flexion Rx(-ratio x flexion) about the flexion axis,
    seating depth along ``-seat_axis``) plus a tilt about the patella's long axis.

    pf_pose solves the depth for its target force at every call (about 0.7 s); here the depth is
    given, so each of the cohort's ~1000 frames costs microseconds. A test checks both agree.
    """
    tilt = _frames.compose(_frames.from_rt(np.eye(3), centre),
                           _frames.rotation(long_axis, -tilt_deg),     # right knee: + = lateral tilt
                           _frames.from_rt(np.eye(3), -np.asarray(centre)))
    return (_frames.rotation("z", -internal_rotation_deg)
            @ _frames.rotation("x", -shape.patellar_flexion_ratio * flexion_deg)
            @ _frames.from_rt(np.eye(3), -depth_mm * np.asarray(seat_axis)) @ tilt)


def seat_axis(shape) -> np.ndarray:
    """Radial direction (femoral frame) along which pf_pose seats the patella at the scan."""
    th = np.radians(shape.patella_seat_theta_deg)
    return np.array([0.0, np.cos(th), -np.sin(th)])


def _bump(s, centre, width):
    return np.exp(-0.5 * ((s - centre) / width) ** 2)


def _trial_kinematics(group: str, rng, n_pre: int, n_lr: int, n_post: int, subject_offsets: dict):
    """Per-frame knee flexion, femoral internal rotation, tilt and extra compression of one trial."""
    g = GAIT[group]
    n = n_pre + n_lr + n_post
    s = (np.arange(n) - n_pre) / n_lr                       # 0 at heel contact, 1 at end of LR
    f_hc, f_pk = (np.array(g["flexion"]) + subject_offsets["flexion"] + rng.normal(0, 1.0, 2))
    flexion = f_hc + (f_pk - f_hc) * (1 - np.cos(np.pi * np.clip(s, -0.6, 1.6))) / 2
    ir0, ir_amp, ir_c = g["ir"]
    rotation = (ir0 + subject_offsets["ir"] + rng.normal(0, 0.5)
                + ir_amp * _bump(s, ir_c + rng.normal(0, 0.03), 0.25))
    tilt = np.full(n, g["tilt"] + subject_offsets["tilt"] + rng.normal(0, 0.5)) - 1.0 * s
    base, amp, c, w = g["compression"]
    compression = base + amp * subject_offsets["load"] * _bump(s, c + subject_offsets["timing"]
                                                               + rng.normal(0, 0.03), w)
    return {"knee_flexion_deg": flexion, "femoral_internal_rotation_deg": rotation,
            "patellar_tilt_deg": tilt, "compression_mm": compression}


def _femur_in_lab(n: int, n_pre: int, n_lr: int, rng) -> np.ndarray:
    """T_lab_femur per frame: the thigh moves forward and down a slope, the hip extends."""
    t = (np.arange(n) - n_pre) / FRAME_RATE_HZ
    s = (np.arange(n) - n_pre) / n_lr
    start = np.array([rng.uniform(-20, 20), rng.uniform(-180, -120), rng.uniform(420, 470)])
    speed = np.array([0.0, 1000.0, -120.0]) * rng.uniform(0.9, 1.1)   # mm/s, downhill
    hip = 22.0 - 8.0 * s + rng.normal(0, 1)
    out = np.empty((n, 4, 4))
    for i in range(n):   # a few dozen frames: one small composition each
        out[i] = _frames.from_rt(np.eye(3), start + speed * t[i]) @ _frames.rotation("x", hip[i]) \
            @ _frames.rotation("z", 3.0 * np.sin(np.pi * s[i]))
    return out


# ---------------------------------------------------------------------------------- subjects
def _make_subject(row, seed: int, index: int) -> Subject:
    rng = np.random.default_rng([seed, 1, index])
    sid, group, side = row["id"], row["group"], row["side"]
    shape = _subject_shape(row, rng)                      # right knee; mirrored at the end
    mr = {k: v for k, v in _phantom.knee_surfaces(shape, MR_EDGE_MM, BONE_EDGE_MM).items() if k in MR_MESHES}
    ct_native = _phantom.knee_surfaces(shape, CT_BONE_EDGE_MM, CT_BONE_EDGE_MM)
    lm_true = _true_landmarks(shape, mr)

    # MR -> CT: arbitrary CT frame; the patella scanned in extension at another seat than in MR
    err_pat, err_fem = _d1_error(sid, seed)
    mean_pat = np.mean([v[0] for v in TABLE_D1_AVG_ERROR.values()])
    mean_fem = np.mean([v[1] for v in TABLE_D1_AVG_ERROR.values()])
    noise_rms = {"femur": CT_NOISE_MM * err_fem / mean_fem, "patella": CT_NOISE_MM * err_pat / mean_pat}
    G = _random_rigid(rng, 150.0)
    pat_bone = _phantom.landmarks(shape)["patella"]
    centre = (pat_bone["medial"] + pat_bone["lateral"]) / 2
    long_axis = pat_bone["superior"] - pat_bone["inferior"]
    seat = seat_axis(shape)
    T_fp_ct = patella_pose(shape, seat, centre, long_axis, rng.uniform(-2, 3), rng.uniform(-2, 2),
                            rng.uniform(-2, 2), -rng.uniform(0.5, 2.0))
    T_ct_mr = {"femur": G, "patella": G @ T_fp_ct}

    # kinematics
    offsets = {"flexion": rng.normal(0, 2.0), "ir": rng.normal(0, 1.0), "tilt": rng.normal(0, 1.0),
               "load": rng.uniform(0.8, 1.2), "timing": rng.normal(0, 0.04)}
    # the latent severity tilts the patella laterally (SYMPTOM_RULE; centred: group tilt unchanged)
    offsets["tilt"] += TILT_PER_SEVERITY_DEG * (row["severity"] - SYMPTOM_RULE["severity"][group]["mean"])
    depth_ref = _phantom.pf_pose(shape, 20.0, "neutral")["depth_mm"]
    trials = []
    for k in (1, 2, 3):
        n_pre, n_post = int(rng.integers(5, 9)), int(rng.integers(5, 9))
        n_lr = int(round(GAIT[group]["lr_s"] * rng.uniform(0.9, 1.1) * FRAME_RATE_HZ))
        kin = _trial_kinematics(group, rng, n_pre, n_lr, n_post, offsets)
        n = n_pre + n_lr + n_post
        kin["seating_depth_mm"] = depth_ref + kin.pop("compression_mm")
        T_lab_femur = _femur_in_lab(n, n_pre, n_lr, rng)
        T_fp = np.stack([patella_pose(shape, seat, centre, long_axis, kin["knee_flexion_deg"][i],
                                       kin["femoral_internal_rotation_deg"][i],
                                       kin["patellar_tilt_deg"][i], kin["seating_depth_mm"][i])
                         for i in range(n)])
        T_lab_mr = {"femur": T_lab_femur, "patella": T_lab_femur @ T_fp}
        trials.append(dict(number=k, n=n, hc=n_pre, end=n_pre + n_lr, kin=kin, T_lab_mr=T_lab_mr))

    # left knees: mirror everything built as a right knee
    if side == "L":
        mr = {k: _mirror(m) for k, m in mr.items()}
        ct_native = {k: _mirror(m) for k, m in ct_native.items()}
        lm_true = {b: {k: v * [-1.0, 1.0, 1.0] for k, v in d.items()} for b, d in lm_true.items()}
        T_ct_mr = {b: MIRROR @ T @ MIRROR for b, T in T_ct_mr.items()}
        for tr in trials:
            tr["T_lab_mr"] = {b: MIRROR @ T @ MIRROR for b, T in tr["T_lab_mr"].items()}
    ct = {}
    for body in BODIES:
        noisy = _segmentation_noise(ct_native[f"{body}_bone"], noise_rms[body], rng)
        ct[f"{body}_bone"] = _transform(noisy, T_ct_mr[body])
    lm_mr = _picked(lm_true, mr, PICK_NOISE_MM["mr"], rng)
    lm_ct_true = {b: {k: _frames.apply(T_ct_mr[b], v) for k, v in d.items()} for b, d in lm_true.items()}
    lm_ct = _picked(lm_ct_true, ct, PICK_NOISE_MM["ct"], rng)

    out_trials = []
    for tr in trials:
        T_lab_ct = {}
        for body in BODIES:
            T = tr["T_lab_mr"][body] @ _frames.invert(T_ct_mr[body])
            noise = np.stack([_small_rigid(rng, *DSX_NOISE) for _ in range(tr["n"])])
            T_lab_ct[body] = T @ noise
        truth = dict(tr["kin"], T_lab_mr=tr["T_lab_mr"])
        out_trials.append(Trial(number=tr["number"], frame=np.arange(tr["n"]), T_lab_ct=T_lab_ct,
                                heel_contact=tr["hc"], end_loading_response=tr["end"], truth=truth))
    return Subject(id=sid, group=group, side=side, shape=dataclasses.replace(shape, side=side),
                   mr=mr, ct=ct, landmarks_mr=lm_mr, landmarks_ct=lm_ct, T_ct_mr=T_ct_mr,
                   trials=out_trials, severity=float(row["severity"]))


def cohort(seed: int = 0, ids=None, n_subjects: int | None = None) -> Cohort:
    """The phantom gait cohort of Aim 3: 6 controls and 5 patellofemoral OA subjects.

    Parameters
    ----------
    seed : int
        Same seed, same cohort (byte-identical files through :func:`write_cohort`).
    ids : sequence of str, optional
        Build only these subjects (each subject has its own random stream, so a subset is
        identical to the same subjects of the full cohort).
    n_subjects : int, optional
        Cohort size (:func:`cohort_table`; default the 11 of Table D.1). Every subject has its own
        random stream, so a subject is the same in every cohort size.

    Returns
    -------
    Cohort
        ``.subjects`` (DataFrame of subjects.csv) and ``.members`` (:class:`Subject`).

    Examples
    --------
    >>> c = cohort(seed=0, ids=["s04"])
    >>> c.subjects.group.value_counts().to_dict(), len(c["s04"].trials)
    ({'control': 1}, 3)
    """
    table = _table_with_severity(int(seed), n_subjects)
    if ids is not None:
        ids = list(ids)
        unknown = sorted(set(ids) - set(table.id))
        if unknown:
            raise InputError(f"cohort(ids): unknown subjects {unknown}; known: {list(table.id)}")
    keep = table.id.isin(ids) if ids is not None else pd.Series(True, index=table.index)
    members = [_make_subject(row, int(seed), i) for i, row in table.iterrows() if keep[i]]
    return Cohort(seed=int(seed), subjects=table[keep].drop(columns="severity").reset_index(drop=True),
                  members=members)


# ------------------------------------------------------------------------------------ writing
def write_stl(path, mesh: trimesh.Trimesh) -> None:
    """Binary STL with a fixed header (deterministic bytes; float32 as the format stores).

    Examples
    --------
    >>> import tempfile, os, trimesh
    >>> p = os.path.join(tempfile.mkdtemp(), "box.stl")
    >>> write_stl(p, trimesh.creation.box())
    >>> os.path.getsize(p)
    684
    """
    tri = mesh.vertices[mesh.faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    normal = np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
    rec = np.zeros(len(tri), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"], rec["v"] = normal, tri
    header = b"pfdea phantom (synthetic), mm".ljust(80, b" ")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_bytes(header + np.uint32(len(tri)).tobytes() + rec.tobytes())


def _json(path, obj) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(obj, indent=2) + "\n", encoding="utf-8")


def _landmark_json(landmarks: dict) -> dict:
    return {b: {k: [round(float(x), 4) + 0.0 for x in v] for k, v in d.items()} for b, d in landmarks.items()}


def _write_trial(path, trial: Trial) -> None:
    lines = ["frame,time_s,body," + ",".join(f"t{i}{j}" for i in range(4) for j in range(4))]
    for i, frame in enumerate(trial.frame):
        for body in BODIES:
            values = ",".join(f"{v:.9f}" for v in (np.round(trial.T_lab_ct[body][i].ravel(), 9) + 0.0))
            lines.append(f"{frame},{frame / FRAME_RATE_HZ:.2f},{body},{values}")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_cohort(out_dir, seed: int = 0, ids=None, cohort_obj: Cohort | None = None,
                 n_subjects: int | None = None) -> Path:
    """Write the phantom cohort to ``out_dir/cohort/`` in the data layout (docs/architecture.md).

    Parameters
    ----------
    out_dir : str or Path
        Parent folder (``data/raw`` for the project).
    seed : int
        Passed to :func:`cohort`.
    ids : sequence of str, optional
        Subset of subjects (tests); default all 11.
    cohort_obj : Cohort, optional
        An already built cohort to write instead of building one.
    n_subjects : int, optional
        Cohort size (see :func:`cohort`); recorded in ``phantom.json`` when given.

    Returns
    -------
    Path of the ``cohort`` folder.

    Examples
    --------
    >>> import tempfile
    >>> d = write_cohort(tempfile.mkdtemp(), seed=0, ids=["s03"])
    >>> sorted(p.name for p in (d / "s03").iterdir())
    ['ct', 'dsx', 'landmarks_ct.json', 'landmarks_mr.json', 'mr']
    """
    c = cohort(seed, ids, n_subjects) if cohort_obj is None else cohort_obj
    root = Path(out_dir) / "cohort"
    root.mkdir(parents=True, exist_ok=True)
    c.subjects.to_csv(root / "subjects.csv", index=False, lineterminator="\n")
    truth = {}
    for s in c.members:
        d = root / s.id
        for name, mesh in s.mr.items():
            write_stl(d / "mr" / f"{name}.stl", mesh)
        for name, mesh in s.ct.items():
            write_stl(d / "ct" / f"{name}.stl", mesh)
        _json(d / "landmarks_mr.json", _landmark_json(s.landmarks_mr))
        _json(d / "landmarks_ct.json", _landmark_json(s.landmarks_ct))
        events = {}
        for tr in s.trials:
            _write_trial(d / "dsx" / f"trial_{tr.number}.csv", tr)
            events[f"trial_{tr.number}"] = {"heel_contact": int(tr.heel_contact),
                                            "end_loading_response": int(tr.end_loading_response)}
        _json(d / "dsx" / "events.json", {"frame_rate_hz": FRAME_RATE_HZ, "trials": events})
        from pfdea.synth.lesions import write_lesions   # OA: full-thickness holes drilled into mr/ (issue 15)
        truth[s.id] = {"T_ct_mr": {b: [round(float(x), 9) + 0.0 for x in T.ravel()] for b, T in s.T_ct_mr.items()},
                       "shape": dataclasses.asdict(s.shape), "severity": round(float(s.severity), 9),
                       **write_lesions(s, d, c.seed, write_stl)}
    from pfdea import __version__
    _json(root / "phantom.json", {
        "synthetic": True,
        "generator": "pfdea.synth.cohort.write_cohort", "pfdea_version": __version__, "seed": c.seed,
        "description": "Synthetic gait cohort (seed chapter 5): MR/CT/DSX stand-ins, not patient data.",
        "parameters": {"gait": GAIT, "frame_rate_hz": FRAME_RATE_HZ, "mr_edge_mm": MR_EDGE_MM,
                       "bone_edge_mm": BONE_EDGE_MM, "ct_bone_edge_mm": CT_BONE_EDGE_MM,
                       "ct_noise_rms_mm": CT_NOISE_MM, "ct_white_noise_mm": CT_WHITE_NOISE_MM,
                       "landmark_pick_noise_mm": PICK_NOISE_MM, "dsx_noise_mm_deg": DSX_NOISE,
                       "symptom_rule": SYMPTOM_RULE},
        "truth": truth, **({"n_subjects": int(n_subjects)} if n_subjects is not None else {})})
    return root
