"""The dissertation's own tables as data, and the logic that compares recomputed statistics with them.

Every numeric table of the Gustafson (2017) dissertation is transcribed, as printed, into a tidy CSV
shipped as package data in ``pfdea/data/dissertation/`` (``data/raw/dissertation`` in the repository
links there; see the README for pages and column meanings), so a regular ``pip install`` finds them. Numbers are
stored with exactly the digits printed, so that :func:`printed_decimals` can recover the precision of
each reported value and :func:`compare_reported` can judge a recomputation against the rounding of
the published number.

Examples
--------
>>> from pfdea.datasets import dissertation_table
>>> t = dissertation_table("4.2")
>>> t.loc[(t.position == "0_neutral") & (t.facet == "lateral"), "dea_peak_mpa"].item()
1.1
"""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import pandas as pd

from importlib import resources
from pathlib import Path

from pfdea.errors import InputError


__all__ = ["data_path", "DISSERTATION_DIR", "TABLE_FILES", "list_dissertation_tables", "read_table_text",
           "dissertation_table", "printed_decimals", "reported_from_table", "compare_reported",
           "lateral_medial_ratios", "SECTION_TABLES", "section_tables", "recompute_repeatability",
           "recompute_validation", "recompute_cohort", "print_resolution", "rounding_envelope", "pearson_p_from_r",
           "KNOWN_DIFFERENCES", "all_reported", "published_comparison"]


def data_path(*parts: str) -> Path:
    """Path of a file or folder shipped with pfdea as package data (``pfdea/data/...``).

    Found through :mod:`importlib.resources`, so it works for an editable install, a wheel and a
    source checkout alike.

    Parameters
    ----------
    *parts : str
        Path components below ``pfdea/data``, e.g. ``("dissertation", "table_4.1.csv")``.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    InputError
        If nothing of that name is shipped.

    Examples
    --------
    >>> from pfdea.datasets import data_path
    >>> data_path("dissertation", "table_4.1.csv").name
    'table_4.1.csv'
    """
    root = resources.files("pfdea") / "data"
    target = root.joinpath(*parts) if parts else root
    path = Path(str(target))
    if not path.exists():
        raise InputError(f"pfdea data: {'/'.join(parts)} is not shipped with this installation "
                         f"(looked in {root})")
    return path


#: Folder holding the transcribed tables (package data).
DISSERTATION_DIR = data_path("dissertation")

#: Table name -> CSV file name inside :data:`DISSERTATION_DIR`.
TABLE_FILES = {
    "3.1": "table_3.1.csv",
    "3.2": "table_3.2.csv",
    "3.3": "table_3.3.csv",
    "4.1": "table_4.1.csv",
    "4.2": "table_4.2.csv",
    "5.1": "table_5.1.csv",
    "5.2": "table_5.2.csv",
    "5.3": "table_5.3.csv",
    "5.4": "table_5.4.csv",
    "D.1": "table_D.1.csv",
    "C": "table_C.csv",
    "reported": "reported_statistics.csv",
}

# Columns that are identifiers and must stay text (e.g. subject "04", not the integer 4).
_TEXT_COLUMNS = ("position", "position_label", "subject_id", "quantity", "comparator", "p_comparator",
                 "unit", "quote", "page_or_section")
_BOOL_COLUMNS = ("significant", "double_dagger", "recomputable")


def list_dissertation_tables() -> list[str]:
    """Names accepted by :func:`dissertation_table`, in the dissertation's order.

    Returns
    -------
    list of str
        ``["3.1", "3.2", "3.3", "4.1", "4.2", "5.1", "5.2", "5.3", "5.4", "D.1", "C", "reported"]``;
        ``"C"`` is the Appendix C correlation table, ``"reported"`` the statistics quoted in the
        running text.

    Examples
    --------
    >>> from pfdea.datasets import list_dissertation_tables
    >>> list_dissertation_tables()[:3]
    ['3.1', '3.2', '3.3']
    """
    return list(TABLE_FILES)


def _table_path(name: str):
    key = str(name).strip()
    if key.lower().startswith("table"):
        key = key[5:].strip(" _")
    if key.lower() == "d.1":
        key = "D.1"
    if key.lower() == "c":
        key = "C"
    if key not in TABLE_FILES:
        raise InputError(f"dissertation_table: unknown table {name!r}; valid names are "
                         f"{', '.join(TABLE_FILES)}")
    path = DISSERTATION_DIR / TABLE_FILES[key]
    if not path.exists():
        raise InputError(f"dissertation_table: {path} is missing (the transcribed tables belong in "
                         f"pfdea/data/dissertation/)")
    return key, path


def read_table_text(name: str) -> pd.DataFrame:
    """The CSV exactly as written, every cell a string (empty cells as empty strings)."""
    _, path = _table_path(name)
    return pd.read_csv(path, dtype=str, keep_default_na=False)


