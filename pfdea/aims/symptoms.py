"""Stress and symptoms, and how many knees a study needs: Aim 3's two open questions (issue 24).

The dissertation ends Aim 3 (seed 5.4) asking how joint contact stress relates to the self-reported
clinical measures it collected (WOMAC, ADLS; Table 5.2-5.3), and notes that its moderate to strong
group differences (Table 5.4) were not significant "partially attributed to the small sample" of
11 knees. This aim answers both from the same per-subject numbers that Aim 3 computes
(:mod:`pfdea.aims.gait`):

1. **Per-subject facet metrics** (:func:`subject_metrics`): the six Table 5.4 outcomes (lateral /
   medial mean and peak stress, their lateral-to-medial ratios) and the total contact area, each
   averaged over the trials and then over the loading-response time points.
2. **Associations** (:func:`association_tables`): every metric x score (WOMAC total, pain,
   stiffness, physical function; ADLS) by Pearson and Spearman correlation with 95 % CIs and p
   corrected over the whole family (Holm; Benjamini-Hochberg FDR), and the partial correlations
   adjusted for age, BMI, sex and group (:mod:`pfdea.stats`).
3. **The generator's rule, recovered** (:func:`severity_recovery`): on a phantom cohort
   (``phantom.json`` states a latent severity per subject and the rule that made its scores,
   :data:`pfdea.synth.cohort.SYMPTOM_RULE`), each score regressed on the latent severity (HC3
   CIs) beside the rule's slope, and each facet metric's correlation with the severity: on a
   synthetic cohort, whatever stress-symptom association is found is the generator's.
4. **Study design** (:func:`design_table`, :func:`power_curves`, :func:`correlation_design`): for
   every Table 5.4 metric the published d and pfdea's, the n per group for 80 % power (exact
   noncentral t, :func:`pfdea.stats.sample_size`), the power of the 6 + 5 design, power against n;
   the n to detect r = 0.1, 0.3, 0.5 and the smallest r 11 knees detect.
5. **Intervals against n** (:func:`interval_widths`): the CI widths of r (Fisher z) and of d
   (Hedges and Olkin) observed at two cohort sizes beside the widths predicted from the smaller.

:func:`build` runs Aim 3's analysis (:func:`pfdea.aims.gait.analyze_cohort`) and returns the
``09_*`` tables; the notebook ``09_symptoms_and_study_design`` computes the same tables from the
``pfdea batch`` frame table (:func:`pfdea.batch.frames_to_facets`), at the default size and at 60
subjects.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from pfdea import stats as _stats
from pfdea.aims import gait as _gait
from pfdea.aims.tables import StudyTables, as_dataframes, collect_warnings, merge_parameters
from pfdea.errors import InputError, PfdeaWarning
from pfdea.layout import cohort_dir as layout_cohort_dir
from pfdea.layout import read_severity, read_symptom_rule
from pfdea.paths import PROCESSED, RAW

__all__ = ["SymptomsWarning", "METRICS", "SCORES", "COVARIATES", "DEFAULTS", "subject_metrics", "subject_table",
           "association_tables", "severity_recovery", "design_table",
           "power_curves", "correlation_design", "interval_widths", "symptom_tables", "study_tables", "build",
           "run", "plot_scatter_matrix", "plot_power_curves"]

#: Per-subject facet metrics: (column, unit); the six Table 5.4 outcomes and the total contact area.
METRICS = tuple((m[0], m[3]) for m in _gait.OUTCOMES) + (("contact_area_mm2", "mm2"),)
#: Self-reported clinical scores (subjects.csv columns, Table 5.3).
SCORES = ("womac_total", "womac_pain", "womac_stiffness", "womac_physical_function", "adls")
#: Covariates of the partial correlations (``female`` is sex, 0/1; ``group`` enters as a 0/1 dummy).
COVARIATES = ("age", "bmi", "female", "group")


# -------------------------------------------------------------------------------------- subjects
def subject_metrics(facets: pd.DataFrame) -> pd.DataFrame:
    """One row per subject: the facet metrics of :data:`METRICS` averaged over the trials and the
    loading-response time points.

    Parameters
    ----------
    facets : pandas.DataFrame
        Per-trial facet rows (:func:`pfdea.aims.gait.subject_contact` layout, as
        ``CohortAnalysis.facets`` or :func:`pfdea.batch.frames_to_facets`).

    Returns
    -------
    pandas.DataFrame
        ``subject_id, group, side, n_time_points`` and one column per metric.

    Examples
    --------
    >>> import pandas as pd
    >>> rows = pd.DataFrame({"subject_id": "a", "group": "oa", "side": "R", "trial": "trial_1",
    ...                      "time_pct": [0, 0, 0, 50, 50, 50], "facet": ["lateral", "medial", "total"] * 2,
    ...                      "mean_mpa": [2.0, 1.0, 1.5, 4.0, 1.0, 2.5], "peak_mpa": [3.0, 2.0, 3.0, 6.0, 2.0, 6.0],
    ...                      "area_mm2": [100.0, 80.0, 180.0, 120.0, 100.0, 220.0]})
    >>> subject_metrics(rows)[["lateral_mean_stress", "ratio_mean_stress", "contact_area_mm2"]].values.tolist()
    [[3.0, 3.0, 200.0]]
    """
    averaged = _gait.average_trials(facets)
    outcomes = _gait.outcome_table(averaged)
    keys = ["subject_id", "group", "side"]
    names = [m for m, _ in METRICS if m != "contact_area_mm2"]
    out = outcomes.groupby(keys, sort=False)[names].mean().reset_index()
    out.insert(3, "n_time_points", outcomes.groupby(keys, sort=False).time_pct.nunique().to_numpy())
    total = averaged[averaged.facet == "total"]
    if "area_mm2" not in total or total.empty:
        raise InputError("subject_metrics: facets need 'total' rows with area_mm2 (the contact area)")
    area = total.groupby("subject_id", sort=False).area_mm2.mean()
    out["contact_area_mm2"] = out.subject_id.map(area).to_numpy()
    return out


def subject_table(subjects: pd.DataFrame, metrics: pd.DataFrame, severity: pd.Series | None = None) -> pd.DataFrame:
    """subjects.csv (demographics, scores) joined with :func:`subject_metrics` (and, for a phantom,
    the latent severity of :func:`pfdea.layout.read_severity`), one row per subject in subjects.csv order.

    Raises
    ------
    InputError
        A subject of ``metrics`` missing from ``subjects`` (or from ``severity``), missing columns.
    """
    need = ["id", "group", *[c for c in COVARIATES if c != "group"], *SCORES]
    missing = [c for c in need if c not in subjects.columns]
    if missing:
        raise InputError(f"subject_table: subjects.csv lacks {missing}")
    unknown = sorted(set(metrics.subject_id) - set(subjects.id))
    if unknown:
        raise InputError(f"subject_table: metrics of subjects {unknown} not in subjects.csv")
    sub = subjects[need].rename(columns={"id": "subject_id"})
    table = sub.merge(metrics.drop(columns=["group"]), on="subject_id", how="inner", validate="one_to_one")
    if severity is not None:
        lacking = sorted(set(table.subject_id) - set(severity.index))
        if lacking:
            raise InputError(f"subject_table: no latent severity for subjects {lacking}")
        table["severity"] = table.subject_id.map(severity).astype(float).to_numpy()
    return table


class SymptomsWarning(PfdeaWarning):
    """An association that could not be computed on this cohort (a constant column, too few subjects
    for the covariates); the text is kept in the tables' provenance."""


