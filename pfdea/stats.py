"""Statistics of the dissertation: repeatability, agreement, effect sizes and group tests.

Thin, checked wrappers around pingouin (>= 0.7), scipy and statsmodels, so that each statistic the
dissertation reports (ICC, SD and SD % of the mean over repeated trials, Pearson r, Bland-Altman
bias and limits, Cohen's d, two-group ANOVA p from summaries, chi-square, Shapiro-Wilk, the 2 x 5
mixed ANOVA of Aim 3 and its post hoc tests) is computed one way, from one place.

Every function checks its input first and raises :class:`pfdea.errors.InputError` naming the
argument and the problem (NaN, too few values, zero variance, mismatched lengths, missing columns),
so that a bad input never turns into a silent NaN.

Conventions
-----------
* Standard deviations are sample standard deviations (``ddof=1``) throughout, as SPSS reports them.
* Results with several numbers are small named tuples (they unpack like tuples:
  ``r, p = pearson(x, y)``) or frozen dataclasses; DataFrames come straight from pingouin.
"""
from __future__ import annotations

import warnings
from collections.abc import Iterable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pandas as pd
from scipy import stats as sps

from pfdea.errors import InputError

__all__ = [
    "ICC_ALIASES",
    "ICC_KINDS",
    "PADJUST_METHODS",
    "ANOVA_DESIGNS",
    "CORRECTION_METHODS",
    "CORRELATION_METHODS",
    "CORRELATION_POWER_METHODS",
    "COV_TYPES",
    "POWER_KINDS",
    "BlandAltman",
    "Chi2Result",
    "Correlation",
    "Regression",
    "adjust_pvalues",
    "association_table",
    "correlation",
    "f_from_eta_squared",
    "partial_correlation",
    "power",
    "power_curve",
    "regression",
    "sample_size",
    "ICCResult",
    "Pearson",
    "Shapiro",
    "SdPercentOfMean",
    "bland_altman",
    "chi2_from_counts",
    "cohens_d",
    "cohens_d_samples",
    "icc",
    "log_transform",
    "mixed_anova",
    "pearson",
    "posthoc",
    "repeatability_sd",
    "repeatability_summary",
    "sd_percent_of_mean",
    "shapiro",
    "ttest_from_summary",
]

# ----------------------------------------------------------------------------------------------
# Result types
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ICCResult:
    """One intraclass correlation coefficient with its 95 % CI and F test.

    Attributes
    ----------
    icc : float
        The coefficient.
    ci95 : tuple of float
        (lower, upper) 95 % confidence limits, full precision.
    p : float
        p-value of the F test of ICC = 0.
    F, df1, df2 : float, int, int
        F statistic and its degrees of freedom.
    kind : str
        pingouin's label of the form computed, e.g. ``"ICC(1,1)"``.
    """

    icc: float
    ci95: tuple[float, float]
    p: float
    F: float
    df1: int
    df2: int
    kind: str


class Pearson(NamedTuple):
    """Pearson correlation coefficient ``r`` and its two-sided p-value ``p``."""

    r: float
    p: float


class BlandAltman(NamedTuple):
    """Bland-Altman agreement: mean difference, its SD (ddof=1), 95 % limits, number of pairs."""

    bias: float
    sd: float
    lower: float
    upper: float
    n: int


class Chi2Result(NamedTuple):
    """Chi-square test of independence: statistic, p-value, degrees of freedom."""

    chi2: float
    p: float
    dof: int


class Shapiro(NamedTuple):
    """Shapiro-Wilk normality test: statistic ``W`` and p-value ``p``."""

    W: float
    p: float


@dataclass(frozen=True)
class SdPercentOfMean:
    """SD over repeated trials as a percentage of their mean, per group and overall.

    Attributes
    ----------
    per_group : pandas.Series or pandas.DataFrame
        100 * SD / mean for each group (one column per value when several values were given).
    overall : float or pandas.Series
        The mean of ``per_group`` over the groups (one per value), the way the dissertation
        summarises Table 3.3 "across both facets".
    """

    per_group: pd.Series | pd.DataFrame
    overall: float | pd.Series


# ----------------------------------------------------------------------------------------------
# Input checks (private)
# ----------------------------------------------------------------------------------------------


def _as_vector(x, name: str, min_n: int = 1) -> np.ndarray:
    """``x`` as a 1-D float array with no NaN/inf and at least ``min_n`` values, else InputError."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as err:
        raise InputError(f"{name}: cannot be read as numbers ({err})") from None
    if arr.ndim != 1:
        raise InputError(f"{name}: expected a 1-D sequence of numbers, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        raise InputError(f"{name}: {int(bad.sum())} of {arr.size} values are NaN or infinite")
    if arr.size < min_n:
        raise InputError(f"{name}: needs at least {min_n} values, got {arr.size}")
    return arr


def _as_pair(x, y, names: tuple[str, str], min_n: int) -> tuple[np.ndarray, np.ndarray]:
    """Two vectors of the same length (at least ``min_n``), else InputError."""
    a = _as_vector(x, names[0])
    b = _as_vector(y, names[1])
    if a.size != b.size:
        raise InputError(
            f"{names[0]} and {names[1]}: lengths differ ({a.size} vs {b.size}); they must be paired"
        )
    if a.size < min_n:
        raise InputError(f"{names[0]}, {names[1]}: need at least {min_n} pairs, got {a.size}")
    return a, b


def _check_variance(a: np.ndarray, b: np.ndarray, what: str) -> None:
    """Refuse a pair where either variable is constant: ``what`` (e.g. ``"Pearson r"``) is undefined."""
    for name, v in (("x", a), ("y", b)):
        if np.ptp(v) == 0:
            raise InputError(f"{name}: all values are equal (zero variance); {what} is undefined")


def _as_number(value, name: str, minimum: float | None = None, strict: bool = False) -> float:
    """A finite scalar, optionally >= (or > with ``strict``) ``minimum``, else InputError."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number, got {value!r}") from None
    if not np.isfinite(v):
        raise InputError(f"{name}: must be finite, got {v}")
    if minimum is not None and (v <= minimum if strict else v < minimum):
        relation = ">" if strict else ">="
        raise InputError(f"{name}: must be {relation} {minimum}, got {v}")
    return v


def _as_count(value, name: str, minimum: int) -> int:
    """An integer sample size >= ``minimum``, else InputError."""
    v = _as_number(value, name)
    if v != int(v) or v < minimum:
        raise InputError(f"{name}: must be an integer sample size >= {minimum}, got {value!r}")
    return int(v)


def _as_names(columns: str | Sequence[str]) -> list[str]:
    return [columns] if isinstance(columns, str) else list(columns)


def _check_frame(df, columns: Iterable[str], numeric: Iterable[str] = (), name: str = "df") -> pd.DataFrame:
    """``df`` is a DataFrame holding ``columns``; ``numeric`` ones are numbers; none has NaN."""
    if not isinstance(df, pd.DataFrame):
        raise InputError(f"{name}: expected a pandas DataFrame, got {type(df).__name__}")
    columns = list(dict.fromkeys(columns))
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise InputError(f"{name}: missing column(s) {missing}; it has {list(df.columns)}")
    for c in numeric:
        if not pd.api.types.is_numeric_dtype(df[c]) or pd.api.types.is_bool_dtype(df[c]):
            raise InputError(f"{name}[{c!r}]: must be numeric, got dtype {df[c].dtype}")
    for c in columns:
        n_nan = int(df[c].isna().sum())
        if n_nan:
            raise InputError(f"{name}[{c!r}]: {n_nan} of {len(df)} values are NaN")
    for c in numeric:
        n_inf = int((~np.isfinite(df[c].to_numpy(dtype=float))).sum())
        if n_inf:
            raise InputError(f"{name}[{c!r}]: {n_inf} of {len(df)} values are infinite")
    return df


def _check_complete_crossing(df, rows: str, cols: str, what: str) -> None:
    """Every level of ``rows`` appears exactly once with every level of ``cols``."""
    counts = pd.crosstab(df[rows], df[cols])
    if not (counts.to_numpy() == 1).all():
        bad = counts[(counts != 1).any(axis=1)].index.tolist()
        raise InputError(
            f"df: {what} must be complete and balanced: each {rows!r} needs exactly one row per "
            f"{cols!r} level; {rows!r} {bad[:5]}{' ...' if len(bad) > 5 else ''} do not"
        )