def dissertation_table(name: str) -> pd.DataFrame:
    """One transcribed table of the dissertation as a tidy DataFrame.

    Parameters
    ----------
    name : str
        ``"3.1"`` ... ``"5.4"``, ``"D.1"``, ``"C"`` (Appendix C correlation table) or ``"reported"``
        (statistics quoted in the running text). A ``"Table "`` prefix is accepted.

    Returns
    -------
    pandas.DataFrame
        Numeric columns as floats (integers where the column holds only integers), identifiers such
        as ``position`` and ``subject_id`` as text, flags as bool. For ``"reported"`` a ``decimals``
        column (digits printed after the decimal point) is added.

    Raises
    ------
    InputError
        If the name is unknown (the message lists the valid names) or the CSV is missing.

    Examples
    --------
    >>> from pfdea.datasets import dissertation_table
    >>> float(dissertation_table("5.4").set_index("measure").loc["lateral_mean_stress", "cohens_d"])
    0.87
    >>> dissertation_table("D.1").subject_id.iloc[0]
    '04'
    >>> rep = dissertation_table("reported").set_index("quantity")
    >>> row = rep.loc["overall_sd_percent_contact_area"]
    >>> float(row.value), int(row.decimals), row.comparator
    (5.3, 1, '=')
    """
    key, _ = _table_path(name)
    text = read_table_text(key)
    out = pd.DataFrame(index=text.index)
    for col in text.columns:
        s = text[col]
        if col in _TEXT_COLUMNS:
            out[col] = s
        elif col in _BOOL_COLUMNS:
            bad = ~s.isin(["True", "False"])
            if bad.any():
                raise InputError(f"{TABLE_FILES[key]}: column {col!r} must be True/False, got "
                                 f"{sorted(set(s[bad]))}")
            out[col] = s == "True"
        else:
            num = pd.to_numeric(s.replace("", np.nan), errors="coerce")
            if num.notna().sum() == (s != "").sum():  # every non-empty cell is a number
                if num.notna().all() and (num == num.round()).all() and not s.str.contains(r"\.").any():
                    num = num.astype(int)
                out[col] = num
            else:
                out[col] = s
    if key == "reported":
        out["decimals"] = _decimals(text["value"])
    return out


def _decimals(strings: pd.Series) -> pd.Series:
    """Digits after the decimal point in each printed number ('0.40' -> 2, '.40' -> 2, '9' -> 0)."""
    return strings.str.extract(r"\.(\d+)$")[0].str.len().fillna(0).astype(int)


def printed_decimals(name: str, column: str) -> pd.Series:
    """Number of decimals with which each value of a table column was printed in the dissertation.

    Parameters
    ----------
    name : str
        Table name, as for :func:`dissertation_table`.
    column : str
        A numeric column of that table.

    Returns
    -------
    pandas.Series of int
        Aligned with the rows of ``dissertation_table(name)``; 0 for empty cells.

    Examples
    --------
    >>> from pfdea.datasets import printed_decimals
    >>> printed_decimals("C", "p").tolist()
    [3, 3, 3, 3, 2, 3, 3, 3, 2]
    """
    text = read_table_text(name)
    if column not in text.columns:
        raise InputError(f"printed_decimals: table {name!r} has no column {column!r}; columns are "
                         f"{', '.join(text.columns)}")
    return _decimals(text[column])


def reported_from_table(name: str, value_column: str, key_columns: list[str], prefix: str,
                        rows: pd.Series | None = None, comparator_column: str | None = None
                        ) -> pd.DataFrame:
    """Turn published table values into the ``quantity, value, decimals, comparator`` frame.

    The quantity of each row is ``prefix`` followed by its key columns joined with ``_``, so
    recomputed values can be keyed the same way and passed to :func:`compare_reported`.

    Parameters
    ----------
    name : str
        Table name, as for :func:`dissertation_table`.
    value_column : str
        Column holding the reported value.
    key_columns : list of str
        Columns that, joined, make each quantity's name unique.
    prefix : str
        Prepended to every quantity (e.g. ``"t3.1_mean_"``).
    rows : boolean Series, optional
        Which rows of the table to keep (default all).
    comparator_column : str, optional
        Column holding ``"="``/``"<"`` per row (e.g. ``"p_comparator"`` of Table C).

    Returns
    -------
    pandas.DataFrame
        Columns ``quantity, value, decimals, comparator, source``.

    Examples
    --------
    >>> from pfdea.datasets import reported_from_table
    >>> rep = reported_from_table("5.4", "cohens_d", ["measure"], "t5.4_d_")
    >>> rep.quantity.iloc[0], float(rep.value.iloc[0]), int(rep.decimals.iloc[0])
    ('t5.4_d_lateral_mean_stress', 0.87, 2)
    """
    table = dissertation_table(name)
    for col in [value_column, *key_columns] + ([comparator_column] if comparator_column else []):
        if col not in table.columns:
            raise InputError(f"reported_from_table: table {name!r} has no column {col!r}")
    decimals = printed_decimals(name, value_column)
    keep = pd.Series(True, index=table.index) if rows is None else rows.reindex(table.index).fillna(False)
    keep = keep.astype(bool)
    keys = table[key_columns].astype(str).agg("_".join, axis=1)
    comp = table[comparator_column] if comparator_column else pd.Series("=", index=table.index)
    label = "Appendix C" if name == "C" else f"Table {name}"
    return pd.DataFrame({
        "quantity": (prefix + keys)[keep].to_numpy(),
        "value": table[value_column][keep].astype(float).to_numpy(),
        "decimals": decimals[keep].to_numpy(),
        "comparator": comp[keep].to_numpy(),
        "source": label,
    })