def _varying(table: pd.DataFrame, columns, what: str) -> list[str]:
    import warnings

    keep = []
    for c in columns:
        if np.ptp(table[c].to_numpy(dtype=float)) == 0:
            warnings.warn(f"association_tables: {what} {c!r} is constant over the {len(table)} subjects; "
                          "its associations are left out", SymptomsWarning, stacklevel=3)
        else:
            keep.append(c)
    return keep


def association_tables(table: pd.DataFrame, metrics=None, scores=SCORES, covariates=COVARIATES,
                       corrections=("holm", "fdr_bh")) -> dict[str, pd.DataFrame]:
    """Every metric x score association of a :func:`subject_table`.

    A constant metric or score (possible in a small cohort: every control's WOMAC pain 0) is left
    out with a :class:`SymptomsWarning`; so are the partial correlations when the cohort has too
    few subjects for the covariates (n < k + 4 with k covariate columns) or a covariate is constant.

    Returns
    -------
    dict
        ``"associations"``: Pearson and Spearman rows (``method`` column), each method corrected
        over its own family of metric x score pairs (``p_holm``, ``p_fdr_bh``);
        ``"partial_associations"``: Pearson partial correlations adjusted for ``covariates``
        (empty when they cannot be computed).
    """
    import warnings

    metrics = [m for m, _ in METRICS] if metrics is None else list(metrics)
    metrics, scores = _varying(table, metrics, "metric"), _varying(table, scores, "score")
    if not metrics or not scores:
        raise InputError("association_tables: no varying metric or score to associate")
    plain = pd.concat([_stats.association_table(table, metrics, scores, method=m, corrections=corrections)
                       for m in _stats.CORRELATION_METHODS], ignore_index=True)
    covariates = list(covariates)
    n_cov = sum(table[c].nunique() - 1 if not pd.api.types.is_numeric_dtype(table[c]) else 1 for c in covariates)
    constant = [c for c in covariates if table[c].nunique() < 2]
    if len(table) < n_cov + 4 or constant:
        why = f"covariates {constant} are constant" if constant else \
            f"{len(table)} subjects are too few for {n_cov} covariate columns (need {n_cov + 4})"
        warnings.warn(f"association_tables: partial correlations not computed: {why}", SymptomsWarning, stacklevel=2)
        partial = pd.DataFrame(columns=list(plain.columns) + ["covariates"])
    else:
        partial = _stats.association_table(table, metrics, scores, method="pearson", covariates=covariates,
                                           corrections=corrections)
    return {"associations": plain, "partial_associations": partial}