@contextmanager
def _pingouin_call():
    """Run pingouin at full precision and quietly; yields the module (imported here, on first use:
    it costs about 0.9 s, which processes that never test, such as the batch workers, do not pay).

    pingouin rounds CI95 to 2 decimals by default: switched off here. Deprecation warnings that
    pingouin 0.7's own code triggers in newer pandas (not the caller's doing, and noise in the
    notebooks' stored outputs) are silenced; every other warning passes through.
    """
    import pingouin as pg

    saved = dict(pg.options)
    for key in [k for k in pg.options if k.startswith("round.")]:
        del pg.options[key]
    pg.options["round"] = None
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", category=DeprecationWarning, module=r"pingouin(\.|$)")
            warnings.filterwarnings("ignore", category=FutureWarning, module=r"pingouin(\.|$)")
            yield pg
    finally:
        pg.options.clear()
        pg.options.update(saved)


def _no_nan_result(values: dict, what: str) -> None:
    bad = [k for k, v in values.items() if not np.all(np.isfinite(np.asarray(v, dtype=float)))]
    if bad:
        raise InputError(f"{what}: undefined for this input ({', '.join(bad)} came out NaN/inf)")


# ----------------------------------------------------------------------------------------------
# Repeatability
# ----------------------------------------------------------------------------------------------

#: pingouin >= 0.7 labels (McGraw & Wong: 1 = one-way, A = absolute agreement, C = consistency).
ICC_KINDS = ("ICC(1,1)", "ICC(A,1)", "ICC(C,1)", "ICC(1,k)", "ICC(A,k)", "ICC(C,k)")
#: Other spellings accepted: pingouin < 0.7 labels and Shrout & Fleiss' ICC(2,.)/ICC(3,.).
ICC_ALIASES = {
    "ICC1": "ICC(1,1)", "ICC2": "ICC(A,1)", "ICC3": "ICC(C,1)",
    "ICC1k": "ICC(1,k)", "ICC2k": "ICC(A,k)", "ICC3k": "ICC(C,k)",
    "ICC(2,1)": "ICC(A,1)", "ICC(3,1)": "ICC(C,1)", "ICC(2,k)": "ICC(A,k)", "ICC(3,k)": "ICC(C,k)",
}


def icc(df: pd.DataFrame, targets: str, raters: str, ratings: str, kind: str = "ICC(1,1)") -> ICCResult:
    """Intraclass correlation coefficient of long-format ratings (pingouin.intraclass_corr).

    The dissertation's test-retest repeatability (Chapter 3) is ICC(1,1): targets are the test
    positions, "raters" the repeated trials, ratings the measured variable.

    Parameters
    ----------
    df : pandas.DataFrame
        Long format, one row per (target, rater), complete and balanced, no NaN.
    targets, raters, ratings : str
        Column names: what is measured (>= 3 levels), who/which trial measures it (>= 2 levels),
        the numeric measurement.
    kind : str
        One of ``ICC_KINDS`` (pingouin >= 0.7 labels ``"ICC(1,1)"``, ``"ICC(A,1)"``,
        ``"ICC(C,1)"``, ``"ICC(1,k)"``, ``"ICC(A,k)"``, ``"ICC(C,k)"``) or an alias in
        ``ICC_ALIASES`` (``"ICC1"``..``"ICC3k"``, Shrout & Fleiss ``"ICC(2,1)"`` = ``"ICC(A,1)"``,
        ``"ICC(3,1)"`` = ``"ICC(C,1)"``, and their ``k`` forms).

    Returns
    -------
    ICCResult
        icc, ci95 (lower, upper) at full precision (pingouin's table rounds it to 2 decimals),
        p, F, df1, df2 and kind (pingouin's label).

    Raises
    ------
    InputError
        Unknown kind (the message lists the valid ones), missing columns, NaN, unbalanced or
        incomplete design, fewer than 3 targets or 2 raters, ratings with zero variance.

    Examples
    --------
    >>> import pandas as pd
    >>> from pfdea.stats import icc
    >>> df = pd.DataFrame({"position": [1, 1, 2, 2, 3, 3, 4, 4],
    ...                    "trial": [1, 2] * 4,
    ...                    "value": [1.0, 1.1, 2.0, 2.2, 3.1, 2.9, 4.0, 4.1]})
    >>> res = icc(df, "position", "trial", "value")
    >>> res.kind, round(res.icc, 3), res.df1, res.df2
    ('ICC(1,1)', 0.992, 3, 4)
    """
    if not isinstance(kind, str) or ICC_ALIASES.get(kind, kind) not in ICC_KINDS:
        raise InputError(
            f"kind: unknown ICC kind {kind!r}; valid kinds are {list(ICC_KINDS)} "
            f"(aliases {list(ICC_ALIASES)})"
        )
    label = ICC_ALIASES.get(kind, kind)
    _check_frame(df, [targets, raters, ratings], numeric=[ratings])
    n_targets, n_raters = df[targets].nunique(), df[raters].nunique()
    if n_targets < 3:
        raise InputError(f"df[{targets!r}]: ICC needs at least 3 targets, got {n_targets}")
    if n_raters < 2:
        raise InputError(f"df[{raters!r}]: ICC needs at least 2 raters/trials, got {n_raters}")
    _check_complete_crossing(df, targets, raters, "ICC ratings")
    if np.ptp(df[ratings].to_numpy(dtype=float)) == 0:
        raise InputError(f"df[{ratings!r}]: all ratings are equal (zero variance); ICC is undefined")
    if (df.groupby(targets)[ratings].agg(np.ptp) == 0).all():
        raise InputError(
            f"df[{ratings!r}]: every target's ratings are identical across raters (zero within-target "
            "variance): agreement is perfect but the ICC's F test and CI are undefined"
        )
    with _pingouin_call() as pg, np.errstate(divide="ignore", invalid="ignore"):
        table = pg.intraclass_corr(data=df, targets=targets, raters=raters, ratings=ratings)
    row = table.set_index("Type").loc[label]
    lower, upper = (float(v) for v in row["CI95"])
    out = ICCResult(
        icc=float(row["ICC"]), ci95=(lower, upper), p=float(row["pval"]), F=float(row["F"]),
        df1=int(row["df1"]), df2=int(row["df2"]), kind=label,
    )
    _no_nan_result({"icc": out.icc, "ci95": out.ci95, "p": out.p}, f"icc({label})")
    return out


def repeatability_sd(df: pd.DataFrame, group: str | Sequence[str], value: str | Sequence[str]):
    """Standard deviation over repeated trials within each group (e.g. test position).

    This is one cell of the dissertation's Tables 3.1/3.2: the SD of the three repeated trials at
    one test position. Sample SD, ``ddof=1`` (n - 1 in the denominator).

    Parameters
    ----------
    df : pandas.DataFrame
        One row per trial.
    group : str or list of str
        Column(s) naming the group (position, or e.g. ``["facet", "position"]``).
    value : str or list of str
        Numeric column(s) measured in each trial.

    Returns
    -------
    pandas.Series or pandas.DataFrame
        SD per group (groups in order of first appearance); a DataFrame with one column per value
        when ``value`` is a list.

    Raises
    ------
    InputError
        Missing columns, NaN, a group with fewer than 2 trials.

    Examples
    --------
    >>> import pandas as pd
    >>> from pfdea.stats import repeatability_sd
    >>> df = pd.DataFrame({"position": ["15_neutral"] * 3 + ["45_neutral"] * 3,
    ...                    "LM": [1.0, 1.5, 2.0, 4.0, 4.2, 4.4]})
    >>> repeatability_sd(df, "position", "LM").round(3).to_dict()
    {'15_neutral': 0.5, '45_neutral': 0.2}
    """
    groups, values = _as_names(group), _as_names(value)
    _check_frame(df, groups + values, numeric=values)
    grouped = df.groupby(groups, sort=False)[values]
    sizes = grouped.size()
    if (sizes < 2).any():
        few = sizes[sizes < 2].index.tolist()
        raise InputError(f"df: SD over trials needs >= 2 trials per group; {group!r} {few} have 1")
    sds = grouped.std(ddof=1)
    return sds[values[0]] if isinstance(value, str) else sds