def compare_reported(recomputed: Mapping[str, float], reported: pd.DataFrame,
                     notes: Mapping[str, str] | None = None,
                     envelope: pd.DataFrame | None = None) -> pd.DataFrame:
    """Side-by-side table of reported vs recomputed values, judged against the reported rounding.

    A value *reproduces* when ``|recomputed - reported| <= 0.5 * 10**-decimals`` (half a unit in the
    last printed digit); a reported ``"< x"`` (e.g. ``p < 0.001``) reproduces when the recomputed
    value is below ``x``, and ``"> x"`` when above.

    Parameters
    ----------
    recomputed : mapping of str to float
        Quantity name -> recomputed value. Every name must be in ``reported.quantity``.
    reported : pandas.DataFrame
        Columns ``quantity``, ``value``, ``decimals``; optional ``comparator`` (default ``"="``)
        and ``source`` (e.g. ``dissertation_table("reported")`` or :func:`reported_from_table`).
    notes : mapping of str to str, optional
        Quantity -> reason it does not reproduce (or any remark); shown in a ``note`` column.
    envelope : pandas.DataFrame, optional
        ``quantity, low, high`` from :func:`rounding_envelope`. Adds ``low, high`` and
        ``within_input_rounding``: the reported value lies in ``[low - tolerance, high +
        tolerance]`` (for ``"< x"``: ``low < x``), i.e. the difference can come from the rounding
        of the table's inputs alone.

    Returns
    -------
    pandas.DataFrame
        One row per recomputed quantity, in ``reported`` order: ``quantity, source, comparator,
        reported, recomputed, difference, tolerance, reproduces`` (then ``low, high,
        within_input_rounding`` with an envelope), ``note``.

    Raises
    ------
    InputError
        If a recomputed name is not among the reported quantities, a recomputed value is not a
        finite number, or a required column is missing.

    Examples
    --------
    >>> import pandas as pd
    >>> from pfdea.datasets import compare_reported
    >>> rep = pd.DataFrame({"quantity": ["r", "p"], "value": [0.40, 0.001], "decimals": [2, 3],
    ...                     "comparator": ["=", "<"]})
    >>> compare_reported({"r": 0.4049, "p": 0.0004}, rep)[["quantity", "reproduces"]].values.tolist()
    [['r', True], ['p', True]]
    """
    for col in ("quantity", "value", "decimals"):
        if col not in reported.columns:
            raise InputError(f"compare_reported: reported table lacks column {col!r}")
    if reported.quantity.duplicated().any():
        dup = sorted(set(reported.quantity[reported.quantity.duplicated()]))
        raise InputError(f"compare_reported: duplicated reported quantities {dup}")
    unknown = sorted(set(recomputed) - set(reported.quantity))
    if unknown:
        raise InputError(f"compare_reported: recomputed quantities not in the reported table: {unknown}")
    bad = [k for k, v in recomputed.items() if not np.isfinite(float(v))]
    if bad:
        raise InputError(f"compare_reported: recomputed values are not finite numbers: {bad}")
    rep = reported[reported.quantity.isin(list(recomputed))].copy()
    comp = rep["comparator"] if "comparator" in rep.columns else pd.Series("=", index=rep.index)
    value = rep["value"].astype(float)
    got = rep["quantity"].map(lambda q: float(recomputed[q]))
    tol = 0.5 * 10.0 ** (-rep["decimals"].astype(float))
    eps = 1e-9
    ok = np.where(comp == "<", got < value,
                  np.where(comp == ">", got > value, (got - value).abs() <= tol + eps))
    notes = dict(notes or {})
    if "source" in rep.columns:
        source = rep["source"]
    elif "page_or_section" in rep.columns:
        source = rep["page_or_section"]
    else:
        source = pd.Series("", index=rep.index)
    out = pd.DataFrame({
        "quantity": rep["quantity"].to_numpy(),
        "source": source.to_numpy(),
        "comparator": comp.to_numpy(),
        "reported": value.to_numpy(),
        "recomputed": got.to_numpy(),
        "difference": (got - value).to_numpy(),
        "tolerance": tol.to_numpy(),
        "reproduces": ok.astype(bool),
    })
    if envelope is not None:
        env = envelope.set_index("quantity")
        missing = sorted(set(out.quantity) - set(env.index))
        if missing:
            raise InputError(f"compare_reported: envelope lacks quantities {missing}")
        low = out.quantity.map(env["low"]).astype(float)
        high = out.quantity.map(env["high"]).astype(float)
        inside = np.where(out.comparator == "<", low < out.reported,
                          np.where(out.comparator == ">", high > out.reported,
                                   (out.reported >= low - out.tolerance - eps)
                                   & (out.reported <= high + out.tolerance + eps)))
        out["low"], out["high"] = low.to_numpy(), high.to_numpy()
        out["within_input_rounding"] = inside.astype(bool) | out.reproduces
    out["note"] = out.quantity.map(lambda q: notes.get(q, "")).to_numpy()
    return out