# ------------------------------------------------------------------------------------- the rule
def severity_recovery(table: pd.DataFrame, rule: dict, metrics=None) -> pd.DataFrame:
    """The generator's rule against the data: each score regressed on the latent severity
    (OLS, HC3 95 % CI: the count and gamma noise grows with the mean) beside the rule's slope,
    and each facet metric's Pearson correlation with the severity.

    Columns: ``variable, kind`` (``"score"`` / ``"metric"``), ``rule_slope`` (scores), ``n``,
    ``estimate`` (slope or r), ``ci_low, ci_high``, ``rule_in_ci`` (scores), ``p``.

    Examples
    --------
    >>> import pandas as pd
    >>> t = pd.DataFrame({"severity": [0.0, 0.2, 0.5, 0.9, 1.1, 1.4], "womac_pain": [0, 1, 1, 2, 3, 3],
    ...                   "lateral_mean_stress": [2.0, 2.1, 2.3, 2.2, 2.6, 2.7]})
    >>> rule = {"scores": {"womac_pain": {"slope": 2.0}}}
    >>> r = severity_recovery(t, rule, metrics=["lateral_mean_stress"])
    >>> r[["variable", "estimate", "rule_in_ci"]].round(2).values.tolist()
    [['womac_pain', 2.16, True], ['lateral_mean_stress', 0.92, nan]]
    """
    if "severity" not in table:
        raise InputError("severity_recovery: the table has no 'severity' column (not a phantom cohort?)")
    rules = (rule or {}).get("scores", {})
    if not rules:
        raise InputError("severity_recovery: the rule states no scores")
    metrics = [m for m, _ in METRICS] if metrics is None else list(metrics)
    rows = []
    for score, r in rules.items():
        if score not in table:
            continue
        fit = _stats.regression(table, score, "severity", cov_type="HC3").term("severity")
        slope = float(r["slope"])
        rows.append({"variable": score, "kind": "score", "rule_slope": slope, "n": len(table),
                     "estimate": float(fit.estimate), "ci_low": float(fit.ci_low), "ci_high": float(fit.ci_high),
                     "rule_in_ci": bool(fit.ci_low <= slope <= fit.ci_high), "p": float(fit.p)})
    for m in metrics:
        c = _stats.correlation(table.severity, table[m])
        rows.append({"variable": m, "kind": "metric", "rule_slope": np.nan, "n": c.n, "estimate": c.r,
                     "ci_low": c.ci_low, "ci_high": c.ci_high, "rule_in_ci": np.nan, "p": c.p})
    out = pd.DataFrame(rows)
    out["rule_in_ci"] = out.rule_in_ci.astype(object)
    return out