def repeatability_summary(sds: pd.Series | pd.DataFrame) -> pd.Series | pd.DataFrame:
    """Mean and SD (ddof=1) of per-group SDs: the bottom two rows of Tables 3.1-3.3.

    Parameters
    ----------
    sds : pandas.Series or pandas.DataFrame
        Per-group SDs (or SD %), e.g. from :func:`repeatability_sd`; one column per variable.

    Returns
    -------
    pandas.Series or pandas.DataFrame
        Index ``["mean", "sd"]`` (columns kept for a DataFrame).

    Raises
    ------
    InputError
        NaN, fewer than 2 groups.

    Examples
    --------
    Table 3.1, patellofemoral AP column (0.23 and 0.17 in the table):

    >>> import pandas as pd
    >>> from pfdea.stats import repeatability_summary
    >>> repeatability_summary(pd.Series([0.41, 0.34, 0.09, 0.07])).round(2).to_dict()
    {'mean': 0.23, 'sd': 0.17}
    """
    if not isinstance(sds, (pd.Series, pd.DataFrame)):
        sds = pd.Series(_as_vector(sds, "sds"))
    frame = sds.to_frame() if isinstance(sds, pd.Series) else sds
    _check_frame(frame, list(frame.columns), numeric=list(frame.columns), name="sds")
    if len(frame) < 2:
        raise InputError(f"sds: mean and SD need at least 2 groups, got {len(frame)}")
    out = pd.DataFrame({"mean": frame.mean(), "sd": frame.std(ddof=1)}).T
    return out.iloc[:, 0].rename(sds.name) if isinstance(sds, pd.Series) else out


def sd_percent_of_mean(
    df: pd.DataFrame, group: str | Sequence[str], value: str | Sequence[str]
) -> SdPercentOfMean:
    """SD over repeated trials as a percentage of their mean, per group and overall (Table 3.3).

    ``100 * SD / mean`` in each group (SD with ``ddof=1``); ``overall`` is the mean of those
    percentages over the groups. With ``group=["facet", "position"]`` this gives the
    dissertation's "across both facets" figures (5.3 % area, 6.4 % mean and 6.8 % peak pressure).

    Parameters
    ----------
    df : pandas.DataFrame
        One row per trial.
    group : str or list of str
        Column(s) naming the group.
    value : str or list of str
        Numeric column(s) of a positive quantity (area, pressure).

    Returns
    -------
    SdPercentOfMean
        ``per_group`` (Series, or DataFrame for several values) and ``overall``.

    Raises
    ------
    InputError
        Missing columns, NaN, a group with fewer than 2 trials, a group mean <= 0 (a percentage
        of a non-positive mean is meaningless).

    Examples
    --------
    >>> import pandas as pd
    >>> from pfdea.stats import sd_percent_of_mean
    >>> df = pd.DataFrame({"position": ["a"] * 3 + ["b"] * 3,
    ...                    "area": [90.0, 100.0, 110.0, 195.0, 200.0, 205.0]})
    >>> res = sd_percent_of_mean(df, "position", "area")
    >>> res.per_group.round(2).to_dict(), round(res.overall, 2)
    ({'a': 10.0, 'b': 2.5}, 6.25)
    """
    sds = repeatability_sd(df, group, value)
    values = _as_names(value)
    means = df.groupby(_as_names(group), sort=False)[values].mean()
    means = means[values[0]] if isinstance(value, str) else means
    if (np.asarray(means) <= 0).any():
        raise InputError(f"df[{value!r}]: SD % of the mean needs positive group means; some are <= 0")
    percent = 100.0 * sds / means
    overall = float(percent.mean()) if isinstance(percent, pd.Series) else percent.mean()
    return SdPercentOfMean(per_group=percent, overall=overall)


# ----------------------------------------------------------------------------------------------
# Agreement and correlation
# ----------------------------------------------------------------------------------------------


def pearson(x, y) -> Pearson:
    """Pearson correlation and its two-sided p-value (scipy.stats.pearsonr).

    Parameters
    ----------
    x, y : array_like
        Paired values, same length, at least 3 pairs, no NaN, neither constant.

    Returns
    -------
    Pearson
        ``(r, p)``.

    Raises
    ------
    InputError
        NaN, fewer than 3 pairs, lengths differ, zero variance in x or y (r undefined).

    Examples
    --------
    >>> from pfdea.stats import pearson
    >>> r, p = pearson([1, 2, 3, 4], [2.0, 4.1, 5.9, 8.0])
    >>> round(r, 4), p < 0.001
    (0.9995, True)
    """
    a, b = _as_pair(x, y, ("x", "y"), min_n=3)
    _check_variance(a, b, "Pearson r")
    res = sps.pearsonr(a, b)
    return Pearson(r=float(res.statistic), p=float(res.pvalue))


def bland_altman(model, reference) -> BlandAltman:
    """Bland-Altman agreement of a model against a reference measurement.

    difference = model - reference; bias = mean difference; sd = SD of the differences
    (``ddof=1``); limits of agreement = bias -/+ 1.96 sd.

    Parameters
    ----------
    model, reference : array_like
        Paired values, same length, at least 2 pairs, no NaN.

    Returns
    -------
    BlandAltman
        ``(bias, sd, lower, upper, n)``.

    Raises
    ------
    InputError
        NaN, fewer than 2 pairs, lengths differ.

    Examples
    --------
    >>> from pfdea.stats import bland_altman
    >>> ba = bland_altman([2.0, 3.0, 4.0], [1.0, 3.0, 2.0])
    >>> ba.bias, ba.sd, round(ba.lower, 2), round(ba.upper, 2), ba.n
    (1.0, 1.0, -0.96, 2.96, 3)
    """
    m, r = _as_pair(model, reference, ("model", "reference"), min_n=2)
    diff = m - r
    bias, sd = float(np.mean(diff)), float(np.std(diff, ddof=1))
    return BlandAltman(bias=bias, sd=sd, lower=bias - 1.96 * sd, upper=bias + 1.96 * sd, n=int(diff.size))


# ----------------------------------------------------------------------------------------------
# Effect sizes and group tests
# ----------------------------------------------------------------------------------------------


def cohens_d(m1, s1, m2, s2, n1=None, n2=None) -> float:
    """Cohen's d of two groups from their means and SDs: ``(m1 - m2) / denominator``.

    * without ``n1``, ``n2``: denominator ``sqrt((s1**2 + s2**2) / 2)``, the root mean square of
      the two SDs. This is what the dissertation's Table 5.4 used (it reproduces all six values).
    * with ``n1`` and ``n2``: the pooled SD
      ``sqrt(((n1 - 1) s1**2 + (n2 - 1) s2**2) / (n1 + n2 - 2))``, as :func:`cohens_d_samples`.

    Parameters
    ----------
    m1, s1, m2, s2 : float
        Means and SDs (``ddof=1``, >= 0, not both 0) of group 1 and group 2.
    n1, n2 : int, optional
        Group sizes (>= 2), both or neither.

    Returns
    -------
    float
        Positive when group 1 has the larger mean.

    Raises
    ------
    InputError
        Non-finite numbers, negative SDs, both SDs zero, only one of n1/n2, n < 2.

    Examples
    --------
    Table 5.4, lateral facet mean stress (control 3.25 (1.68), OA 2.05 (1.01); d = 0.87):

    >>> from pfdea.stats import cohens_d
    >>> round(cohens_d(3.25, 1.68, 2.05, 1.01), 2)
    0.87
    >>> round(cohens_d(3.25, 1.68, 2.05, 1.01, n1=6, n2=5), 2)
    0.84
    """
    m1, m2 = _as_number(m1, "m1"), _as_number(m2, "m2")
    s1, s2 = _as_number(s1, "s1", minimum=0), _as_number(s2, "s2", minimum=0)
    if (n1 is None) != (n2 is None):
        raise InputError("n1, n2: give both group sizes (pooled SD) or neither (RMS of the SDs)")
    if n1 is None:
        denominator = np.sqrt((s1**2 + s2**2) / 2.0)
    else:
        n1, n2 = _as_count(n1, "n1", 2), _as_count(n2, "n2", 2)
        denominator = np.sqrt(((n1 - 1) * s1**2 + (n2 - 1) * s2**2) / (n1 + n2 - 2))
    if denominator == 0:
        raise InputError("s1, s2: both SDs are 0; Cohen's d is undefined")
    return float((m1 - m2) / denominator)


def cohens_d_samples(x, y) -> float:
    """Cohen's d of two independent samples with the pooled SD (pingouin.compute_effsize).

    Parameters
    ----------
    x, y : array_like
        The two samples (>= 2 values each, no NaN, not both constant).

    Returns
    -------
    float
        ``(mean(x) - mean(y)) / pooled SD``.

    Raises
    ------
    InputError
        NaN, fewer than 2 values in a sample, zero pooled variance.

    Examples
    --------
    >>> from pfdea.stats import cohens_d_samples
    >>> round(cohens_d_samples([1.0, 2.0, 3.0, 4.0], [2.0, 3.0, 5.0, 6.5]), 3)
    -0.96
    """
    a, b = _as_vector(x, "x", min_n=2), _as_vector(y, "y", min_n=2)
    if np.ptp(a) == 0 and np.ptp(b) == 0:
        raise InputError("x, y: both samples are constant (zero pooled SD); Cohen's d is undefined")
    import pingouin as pg

    return float(pg.compute_effsize(a, b, paired=False, eftype="cohen"))


