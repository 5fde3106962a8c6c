"""Tests of pfdea.datasets: the transcribed dissertation tables, checked line by line against the seed text
(its shipped excerpt, tests/data/dissertation_excerpts.txt)."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pfdea import datasets
from pfdea.datasets import (compare_reported, dissertation_table, lateral_medial_ratios,
                            list_dissertation_tables, printed_decimals, reported_from_table)
from pfdea.errors import InputError
from pfdea.paths import ROOT

#: The lines of the dissertation's text the transcription is checked against, shipped verbatim
#: (scripts/dissertation_excerpts.py writes them from the full text and checks them with --check).
EXCERPTS = Path(__file__).parent / "data" / "dissertation_excerpts.txt"
#: The full text, beside a development checkout only (never read by pfdea itself).
SEED = ROOT.parent / "shared" / "seed" / "000_55bcc746232a363a.txt"

EXPECTED_SHAPES = {
    "3.1": (36, 6), "3.2": (36, 6), "3.3": (36, 6), "4.1": (20, 11), "4.2": (20, 11),
    "5.1": (2, 3), "5.2": (5, 14), "5.3": (9, 9), "5.4": (6, 11), "D.1": (22, 5), "C": (9, 9),
}


@pytest.fixture(scope="module")
def seed_lines() -> list[str]:
    """The shipped excerpt of the text, whitespace-normalised; where the full text is here too, the
    excerpt is first checked to be its lines, verbatim and in order."""
    lines = EXCERPTS.read_text(encoding="utf-8").splitlines()
    if SEED.exists():
        full = iter(SEED.read_text(encoding="utf-8").splitlines())
        missing = [line for line in lines if not any(line == other for other in full)]
        assert not missing, f"{EXCERPTS}: lines not in {SEED} (in order): {missing[:3]}"
    return [" ".join(line.split()) for line in lines]


def table_block(lines: list[str], title: str, length: int = 80) -> list[str]:
    """Lines of the table whose caption starts with ``title`` (the body, not the list of tables)."""
    starts = [i for i, line in enumerate(lines) if line.startswith(title)]
    assert len(starts) == 2, f"caption {title!r} found {len(starts)} times"  # list of tables, body
    return [line for line in lines[starts[1]:starts[1] + length] if line]


def text(name: str) -> pd.DataFrame:
    return datasets.read_table_text(name)


# ---------------------------------------------------------------- loading, names, errors

def test_every_table_loads_with_expected_shape():
    assert list_dissertation_tables() == [*EXPECTED_SHAPES, "reported"]
    for name, shape in EXPECTED_SHAPES.items():
        t = dissertation_table(name)
        assert t.shape == shape, name
        assert t.notna().any().all(), name
    assert dissertation_table("Table 4.1").equals(dissertation_table("4.1"))


def test_columns_and_types():
    t41 = dissertation_table("4.1")
    assert list(t41.columns[-4:]) == ["exp_mean_mpa", "dea_mean_mpa", "exp_peak_mpa", "dea_peak_mpa"]
    assert t41.position.nunique() == 10 and set(t41.facet) == {"lateral", "medial"}
    assert set(dissertation_table("3.1").row_type) == {"position", "mean", "sd"}
    d1 = dissertation_table("D.1")
    assert d1.subject_id.tolist()[:2] == ["04", "07"]
    assert d1.groupby("group").subject_id.nunique().to_dict() == {"control": 6, "oa": 5}
    c = dissertation_table("C")
    assert c.significant.dtype == bool and c.n.tolist() == [23] * 3 + [13] * 3 + [10] * 3
    rep = dissertation_table("reported")
    assert {"quantity", "value", "unit", "page_or_section", "quote", "decimals"} <= set(rep.columns)
    assert not rep.quantity.duplicated().any()


def test_unknown_name_lists_valid_names():
    with pytest.raises(InputError, match=r"unknown table '6\.1'.*3\.1.*D\.1.*reported"):
        dissertation_table("6.1")
    with pytest.raises(InputError, match="no column"):
        printed_decimals("4.1", "nonexistent")


def test_printed_decimals_follow_the_print():
    assert printed_decimals("4.1", "exp_mean_mpa").iloc[:2].tolist() == [1, 2]  # "0.2", "0.24"
    rep = dissertation_table("reported").set_index("quantity")
    assert rep.loc["spec1_lateral_mean_pearson_r", "decimals"] == 2  # printed ".40"
    assert rep.loc["max_facet_mean_sd_percent", "decimals"] == 0


# ---------------------------------------------------------------- every number against the seed text

def test_tables_3_x_match_seed(seed_lines):
    for name, title, col in (("3.1", "Table 3.1.", "trial_sd_mm"), ("3.2", "Table 3.2.", "trial_sd_deg"),
                             ("3.3", "Table 3.3.", "sd_percent_of_mean")):
        block = table_block(seed_lines, title, 90)
        t = text(name)
        for label, rows in t.groupby("position_label", sort=False):
            assert len(rows) == 6
            line = f"{label} {' '.join(rows[col])}"
            assert line in block, f"Table {name}: {line!r} not in the seed text"


def test_tables_4_x_match_seed(seed_lines):
    for name in ("4.1", "4.2"):
        block = table_block(seed_lines, f"Table {name}.", 80)
        t = text(name)
        assert (t.position_label.str.contains("rotation") == (t.femoral_alignment.str.contains("rotation"))).all()
        for label, rows in t.groupby("position_label", sort=False):
            lat, med = rows[rows.facet == "lateral"].iloc[0], rows[rows.facet == "medial"].iloc[0]
            cols = ["exp_mean_mpa", "dea_mean_mpa", "exp_peak_mpa", "dea_peak_mpa"]
            line = " ".join([label, *lat[cols], *med[cols]])
            assert line in block, f"Table {name}: {line!r} not in the seed text"


def test_tables_5_x_match_seed(seed_lines):
    b51 = table_block(seed_lines, "Table 5.1.", 15)
    t51 = text("5.1")
    assert f"Average Error (mm) {' '.join(t51.avg_error_mm)}" in b51
    assert f"RMSE (mm) {' '.join(t51.rmse_mm)}" in b51

    labels52 = {"age": "Age (years)", "female": "Female (%)", "height": "Height (cm)",
                "weight": "Weight (kg)", "bmi": "BMI (kg/m2)"}
    b52 = table_block(seed_lines, "Table 5.2.", 30)
    for _, r in text("5.2").iterrows():
        if r.summary == "mean_sd":
            c, o = f"{r.control_mean} ({r.control_sd})", f"{r.oa_mean} ({r.oa_sd})"
        else:
            c, o = f"{r.control_count} ({r.control_percent})", f"{r.oa_count} ({r.oa_percent})"
        assert f"{labels52[r.measure]} {c} {o} {r.p_value}" in b52, r.measure

    labels53 = {"womac_total": "WOMAC total score", "womac_physical_function": "WOMAC physical function score",
                "womac_pain": "WOMAC pain score", "womac_stiffness": "WOMAC stiffness score",
                "adls": "ADLS score", "knee_extension_strength": "Knee extension strength, Nm/kg",
                "flexion_rom": "Flexion range of motion, degrees",
                "extension_rom": "Extension range of motion, degrees",
                "total_rom": "Total knee range of motion, degrees"}
    b53 = table_block(seed_lines, "Table 5.3.", 45)
    for _, r in text("5.3").iterrows():
        star = "*" if r.measure == "extension_rom" else ""  # footnote: negative = flexion contracture
        line = f"{labels53[r.measure]} {r.control_mean} ({r.control_sd}) {r.oa_mean} ({r.oa_sd}){star} {r.p_value}"
        assert line in b53, line

    labels54 = {"lateral_mean_stress": "Lateral Facet Mean Stress, MPa",
                "lateral_peak_stress": "Lateral Facet Peak Stress, MPa",
                "medial_mean_stress": "Medial Facet Mean Stress, MPa",
                "medial_peak_stress": "Medial Facet Peak Stress, MPa",
                "ratio_mean_stress": "Lateral / Medial Ratio Mean Stress",
                "ratio_peak_stress": "Lateral / Medial Ratio Peak Stress"}
    b54 = table_block(seed_lines, "Table 5.4.", 30)
    for _, r in text("5.4").iterrows():
        line = f"{labels54[r.measure]} {r.control_mean} ({r.control_sd}) {r.oa_mean} ({r.oa_sd}) {r.cohens_d}"
        assert line in b54, line
    for t in (text("5.2"), text("5.3"), text("5.4")):
        assert set(t.control_n) == {"6"} and set(t.oa_n) == {"5"}


def test_table_d1_matches_seed(seed_lines):
    block = table_block(seed_lines, "Table D.1.", 80)
    t = text("D.1")
    wide = t.pivot(index="subject_id", columns="bone", values=["avg_error_mm", "rms_error_mm"])
    for sid, r in wide.iterrows():
        line = " ".join([sid, r[("avg_error_mm", "patella")], r[("rms_error_mm", "patella")],
                         r[("avg_error_mm", "femur")], r[("rms_error_mm", "femur")]])
        assert line in block, line
    # group headings: the six subjects after "Control" are controls, the five after "OA" are OA
    ids = [line.split()[0] for line in block if re.fullmatch(r"\d\d( \d\.\d+){4}", line)]
    assert ids == t.subject_id.drop_duplicates().tolist()


def test_table_c_matches_seed(seed_lines):
    start = next(i for i, line in enumerate(seed_lines)
                 if line.startswith("Correlation Analysis of Lateral to Medial Ratio"))
    body = " ".join(" ".join(seed_lines[start:start + 60]).split()).split("* Significant")[0]
    cells = re.findall(r"R = ([\d.]+)(\*?)(‡?) P ([=<]) ([\d.]+)", body)
    t = text("C")
    assert len(cells) == len(t) == 9
    for (r, star, dagger, comp, p), (_, row) in zip(cells, t.iterrows()):
        assert (r, p, comp) == (row.r, row.p, row.p_comparator)
        assert (star == "*") == (row.significant == "True")
        assert (dagger == "‡") == (row.double_dagger == "True")
    assert re.findall(r"\(n = (\d+)\)", body) == ["23", "13", "10"]


def test_reported_quotes_are_verbatim(seed_lines):
    seed = " ".join(" ".join(seed_lines).split())
    for _, r in text("reported").iterrows():
        quote = " ".join(r.quote.split())
        assert quote in seed, f"{r.quantity}: quote not found in the seed text"
        assert r.value in quote, f"{r.quantity}: value {r.value} not in its quote"


# ---------------------------------------------------------------- internal consistency of the transcription

def test_summary_rows_agree_with_position_rows_within_rounding():
    # A transcription slip in a position row would move its column mean by > the print resolution.
    for name, col, step in (("3.1", "trial_sd_mm", 0.01), ("3.2", "trial_sd_deg", 0.1),
                            ("3.3", "sd_percent_of_mean", 0.1)):
        t = dissertation_table(name)
        keys = [c for c in t.columns if c not in ("row_type", "position", "position_label", col)]
        pos = t[t.row_type == "position"].groupby(keys)[col].mean()
        rep = t[t.row_type == "mean"].set_index(keys)[col]
        assert np.all(np.abs(pos - rep.reindex(pos.index)) <= step + 1e-9), name


def test_table_5_4_d_is_rms_pooled_and_percent_female():
    t = dissertation_table("5.4")
    d = (t.control_mean - t.oa_mean) / np.sqrt((t.control_sd ** 2 + t.oa_sd ** 2) / 2)
    assert np.all(np.abs(d - t.cohens_d) <= 0.005 + 1e-9)
    f = dissertation_table("5.2").set_index("measure").loc["female"]
    assert round(100 * f.control_count / f.control_n) == f.control_percent
    assert round(100 * f.oa_count / f.oa_n) == f.oa_percent


# ---------------------------------------------------------------- comparison helpers

def test_lateral_medial_ratios_by_hand():
    r = lateral_medial_ratios(dissertation_table("4.1")).set_index("position")
    assert r.shape == (10, 5)
    assert r.loc["0_er5", "exp_mean_ratio"] == pytest.approx(0.2 / 0.24)
    assert r.loc["15_valgus5", "dea_peak_ratio"] == pytest.approx(1.24 / 0.92)
    with pytest.raises(InputError, match="lateral and one"):
        lateral_medial_ratios(dissertation_table("4.1").iloc[1:])


def test_compare_reported_tolerance_and_comparators():
    rep = pd.DataFrame({"quantity": ["a", "b", "p", "q"], "value": [0.40, 5.3, 0.001, 0.05],
                        "decimals": [2, 1, 3, 2], "comparator": ["=", "=", "<", "="]})
    out = compare_reported({"a": 0.4049, "b": 5.36, "p": 0.0011, "q": 0.0549}, rep,
                           notes={"b": "rounded inputs"})
    assert out.reproduces.tolist() == [True, False, False, True]
    assert out.tolerance.tolist() == pytest.approx([0.005, 0.05, 0.0005, 0.005])
    assert out.difference.iloc[1] == pytest.approx(0.06)
    assert out.note.tolist() == ["", "rounded inputs", "", ""]
    with pytest.raises(InputError, match="not in the reported"):
        compare_reported({"zzz": 1.0}, rep)
    with pytest.raises(InputError, match="finite"):
        compare_reported({"a": float("nan")}, rep)


def test_reported_from_table_keys_values_and_comparators():
    t = dissertation_table("C")
    rep = reported_from_table("C", "p", ["data_set", "ratio_of"], "C_p_", comparator_column="p_comparator")
    assert rep.quantity.iloc[1] == "C_p_total_mean_stress"
    assert rep.comparator.iloc[1] == "<" and rep.value.tolist() == t.p.tolist()
    assert rep.decimals.tolist() == [3, 3, 3, 3, 2, 3, 3, 3, 2]
    only_mean = reported_from_table("3.1", "trial_sd_mm", ["joint", "direction"], "m_",
                                    rows=dissertation_table("3.1").row_type == "mean")
    assert len(only_mean) == 6 and only_mean.value.iloc[0] == 0.25


# ---------------------------------------------------------------- recomputation of the published statistics

def test_recompute_against_independent_formulas():
    from scipy import stats as sps
    t42 = dissertation_table("4.2")
    out = datasets.recompute_validation(t41=dissertation_table("4.1"), t42=t42)
    lat = t42[t42.facet == "lateral"]
    r, p = sps.pearsonr(lat.exp_peak_mpa, lat.dea_peak_mpa)
    assert out["spec2_lateral_peak_pearson_r"] == pytest.approx(r)
    assert out["spec2_lateral_peak_pearson_p"] == pytest.approx(p)
    rat = lateral_medial_ratios(t42)
    diff = rat.dea_mean_ratio - rat.exp_mean_ratio
    assert out["spec2_ratio_mean_ba_upper"] == pytest.approx(diff.mean() + 1.96 * diff.std(ddof=1))
    coh = datasets.recompute_cohort(**datasets.section_tables("cohort"))
    age = dissertation_table("5.2").set_index("measure").loc["age"]
    sp = np.sqrt((5 * age.control_sd ** 2 + 4 * age.oa_sd ** 2) / 9)
    t = (age.control_mean - age.oa_mean) / (sp * np.sqrt(1 / 6 + 1 / 5))
    assert coh["t5.2_p_age"] == pytest.approx(2 * sps.t.sf(abs(t), 9))
    rep = datasets.recompute_repeatability(**datasets.section_tables("repeatability"))
    assert rep["overall_sd_percent_peak_pressure"] == pytest.approx(54.4 / 8)


def test_rounding_envelope_is_seeded_and_brackets_the_recomputation():
    a = datasets.rounding_envelope(datasets.recompute_cohort, "cohort", n_draws=15, seed=3)
    b = datasets.rounding_envelope(datasets.recompute_cohort, "cohort", n_draws=15, seed=3)
    pd.testing.assert_frame_equal(a, b)
    got = datasets.recompute_cohort(**datasets.section_tables("cohort"))
    env = a.set_index("quantity")
    d = env.loc["t5.4_d_lateral_mean_stress"]
    assert d.low < got["t5.4_d_lateral_mean_stress"] < d.high
    with pytest.raises(InputError, match="n_draws"):
        datasets.rounding_envelope(datasets.recompute_cohort, "cohort", n_draws=2)


def test_published_comparison_key_outcomes():
    cmp = datasets.published_comparison(n_draws=15, seed=0).set_index("quantity")
    assert not cmp.index.duplicated().any()
    assert set(cmp.status) == {"reproduces", "input rounding", "differs"}
    # Table 5.4: the RMS-of-SDs Cohen's d reproduces all six values
    assert (cmp.loc[cmp.index.str.startswith("t5.4_d_"), "status"] == "reproduces").sum() == 6
    assert cmp.loc["t5.2_p_female", "status"] == "reproduces"
    assert cmp.loc["overall_sd_percent_contact_area", "status"] == "reproduces"
    assert cmp.loc["spec2_lateral_peak_pearson_r", "status"] == "reproduces"
    # specimen 1's text statistics use 13 positions; Table 4.1 has 10
    assert cmp.loc["spec1_lateral_mean_pearson_r", "status"] == "differs"
    assert cmp.loc["text_womac_stiffness_oa_mean", "status"] == "differs"
    assert (cmp.loc[cmp.status == "differs", "note"] != "").all()
    assert datasets.pearson_p_from_r(0.40, 13) == pytest.approx(0.176, abs=5e-4)