def lateral_medial_ratios(table: pd.DataFrame) -> pd.DataFrame:
    """Lateral / medial facet ratios of mean and peak stress per position (Tables 4.1/4.2, Fig. 4.16).

    Parameters
    ----------
    table : pandas.DataFrame
        Rows of ``dissertation_table("4.1")`` or ``("4.2")``: one row per position and facet, with
        ``exp_mean_mpa, dea_mean_mpa, exp_peak_mpa, dea_peak_mpa``.

    Returns
    -------
    pandas.DataFrame
        One row per (specimen, position), in table order, with ``exp_mean_ratio, dea_mean_ratio,
        exp_peak_ratio, dea_peak_ratio``.

    Raises
    ------
    InputError
        If a position lacks a lateral or medial row, or a medial stress is not positive.

    Examples
    --------
    >>> from pfdea.datasets import dissertation_table, lateral_medial_ratios
    >>> r = lateral_medial_ratios(dissertation_table("4.2"))
    >>> round(float(r.set_index("position").loc["0_neutral", "exp_mean_ratio"]), 3)
    1.355
    """
    cols = ["exp_mean_mpa", "dea_mean_mpa", "exp_peak_mpa", "dea_peak_mpa"]
    need = {"specimen", "position", "facet", *cols}
    if not need.issubset(table.columns):
        raise InputError(f"lateral_medial_ratios: table lacks columns {sorted(need - set(table.columns))}")
    keys = ["specimen", "position"]
    lat = table[table.facet == "lateral"].set_index(keys)[cols]
    med = table[table.facet == "medial"].set_index(keys)[cols]
    if not lat.index.equals(med.index) or lat.index.duplicated().any():
        raise InputError("lateral_medial_ratios: every position needs exactly one lateral and one "
                         "medial row, in the same order")
    if (med <= 0).to_numpy().any():
        raise InputError("lateral_medial_ratios: medial stresses must be positive to form a ratio")
    ratio = lat / med
    ratio.columns = [c.replace("_mpa", "_ratio") for c in cols]
    return ratio.reset_index()


# ----------------------------------------------------------------------------------------------
# Recomputing the dissertation's statistics from its own tables (notebook 00)
# ----------------------------------------------------------------------------------------------

#: Which published tables each recomputation reads (keyword argument -> table name).
SECTION_TABLES = {
    "repeatability": {"t31": "3.1", "t32": "3.2", "t33": "3.3"},
    "validation": {"t41": "4.1", "t42": "4.2"},
    "cohort": {"t51": "5.1", "t52": "5.2", "t53": "5.3", "t54": "5.4", "d1": "D.1"},
}

_ROTATION_TEXT = {("tibiofemoral", "varus_valgus"): "mean_sd_tf_varus_valgus_deg",
                  ("tibiofemoral", "internal_external"): "mean_sd_tf_internal_external_deg",
                  ("patellofemoral", "spin"): "mean_sd_pf_spin_deg",
                  ("patellofemoral", "tilt"): "mean_sd_pf_tilt_deg",
                  ("tibiofemoral", "flexion"): "mean_sd_tf_flexion_deg",
                  ("patellofemoral", "flexion"): "mean_sd_pf_flexion_deg"}


def section_tables(section: str) -> dict[str, pd.DataFrame]:
    """The published tables one recomputation needs, keyed by its keyword arguments.

    Parameters
    ----------
    section : {"repeatability", "validation", "cohort"}

    Returns
    -------
    dict of str to pandas.DataFrame

    Examples
    --------
    >>> from pfdea.datasets import section_tables
    >>> sorted(section_tables("validation"))
    ['t41', 't42']
    """
    if section not in SECTION_TABLES:
        raise InputError(f"section: unknown {section!r}; valid are {', '.join(SECTION_TABLES)}")
    return {arg: dissertation_table(name) for arg, name in SECTION_TABLES[section].items()}


def recompute_repeatability(t31: pd.DataFrame, t32: pd.DataFrame, t33: pd.DataFrame) -> dict[str, float]:
    """Recompute the summary rows of Tables 3.1-3.3 and the repeatability figures of section 3.1.3.

    Mean and SD (ddof=1) of the per-position SDs via :func:`pfdea.stats.repeatability_summary`;
    the "across both facets" percentages (5.3 / 6.4 / 6.8 %) as the mean over both facets and all
    four positions of Table 3.3; the largest facet mean of Table 3.3 (chapter 6: "< 9 %").

    Parameters
    ----------
    t31, t32, t33 : pandas.DataFrame
        ``dissertation_table("3.1")``, ``("3.2")``, ``("3.3")`` (or perturbed copies).

    Returns
    -------
    dict of str to float
        Keyed like :func:`reported_from_table` (``t3.1_mean_<joint>_<direction>``, ...) and like the
        ``quantity`` column of ``dissertation_table("reported")``.

    Examples
    --------
    >>> from pfdea.datasets import recompute_repeatability, section_tables
    >>> out = recompute_repeatability(**section_tables("repeatability"))
    >>> round(out["overall_sd_percent_contact_area"], 4)
    5.2875
    """
    from pfdea import stats

    out: dict[str, float] = {}
    for name, t, keys, col in (("3.1", t31, ["joint", "direction"], "trial_sd_mm"),
                               ("3.2", t32, ["joint", "rotation"], "trial_sd_deg"),
                               ("3.3", t33, ["facet", "measure"], "sd_percent_of_mean")):
        pos = t[t.row_type == "position"]
        wide = pos.set_index(["position", *keys])[col].unstack(keys)
        summary = stats.repeatability_summary(wide)
        for row in ("mean", "sd"):
            for key, value in summary.loc[row].items():
                out[f"t{name}_{row}_{'_'.join(key)}"] = float(value)
        if name == "3.2":
            for key, quantity in _ROTATION_TEXT.items():
                out[quantity] = float(summary.loc["mean", key])
        if name == "3.3":
            for measure, value in pos.groupby("measure")[col].mean().items():
                out[f"overall_sd_percent_{measure}"] = float(value)
            out["max_facet_mean_sd_percent"] = float(summary.loc["mean"].max())
    return out