def ttest_from_summary(m1, s1, n1, m2, s2, n2) -> float:
    """Two-sided p of the pooled-variance t test from group summaries (scipy ttest_ind_from_stats).

    For two groups this p equals that of a one-way ANOVA (F = t**2), which is how the dissertation
    compared its groups (Tables 5.2 and 5.3, SPSS).

    Parameters
    ----------
    m1, s1, n1, m2, s2, n2 : float, float, int
        Mean, SD (``ddof=1``) and size (>= 2) of each group; the SDs not both zero.

    Returns
    -------
    float
        Two-sided p-value.

    Raises
    ------
    InputError
        Non-finite numbers, negative SDs, both SDs zero, n < 2.

    Examples
    --------
    Table 5.3, WOMAC total, control 0.7 (1.8) n=6 vs OA 6.6 (4.7) n=5; the table reports 0.021,
    the rounded summaries give 0.019:

    >>> from pfdea.stats import ttest_from_summary
    >>> round(ttest_from_summary(0.7, 1.8, 6, 6.6, 4.7, 5), 3)
    0.019
    """
    m1, m2 = _as_number(m1, "m1"), _as_number(m2, "m2")
    s1, s2 = _as_number(s1, "s1", minimum=0), _as_number(s2, "s2", minimum=0)
    n1, n2 = _as_count(n1, "n1", 2), _as_count(n2, "n2", 2)
    if s1 == 0 and s2 == 0:
        raise InputError("s1, s2: both SDs are 0; the t test is undefined")
    res = sps.ttest_ind_from_stats(m1, s1, n1, m2, s2, n2, equal_var=True)
    return float(res.pvalue)


def chi2_from_counts(table, correction: bool = False) -> Chi2Result:
    """Pearson chi-square test of independence from a contingency table of counts.

    scipy.stats.chi2_contingency underneath. The default is ``correction=False`` (no Yates
    continuity correction), unlike scipy's default: the dissertation's statistics come from SPSS,
    whose "Pearson Chi-Square" row is uncorrected, and only that reproduces Table 5.2's sex
    p = 0.819 (Yates gives p = 1.0 for that 2 x 2 table). ``correction=True`` applies Yates'
    correction to 2 x 2 tables (scipy's rule).

    Parameters
    ----------
    table : array_like
        2-D table of non-negative integer counts, at least 2 x 2, no empty row or column.
    correction : bool
        Yates' continuity correction for 2 x 2 tables.

    Returns
    -------
    Chi2Result
        ``(chi2, p, dof)``.

    Raises
    ------
    InputError
        Not 2-D, smaller than 2 x 2, NaN, negative or non-integer counts, an all-zero row/column.

    Examples
    --------
    Table 5.2, female: 2 of 6 controls, 2 of 5 OA (p = 0.819):

    >>> from pfdea.stats import chi2_from_counts
    >>> chi2, p, dof = chi2_from_counts([[2, 4], [2, 3]])
    >>> round(chi2, 4), round(p, 3), dof
    (0.0524, 0.819, 1)
    """
    try:
        counts = np.asarray(table, dtype=float)
    except (TypeError, ValueError) as err:
        raise InputError(f"table: cannot be read as counts ({err})") from None
    if counts.ndim != 2 or min(counts.shape) < 2:
        raise InputError(f"table: expected a 2-D table of at least 2 x 2 counts, got shape {counts.shape}")
    if not np.isfinite(counts).all():
        raise InputError(f"table: {int((~np.isfinite(counts)).sum())} entries are NaN or infinite")
    if (counts < 0).any() or (counts != np.round(counts)).any():
        raise InputError("table: counts must be non-negative integers")
    if (counts.sum(axis=0) == 0).any() or (counts.sum(axis=1) == 0).any():
        raise InputError("table: a row or column is all zeros (expected frequency 0)")
    res = sps.chi2_contingency(counts, correction=bool(correction))
    return Chi2Result(chi2=float(res.statistic), p=float(res.pvalue), dof=int(res.dof))


def shapiro(x) -> Shapiro:
    """Shapiro-Wilk test of normality (scipy.stats.shapiro).

    Parameters
    ----------
    x : array_like
        At least 3 values, no NaN, not all equal.

    Returns
    -------
    Shapiro
        ``(W, p)``; a small p means the data are unlikely to be normal.

    Raises
    ------
    InputError
        NaN, fewer than 3 values, zero range.

    Examples
    --------
    >>> from pfdea.stats import shapiro
    >>> W, p = shapiro([2.1, 2.5, 2.9, 3.0, 3.4, 3.8, 4.4])
    >>> round(W, 3), p > 0.05
    (0.985, True)
    """
    a = _as_vector(x, "x", min_n=3)
    if np.ptp(a) == 0:
        raise InputError("x: all values are equal (zero range); Shapiro-Wilk is undefined")
    res = sps.shapiro(a)
    return Shapiro(W=float(res.statistic), p=float(res.pvalue))


def log_transform(x):
    """Natural logarithm of strictly positive data (the dissertation's normalising transform).

    Parameters
    ----------
    x : array_like, pandas.Series or pandas.DataFrame
        Values > 0, no NaN. pandas objects keep their index and columns.

    Returns
    -------
    numpy.ndarray or pandas object
        ``ln(x)``, same shape and type.

    Raises
    ------
    InputError
        NaN or infinite values, or values <= 0 (the message gives how many).

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.stats import log_transform
    >>> np.round(log_transform([1.0, np.e, 10.0]), 4)
    array([0.    , 1.    , 2.3026])
    """
    is_pandas = isinstance(x, (pd.Series, pd.DataFrame))
    try:
        values = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as err:
        raise InputError(f"x: cannot be read as numbers ({err})") from None
    n_nan = int((~np.isfinite(values)).sum())
    if n_nan:
        raise InputError(f"x: {n_nan} of {values.size} values are NaN or infinite")
    n_bad = int((values <= 0).sum())
    if n_bad:
        raise InputError(f"x: {n_bad} of {values.size} values are <= 0; the log needs positive values")
    return np.log(x.astype(float)) if is_pandas else np.log(values)


# ----------------------------------------------------------------------------------------------
# Mixed (group x time) ANOVA, Aim 3
# ----------------------------------------------------------------------------------------------


def _check_mixed_design(df, dv: str, within: str, between: str, subject: str) -> None:
    _check_frame(df, [dv, within, between, subject], numeric=[dv])
    groups_per_subject = df.groupby(subject)[between].nunique()
    if (groups_per_subject > 1).any():
        bad = groups_per_subject[groups_per_subject > 1].index.tolist()
        raise InputError(f"df[{between!r}]: subjects {bad[:5]} belong to more than one group")
    for col, minimum in ((within, 2), (between, 2)):
        if df[col].nunique() < minimum:
            raise InputError(f"df[{col!r}]: needs at least {minimum} levels, got {df[col].nunique()}")
    sizes = df.groupby(between)[subject].nunique()
    if (sizes < 2).any():
        raise InputError(f"df[{between!r}]: each group needs at least 2 subjects, got {sizes.to_dict()}")
    _check_complete_crossing(df, subject, within, "the repeated measure")
    if np.ptp(df[dv].to_numpy(dtype=float)) == 0:
        raise InputError(f"df[{dv!r}]: all values are equal (zero variance); the ANOVA is undefined")


