"""Tests of pfdea.stats: each statistic against an independent computation.

References used: formulas written out here with numpy (one-way/two-way ANOVA mean squares, mixed
ANOVA sums of squares, Bland-Altman, pooled SD), scipy (f_oneway, ttest_ind, ttest_rel, f), and
statsmodels (OLS ANOVA table, multipletests), plus the dissertation's own Tables 3.1 and 5.4.
"""
import doctest

import numpy as np
import pandas as pd
import pytest
import statsmodels.formula.api as smf
from scipy import stats as sps
from statsmodels.stats.anova import anova_lm
from statsmodels.stats.multitest import multipletests

import pfdea.stats as st
from pfdea.errors import InputError


def test_docstring_examples_run():
    result = doctest.testmod(st, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 20
    assert result.failed == 0


# ----------------------------------------------------------------------------------------------
# ICC
# ----------------------------------------------------------------------------------------------


def _ratings(n_targets=6, n_raters=3, seed=0, noise=0.4):
    rng = np.random.default_rng(seed)
    true = rng.normal(10, 2, n_targets)
    bias = rng.normal(0, 0.3, n_raters)
    wide = true[:, None] + bias[None, :] + rng.normal(0, noise, (n_targets, n_raters))
    df = pd.DataFrame(
        [(t, r, wide[t, r]) for t in range(n_targets) for r in range(n_raters)],
        columns=["position", "trial", "value"],
    )
    return df, wide


def test_icc_1_1_matches_one_way_anova_written_out():
    df, y = _ratings()
    n, k = y.shape
    grand = y.mean()
    ms_between = k * ((y.mean(axis=1) - grand) ** 2).sum() / (n - 1)
    ms_within = ((y - y.mean(axis=1, keepdims=True)) ** 2).sum() / (n * (k - 1))
    expected = (ms_between - ms_within) / (ms_between + (k - 1) * ms_within)
    F = ms_between / ms_within
    df1, df2 = n - 1, n * (k - 1)
    # Shrout & Fleiss (1979) confidence limits for ICC(1,1)
    f_lower = F / sps.f.ppf(0.975, df1, df2)
    f_upper = F * sps.f.ppf(0.975, df2, df1)
    lower, upper = (f_lower - 1) / (f_lower + k - 1), (f_upper - 1) / (f_upper + k - 1)

    res = st.icc(df, "position", "trial", "value", kind="ICC(1,1)")
    assert res.kind == "ICC(1,1)"
    assert res.icc == pytest.approx(expected, rel=1e-10)
    assert res.F == pytest.approx(F, rel=1e-10)
    assert (res.df1, res.df2) == (df1, df2)
    assert res.p == pytest.approx(sps.f.sf(F, df1, df2), rel=1e-8)
    # full precision, not pingouin's 2-decimal rounding
    assert res.ci95 == pytest.approx((lower, upper), rel=1e-10)


def test_icc_consistency_matches_statsmodels_two_way_anova():
    df, y = _ratings(n_targets=7, n_raters=4, seed=3)
    n, k = y.shape
    table = anova_lm(smf.ols("value ~ C(position) + C(trial)", data=df).fit())
    ms_rows = table.loc["C(position)", "mean_sq"]
    ms_error = table.loc["Residual", "mean_sq"]
    expected = (ms_rows - ms_error) / (ms_rows + (k - 1) * ms_error)
    res = st.icc(df, "position", "trial", "value", kind="ICC(3,1)")  # Shrout-Fleiss alias
    assert res.kind == "ICC(C,1)"
    assert res.icc == pytest.approx(expected, rel=1e-10)
    assert res.F == pytest.approx(ms_rows / ms_error, rel=1e-10)
    assert st.icc(df, "position", "trial", "value", kind="ICC3").icc == res.icc


def test_icc_unknown_kind_lists_valid_kinds():
    df, _ = _ratings()
    with pytest.raises(InputError, match=r"ICC\(A,1\)"):
        st.icc(df, "position", "trial", "value", kind="ICC(4,1)")


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.drop(columns="trial"), "missing column"),
        (lambda d: d.assign(value=d["value"].where(d.index != 2)), "NaN"),
        (lambda d: d[d["position"] < 2], "at least 3 targets"),
        (lambda d: d[d["trial"] == 0], "at least 2 raters"),
        (lambda d: d.drop(index=4), "complete and balanced"),
        (lambda d: d.assign(value=1.0), "zero variance"),
        (lambda d: d.assign(value=d["position"] * 1.0), "zero within-target"),
    ],
)
def test_icc_bad_input(mutate, message):
    df, _ = _ratings()
    with pytest.raises(InputError, match=message):
        st.icc(mutate(df), "position", "trial", "value")