def recompute_validation(t41: pd.DataFrame, t42: pd.DataFrame) -> dict[str, float]:
    """Recompute the section 4.1.2 statistics and Appendix C from Tables 4.1 and 4.2.

    Per specimen: the ranges of each facet/metric/method quoted in the text; Pearson r and p of
    DEA vs experiment per facet (mean, peak); the lateral/medial ratios of mean and peak stress,
    their Pearson r and p, and the Bland-Altman bias and 95 % limits (difference = DEA -
    experiment, :func:`pfdea.stats.bland_altman`). Across specimens: the mean of the four biases
    (-0.16 in 4.1.3), the span of specimen 2's limits (-0.40 to 0.64 in 4.1.3), and Appendix C's r/p of the ratios (the "total" rows with
    the 20 tabulated positions, not the 23 of Appendix C).

    Parameters
    ----------
    t41, t42 : pandas.DataFrame
        ``dissertation_table("4.1")`` and ``("4.2")`` (or perturbed copies).

    Returns
    -------
    dict of str to float

    Examples
    --------
    >>> from pfdea.datasets import recompute_validation, section_tables
    >>> out = recompute_validation(**section_tables("validation"))
    >>> round(out["spec2_lateral_peak_pearson_r"], 3)
    0.898
    """
    from pfdea import stats

    out: dict[str, float] = {}
    ratios = []
    for spec, t in ((1, t41), (2, t42)):
        for facet in ("lateral", "medial"):
            f = t[t.facet == facet]
            for metric in ("mean", "peak"):
                exp, dea = f[f"exp_{metric}_mpa"], f[f"dea_{metric}_mpa"]
                for src, v in (("exp", exp), ("dea", dea)):
                    out[f"spec{spec}_{facet}_{metric}_{src}_min_mpa"] = float(v.min())
                    out[f"spec{spec}_{facet}_{metric}_{src}_max_mpa"] = float(v.max())
                r, p = stats.pearson(exp, dea)
                out[f"spec{spec}_{facet}_{metric}_pearson_r"] = r
                out[f"spec{spec}_{facet}_{metric}_pearson_p"] = p
        rat = lateral_medial_ratios(t)
        ratios.append(rat)
        for metric in ("mean", "peak"):
            exp, dea = rat[f"exp_{metric}_ratio"], rat[f"dea_{metric}_ratio"]
            r, p = stats.pearson(exp, dea)
            out[f"spec{spec}_ratio_{metric}_pearson_r"] = out[f"C_r_specimen_{spec}_{metric}_stress"] = r
            out[f"spec{spec}_ratio_{metric}_pearson_p"] = out[f"C_p_specimen_{spec}_{metric}_stress"] = p
            ba = stats.bland_altman(dea, exp)
            out[f"spec{spec}_ratio_{metric}_ba_bias"] = ba.bias
            out[f"spec{spec}_ratio_{metric}_ba_lower"] = ba.lower
            out[f"spec{spec}_ratio_{metric}_ba_upper"] = ba.upper
    both = pd.concat(ratios, ignore_index=True)
    for metric in ("mean", "peak"):
        r, p = stats.pearson(both[f"exp_{metric}_ratio"], both[f"dea_{metric}_ratio"])
        out[f"C_r_total_{metric}_stress"], out[f"C_p_total_{metric}_stress"] = r, p
    biases = [out[f"spec{s}_ratio_{m}_ba_bias"] for s in (1, 2) for m in ("mean", "peak")]
    out["ba_bias_mean_of_four"] = float(np.mean(biases))
    # "limits of agreement ... ranged from -0.40 to 0.64" (4.1.3): the span of specimen 2's limits
    out["ba_loa_min"] = min(out[f"spec2_ratio_{m}_ba_lower"] for m in ("mean", "peak"))
    out["ba_loa_max"] = max(out[f"spec2_ratio_{m}_ba_upper"] for m in ("mean", "peak"))
    return out