def mixed_anova(df: pd.DataFrame, dv: str, within: str, between: str, subject: str) -> pd.DataFrame:
    """Mixed-design (between x within) ANOVA, e.g. Aim 3's 2 groups x 5 loading-response points.

    pingouin.mixed_anova underneath, at full precision. The design must be complete: every
    subject in one group, measured once at every level of ``within`` (pingouin would otherwise
    drop incomplete subjects silently).

    Parameters
    ----------
    df : pandas.DataFrame
        Long format, one row per (subject, within level).
    dv, within, between, subject : str
        Column names: the numeric outcome, the repeated factor (time), the group, the subject id.

    Returns
    -------
    pandas.DataFrame
        pingouin's table: rows ``between``, ``within``, ``"Interaction"``; columns ``Source, SS,
        DF1, DF2, MS, F, p_unc, np2, eps`` (pingouin 0.7 names), plus sphericity-corrected
        columns when pingouin adds them.

    Raises
    ------
    InputError
        Missing columns, NaN, non-numeric dv, a subject in two groups, an incomplete or
        unbalanced repeated measure, fewer than 2 levels/subjects, zero variance.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> from pfdea.stats import mixed_anova
    >>> rng = np.random.default_rng(0)
    >>> df = pd.DataFrame({"subject": np.repeat(np.arange(8), 5),
    ...                    "group": np.repeat(["control", "OA"], 20),
    ...                    "time": np.tile([0, 25, 50, 75, 100], 8)})
    >>> df["stress"] = 3 + 0.01 * df["time"] + rng.normal(0, 0.3, len(df))
    >>> table = mixed_anova(df, dv="stress", within="time", between="group", subject="subject")
    >>> table["Source"].tolist(), table["DF1"].tolist(), table["DF2"].tolist()
    (['group', 'time', 'Interaction'], [1, 4, 4], [6, 24, 24])
    """
    _check_mixed_design(df, dv, within, between, subject)
    with _pingouin_call() as pg:
        return pg.mixed_anova(data=df, dv=dv, within=within, between=between, subject=subject)


#: p-value adjustments accepted by :func:`posthoc` (pingouin's names).
PADJUST_METHODS = ("none", "bonf", "sidak", "holm", "fdr_bh", "fdr_by")


def posthoc(
    df: pd.DataFrame, dv: str, within: str, between: str, subject: str, padjust: str = "bonf"
) -> pd.DataFrame:
    """Post hoc pairwise t tests of a mixed design (pingouin.pairwise_tests).

    Rows: paired tests between every two ``within`` levels (all subjects), the ``between``
    groups compared on subject means, and the groups compared at each ``within`` level
    (``Contrast`` = ``"<within> * <between>"``). ``p_corr`` is adjusted with ``padjust`` within
    each block. Between-group tests use pingouin's ``correction="auto"``: Student's t for equal
    group sizes, Welch's for unequal ones.

    Parameters
    ----------
    df : pandas.DataFrame
        Long format, complete design as for :func:`mixed_anova`.
    dv, within, between, subject : str
        Column names.
    padjust : str
        One of ``PADJUST_METHODS``; default Bonferroni (SPSS's usual post hoc choice).

    Returns
    -------
    pandas.DataFrame
        pingouin's table (``Contrast, <within>, A, B, Paired, Parametric, T, dof, alternative,
        p_unc, p_corr, p_adjust, BF10, hedges``), full precision.

    Raises
    ------
    InputError
        As :func:`mixed_anova`, and an unknown ``padjust``.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> from pfdea.stats import posthoc
    >>> rng = np.random.default_rng(0)
    >>> df = pd.DataFrame({"subject": np.repeat(np.arange(8), 5),
    ...                    "group": np.repeat(["control", "OA"], 20),
    ...                    "time": np.tile([0, 25, 50, 75, 100], 8)})
    >>> df["stress"] = 3 + 0.01 * df["time"] + rng.normal(0, 0.3, len(df))
    >>> table = posthoc(df, dv="stress", within="time", between="group", subject="subject")
    >>> table["Contrast"].value_counts().to_dict()
    {'time': 10, 'time * group': 5, 'group': 1}
    """
    if padjust not in PADJUST_METHODS:
        raise InputError(f"padjust: unknown method {padjust!r}; valid: {list(PADJUST_METHODS)}")
    _check_mixed_design(df, dv, within, between, subject)
    with _pingouin_call() as pg:
        return pg.pairwise_tests(
            data=df, dv=dv, within=within, between=between, subject=subject, padjust=padjust
        )


# ----------------------------------------------------------------------------------------------
# Associations of per-subject tables (issue 24): correlation with CIs, partial correlation,
# covariate-adjusted regression, multiple-comparison corrections
# ----------------------------------------------------------------------------------------------

#: Correlation methods of :func:`correlation` and :func:`partial_correlation`.
CORRELATION_METHODS = ("pearson", "spearman")
#: Multiple-comparison corrections of :func:`adjust_pvalues` (statsmodels' names): Holm's step-down
#: family-wise correction and Benjamini-Hochberg's false discovery rate.
CORRECTION_METHODS = ("holm", "fdr_bh", "bonferroni", "none")


class Correlation(NamedTuple):
    """A correlation coefficient with its 95 % CI (Fisher z), two-sided p and number of pairs."""

    r: float
    ci_low: float
    ci_high: float
    p: float
    n: int
    method: str


def _method(method: str, valid, name: str = "method") -> str:
    if method not in valid:
        raise InputError(f"{name}: unknown {method!r}; valid are {list(valid)}")
    return method


def correlation(x, y, method: str = "pearson") -> Correlation:
    """Pearson or Spearman correlation with its 95 % confidence interval (pingouin.corr).

    The CI is Fisher's z interval ``tanh(atanh(r) -/+ 1.96 / sqrt(n - 3))`` (pingouin's, computed
    here at full precision), for Spearman's rho the same transform of rho, as pingouin does.

    Parameters
    ----------
    x, y : array_like
        Paired values, same length, at least 4 pairs (the CI needs n > 3), no NaN, neither constant.
    method : {"pearson", "spearman"}

    Returns
    -------
    Correlation
        ``(r, ci_low, ci_high, p, n, method)``.

    Raises
    ------
    InputError
        Unknown method, NaN, fewer than 4 pairs, lengths differ, zero variance.

    Examples
    --------
    >>> from pfdea.stats import correlation
    >>> c = correlation([1, 2, 3, 4, 5, 6], [1.2, 1.9, 3.4, 3.9, 5.3, 5.8])
    >>> round(c.r, 3), round(c.ci_low, 3), round(c.ci_high, 3), c.n
    (0.991, 0.92, 0.999, 6)
    """
    _method(method, CORRELATION_METHODS)
    a, b = _as_pair(x, y, ("x", "y"), min_n=4)
    _check_variance(a, b, "the correlation")
    with _pingouin_call() as pg, warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Sample size is too small to estimate power", category=UserWarning)
        res = pg.corr(a, b, method=method)          # (pingouin's own power column is not used)
    r = float(res["r"].iloc[0])
    _no_nan_result({"r": r}, "correlation")
    lo, hi = _fisher_ci(r, a.size)
    return Correlation(r=r, ci_low=lo, ci_high=hi, p=float(res["p_val"].iloc[0]), n=int(a.size), method=method)


def _fisher_ci(r: float, n_eff: float) -> tuple[float, float]:
    """95 % CI of a correlation by Fisher's z: ``tanh(atanh(r) -/+ z_.975 / sqrt(n_eff - 3))``, at full
    precision (pingouin's own CI95 is rounded to 6 decimals whatever its options say)."""
    if abs(r) >= 1:
        return float(r), float(r)
    half = sps.norm.ppf(0.975) / np.sqrt(n_eff - 3)
    z = np.arctanh(r)
    return float(np.tanh(z - half)), float(np.tanh(z + half))


def _covariate_frame(df, columns: list[str], name: str = "df") -> pd.DataFrame:
    """Numeric covariates as they are; text/categorical/bool ones as 0/1 dummies (first level dropped)."""
    out = []
    for c in columns:
        col = df[c]
        if pd.api.types.is_bool_dtype(col) or not pd.api.types.is_numeric_dtype(col):
            dummies = pd.get_dummies(col.astype(str), prefix=c, drop_first=True, dtype=float)
            if dummies.shape[1] == 0:
                raise InputError(f"{name}[{c!r}]: a covariate with one level only ({col.iloc[0]!r}) adjusts nothing")
            out.append(dummies)
        else:
            out.append(col.astype(float).to_frame(c))
    return pd.concat(out, axis=1) if out else pd.DataFrame(index=df.index)