# ----------------------------------------------------------------------------------------------
# Repeatability (Tables 3.1-3.3)
# ----------------------------------------------------------------------------------------------


def _trials(seed=1):
    rng = np.random.default_rng(seed)
    positions = ["15_neutral", "15_ir5", "45_neutral", "75_neutral"]
    rows = [
        (pos, facet, trial, 100 + 20 * i + rng.normal(0, 3), 2 + i + rng.normal(0, 0.2))
        for i, pos in enumerate(positions)
        for facet in ("lateral", "medial")
        for trial in range(3)
    ]
    return pd.DataFrame(rows, columns=["position", "facet", "trial", "area", "pressure"])


def test_repeatability_sd_is_sample_sd_per_group_in_table_order():
    df = _trials()
    sd = st.repeatability_sd(df, ["position", "facet"], "area")
    for (pos, facet), value in sd.items():
        trials = df.loc[(df.position == pos) & (df.facet == facet), "area"].to_numpy()
        assert value == pytest.approx(np.sqrt(((trials - trials.mean()) ** 2).sum() / 2))
    assert sd.index[0] == ("15_neutral", "lateral")  # order of first appearance
    both = st.repeatability_sd(df, "position", ["area", "pressure"])
    assert list(both.columns) == ["area", "pressure"]
    assert list(both.index) == ["15_neutral", "15_ir5", "45_neutral", "75_neutral"]


def test_repeatability_summary_reproduces_table_3_1_bottom_rows():
    # Table 3.1 (seed, section 3.1.3): per-position SDs (mm) and their Mean / Standard Deviation rows.
    # Columns where the table's summary rows follow from its own rounded cells (PF AP, TF LM, TF AP).
    sds = pd.DataFrame(
        {
            "PF_AP": [0.41, 0.34, 0.09, 0.07],
            "TF_LM": [0.80, 0.42, 0.58, 0.23],
            "TF_AP": [0.34, 0.51, 0.03, 0.69],
        }
    )
    reported = pd.DataFrame(
        {"PF_AP": [0.23, 0.17], "TF_LM": [0.51, 0.24], "TF_AP": [0.39, 0.28]}, index=["mean", "sd"]
    )
    summary = st.repeatability_summary(sds)
    assert list(summary.index) == ["mean", "sd"]
    np.testing.assert_allclose(summary.to_numpy(), reported.to_numpy(), atol=0.005 + 1e-12)
    one = st.repeatability_summary(sds["PF_AP"])
    assert one["sd"] == pytest.approx(np.std(sds["PF_AP"], ddof=1))


def test_sd_percent_of_mean_reproduces_text_overall_from_table_3_3():
    df = _trials()
    res = st.sd_percent_of_mean(df, ["facet", "position"], "area")
    sd = df.groupby(["facet", "position"])["area"].std(ddof=1)
    mean = df.groupby(["facet", "position"])["area"].mean()
    expected = 100 * sd / mean
    for key, value in res.per_group.items():
        assert value == pytest.approx(expected[key])
    assert res.overall == pytest.approx(expected.mean())
    # The text's "across both facets ... 5.3 % for contact area" is the mean of Table 3.3's
    # lateral (2.9) and medial (7.7) area means: the mean of per-group percentages.
    table_3_3_area = [4.0, 2.7, 2.0, 2.8, 5.0, 7.8, 5.6, 12.4]
    assert round(np.mean(table_3_3_area), 1) == 5.3
    several = st.sd_percent_of_mean(df, "position", ["area", "pressure"])
    assert list(several.overall.index) == ["area", "pressure"]