# -------------------------------------------------------------------------------- study design
def design_table(effect_sizes: pd.DataFrame, published: pd.DataFrame | None = None, power: float = 0.8,
                 alpha: float = 0.05) -> pd.DataFrame:
    """For every Table 5.4 metric: the published d and pfdea's d, the n per group each needs for
    ``power`` (two-sided two-sample t test, exact noncentral t), and the power of the seed's own
    design (6 controls, 5 OA) at each d.

    Parameters
    ----------
    effect_sizes : pandas.DataFrame
        :func:`pfdea.aims.gait.effect_size_table` (``measure``, ``cohens_d``, ``control_n``, ``oa_n``).
    published : pandas.DataFrame, optional
        Table 5.4 (default :func:`pfdea.datasets.dissertation_table` ``"5.4"``).

    Examples
    --------
    >>> import pandas as pd
    >>> es = pd.DataFrame({"measure": ["lateral_mean_stress"], "cohens_d": [0.5], "control_n": [6], "oa_n": [5]})
    >>> t = design_table(es)
    >>> t[["published_d", "published_n_per_group", "pfdea_n_per_group"]].values.tolist()
    [[0.87, 22, 64]]
    """
    from pfdea.datasets import dissertation_table

    pub = dissertation_table("5.4") if published is None else published
    pub = pub.set_index("measure")
    rows = []
    for r in effect_sizes.itertuples(index=False):
        row = {"measure": r.measure}
        for who, d, n1, n2 in (("published", float(pub.loc[r.measure, "cohens_d"]) if r.measure in pub.index else np.nan,
                                int(pub.loc[r.measure, "control_n"]) if r.measure in pub.index else 6,
                                int(pub.loc[r.measure, "oa_n"]) if r.measure in pub.index else 5),
                               ("pfdea", float(r.cohens_d), int(r.control_n), int(r.oa_n))):
            row[f"{who}_d"] = d
            ok = np.isfinite(d) and d != 0
            row[f"{who}_n_per_group"] = _stats.sample_size(d, "two_sample", alpha=alpha, power=power) if ok else np.nan
            row[f"{who}_power_at_study_n"] = (_stats.power(d, n1, "two_sample", alpha=alpha, ratio=n2 / n1)
                                              if ok else np.nan)
        rows.append(row)
    out = pd.DataFrame(rows)
    for c in ("published_n_per_group", "pfdea_n_per_group"):
        out[c] = out[c].astype("Int64")
    return out


#: n per group of :func:`power_curves` (about log-spaced, 4 to 300).
CURVE_N = (4, 5, 6, 7, 8, 10, 12, 14, 17, 20, 24, 28, 33, 40, 48, 57, 68, 80, 100, 120, 150, 180, 220, 260, 300)


def power_curves(design: pd.DataFrame, n_values=CURVE_N,
                 alpha: float = 0.05) -> pd.DataFrame:
    """Power against n per group for each metric's published and pfdea d (long table: ``measure,
    source, d, n, power``)."""
    rows = []
    for r in design.itertuples(index=False):
        for source in ("published", "pfdea"):
            d = getattr(r, f"{source}_d")
            if not np.isfinite(d) or d == 0:
                continue
            curve = _stats.power_curve(d, n_values, "two_sample", alpha=alpha)
            rows.append(curve.assign(measure=r.measure, source=source, d=d))
    return pd.concat(rows, ignore_index=True)[["measure", "source", "d", "n", "power"]]


