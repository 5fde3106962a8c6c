"""Aim 3's open questions (pfdea.aims.symptoms, issue 24): per-subject metrics, associations, the
generator's rule recovered, study design; through the `pfdea batch` code path on a small cohort."""
import numpy as np
import pandas as pd
import pytest
from statsmodels.stats.power import TTestIndPower

from pfdea import batch, stats
from pfdea.aims import study, symptoms
from pfdea.datasets import dissertation_table
from pfdea.layout import read_severity, read_subjects, read_symptom_rule
from pfdea.synth import cohort as pc
from pfdea.synth.example import example_cohort_dir

PERCENTS = [50]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The example cohort (2 controls, 2 OA) run as notebook 09 runs its 60 subjects: pfdea batch,
    its frame table, frames_to_facets, symptom_tables."""
    d = example_cohort_dir()
    out = tmp_path_factory.mktemp("batch09")
    res = batch.run_batch(d, out, {"percents": PERCENTS, "icp_options": {"n_samples": 1000, "max_iter": 20}},
                          workers=0, progress=False)
    assert res.ok, res.failed
    frames = batch.read_frames(out)
    facets = batch.frames_to_facets(frames)
    with pytest.warns(symptoms.SymptomsWarning, match="partial correlations not computed"):
        tables = symptoms.symptom_tables(read_subjects(d), facets, read_severity(d),
                                         read_symptom_rule(d))
    return frames, tables


def test_subject_metrics_from_the_frame_table(small):
    frames, tables = small
    t = tables["09_subjects"].set_index("subject_id")
    assert list(t.index) == ["s04", "s07", "s03", "s06"] and (t.n_time_points == len(PERCENTS)).all()
    # independently from the batch's per-frame columns: trial means per time point, then over time
    per_time = frames.groupby(["subject_id", "time_pct"])[["lateral_mean_mpa", "medial_mean_mpa", "lateral_peak_mpa",
                                                           "medial_peak_mpa", "total_area_mm2"]].mean()
    per_time["ratio"] = per_time.lateral_mean_mpa / per_time.medial_mean_mpa
    expected = per_time.groupby("subject_id").mean()
    for ours, theirs in (("lateral_mean_stress", "lateral_mean_mpa"), ("medial_peak_stress", "medial_peak_mpa"),
                         ("ratio_mean_stress", "ratio"), ("contact_area_mm2", "total_area_mm2")):
        np.testing.assert_allclose(t[ours], expected.loc[t.index, theirs], rtol=1e-12)
    # scores and covariates come from subjects.csv; the severity from phantom.json (= the generator's)
    sev = pc.latent_severity(0)
    np.testing.assert_allclose(t.severity, sev[t.index], atol=1e-9)


def test_associations_have_cis_and_corrections(small):
    _, tables = small
    a = tables["09_associations"]
    assert set(a.method) == {"pearson", "spearman"}
    assert len(a) == 2 * len(symptoms.METRICS) * len(symptoms.SCORES)
    assert ((a.ci_low <= a.r) & (a.r <= a.ci_high)).all()
    for _, g in a.groupby("method"):
        np.testing.assert_allclose(g.p_holm, stats.adjust_pvalues(g.p, "holm"))
        assert (g.p_fdr_bh <= g.p_holm + 1e-12).all()
    assert tables["09_partial_associations"].empty          # 4 subjects cannot carry 4 covariates


def test_severity_recovery_states_the_rule(small):
    _, tables = small
    r = tables["09_severity_recovery"].set_index("variable")
    for k in pc.SYMPTOM_SCORES:
        assert r.loc[k, "rule_slope"] == pytest.approx(pc.SYMPTOM_RULE["scores"][k]["slope"])
        assert r.loc[k, "ci_low"] <= r.loc[k, "estimate"] <= r.loc[k, "ci_high"]
    assert (r.loc[[m for m, _ in symptoms.METRICS], "kind"] == "metric").all()


def test_design_table_against_statsmodels(small):
    _, tables = small
    d = tables["09_study_design"].set_index("measure")
    pub = dissertation_table("5.4").set_index("measure")
    solver = TTestIndPower()
    for m in pub.index:
        dpub = float(pub.loc[m, "cohens_d"])
        assert d.loc[m, "published_d"] == dpub
        assert d.loc[m, "published_n_per_group"] == int(np.ceil(solver.solve_power(abs(dpub), power=0.8, alpha=0.05)))
        assert d.loc[m, "published_power_at_study_n"] == pytest.approx(
            solver.power(abs(dpub), 6, 0.05, ratio=5 / 6), abs=1e-9)
    c = tables["09_correlation_design"]
    assert c.n_needed.iloc[:3].tolist() == [stats.sample_size(r, "correlation") for r in (0.1, 0.3, 0.5)]
    last = c.iloc[-1]
    assert stats.power(last.r, 4, "correlation") == pytest.approx(0.8, abs=1e-6)
    curves = tables["09_power_curves"]
    for _, g in curves.groupby(["measure", "source"]):
        assert (np.diff(g.power) >= 0).all()


def test_interval_widths_follow_fisher_and_hedges_olkin():
    assoc = lambda n, r: pd.DataFrame({"predictor": ["m"], "outcome": ["s"], "method": ["pearson"], "n": [n],  # noqa: E731
                                       "r": [r], "ci_low": [stats.correlation(*_pair(n, r)).ci_low],
                                       "ci_high": [stats.correlation(*_pair(n, r)).ci_high]})
    es = lambda n1, n2, d: pd.DataFrame({"measure": ["m"], "cohens_d_pooled": [d], "control_n": [n1], "oa_n": [n2]})  # noqa: E731
    small, large = {"associations": assoc(11, 0.5), "effect_sizes": es(6, 5, 0.8)}, \
        {"associations": assoc(60, 0.5), "effect_sizes": es(30, 30, 0.8)}
    w = symptoms.interval_widths(small, large).set_index("kind")
    r_large = stats.correlation(*_pair(60, 0.5))
    assert w.loc["r", "predicted_width_large"] == pytest.approx(r_large.ci_high - r_large.ci_low, rel=0.05)
    assert w.loc["r", "predicted_ratio"] == pytest.approx(np.sqrt(8 / 57))
    # d: the same estimate at the larger n gives exactly the predicted width
    assert w.loc["d", "predicted_width_large"] == pytest.approx(w.loc["d", "width_large"])


def _pair(n, r):
    """n pairs with sample correlation exactly r."""
    rng = np.random.default_rng(n)
    x, e = rng.normal(size=n), rng.normal(size=n)
    x, e = x - x.mean(), e - e.mean()
    e = e - x * (x @ e) / (x @ x)
    y = r * x / np.linalg.norm(x) + np.sqrt(1 - r ** 2) * e / np.linalg.norm(e)
    return x, y


def test_pfdea_run_includes_the_aim():
    assert ("symptoms", "cohort") in study.STEPS
    assert symptoms.build.__doc__ and set(symptoms.DEFAULTS) == {"ids", "icp_options", "method", "percents"}