def test_repeatability_bad_input():
    df = _trials()
    with pytest.raises(InputError, match="missing column"):
        st.repeatability_sd(df, "knee", "area")
    with pytest.raises(InputError, match=">= 2 trials"):
        st.repeatability_sd(df.drop_duplicates("position"), "position", "area")
    with pytest.raises(InputError, match="NaN"):
        st.repeatability_sd(df.assign(area=np.nan), "position", "area")
    with pytest.raises(InputError, match="at least 2 groups"):
        st.repeatability_summary(pd.Series([0.3]))
    with pytest.raises(InputError, match="positive"):
        st.sd_percent_of_mean(df.assign(area=-df["area"]), "position", "area")


# ----------------------------------------------------------------------------------------------
# Pearson and Bland-Altman
# ----------------------------------------------------------------------------------------------


def test_pearson_matches_formula_and_t_distribution():
    rng = np.random.default_rng(2)
    x = rng.normal(size=12)
    y = 0.6 * x + rng.normal(size=12)
    dx, dy = x - x.mean(), y - y.mean()
    r = (dx * dy).sum() / np.sqrt((dx**2).sum() * (dy**2).sum())
    t = r * np.sqrt((12 - 2) / (1 - r**2))
    res = st.pearson(x, y)
    assert res.r == pytest.approx(r, rel=1e-12)
    assert res.p == pytest.approx(2 * sps.t.sf(abs(t), 10), rel=1e-8)
    r2, p2 = res  # unpacks as a tuple
    assert (r2, p2) == (res.r, res.p)


@pytest.mark.parametrize(
    "x, y, message",
    [
        ([1, 2], [1, 2], "at least 3"),
        ([1, 2, 3], [1, 2, 3, 4], "lengths differ"),
        ([1, 2, np.nan], [1, 2, 3], "NaN"),
        ([1, 1, 1], [1, 2, 3], "zero variance"),
        ([1, 2, 3], [5, 5, 5], "zero variance"),
    ],
)
def test_pearson_bad_input(x, y, message):
    with pytest.raises(InputError, match=message):
        st.pearson(x, y)


def test_bland_altman_matches_numpy():
    rng = np.random.default_rng(4)
    reference = rng.normal(3, 1, 20)
    model = reference + 0.2 + rng.normal(0, 0.3, 20)
    d = model - reference
    sd = np.sqrt(((d - d.mean()) ** 2).sum() / (d.size - 1))
    ba = st.bland_altman(model, reference)
    assert ba.n == 20
    assert ba.bias == pytest.approx(d.mean())
    assert ba.sd == pytest.approx(sd)
    assert (ba.lower, ba.upper) == pytest.approx((d.mean() - 1.96 * sd, d.mean() + 1.96 * sd))
    assert st.bland_altman(reference, model).bias == pytest.approx(-ba.bias)  # model - reference


def test_bland_altman_bad_input():
    with pytest.raises(InputError, match="lengths differ"):
        st.bland_altman([1, 2, 3], [1, 2])
    with pytest.raises(InputError, match="NaN"):
        st.bland_altman([1, np.nan, 3], [1, 2, 3])
    with pytest.raises(InputError, match="at least 2"):
        st.bland_altman([1], [2])


# ----------------------------------------------------------------------------------------------
# Effect sizes
# ----------------------------------------------------------------------------------------------