def recompute_cohort(t51: pd.DataFrame, t52: pd.DataFrame, t53: pd.DataFrame, t54: pd.DataFrame,
                     d1: pd.DataFrame) -> dict[str, float]:
    """Recompute the chapter 5 statistics from Tables 5.1-5.4 and D.1.

    Table 5.1 and the co-registration error of 5.1.2.5 from the individual rows of Table D.1
    (mean and SD, ddof=1); Tables 5.2/5.3 p-values from the group summaries with the pooled t test
    (:func:`pfdea.stats.ttest_from_summary`, = one-way ANOVA for two groups), the sex chi-square
    (uncorrected, :func:`pfdea.stats.chi2_from_counts`) and percentages from the counts; Table 5.4
    Cohen's d with the RMS of the two SDs (:func:`pfdea.stats.cohens_d` without n); the WOMAC/ROM
    summaries quoted in 5.1.3.1 from Table 5.3.

    Parameters
    ----------
    t51, t52, t53, t54, d1 : pandas.DataFrame
        ``dissertation_table("5.1")`` ... ``("5.4")`` and ``("D.1")`` (or perturbed copies).

    Returns
    -------
    dict of str to float

    Examples
    --------
    >>> from pfdea.datasets import recompute_cohort, section_tables
    >>> out = recompute_cohort(**section_tables("cohort"))
    >>> round(out["t5.4_d_lateral_mean_stress"], 3), round(out["t5.2_p_female"], 3)
    (0.866, 0.819)
    """
    from pfdea import stats

    out: dict[str, float] = {}
    for bone, g in d1.groupby("bone"):
        out[f"t5.1_avg_error_mm_{bone}"] = float(g.avg_error_mm.mean())
        out[f"t5.1_rmse_mm_{bone}"] = float(g.avg_error_mm.std(ddof=1))
    out["coregistration_error_mean_mm"] = float(d1.avg_error_mm.mean())
    out["coregistration_error_sd_mm"] = float(d1.avg_error_mm.std(ddof=1))
    for name, t in (("5.2", t52), ("5.3", t53)):
        for _, r in t.iterrows():
            if name == "5.2" and r.summary == "count_percent":
                counts = [[r.control_count, r.control_n - r.control_count],
                          [r.oa_count, r.oa_n - r.oa_count]]
                out[f"t5.2_p_{r.measure}"] = stats.chi2_from_counts(counts).p
                out[f"t5.2_control_percent_{r.measure}"] = 100.0 * r.control_count / r.control_n
                out[f"t5.2_oa_percent_{r.measure}"] = 100.0 * r.oa_count / r.oa_n
            else:
                out[f"t{name}_p_{r.measure}"] = stats.ttest_from_summary(
                    r.control_mean, r.control_sd, r.control_n, r.oa_mean, r.oa_sd, r.oa_n)
    for _, r in t54.iterrows():
        out[f"t5.4_d_{r.measure}"] = stats.cohens_d(r.control_mean, r.control_sd, r.oa_mean, r.oa_sd)
    t53i = t53.set_index("measure")
    for measure in ("womac_total", "womac_physical_function", "womac_stiffness", "extension_rom", "total_rom"):
        for group in ("oa", "control"):
            for stat in ("mean", "sd"):
                out[f"text_{measure}_{group}_{stat}"] = float(t53i.loc[measure, f"{group}_{stat}"])
    return out


def print_resolution(name: str) -> dict[str, float]:
    """Printing step of each numeric column of a table: ``10**-d`` with d its most printed decimals.

    A column printed as ``0.2, 0.24, 0.63`` has step 0.01 (the print drops trailing zeros, so the
    most decimals in the column is taken, not each cell's own).

    Examples
    --------
    >>> from pfdea.datasets import print_resolution
    >>> print_resolution("4.1")["exp_mean_mpa"], print_resolution("3.2")["trial_sd_deg"]
    (0.01, 0.1)
    """
    table = dissertation_table(name)
    skip = {"specimen", "flexion_deg", "alignment_deg", "control_n", "oa_n", "n", "control_count",
            "oa_count", "control_percent", "oa_percent", "p_value", "p", "r", "cohens_d", "decimals"}
    out = {}
    for col in table.columns:
        if col in skip or not pd.api.types.is_numeric_dtype(table[col]) or table[col].dtype == bool:
            continue
        out[col] = float(10.0 ** -int(printed_decimals(name, col).max()))
    return out


def rounding_envelope(compute, section: str, n_draws: int = 300, seed: int = 0) -> pd.DataFrame:
    """Range of each recomputed statistic when the table inputs move within their printed rounding.

    Every input value ``v`` printed with step ``s`` (:func:`print_resolution`) is replaced by
    ``v + U(-s/2, s/2)``, independently, ``n_draws`` times; ``compute`` is rerun on each perturbed
    set of tables. A reported value inside ``[low, high]`` (widened by its own rounding) differs
    from the straight recomputation only because the dissertation computed it from unrounded data.
    Summary rows and statistics (means, SDs, p, r, d) of the tables are not perturbed.

    Parameters
    ----------
    compute : callable
        :func:`recompute_repeatability`, :func:`recompute_validation` or :func:`recompute_cohort`.
    section : {"repeatability", "validation", "cohort"}
        Which tables ``compute`` takes (:data:`SECTION_TABLES`).
    n_draws : int
        Number of perturbed draws (>= 10).
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed gives the same envelope.

    Returns
    -------
    pandas.DataFrame
        Columns ``quantity, low, high``.

    Examples
    --------
    >>> from pfdea.datasets import recompute_repeatability, rounding_envelope
    >>> env = rounding_envelope(recompute_repeatability, "repeatability", n_draws=50, seed=1)
    >>> row = env.set_index("quantity").loc["overall_sd_percent_contact_area"]
    >>> bool(row.low < 5.2875 < row.high)
    True
    """
    if int(n_draws) < 10:
        raise InputError(f"n_draws: need at least 10 draws, got {n_draws}")
    tables = section_tables(section)
    steps = {arg: print_resolution(name) for arg, name in SECTION_TABLES[section].items()}
    rng = np.random.default_rng(seed)
    draws = []
    # rows that hold inputs (not the summary rows of Tables 3.x), per table
    inputs = {arg: (t.row_type == "position").to_numpy() if "row_type" in t.columns
              else np.ones(len(t), dtype=bool) for arg, t in tables.items()}
    for _ in range(int(n_draws)):
        perturbed = {}
        for arg, table in tables.items():
            t = table.copy()
            for col, step in steps[arg].items():
                noise = rng.uniform(-step / 2, step / 2, len(t)) * inputs[arg]
                t[col] = t[col].to_numpy(dtype=float) + noise  # NaN cells stay NaN
            perturbed[arg] = t
        draws.append(compute(**perturbed))
    frame = pd.DataFrame(draws)
    return pd.DataFrame({"quantity": frame.columns, "low": frame.min().to_numpy(),
                         "high": frame.max().to_numpy()})