def partial_correlation(df: pd.DataFrame, x: str, y: str, covariates: Sequence[str],
                        method: str = "pearson") -> Correlation:
    """Correlation of two columns adjusted for covariates (pingouin.partial_corr).

    Text, categorical or boolean covariates (sex, group) enter as 0/1 indicator columns. The
    partial r is the correlation of the residuals of ``x`` and ``y`` after regressing each on the
    covariates; p uses ``n - 2 - k`` degrees of freedom (k covariate columns) and the Fisher z CI
    ``n - k`` pairs, as pingouin does.

    Parameters
    ----------
    df : pandas.DataFrame
        One row per subject.
    x, y : str
        Numeric columns.
    covariates : sequence of str
        Columns to adjust for (at least one).
    method : {"pearson", "spearman"}

    Returns
    -------
    Correlation

    Raises
    ------
    InputError
        Missing columns, NaN, non-numeric x/y, no covariates, too few subjects (n must exceed
        k + 3), a constant column.

    Examples
    --------
    >>> import pandas as pd
    >>> from pfdea.stats import partial_correlation
    >>> df = pd.DataFrame({"stress": [2.1, 2.9, 3.2, 3.8, 4.1, 5.0, 5.2, 6.1],
    ...                    "pain": [0, 1, 1, 2, 2, 3, 4, 4],
    ...                    "age": [60, 66, 61, 70, 65, 72, 68, 75]})
    >>> c = partial_correlation(df, "stress", "pain", ["age"])
    >>> round(c.r, 3), c.n
    (0.929, 8)
    """
    _method(method, CORRELATION_METHODS)
    covariates = _as_names(covariates)
    if not covariates:
        raise InputError("covariates: give at least one column (without covariates use correlation())")
    if x in covariates or y in covariates or x == y:
        raise InputError(f"x, y, covariates: {x!r}, {y!r} and {covariates} must be different columns")
    _check_frame(df, [x, y, *covariates], numeric=[x, y])
    cov = _covariate_frame(df, covariates)
    n, k = len(df), cov.shape[1]
    if n < k + 4:
        raise InputError(f"df: a partial correlation with {k} covariate column(s) needs at least {k + 4} rows, got {n}")
    for c in [x, y, *cov.columns]:
        values = df[c] if c in (x, y) else cov[c]
        if np.ptp(values.to_numpy(dtype=float)) == 0:
            raise InputError(f"df[{c!r}]: constant column; the partial correlation is undefined")
    data = pd.concat([df[[x, y]].astype(float).reset_index(drop=True), cov.reset_index(drop=True)], axis=1)
    with _pingouin_call() as pg:
        res = pg.partial_corr(data=data, x=x, y=y, covar=list(cov.columns), method=method)
    r = float(res["r"].iloc[0])
    _no_nan_result({"r": r}, "partial_correlation")
    lo, hi = _fisher_ci(r, n - k)
    return Correlation(r=r, ci_low=lo, ci_high=hi, p=float(res["p_val"].iloc[0]), n=n, method=method)


@dataclass(frozen=True)
class Regression:
    """An ordinary least-squares fit (statsmodels OLS).

    Attributes
    ----------
    coefficients : pandas.DataFrame
        One row per term (``"Intercept"``, the predictor, each covariate column): ``term, estimate,
        se, t, p, ci_low, ci_high`` (95 %).
    n : int
        Rows fitted.
    r_squared, adj_r_squared : float
    residual_sd : float
        sqrt of the residual mean square.
    """

    coefficients: pd.DataFrame
    n: int
    r_squared: float
    adj_r_squared: float
    residual_sd: float

    def term(self, name: str) -> pd.Series:
        """The row of one term."""
        rows = self.coefficients[self.coefficients.term == name]
        if rows.empty:
            raise InputError(f"term: no term {name!r}; terms are {self.coefficients.term.tolist()}")
        return rows.iloc[0]


#: Covariance estimators of :func:`regression` (statsmodels' names): the classical one, or White's
#: heteroscedasticity-consistent ones (HC3: MacKinnon and White 1985, for small samples).
COV_TYPES = ("nonrobust", "HC0", "HC1", "HC2", "HC3")


def regression(df: pd.DataFrame, y: str, x: str | Sequence[str], covariates: Sequence[str] = (),
               alpha: float = 0.05, cov_type: str = "nonrobust") -> Regression:
    """Linear regression of ``y`` on predictor(s) ``x`` adjusting for ``covariates`` (statsmodels OLS).

    Text, categorical or boolean covariates (sex, group) enter as 0/1 indicator columns named
    ``<column>_<level>`` (first level in sorted order is the reference).

    Parameters
    ----------
    df : pandas.DataFrame
        One row per subject.
    y : str
        Numeric outcome.
    x : str or sequence of str
        Numeric predictor(s).
    covariates : sequence of str
        Adjustment columns (numeric, or text/categorical: dummies).
    alpha : float
        ``1 - alpha`` confidence intervals (default 95 %).
    cov_type : str
        One of :data:`COV_TYPES`: ``"nonrobust"`` (constant residual variance) or a
        heteroscedasticity-consistent estimator (``"HC3"`` where the noise grows with the mean,
        e.g. count scores).

    Returns
    -------
    Regression

    Raises
    ------
    InputError
        Missing columns, NaN, non-numeric ``y``/``x``, no residual degrees of freedom, a design
        matrix of deficient rank (e.g. a covariate that equals a predictor).

    Examples
    --------
    >>> import pandas as pd
    >>> from pfdea.stats import regression
    >>> df = pd.DataFrame({"severity": [0.0, 0.5, 1.0, 1.5, 2.0, 2.5],
    ...                    "womac": [0.2, 2.1, 3.8, 6.2, 8.1, 9.7],
    ...                    "sex": ["f", "m", "f", "m", "f", "m"]})
    >>> fit = regression(df, "womac", "severity", ["sex"])
    >>> fit.coefficients.term.tolist(), round(float(fit.term("severity").estimate), 3)
    (['Intercept', 'severity', 'sex_m'], 3.875)
    """
    from statsmodels.regression.linear_model import OLS

    xs, covariates = _as_names(x), _as_names(covariates)
    _method(cov_type, COV_TYPES, "cov_type")
    alpha = _as_number(alpha, "alpha", minimum=0, strict=True)
    if alpha >= 1:
        raise InputError(f"alpha: must be in (0, 1), got {alpha}")
    _check_frame(df, [y, *xs, *covariates], numeric=[y, *xs])
    design = pd.concat([df[xs].astype(float), _covariate_frame(df, covariates)], axis=1)
    design.insert(0, "Intercept", 1.0)
    n, p = design.shape
    if n <= p:
        raise InputError(f"df: {n} rows cannot fit {p} coefficients ({list(design.columns)}); need more rows")
    if np.linalg.matrix_rank(design.to_numpy(dtype=float)) < p:
        raise InputError(f"df: the design matrix {list(design.columns)} is rank-deficient "
                         "(a constant or duplicated predictor/covariate)")
    fit = OLS(df[y].astype(float).to_numpy(), design.to_numpy(dtype=float)).fit(cov_type=cov_type)
    ci = np.asarray(fit.conf_int(alpha))
    table = pd.DataFrame({"term": list(design.columns), "estimate": fit.params, "se": fit.bse,
                          "t": fit.tvalues, "p": fit.pvalues, "ci_low": ci[:, 0], "ci_high": ci[:, 1]})
    return Regression(coefficients=table, n=int(n), r_squared=float(fit.rsquared),
                      adj_r_squared=float(fit.rsquared_adj), residual_sd=float(np.sqrt(fit.scale)))


def adjust_pvalues(p, method: str = "holm") -> np.ndarray:
    """p-values adjusted for multiple comparisons (statsmodels.stats.multitest.multipletests).

    ``"holm"``: Holm's step-down family-wise error correction; ``"fdr_bh"``: Benjamini and
    Hochberg's false discovery rate; ``"bonferroni"``; ``"none"`` returns them unchanged.

    Parameters
    ----------
    p : array_like
        p-values in [0, 1], no NaN.
    method : str
        One of :data:`CORRECTION_METHODS`.

    Returns
    -------
    numpy.ndarray
        Adjusted p-values in the input order (reject where <= the level).

    Raises
    ------
    InputError
        Unknown method, NaN, values outside [0, 1], an empty input.

    Examples
    --------
    >>> from pfdea.stats import adjust_pvalues
    >>> adjust_pvalues([0.01, 0.04, 0.03], "holm").round(3).tolist()
    [0.03, 0.06, 0.06]
    >>> adjust_pvalues([0.01, 0.04, 0.03], "fdr_bh").round(3).tolist()
    [0.03, 0.04, 0.04]
    """
    from statsmodels.stats.multitest import multipletests

    _method(method, CORRECTION_METHODS)
    values = _as_vector(p, "p", min_n=1)
    if ((values < 0) | (values > 1)).any():
        raise InputError(f"p: {int(((values < 0) | (values > 1)).sum())} values are outside [0, 1]")
    if method == "none":
        return values.copy()
    return np.asarray(multipletests(values, method=method)[1], dtype=float)