# Table 5.4 (seed, section 5.1.3): "Cohen's d test statistic of DEA outcome measures",
# control (n = 6) vs OA (n = 5), values mean (SD), and the reported d.
TABLE_5_4 = [
    ("Lateral facet mean stress", 3.25, 1.68, 2.05, 1.01, 0.87),
    ("Lateral facet peak stress", 6.34, 3.50, 4.33, 2.04, 0.70),
    ("Medial facet mean stress", 1.62, 0.86, 2.08, 1.20, -0.44),
    ("Medial facet peak stress", 2.57, 1.06, 3.71, 2.23, -0.65),
    ("Lateral/medial ratio mean stress", 1.99, 1.12, 1.52, 1.63, 0.34),
    ("Lateral/medial ratio peak stress", 2.35, 1.39, 2.13, 2.64, 0.10),
]


@pytest.mark.parametrize("row", TABLE_5_4, ids=[r[0] for r in TABLE_5_4])
def test_cohens_d_reproduces_table_5_4(row):
    _, m_control, s_control, m_oa, s_oa, reported = row
    d = st.cohens_d(m_control, s_control, m_oa, s_oa)
    assert round(d, 2) == pytest.approx(reported, abs=1e-9)


def test_cohens_d_pooled_differs_from_table_5_4_convention():
    # With n the pooled SD is used, which does NOT give the table's 0.87 for the first row.
    pooled = st.cohens_d(3.25, 1.68, 2.05, 1.01, n1=6, n2=5)
    expected = 1.2 / np.sqrt((5 * 1.68**2 + 4 * 1.01**2) / 9)
    assert pooled == pytest.approx(expected)
    assert round(pooled, 2) == 0.84


def test_cohens_d_summary_with_n_equals_samples_version():
    rng = np.random.default_rng(5)
    x, y = rng.normal(3, 1.5, 6), rng.normal(2, 1, 5)
    from_summary = st.cohens_d(x.mean(), x.std(ddof=1), y.mean(), y.std(ddof=1), n1=6, n2=5)
    assert st.cohens_d_samples(x, y) == pytest.approx(from_summary, rel=1e-12)


def test_cohens_d_bad_input():
    with pytest.raises(InputError, match="both SDs are 0"):
        st.cohens_d(1, 0, 2, 0)
    with pytest.raises(InputError, match="s1"):
        st.cohens_d(1, -1, 2, 1)
    with pytest.raises(InputError, match="both group sizes"):
        st.cohens_d(1, 1, 2, 1, n1=5)
    with pytest.raises(InputError, match="m1"):
        st.cohens_d(np.nan, 1, 2, 1)
    with pytest.raises(InputError, match="at least 2"):
        st.cohens_d_samples([1.0], [1.0, 2.0])
    with pytest.raises(InputError, match="constant"):
        st.cohens_d_samples([1.0, 1.0], [2.0, 2.0])


# ----------------------------------------------------------------------------------------------
# Group tests
# ----------------------------------------------------------------------------------------------


def _sample_with(mean, sd, n, seed):
    """n values with exactly this sample mean and SD (ddof=1)."""
    z = np.random.default_rng(seed).normal(size=n)
    z = (z - z.mean()) / z.std(ddof=1)
    return mean + sd * z


def test_ttest_from_summary_equals_one_way_anova_on_matching_samples():
    a, b = _sample_with(67.7, 5.4, 6, seed=1), _sample_with(69.8, 9.1, 5, seed=2)
    p = st.ttest_from_summary(67.7, 5.4, 6, 69.8, 9.1, 5)
    assert p == pytest.approx(sps.f_oneway(a, b).pvalue, rel=1e-9)
    assert p == pytest.approx(sps.ttest_ind(a, b, equal_var=True).pvalue, rel=1e-9)


def test_ttest_from_summary_bad_input():
    with pytest.raises(InputError, match="n2"):
        st.ttest_from_summary(1, 1, 5, 2, 1, 1)
    with pytest.raises(InputError, match="both SDs are 0"):
        st.ttest_from_summary(1, 0, 5, 2, 0, 5)
    with pytest.raises(InputError, match="n1"):
        st.ttest_from_summary(1, 1, 4.5, 2, 1, 5)


