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
    "BlandAltman",
    "Chi2Result",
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
    for name, v in (("x", a), ("y", b)):
        if np.ptp(v) == 0:
            raise InputError(f"{name}: all values are equal (zero variance); Pearson r is undefined")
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