def association_table(df: pd.DataFrame, predictors: Sequence[str], outcomes: Sequence[str],
                      method: str = "pearson", covariates: Sequence[str] = (),
                      corrections: Sequence[str] = ("holm", "fdr_bh")) -> pd.DataFrame:
    """Every predictor x outcome correlation of a per-subject table, with CIs and corrected p.

    One row per pair: ``predictor, outcome, method, n, r, ci_low, ci_high, p`` (from
    :func:`correlation`, or :func:`partial_correlation` when ``covariates`` are given) and one
    ``p_<correction>`` column per correction, applied over all the pairs of the table (one family).

    Parameters
    ----------
    df : pandas.DataFrame
        One row per subject.
    predictors, outcomes : sequence of str
        Numeric columns (e.g. facet stress metrics, clinical scores).
    method : {"pearson", "spearman"}
    covariates : sequence of str
        Adjust each pair for these columns (partial correlation).
    corrections : sequence of str
        Methods of :func:`adjust_pvalues`.

    Returns
    -------
    pandas.DataFrame

    Examples
    --------
    >>> import pandas as pd
    >>> from pfdea.stats import association_table
    >>> df = pd.DataFrame({"stress": [1.0, 2.0, 3.0, 4.0, 5.0], "pain": [0, 1, 1, 3, 4],
    ...                    "adls": [70, 66, 68, 60, 58]})
    >>> t = association_table(df, ["stress"], ["pain", "adls"])
    >>> t[["outcome", "r", "p_holm"]].round(3).values.tolist()
    [['pain', 0.962, 0.018], ['adls', -0.916, 0.029]]
    """
    for c in corrections:
        _method(c, CORRECTION_METHODS, "corrections")
    predictors, outcomes, covariates = _as_names(predictors), _as_names(outcomes), _as_names(covariates)
    if not predictors or not outcomes:
        raise InputError("predictors, outcomes: give at least one column each")
    rows = []
    for pred in predictors:
        for out in outcomes:
            c = (partial_correlation(df, pred, out, covariates, method) if covariates
                 else correlation(_check_frame(df, [pred, out], numeric=[pred, out])[pred],
                                  df[out], method))
            rows.append({"predictor": pred, "outcome": out, "method": method, "n": c.n, "r": c.r,
                         "ci_low": c.ci_low, "ci_high": c.ci_high, "p": c.p})
    table = pd.DataFrame(rows)
    for c in corrections:
        table[f"p_{c}"] = adjust_pvalues(table.p, c)
    if covariates:
        table["covariates"] = ", ".join(covariates)
    return table


# ----------------------------------------------------------------------------------------------
# Sample size and power (issue 24): exact noncentral t and F; Fisher's z or the exact
# distribution of r for correlations
# ----------------------------------------------------------------------------------------------

#: Designs of :func:`power` and :func:`sample_size`.
POWER_KINDS = ("two_sample", "correlation", "anova")
#: ANOVA designs: one-way; the between-subjects (group) effect, the within (time) effect or the
#: group x time interaction of a mixed design with ``n_measures`` repeated measures correlated ``rho``.
ANOVA_DESIGNS = ("one_way", "mixed_between", "mixed_within", "mixed_interaction")
#: Methods for the correlation: the exact distribution of the sample r of a bivariate normal
#: (Fisher 1915; G*Power's "exact" test), the default, or Fisher's z normal approximation.
CORRELATION_POWER_METHODS = ("fisher_z", "exact")


def f_from_eta_squared(eta_squared) -> float:
    """Cohen's f of an ANOVA effect from (partial) eta squared: ``sqrt(eta2 / (1 - eta2))``.

    Examples
    --------
    >>> from pfdea.stats import f_from_eta_squared
    >>> round(f_from_eta_squared(0.0588), 3)      # Cohen's "medium" f = 0.25
    0.25
    """
    e = _as_number(eta_squared, "eta_squared", minimum=0, strict=True)
    if e >= 1:
        raise InputError(f"eta_squared: must be in (0, 1), got {e}")
    return float(np.sqrt(e / (1 - e)))


def _power_options(kind, alpha, alternative, options) -> dict:
    _method(kind, POWER_KINDS, "kind")
    alpha = _as_number(alpha, "alpha", minimum=0, strict=True)
    if alpha >= 1:
        raise InputError(f"alpha: must be in (0, 1), got {alpha}")
    _method(alternative, ("two-sided", "larger"), "alternative")
    valid = {"two_sample": {"ratio"},
             "correlation": {"method"},
             "anova": {"k_groups", "design", "n_measures", "rho", "epsilon", "effect_measure"}}[kind]
    unknown = sorted(set(options) - valid)
    if unknown:
        raise InputError(f"{kind}: unknown option(s) {unknown}; valid are {sorted(valid)}")
    out = {"alpha": alpha, "alternative": alternative, **options}
    if kind == "two_sample":
        out["ratio"] = _as_number(options.get("ratio", 1.0), "ratio", minimum=0, strict=True)
    elif kind == "correlation":
        out["method"] = _method(options.get("method", "exact"), CORRELATION_POWER_METHODS)
    else:
        if alternative != "two-sided":
            raise InputError("alternative: the F test of an ANOVA has one form; leave 'two-sided'")
        out["k_groups"] = _as_count(options.get("k_groups", 2), "k_groups", 2)
        out["design"] = _method(options.get("design", "one_way"), ANOVA_DESIGNS, "design")
        out["n_measures"] = _as_count(options.get("n_measures", 1), "n_measures", 1)
        rho = _as_number(options.get("rho", 0.5), "rho")
        if not -1 < rho < 1:
            raise InputError(f"rho: the correlation among repeated measures must be in (-1, 1), got {rho}")
        out["rho"] = rho
        eps = _as_number(options.get("epsilon", 1.0), "epsilon", minimum=0, strict=True)
        if eps > 1:
            raise InputError(f"epsilon: the sphericity correction must be in (0, 1], got {eps}")
        out["epsilon"] = eps
        out["effect_measure"] = _method(options.get("effect_measure", "f"), ("f", "eta_squared"), "effect_measure")
        if out["design"] != "one_way" and out["n_measures"] < 2:
            raise InputError(f"n_measures: a {out['design']} design needs at least 2 repeated measures")
    return out


def _exact_r_power(rho: float, n: int, alpha: float, two_sided: bool) -> float:
    """P(reject H0: rho = 0) of the t test of r when the sample comes from a bivariate normal with
    correlation ``rho``: the exact density of r (Hotelling 1953's hypergeometric form) integrated
    beyond the critical r of the null t distribution."""
    from scipy import integrate, special

    df = n - 2
    tc = sps.t.ppf(1 - alpha / 2 if two_sided else 1 - alpha, df)
    rc = tc / np.sqrt(tc ** 2 + df)
    log_c = (np.log(n - 2) + special.gammaln(n - 1) - 0.5 * np.log(2 * np.pi) - special.gammaln(n - 0.5)
             + (n - 1) / 2 * np.log1p(-rho ** 2))

    def density(r):
        return np.exp(log_c + (n - 4) / 2 * np.log1p(-r ** 2) - (n - 1.5) * np.log1p(-rho * r)) \
            * special.hyp2f1(0.5, 0.5, n - 0.5, (1 + rho * r) / 2)

    upper = integrate.quad(density, rc, 1, epsabs=1e-12, limit=200)[0]
    lower = integrate.quad(density, -1, -rc, epsabs=1e-12, limit=200)[0] if two_sided else 0.0
    return float(min(1.0, upper + lower))


def _nct_tail(tc: float, df: float, nc: float) -> float:
    """P(T' > tc) of the noncentral t, from whichever of scipy's sf / cdf is defined."""
    p = sps.nct.sf(tc, df, nc)
    if not np.isfinite(p):
        p = 1.0 - sps.nct.cdf(tc, df, nc)
    if not np.isfinite(p):
        raise InputError(f"power: the noncentral t (df {df:g}, nc {nc:.3g}) could not be evaluated")
    return float(p)


