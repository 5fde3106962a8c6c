"""Sample size and power (pfdea.stats.power, sample_size; issue 24) against Cohen's tables,
statsmodels' power classes, a Monte Carlo and analytic identities."""
import numpy as np
import pytest
from statsmodels.stats.power import FTestAnovaPower, NormalIndPower, TTestIndPower

from pfdea import stats
from pfdea.errors import InputError

# Cohen, J. (1988). Statistical Power Analysis for the Behavioral Sciences, 2nd ed. Table 2.4.1
# ("n to detect d by t test", a2 = .05, power .80; pp. 54-55) and Table 3.4.1 ("n to detect r by
# t test", a2 = .05, power .80; pp. 101-102); the same values are Table 2 of Cohen, J. (1992), A
# power primer, Psychological Bulletin 112, 155-159 (p. 158): 393 / 64 / 26 per group for
# d = .2 / .5 / .8 and 783 / 85 / 28 in all for r = .1 / .3 / .5.
COHEN_D = {0.2: 393, 0.5: 64, 0.8: 26}
COHEN_R = {0.1: 783, 0.3: 85, 0.5: 28}


@pytest.mark.parametrize("d, n", COHEN_D.items())
def test_two_sample_n_equals_cohens_table_2_4_1(d, n):
    got = stats.sample_size(d, "two_sample")
    assert abs(got - n) <= 1, (d, got, n)
    # the exact noncentral t: power reaches 0.8 at got and not one subject before
    assert stats.power(d, got) >= 0.8 > stats.power(d, got - 1)


@pytest.mark.parametrize("r, n", COHEN_R.items())
def test_correlation_n_equals_cohens_table_3_4_1(r, n):
    got = stats.sample_size(r, "correlation")
    assert abs(got - n) <= 1, (r, got, n)
    fisher = stats.sample_size(r, "correlation", method="fisher_z")
    # Fisher's z: n = ((z_.975 + z_.8) / atanh(r))**2 + 3, rounded up (closed form)
    from scipy.stats import norm
    assert fisher == int(np.ceil(((norm.ppf(0.975) + norm.ppf(0.8)) / np.arctanh(r)) ** 2 + 3))


def test_two_sample_power_equals_statsmodels():
    ref = TTestIndPower()
    for d, n, ratio in ((0.2, 50, 1.0), (0.5, 30, 1.0), (0.87, 6, 5 / 6), (1.3, 9, 2.0)):
        for alt, sm_alt in (("two-sided", "two-sided"), ("larger", "larger")):
            assert stats.power(d, n, ratio=ratio, alternative=alt) == pytest.approx(
                ref.power(d, n, 0.05, ratio=ratio, alternative=sm_alt), abs=1e-9)
    assert stats.sample_size(0.5) == int(np.ceil(ref.solve_power(0.5, power=0.8, alpha=0.05)))


def test_anova_power_equals_statsmodels_and_two_groups_equal_the_t_test():
    ref = FTestAnovaPower()
    for f, n, k in ((0.1, 100, 2), (0.25, 20, 3), (0.4, 12, 4)):
        assert stats.power(f, n, "anova", k_groups=k) == pytest.approx(ref.power(f, n * k, 0.05, k_groups=k), abs=1e-9)
    # two groups: F = t**2 and f = d / 2
    for d in (0.2, 0.5, 0.8):
        assert stats.sample_size(d / 2, "anova", k_groups=2) == stats.sample_size(d)
    # eta squared 0.0588 is Cohen's medium f = 0.25 (Cohen 1988, sect. 8.2)
    assert stats.sample_size(0.0588, "anova", effect_measure="eta_squared") == stats.sample_size(
        stats.f_from_eta_squared(0.0588), "anova")


def test_mixed_between_reduces_to_one_way():
    # one measure, or perfectly correlated measures, carry the information of one measure
    one = stats.power(0.3, 20, "anova")
    assert stats.power(0.3, 20, "anova", design="mixed_between", n_measures=5, rho=0.999999) == pytest.approx(one, abs=1e-4)
    # uncorrelated repeated measures: the group mean of m measures has m times the information
    assert stats.power(0.3, 20, "anova", design="mixed_between", n_measures=4, rho=0.0) == pytest.approx(
        stats.power(0.6, 20, "anova"), abs=1e-12)
    assert stats.sample_size(0.25, "anova", design="mixed_interaction", n_measures=5, rho=0.5) < \
        stats.sample_size(0.25, "anova")


def test_exact_correlation_power_monte_carlo_and_null():
    assert stats.power(0.0, 30, "correlation") == pytest.approx(0.05, abs=1e-9)
    rng = np.random.default_rng(7)
    rho, n, reps = 0.4, 20, 20000
    cov = [[1, rho], [rho, 1]]
    xy = rng.multivariate_normal([0, 0], cov, size=(reps, n))
    x, y = xy[..., 0] - xy[..., 0].mean(1, keepdims=True), xy[..., 1] - xy[..., 1].mean(1, keepdims=True)
    r = (x * y).sum(1) / np.sqrt((x ** 2).sum(1) * (y ** 2).sum(1))
    from scipy.stats import t
    tc = t.ppf(0.975, n - 2)
    rc = tc / np.sqrt(tc ** 2 + n - 2)
    mc = float(np.mean(np.abs(r) > rc))
    se = np.sqrt(mc * (1 - mc) / reps)
    assert abs(stats.power(rho, n, "correlation") - mc) < 3 * se
    # Fisher's z agrees with statsmodels' normal power of atanh(r) with n - 3
    assert stats.power(rho, n, "correlation", method="fisher_z") == pytest.approx(
        NormalIndPower().power(np.arctanh(rho) * np.sqrt(n - 3), 1, 0.05, ratio=0), abs=1e-9)


def test_power_curve_rises_with_n():
    c = stats.power_curve(0.5, [5, 10, 20, 40, 80])
    assert np.all(np.diff(c.power) > 0) and c.power.iloc[-1] > 0.8


@pytest.mark.parametrize("call", [
    lambda: stats.sample_size(0.5, "three_sample"),
    lambda: stats.sample_size(0.0),
    lambda: stats.sample_size(1.2, "correlation"),
    lambda: stats.sample_size(0.5, power=1.2),
    lambda: stats.power(0.5, 1),
    lambda: stats.power(0.5, 10, alpha=0.0),
    lambda: stats.power(0.25, 10, "anova", rho=1.0, design="mixed_between", n_measures=3),
    lambda: stats.power(0.25, 10, "anova", design="mixed_within"),
    lambda: stats.power(0.25, 10, "anova", k=3),
    lambda: stats.power(0.3, 10, "correlation", method="bootstrap"),
])
def test_bad_input_names_the_argument(call):
    with pytest.raises(InputError):
        call()


def test_no_effect_has_the_power_alpha():
    for kind, n in (("two_sample", 10), ("correlation", 10), ("anova", 10)):
        assert stats.power(0.0, n, kind) == pytest.approx(0.05, abs=1e-9), kind
    assert stats.power(0.0, 10, "anova", effect_measure="eta_squared", k_groups=3) == pytest.approx(0.05)