def _detectable_r(n: int, power: float, alpha: float) -> float:
    from scipy.optimize import brentq

    return float(brentq(lambda r: _stats.power(r, n, "correlation", alpha=alpha) - power, 1e-6, 0.999, xtol=1e-8))


def correlation_design(r_values=(0.1, 0.3, 0.5), n_study: int = 11, power: float = 0.8,
                       alpha: float = 0.05) -> pd.DataFrame:
    """n (in all) to detect each r (two-sided test of r = 0, exact distribution of r) and the power
    at ``n_study``; the last row is the smallest r that ``n_study`` subjects detect with ``power``.

    Examples
    --------
    >>> correlation_design((0.3,))[["r", "n_needed"]].values.tolist()[0]
    [0.3, 84.0]
    """
    rows = [{"r": float(r), "n_needed": _stats.sample_size(r, "correlation", alpha=alpha, power=power),
             "n_study": n_study, "power_at_n_study": _stats.power(r, n_study, "correlation", alpha=alpha),
             "what": "n to detect r"} for r in r_values]
    r_min = _detectable_r(int(n_study), power, alpha)
    rows.append({"r": r_min, "n_needed": n_study, "n_study": n_study, "power_at_n_study": power,
                 "what": f"smallest r detected by n_study with power {power}"})
    return pd.DataFrame(rows)


def _d_ci(d: float, n1: int, n2: int) -> tuple[float, float]:
    """95 % CI of Cohen's d (Hedges and Olkin 1985: SE = sqrt((n1 + n2) / (n1 n2) + d**2 / (2 (n1 + n2))))."""
    se = np.sqrt((n1 + n2) / (n1 * n2) + d ** 2 / (2 * (n1 + n2)))
    return d - 1.959964 * se, d + 1.959964 * se


def interval_widths(small: dict, large: dict) -> pd.DataFrame:
    """CI widths at two cohort sizes, observed, and predicted for the larger from the smaller.

    Parameters
    ----------
    small, large : dict
        Each ``{"associations": association rows (Pearson used), "effect_sizes": Table 5.4 rows}``.

    Returns
    -------
    pandas.DataFrame
        Per quantity (``r: metric ~ score``, ``d: metric``): ``n_small, estimate_small,
        width_small, n_large, estimate_large, width_large, predicted_width_large`` (the small
        cohort's estimate at the large n: Fisher z for r, Hedges-Olkin for d) and
        ``predicted_ratio`` = sqrt of the ratio of the sizes' information.
    """
    rows = []
    a_s = small["associations"].query("method == 'pearson'").set_index(["predictor", "outcome"])
    a_l = large["associations"].query("method == 'pearson'").set_index(["predictor", "outcome"])
    for key in a_s.index.intersection(a_l.index):
        s, l_ = a_s.loc[key], a_l.loc[key]
        half = 1.959964 / np.sqrt(l_.n - 3)
        z = np.arctanh(s.r)
        rows.append({"quantity": f"r: {key[0]} ~ {key[1]}", "kind": "r", "n_small": int(s.n), "estimate_small": s.r,
                     "width_small": s.ci_high - s.ci_low, "n_large": int(l_.n), "estimate_large": l_.r,
                     "width_large": l_.ci_high - l_.ci_low,
                     "predicted_width_large": float(np.tanh(z + half) - np.tanh(z - half)),
                     "predicted_ratio": float(np.sqrt((s.n - 3) / (l_.n - 3)))})
    e_s = small["effect_sizes"].set_index("measure")
    e_l = large["effect_sizes"].set_index("measure")
    for m in e_s.index.intersection(e_l.index):
        s, l_ = e_s.loc[m], e_l.loc[m]
        lo_s, hi_s = _d_ci(s.cohens_d_pooled, s.control_n, s.oa_n)
        lo_l, hi_l = _d_ci(l_.cohens_d_pooled, l_.control_n, l_.oa_n)
        lo_p, hi_p = _d_ci(s.cohens_d_pooled, l_.control_n, l_.oa_n)
        info = lambda n1, n2: n1 * n2 / (n1 + n2)   # noqa: E731
        rows.append({"quantity": f"d: {m}", "kind": "d", "n_small": int(s.control_n + s.oa_n),
                     "estimate_small": s.cohens_d_pooled, "width_small": hi_s - lo_s,
                     "n_large": int(l_.control_n + l_.oa_n), "estimate_large": l_.cohens_d_pooled,
                     "width_large": hi_l - lo_l, "predicted_width_large": hi_p - lo_p,
                     "predicted_ratio": float(np.sqrt(info(s.control_n, s.oa_n) / info(l_.control_n, l_.oa_n)))})
    out = pd.DataFrame(rows)
    out["observed_ratio"] = out.width_large / out.width_small
    return out