def _power(effect: float, n: int, kind: str, o: dict) -> float:
    """Power for one (effect, n) after checks; n per group (two_sample, anova) or in all (correlation)."""
    alpha, two_sided = o["alpha"], o["alternative"] == "two-sided"
    if kind == "two_sample":
        n1, n2 = n, n * o["ratio"]
        df = n1 + n2 - 2
        nc = effect * np.sqrt(n1 * n2 / (n1 + n2))
        tc = sps.t.ppf(1 - alpha / 2 if two_sided else 1 - alpha, df)
        major = _nct_tail(tc, df, nc)
        # the other tail (d >= 0 here): P(T' < -tc) = P(T' > tc | -nc); scipy's nct returns NaN for
        # some far-tail values, where the tail is below 1e-15 anyway
        minor = float(np.nan_to_num(sps.nct.sf(tc, df, -nc), nan=0.0)) if two_sided else 0.0
        return float(min(1.0, major + minor))
    if kind == "correlation":
        if o["method"] == "exact":
            return _exact_r_power(effect, n, alpha, two_sided)
        z, zc = np.arctanh(effect) * np.sqrt(n - 3), sps.norm.ppf(1 - alpha / 2 if two_sided else 1 - alpha)
        return float(sps.norm.sf(zc - z) + (sps.norm.cdf(-zc - z) if two_sided else 0.0))
    f = f_from_eta_squared(effect) if o["effect_measure"] == "eta_squared" and effect > 0 else effect
    k, m, rho, eps, design = o["k_groups"], o["n_measures"], o["rho"], o["epsilon"], o["design"]
    total = n * k
    if design == "one_way":
        lam, df1, df2 = f ** 2 * total, k - 1, total - k
    elif design == "mixed_between":
        lam, df1, df2 = f ** 2 * total * m / (1 + (m - 1) * rho), k - 1, total - k
    else:
        lam = f ** 2 * total * m * eps / (1 - rho)
        df1 = ((m - 1) if design == "mixed_within" else (k - 1) * (m - 1)) * eps
        df2 = (total - k) * (m - 1) * eps
    fc = sps.f.ppf(1 - alpha, df1, df2)
    if lam == 0:                     # scipy's ncf is wrong at nc = 0 (gave -0.95 for alpha 0.05)
        return float(alpha)
    p = float(sps.ncf.sf(fc, df1, df2, lam))
    if not 0 <= p <= 1:
        raise InputError(f"power: the noncentral F (df {df1:g}, {df2:g}, nc {lam:.3g}) could not be evaluated")
    return p


def _check_effect(effect, kind: str, o: dict) -> float:
    e = _as_number(effect, "effect")
    if kind == "correlation" and not -1 < e < 1:
        raise InputError(f"effect: a correlation must be in (-1, 1), got {e}")
    if kind == "anova":
        if e < 0 or (o["effect_measure"] == "eta_squared" and e >= 1):
            raise InputError(f"effect: Cohen's f must be >= 0 (eta squared in [0, 1)), got {e}")
    if kind == "two_sample":
        e = abs(e) if o["alternative"] == "two-sided" else e
    if kind == "correlation" and o["alternative"] == "two-sided":
        e = abs(e)
    return e


def _min_n(kind: str, o: dict) -> int:
    if kind == "correlation":
        return 4
    return 2


def power(effect, n, kind: str = "two_sample", alpha: float = 0.05, alternative: str = "two-sided",
          **options) -> float:
    """Statistical power of a test of ``effect`` with ``n`` subjects (exact noncentral distributions).

    * ``"two_sample"``: Student's two-sample t test of Cohen's d, ``n`` per group (``ratio``: the
      second group has ``ratio * n``); power from the noncentral t with ``nc = d sqrt(n1 n2 /
      (n1 + n2))``, both tails.
    * ``"correlation"``: the test of r = 0, ``n`` pairs in all; ``method="exact"`` (default): the
      exact density of the sample r of a bivariate normal with correlation r integrated beyond the
      critical r of the t test (n = 782, 84, 29 for r = 0.1, 0.3, 0.5 at power 0.8: Cohen's Table
      3.4.1 prints 783, 85, 28); ``"fisher_z"``: ``atanh(r) sqrt(n - 3)`` against the normal
      (783, 85, 30).
    * ``"anova"``: the F test of Cohen's f (``effect_measure="eta_squared"`` to give eta squared),
      ``n`` per group of ``k_groups``; ``design="one_way"``: ``lambda = f**2 N``;
      ``"mixed_between"``: the group effect of a mixed design with ``n_measures`` repeated measures
      correlated ``rho``, ``lambda = f**2 N m / (1 + (m - 1) rho)``; ``"mixed_within"`` and
      ``"mixed_interaction"``: ``lambda = f**2 N m eps / (1 - rho)`` with df scaled by the sphericity
      correction ``epsilon`` (the noncentrality of G*Power 3, Faul et al. 2007).

    Parameters
    ----------
    effect : float
        d, r, or f (eta squared).
    n : int
        Per group (two_sample, anova) or in all (correlation).
    kind : {"two_sample", "correlation", "anova"}
    alpha : float
        Significance level.
    alternative : {"two-sided", "larger"}
        Not for ANOVA.
    **options
        ``ratio`` (two_sample); ``method`` (correlation); ``k_groups``, ``design``,
        ``n_measures``, ``rho``, ``epsilon``, ``effect_measure`` (anova).

    Returns
    -------
    float
        Probability of rejecting H0.

    Raises
    ------
    InputError
        Unknown kind, option or method; an effect out of range; n too small (2 per group, 4 pairs).

    Examples
    --------
    >>> from pfdea.stats import power
    >>> round(power(0.5, 64), 3), round(power(0.3, 84, "correlation"), 3)
    (0.801, 0.8)
    >>> round(power(0.25, 64, "anova", k_groups=2), 3)
    0.801
    """
    o = _power_options(kind, alpha, alternative, options)
    e = _check_effect(effect, kind, o)
    n = _as_count(n, "n", _min_n(kind, o))
    return _power(e, n, kind, o)


def sample_size(effect, kind: str = "two_sample", alpha: float = 0.05, power: float = 0.8,
                alternative: str = "two-sided", max_n: int = 10_000_000, **options) -> int:
    """Smallest n whose power (:func:`power`) reaches ``power``: per group for ``"two_sample"`` and
    ``"anova"``, in all for ``"correlation"``.

    Checked against Cohen (1988) Tables 2.4.1 (d) and 3.4.1 (r) and statsmodels' power classes
    (``tests/test_power.py``). Power is computed with exact noncentral t / F distributions, so for
    d = 0.2 this gives 394 per group where Cohen's table, from an approximation, prints 393.

    Parameters
    ----------
    effect : float
        d, r or f (eta squared with ``effect_measure="eta_squared"``); not 0.
    kind, alpha, alternative, **options
        As :func:`power`.
    power : float
        Target power, in (alpha, 1).
    max_n : int
        Give up (InputError) beyond this n.

    Returns
    -------
    int

    Raises
    ------
    InputError
        As :func:`power`; a zero effect; a target that ``max_n`` does not reach.

    Examples
    --------
    >>> from pfdea.stats import sample_size
    >>> sample_size(0.5), sample_size(0.8), sample_size(0.3, "correlation")
    (64, 26, 84)
    >>> sample_size(0.1, "anova", effect_measure="eta_squared", k_groups=2)
    37
    """
    o = _power_options(kind, alpha, alternative, options)
    e = _check_effect(effect, kind, o)
    target = _as_number(power, "power", minimum=0, strict=True)
    if not o["alpha"] < target < 1:
        raise InputError(f"power: must be between alpha ({o['alpha']}) and 1, got {target}")
    if e == 0 or (kind != "anova" and e < 0):
        raise InputError(f"effect: {effect!r} cannot be detected (zero, or against the one-sided alternative)")
    lo = _min_n(kind, o)
    if _power(e, lo, kind, o) >= target:
        return lo
    hi = lo
    while _power(e, hi, kind, o) < target:     # power rises with n: bracket, then bisect
        lo, hi = hi, hi * 2
        if hi > max_n:
            raise InputError(f"effect: {effect!r} needs more than max_n = {max_n} subjects for power {target}")
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if _power(e, mid, kind, o) < target else (lo, mid)
    return int(hi)


def power_curve(effect, n_values, kind: str = "two_sample", alpha: float = 0.05, **options) -> pd.DataFrame:
    """Power at each n of ``n_values`` (a table for a power-versus-n figure): columns ``n, power``.

    Examples
    --------
    >>> from pfdea.stats import power_curve
    >>> power_curve(0.8, [10, 26, 40]).round(3).values.tolist()
    [[10.0, 0.395], [26.0, 0.807], [40.0, 0.942]]
    """
    ns = _as_vector(n_values, "n_values", min_n=1)
    return pd.DataFrame({"n": ns.astype(int), "power": [power(effect, int(n), kind, alpha, **options) for n in ns]})
