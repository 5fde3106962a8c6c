"""Association statistics of pfdea.stats (issue 24) against scipy, numpy, statsmodels and a
textbook example (Benjamini and Hochberg 1995)."""
import numpy as np
import pandas as pd
import pytest
from scipy import stats as sps

from pfdea import stats
from pfdea.errors import InputError


@pytest.fixture(scope="module")
def cohort():
    rng = np.random.default_rng(11)
    n = 40
    df = pd.DataFrame({"age": rng.normal(68, 7, n), "bmi": rng.normal(26, 4, n),
                       "female": rng.integers(0, 2, n), "group": np.where(rng.random(n) < 0.5, "control", "oa")})
    df["stress"] = 2 + 0.02 * df.age + 0.5 * (df.group == "oa") + rng.normal(0, 0.4, n)
    df["pain"] = 0.8 * df.stress + 0.05 * df.bmi + rng.normal(0, 0.5, n)
    return df


def test_pearson_and_spearman_ci_against_scipy(cohort):
    x, y = cohort.stress.to_numpy(), cohort.pain.to_numpy()
    c = stats.correlation(x, y)
    ref = sps.pearsonr(x, y)
    ci = ref.confidence_interval(0.95)            # scipy: Fisher z
    assert (c.r, c.p) == pytest.approx((ref.statistic, ref.pvalue), rel=1e-9)
    assert (c.ci_low, c.ci_high) == pytest.approx((ci.low, ci.high), abs=1e-9)
    s = stats.correlation(x, y, "spearman")
    ref = sps.spearmanr(x, y)
    assert (s.r, s.p) == pytest.approx((ref.statistic, ref.pvalue), rel=1e-9)
    half = 1.959964 / np.sqrt(len(x) - 3)
    assert (s.ci_low, s.ci_high) == pytest.approx(np.tanh(np.arctanh(s.r) + np.array([-half, half])), abs=1e-6)


def test_partial_correlation_is_the_correlation_of_residuals(cohort):
    covs = ["age", "bmi", "female", "group"]
    c = stats.partial_correlation(cohort, "stress", "pain", covs)
    Z = np.column_stack([np.ones(len(cohort)), cohort.age, cohort.bmi, cohort.female, cohort.group == "oa"]).astype(float)
    res = lambda v: v - Z @ np.linalg.lstsq(Z, v, rcond=None)[0]   # noqa: E731
    r = np.corrcoef(res(cohort.stress.to_numpy()), res(cohort.pain.to_numpy()))[0, 1]
    dof = len(cohort) - 2 - 4
    t = r * np.sqrt(dof / (1 - r ** 2))
    assert c.r == pytest.approx(r, abs=1e-10)
    assert c.p == pytest.approx(2 * sps.t.sf(abs(t), dof), rel=1e-6)
    half = 1.959964 / np.sqrt(len(cohort) - 4 - 3)
    assert (c.ci_low, c.ci_high) == pytest.approx(np.tanh(np.arctanh(r) + np.array([-half, half])), abs=1e-6)


def test_regression_against_least_squares(cohort):
    fit = stats.regression(cohort, "pain", "stress", ["age", "group"])
    X = np.column_stack([np.ones(len(cohort)), cohort.stress, cohort.age, cohort.group == "oa"]).astype(float)
    beta, *_ = np.linalg.lstsq(X, cohort.pain.to_numpy(), rcond=None)
    resid = cohort.pain.to_numpy() - X @ beta
    dof = len(cohort) - 4
    se = np.sqrt(np.diag(np.linalg.inv(X.T @ X)) * (resid @ resid) / dof)
    assert fit.coefficients.term.tolist() == ["Intercept", "stress", "age", "group_oa"]
    np.testing.assert_allclose(fit.coefficients.estimate, beta, rtol=1e-9)
    np.testing.assert_allclose(fit.coefficients.se, se, rtol=1e-9)
    row = fit.term("stress")
    assert row.ci_low == pytest.approx(beta[1] - sps.t.ppf(0.975, dof) * se[1], rel=1e-9)
    # HC3 (MacKinnon & White 1985): (X'X)^-1 X' diag(e_i^2 / (1 - h_i)^2) X (X'X)^-1
    hc3 = stats.regression(cohort, "pain", "stress", ["age", "group"], cov_type="HC3")
    XtX = np.linalg.inv(X.T @ X)
    h = np.einsum("ij,jk,ik->i", X, XtX, X)
    V = XtX @ (X.T * (resid ** 2 / (1 - h) ** 2)) @ X @ XtX
    np.testing.assert_allclose(hc3.coefficients.se, np.sqrt(np.diag(V)), rtol=1e-9)


def test_holm_and_fdr_on_benjamini_hochberg_1995():
    # Benjamini & Hochberg (1995), J. R. Stat. Soc. B 57, 289-300, section 4.2: 15 p-values; at
    # 0.05 the FDR procedure rejects the four smallest, the Bonferroni-type procedure three.
    p = [0.0001, 0.0004, 0.0019, 0.0095, 0.0201, 0.0278, 0.0298, 0.0344, 0.0459, 0.3240, 0.4262,
         0.5719, 0.6528, 0.7590, 1.000]
    assert int((stats.adjust_pvalues(p, "fdr_bh") <= 0.05).sum()) == 4
    assert int((stats.adjust_pvalues(p, "holm") <= 0.05).sum()) == 3
    # Holm by hand: max over the step-down products, capped at 1
    order = np.argsort(p)
    hand = np.minimum(1, np.maximum.accumulate((15 - np.arange(15)) * np.asarray(p)[order]))
    np.testing.assert_allclose(stats.adjust_pvalues(p, "holm")[order], hand)


def test_association_table_corrects_over_the_family(cohort):
    t = stats.association_table(cohort, ["stress", "age"], ["pain", "bmi"])
    assert len(t) == 4 and t.method.eq("pearson").all()
    np.testing.assert_allclose(t.p_holm, stats.adjust_pvalues(t.p, "holm"))
    assert (t.p_fdr_bh >= t.p).all()
    part = stats.association_table(cohort, ["stress"], ["pain"], covariates=["age", "group"])
    assert part.r.iloc[0] == pytest.approx(stats.partial_correlation(cohort, "stress", "pain", ["age", "group"]).r)


@pytest.mark.parametrize("call", [
    lambda df: stats.correlation([1, 2, 3], [1, 2, 4]),
    lambda df: stats.correlation([1, 2, 3, 4], [1, 1, 1, 1]),
    lambda df: stats.correlation([1, 2, 3, np.nan], [1, 2, 3, 4]),
    lambda df: stats.correlation(df.stress, df.pain, "kendall"),
    lambda df: stats.partial_correlation(df, "stress", "pain", []),
    lambda df: stats.partial_correlation(df.head(6), "stress", "pain", ["age", "bmi", "female"]),
    lambda df: stats.regression(df, "pain", "stress", ["missing"]),
    lambda df: stats.regression(df.assign(s2=df.stress * 2), "pain", "stress", ["s2"]),
    lambda df: stats.adjust_pvalues([0.1, 1.2]),
    lambda df: stats.adjust_pvalues([0.1], "sidak_x"),
])
def test_bad_input_raises(cohort, call):
    with pytest.raises(InputError):
        call(cohort)