def pearson_p_from_r(r: float, n: int) -> float:
    """Two-sided p of a Pearson r from n pairs (t = r sqrt(n-2) / sqrt(1-r^2), n-2 dof).

    Used to ask which n a reported (r, p) pair implies (specimen 1: 10 tabulated positions vs the
    13 of Appendix C). ``pfdea.stats`` has no r -> p helper, so scipy's t distribution is used here.

    Examples
    --------
    >>> from pfdea.datasets import pearson_p_from_r
    >>> round(pearson_p_from_r(0.40, 13), 3), round(pearson_p_from_r(0.40, 10), 3)
    (0.176, 0.252)
    """
    from scipy import stats as sps

    r, n = float(r), int(n)
    if not -1 < r < 1 or n < 3:
        raise InputError(f"pearson_p_from_r: need -1 < r < 1 and n >= 3, got r={r}, n={n}")
    t = r * np.sqrt((n - 2) / (1 - r * r))
    return float(2 * sps.t.sf(abs(t), n - 2))


#: Why a reported value does not reproduce from the tables (quantity -> reason); see notebook 00.
KNOWN_DIFFERENCES = {
    **{f"spec1_{f}_{m}_pearson_{s}": "text statistics of specimen 1 use 13 positions (Appendix C), "
       "Table 4.1 lists 10" for f in ("lateral", "medial", "ratio") for m in ("mean", "peak") for s in ("r", "p")},
    **{f"spec1_ratio_{m}_ba_{s}": "specimen 1's Bland-Altman used 13 positions (Appendix C); Table 4.1 lists 10"
       for m in ("mean", "peak") for s in ("bias", "lower", "upper")},
    **{f"C_{s}_specimen_1_{m}_stress": "Appendix C specimen 1 has n = 13; Table 4.1 lists 10 positions"
       for s in ("r", "p") for m in ("mean", "peak")},
    **{f"C_{s}_total_{m}_stress": "Appendix C total has n = 23 (13 + 10); the tables hold 20 positions"
       for s in ("r", "p") for m in ("mean", "peak")},
    "C_p_specimen_1_mean_stress": "printed P = 0.59 is a typo: r = 0.535 with n = 13 gives p = 0.060; "
                                  "Table 4.1 (n = 10) gives 0.088",
    "spec1_medial_peak_pearson_p": "r = 0.28 and p = 0.11 are inconsistent for n = 10 or 13 "
                                   "(p = 0.43 / 0.35); 13 positions in the text",
    "spec1_lateral_mean_exp_min_mpa": "Table 4.1 has 0.2 (0, ER5); the text's ranges come from the 13-position data",
    "spec1_lateral_peak_dea_max_mpa": "Table 4.1 has 1.24 (15, valgus 5); text range from the 13-position data",
    "spec1_medial_peak_exp_min_mpa": "Table 4.1 has 0.22 (15, valgus 5); text range from the 13-position data",
    "spec2_medial_mean_exp_min_mpa": "Table 4.2 has 0.22 (15, neutral); text says 0.23",
    "spec2_medial_peak_dea_min_mpa": "Table 4.2 has 0.36 (15, IR5); text says 0.37",
    "ba_bias_mean_of_four": "-0.16 is the mean of the four reported biases (-0.155); from the tables "
                            "specimen 1's biases differ (13 vs 10 positions)",
    "ba_loa_min": "no reported limit is -0.40 (specimen 2's are -0.38 and -0.35)",
    "t5.1_avg_error_mm_patella": "Table D.1's patellar rows give 0.75, not 0.72: not explained by rounding",
    "t5.1_rmse_mm_patella": "Table 5.1's 'RMSE' row is the SD of the average errors; D.1 gives 0.32",
    "t5.1_rmse_mm_femur": "Table 5.1's 'RMSE' row is the SD of the average errors (0.137 from D.1)",
    "coregistration_error_mean_mm": "0.73 = mean of Table 5.1's two averages (0.72, 0.74); D.1's 22 rows give 0.74",
    "coregistration_error_sd_mm": "0.21 ~ mean of Table 5.1's 'RMSE' row (0.30, 0.13); D.1's 22 rows give SD 0.24",
    "t5.3_p_adls": "not explained: pooled t gives 0.063 (0.060-0.067 within input rounding), Welch 0.066",
    "t5.3_p_womac_pain": "same summaries as physical function (0.3 (0.7) vs 1.6 (1.2)) but p 0.058 vs 0.044",
    "t5.3_p_knee_extension_strength": "0.4 (0.1) vs 0.4 (0.1): the rounding hides the group difference",
    **{f"text_womac_stiffness_{g}_{s}": "text copies the physical-function summary; Table 5.3 has "
       "stiffness 0.2 (0.4) vs 3.4 (2.5)" for g in ("oa", "control") for s in ("mean", "sd")},
}