def test_chi2_from_counts_matches_formula_and_table_5_2():
    table = np.array([[2, 4], [2, 3]])  # Table 5.2: females / males, control vs OA
    expected_freq = table.sum(1, keepdims=True) * table.sum(0, keepdims=True) / table.sum()
    chi2 = ((table - expected_freq) ** 2 / expected_freq).sum()
    res = st.chi2_from_counts(table)
    assert res.chi2 == pytest.approx(chi2)
    assert res.dof == 1
    assert res.p == pytest.approx(sps.chi2.sf(chi2, 1))
    assert round(res.p, 3) == 0.819  # as reported (SPSS Pearson chi-square, uncorrected)
    yates = st.chi2_from_counts(table, correction=True)
    assert yates.p > res.p


def test_chi2_from_counts_bad_input():
    for bad, message in [([1, 2, 3], "2-D"), ([[1, -1], [2, 3]], "non-negative"),
                         ([[1.5, 1], [2, 3]], "integers"), ([[0, 0], [2, 3]], "all zeros"),
                         ([[np.nan, 1], [2, 3]], "NaN")]:
        with pytest.raises(InputError, match=message):
            st.chi2_from_counts(bad)


def test_shapiro_and_log_transform():
    rng = np.random.default_rng(6)
    x = rng.lognormal(0, 1, 40)
    # independent reference: the lognormal fails normality, its log passes
    assert st.shapiro(x).p < 0.01
    logged = st.log_transform(x)
    np.testing.assert_allclose(np.exp(logged), x)
    assert st.shapiro(logged).p > 0.05
    s = pd.Series(x[:3], index=["a", "b", "c"])
    assert list(st.log_transform(s).index) == ["a", "b", "c"]
    # scipy's own values on a fixed sample (W = 1 only for perfectly normal order statistics)
    fixed = [2.1, 2.5, 2.9, 3.0, 3.4, 3.8, 4.4]
    assert tuple(st.shapiro(fixed)) == pytest.approx(tuple(sps.shapiro(fixed)))


def test_shapiro_and_log_bad_input():
    with pytest.raises(InputError, match="at least 3"):
        st.shapiro([1.0, 2.0])
    with pytest.raises(InputError, match="zero range"):
        st.shapiro([2.0, 2.0, 2.0, 2.0])
    with pytest.raises(InputError, match="NaN"):
        st.shapiro([1.0, 2.0, np.nan, 4.0])
    with pytest.raises(InputError, match="2 of 4 values are <= 0"):
        st.log_transform([1.0, 0.0, -3.0, 4.0])
    with pytest.raises(InputError, match="NaN"):
        st.log_transform([1.0, np.nan])
    with pytest.raises(InputError, match="infinite"):
        st.log_transform([1.0, np.inf])


# ----------------------------------------------------------------------------------------------
# Mixed ANOVA and post hoc (Aim 3: 2 groups x 5 time points)
# ----------------------------------------------------------------------------------------------

TIMES = [0, 25, 50, 75, 100]


def _cohort(n_per_group=(5, 5), seed=7):
    rng = np.random.default_rng(seed)
    rows, subject = [], 0
    for group, n in zip(("control", "OA"), n_per_group):
        for _ in range(n):
            level = rng.normal(3, 0.8)
            for t in TIMES:
                bump = 1.5 if (group == "OA" and t == 25) else 0.0
                rows.append((f"s{subject}", group, t, level + bump - 0.01 * t + rng.normal(0, 0.4)))
            subject += 1
    return pd.DataFrame(rows, columns=["subject", "group", "time", "stress"])