# ------------------------------------------------------------------------------------ all tables
def symptom_tables(subjects: pd.DataFrame, facets: pd.DataFrame, severity: pd.Series | None = None,
                   rule: dict | None = None, prefix: str = "09") -> dict[str, pd.DataFrame]:
    """Every table of this aim from subjects.csv and per-trial facet rows, keyed by their saved
    names (``<prefix>_*``); the severity recovery only where a rule and severities are given."""
    metrics = subject_metrics(facets)
    table = subject_table(subjects, metrics, severity)
    assoc = association_tables(table)
    outcomes = _gait.outcome_table(_gait.average_trials(facets))
    effects = _gait.effect_size_table(outcomes)
    design = design_table(effects)
    tables = {f"{prefix}_subjects": table, f"{prefix}_associations": assoc["associations"],
              f"{prefix}_partial_associations": assoc["partial_associations"],
              f"{prefix}_effect_sizes": effects, f"{prefix}_study_design": design,
              f"{prefix}_power_curves": power_curves(design),
              f"{prefix}_correlation_design": correlation_design(n_study=len(table))}
    if severity is not None and rule is not None:
        tables[f"{prefix}_severity_recovery"] = severity_recovery(table, rule)
    return tables


def study_tables(tables: dict, parameters: dict, inputs) -> StudyTables:
    """This aim's tables with their parameters and inputs; save them with :meth:`StudyTables.save`.

    Examples
    --------
    >>> import pandas as pd
    >>> study_tables({"09_demo": pd.DataFrame({"a": [1]})}, {"n": 1}, []).name
    '09_symptoms_and_study_design'
    """
    return StudyTables("09_symptoms_and_study_design", as_dataframes(tables), dict(parameters), list(inputs))


#: What the tables hold and how they were tested (recorded in the provenance).
DESIGN_PARAMETERS = {"scores": list(SCORES), "metrics": [m for m, _ in METRICS], "covariates": list(COVARIATES),
                     "corrections": ["holm", "fdr_bh"], "power": 0.8, "alpha": 0.05,
                     "sample_size": "two-sided two-sample t (exact noncentral t); r: exact distribution of r"}
#: Parameters of :func:`build` (those of :func:`pfdea.aims.gait.analyze_cohort`).
DEFAULTS = {"ids": None, "icp_options": None, "method": "ray", "percents": list(_gait.TIME_POINTS_PCT)}