def all_reported() -> pd.DataFrame:
    """Every published value notebook 00 recomputes: table summary rows, table statistics and text.

    Left out, because no table holds their inputs: the contact-area rows of Appendix C and the
    text values flagged ``recomputable = False`` (ICCs, F statistics, time-point stresses).

    Returns
    -------
    pandas.DataFrame
        Columns ``quantity, value, decimals, comparator, source``; ``source`` is ``"Table 3.1"``,
        ..., ``"Appendix C"`` or the section of the running text.

    Examples
    --------
    >>> from pfdea.datasets import all_reported
    >>> rep = all_reported()
    >>> rep.set_index("quantity").loc["t5.4_d_lateral_mean_stress", "source"]
    'Table 5.4'
    """
    t31, t32, t33, t52 = (dissertation_table(n) for n in ("3.1", "3.2", "3.3", "5.2"))
    counts = t52.summary == "count_percent"
    stress = dissertation_table("C").ratio_of != "contact_area"  # contact areas are not tabulated
    text = dissertation_table("reported")
    text = text[text.recomputable].rename(columns={"page_or_section": "source"})
    parts = [
        reported_from_table("3.1", "trial_sd_mm", ["row_type", "joint", "direction"], "t3.1_",
                            rows=t31.row_type != "position"),
        reported_from_table("3.2", "trial_sd_deg", ["row_type", "joint", "rotation"], "t3.2_",
                            rows=t32.row_type != "position"),
        reported_from_table("3.3", "sd_percent_of_mean", ["row_type", "facet", "measure"], "t3.3_",
                            rows=t33.row_type != "position"),
        reported_from_table("C", "r", ["data_set", "ratio_of"], "C_r_", rows=stress),
        reported_from_table("C", "p", ["data_set", "ratio_of"], "C_p_", rows=stress,
                            comparator_column="p_comparator"),
        reported_from_table("5.1", "avg_error_mm", ["bone"], "t5.1_avg_error_mm_"),
        reported_from_table("5.1", "rmse_mm", ["bone"], "t5.1_rmse_mm_"),
        reported_from_table("5.2", "p_value", ["measure"], "t5.2_p_"),
        reported_from_table("5.2", "control_percent", ["measure"], "t5.2_control_percent_", rows=counts),
        reported_from_table("5.2", "oa_percent", ["measure"], "t5.2_oa_percent_", rows=counts),
        reported_from_table("5.3", "p_value", ["measure"], "t5.3_p_"),
        reported_from_table("5.4", "cohens_d", ["measure"], "t5.4_d_"),
        text[["quantity", "value", "decimals", "comparator", "source"]],
    ]
    return pd.concat(parts, ignore_index=True)


def published_comparison(n_draws: int = 200, seed: int = 0) -> pd.DataFrame:
    """Recompute every published statistic the tables allow and compare it with the reported value.

    Runs :func:`recompute_repeatability`, :func:`recompute_validation` and :func:`recompute_cohort`
    on the transcribed tables, their :func:`rounding_envelope`, and :func:`compare_reported`
    against :func:`all_reported`, with :data:`KNOWN_DIFFERENCES` as notes.

    Parameters
    ----------
    n_draws : int
        Draws of the rounding envelope per section.
    seed : int
        Seed of the envelope's generator.

    Returns
    -------
    pandas.DataFrame
        :func:`compare_reported`'s columns plus ``section`` and ``status``: ``"reproduces"``
        (within the reported rounding), ``"input rounding"`` (only within the rounding of the
        table's inputs) or ``"differs"``. Values that the text quotes but that come only from
        the text (the inputs of a difference) are compared with themselves and not listed.

    Examples
    --------
    >>> from pfdea.datasets import published_comparison
    >>> cmp = published_comparison(n_draws=20, seed=0)
    >>> cmp.set_index("quantity").loc["t5.4_d_ratio_peak_stress", "status"]
    'reproduces'
    """
    reported = all_reported()
    text_values = dissertation_table("reported").set_index("quantity")["value"]
    frames = []
    for section, compute in (("repeatability", recompute_repeatability),
                             ("validation", recompute_validation), ("cohort", recompute_cohort)):
        got = compute(**section_tables(section))
        env = rounding_envelope(compute, section, n_draws=n_draws, seed=seed)
        frames.append(compare_reported(got, reported, notes=KNOWN_DIFFERENCES, envelope=env)
                      .assign(section=section))
    # differences the text computes from its own quoted numbers (5.1.3.2)
    own = {"control_lat_peak_hc_to_50lr_diff_mpa":
           text_values["control_lat_peak_50lr_mpa"] - text_values["control_lat_peak_hc_mpa"],
           "oa_lat_peak_hc_to_25lr_diff_mpa":
           text_values["oa_lat_peak_25lr_mpa"] - text_values["oa_lat_peak_hc_mpa"],
           "oa_lat_peak_25lr_to_100lr_drop_mpa":
           text_values["oa_lat_peak_25lr_mpa"] - text_values["oa_lat_peak_100lr_mpa"]}
    frames.append(compare_reported(own, reported).assign(section="cohort", low=np.nan, high=np.nan,
                                                         within_input_rounding=lambda d: d.reproduces))
    out = pd.concat(frames, ignore_index=True)
    out["status"] = np.where(out.reproduces, "reproduces",
                             np.where(out.within_input_rounding, "input rounding", "differs"))
    missing = sorted(set(reported.quantity) - set(out.quantity))
    if missing:
        raise InputError(f"published_comparison: reported quantities not recomputed: {missing}")
    cols = ["section", "quantity", "source", "comparator", "reported", "recomputed", "difference",
            "tolerance", "reproduces", "low", "high", "within_input_rounding", "status", "note"]
    return out[cols]