def test_mixed_anova_matches_hand_sums_of_squares():
    df = _cohort()
    a, n, k = 2, 5, len(TIMES)
    grand = df.stress.mean()
    g_mean = df.groupby("group").stress.transform("mean")
    t_mean = df.groupby("time").stress.transform("mean")
    s_mean = df.groupby("subject").stress.transform("mean")
    gt_mean = df.groupby(["group", "time"]).stress.transform("mean")
    ss_group = ((g_mean - grand) ** 2).sum()
    ss_subjects = ((s_mean - g_mean) ** 2).sum()
    ss_time = ((t_mean - grand) ** 2).sum()
    ss_inter = ((gt_mean - g_mean - t_mean + grand) ** 2).sum()
    ss_error = ((df.stress - gt_mean - s_mean + g_mean) ** 2).sum()
    df_subjects, df_error = a * (n - 1), a * (n - 1) * (k - 1)
    ms_subjects, ms_error = ss_subjects / df_subjects, ss_error / df_error
    expected = {
        "group": (ss_group, 1, df_subjects, ss_group / ms_subjects),
        "time": (ss_time, k - 1, df_error, ss_time / (k - 1) / ms_error),
        "Interaction": (ss_inter, k - 1, df_error, ss_inter / (k - 1) / ms_error),
    }
    table = st.mixed_anova(df, dv="stress", within="time", between="group", subject="subject")
    table = table.set_index("Source")
    for source, (ss, df1, df2, F) in expected.items():
        assert table.loc[source, "SS"] == pytest.approx(ss, rel=1e-9)
        assert (table.loc[source, "DF1"], table.loc[source, "DF2"]) == (df1, df2)
        assert table.loc[source, "F"] == pytest.approx(F, rel=1e-9)
        assert table.loc[source, "p_unc"] == pytest.approx(sps.f.sf(F, df1, df2), rel=1e-8)


def test_mixed_anova_runs_on_aim3_group_sizes():
    table = st.mixed_anova(_cohort((6, 5)), dv="stress", within="time", between="group", subject="subject")
    assert table.set_index("Source").loc["time", ["DF1", "DF2"]].tolist() == [4, 36]  # F(4,36) as in 5.1.3


def test_posthoc_matches_scipy_and_statsmodels_bonferroni():
    df = _cohort()
    table = st.posthoc(df, dv="stress", within="time", between="group", subject="subject")
    wide = df.pivot(index="subject", columns="time", values="stress")
    # within: paired t tests over all subjects, Bonferroni over the 10 pairs
    within = table[table.Contrast == "time"]
    p_raw = [sps.ttest_rel(wide[a], wide[b]).pvalue for a, b in zip(within.A, within.B)]
    np.testing.assert_allclose(within.p_unc, p_raw, rtol=1e-8)
    np.testing.assert_allclose(within.p_corr, multipletests(p_raw, method="bonferroni")[1], rtol=1e-8)
    # interaction: groups compared at each time point (equal sizes -> Student's t)
    inter = table[table.Contrast == "time * group"]
    p_raw = []
    for _, row in inter.iterrows():
        at = df[df.time == row["time"]]
        p_raw.append(sps.ttest_ind(at.stress[at.group == row.A], at.stress[at.group == row.B]).pvalue)
    np.testing.assert_allclose(inter.p_unc, p_raw, rtol=1e-8)
    np.testing.assert_allclose(inter.p_corr, multipletests(p_raw, method="bonferroni")[1], rtol=1e-8)


@pytest.mark.parametrize("function", [st.mixed_anova, st.posthoc])
@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.drop(columns="group"), "missing column"),
        (lambda d: d.assign(stress=d.stress.where(d.index != 3)), "NaN"),
        (lambda d: d.drop(index=7), "complete and balanced"),
        (lambda d: d.assign(group=np.where(d.index == 0, "OA", d.group)), "more than one group"),
        (lambda d: d.assign(stress=1.0), "zero variance"),
        (lambda d: d[d.time == 0], "at least 2 levels"),
    ],
)
def test_mixed_design_bad_input(function, mutate, message):
    with pytest.raises(InputError, match=message):
        function(mutate(_cohort()), dv="stress", within="time", between="group", subject="subject")


def test_posthoc_unknown_padjust():
    with pytest.raises(InputError, match="bonf"):
        st.posthoc(_cohort(), "stress", "time", "group", "subject", padjust="tukey")