def build(raw_dir=RAW, params=None) -> StudyTables:
    """Aim 3's analysis of ``raw_dir/cohort`` (:func:`pfdea.aims.gait.analyze_cohort`), then every
    ``09_*`` table (:func:`symptom_tables`) as :class:`~pfdea.aims.tables.StudyTables`.

    Examples
    --------
    The DEA of a cohort takes seconds per subject (tests/test_symptoms.py runs the same tables on
    the four-subject example cohort), so this example is not run by the doctests:

    >>> from pfdea.synth.example import example_cohort_dir
    >>> st = build(example_cohort_dir().parent, {"percents": [50]})     # doctest: +SKIP
    >>> sorted(st)[:3]                                                  # doctest: +SKIP
    ['09_associations', '09_correlation_design', '09_effect_sizes']
    """
    p = merge_parameters(DEFAULTS, params, "symptoms.build")
    with collect_warnings() as notes:
        analysis = _gait.analyze_cohort(raw_dir, ids=p["ids"], icp_options=p["icp_options"], method=p["method"],
                                        percents=tuple(p["percents"]), progress=False)
        severity, rule = read_severity(analysis.cohort_dir), read_symptom_rule(analysis.cohort_dir)
        tables = symptom_tables(analysis.subjects, analysis.facets, severity, rule)
    st = study_tables(tables, {**analysis.parameters, **DESIGN_PARAMETERS}, [analysis.cohort_dir])
    st.notes.extend(notes)
    return st


def run(raw_dir=RAW, out_dir=PROCESSED, **params) -> dict[str, pd.DataFrame]:
    """:func:`build` then :meth:`StudyTables.save` to ``out_dir``; returns the tables by name."""
    st = build(raw_dir, params)
    st.save(out_dir)
    return dict(st.tables)


# ---------------------------------------------------------------------------------------- figures
def plot_scatter_matrix(table: pd.DataFrame, metrics=None, scores=SCORES, associations: pd.DataFrame | None = None):
    """Scatter matrix: one row per facet metric, one column per score, controls and OA coloured,
    with each panel's Pearson r (and Holm-corrected p when ``associations`` is given).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    from pfdea.viz import style

    metrics = [m for m, _ in METRICS] if metrics is None else list(metrics)
    fig, axes = plt.subplots(len(metrics), len(scores), figsize=(2.1 * len(scores), 1.7 * len(metrics)),
                             squeeze=False, sharex="col", sharey="row")
    style.use()
    colours = {"control": "#1f77b4", "oa": "#d62728"}
    assoc = (associations.query("method == 'pearson'").set_index(["predictor", "outcome"])
             if associations is not None else None)
    for i, m in enumerate(metrics):
        for j, s in enumerate(scores):
            ax = axes[i, j]
            for g, sub in table.groupby("group", sort=False):
                ax.scatter(sub[s], sub[m], s=10, color=colours.get(g, "grey"), label=g, alpha=0.8)
            if assoc is not None and (m, s) in assoc.index:
                a = assoc.loc[(m, s)]
                ax.set_title(f"r {a.r:+.2f}, p_Holm {a.p_holm:.2f}", fontsize=7)
            if i == len(metrics) - 1:
                ax.set_xlabel(s.replace("womac_", "WOMAC ").replace("_", " "), fontsize=8)
            if j == 0:
                ax.set_ylabel(m.replace("_stress", "").replace("_", " "), fontsize=8)
            ax.tick_params(labelsize=6)
    axes[0, 0].legend(fontsize=6, frameon=False)
    return fig


def plot_power_curves(curves: pd.DataFrame, n_study: int | None = 6, power: float = 0.8):
    """Power against n per group for each metric (solid: pfdea's d, dashed: the published d).

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib.pyplot as plt

    measures = list(dict.fromkeys(curves.measure))
    fig, ax = plt.subplots(figsize=(8.4, 4.0))
    for k, m in enumerate(measures):
        colour = f"C{k}"
        for source, ls in (("pfdea", "-"), ("published", "--")):
            c = curves[(curves.measure == m) & (curves.source == source)]
            if len(c):
                ax.plot(c.n, c.power, ls, color=colour, label=f"{m} ({source}, d {c.d.iloc[0]:+.2f})")
    ax.axhline(power, color="grey", lw=0.8)
    if n_study:
        ax.axvline(n_study, color="grey", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("n per group")
    ax.set_ylabel("power (two-sided, alpha 0.05)")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=6, frameon=False, loc="center left", bbox_to_anchor=(1.01, 0.5))
    return fig
