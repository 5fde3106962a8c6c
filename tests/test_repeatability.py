"""Tests of pfdea.aims.repeatability (Aim 1, seed chapter 3).

Independent references: numpy SDs of a hand-made table, a one-way ANOVA ICC written out, the true
poses a generated phantom was made with (specimen.json ``true_poses``), and the dissertation's own
Tables 3.1-3.3 (pfdea.datasets).
"""
import json
import shutil

import numpy as np
import pandas as pd
import pytest

import pfdea.aims.repeatability as rep
from pfdea import layout
from pfdea.datasets import dissertation_table
from pfdea.errors import InputError


@pytest.fixture(scope="module")
def specimen_dir():
    """A small phantom specimen 1 (3 mm cartilage mesh: the experiments do not depend on it): the example's."""
    from pfdea.synth.example import example_specimen_dir

    return example_specimen_dir()


@pytest.fixture(scope="module")
def kinematics(specimen_dir):
    return rep.trial_kinematics(specimen_dir)


# ------------------------------------------------------------------------- tables vs numpy
def _hand_table():
    rng = np.random.default_rng(3)
    rows = []
    for pos in rep.REPEAT_POSITIONS:
        for joint in ("patellofemoral", "tibiofemoral"):
            for direction in ("lateral_medial", "anterior_posterior"):
                for trial, v in enumerate(rng.normal(5.0, 0.7, 3), 1):
                    rows.append({"position": pos, "trial": trial, "joint": joint, "direction": direction,
                                 "value": v})
    return pd.DataFrame(rows)


def test_per_position_sd_and_summary_equal_numpy():
    df = _hand_table()
    table = rep.sd_layout(df, ["joint", "direction"], "value", "trial_sd_mm")
    per = table[table.row_type == "position"]
    assert len(per) == 4 * 2 * 2
    for _, row in per.iterrows():
        values = df[(df.position == row.position) & (df.joint == row.joint)
                    & (df.direction == row.direction)].value.to_numpy()
        assert row.trial_sd_mm == pytest.approx(np.std(values, ddof=1), rel=1e-12)
    for stat, fn in (("mean", np.mean), ("sd", lambda x: np.std(x, ddof=1))):
        summary = table[table.row_type == stat]
        assert len(summary) == 4
        for _, row in summary.iterrows():
            sds = per[(per.joint == row.joint) & (per.direction == row.direction)].trial_sd_mm.to_numpy()
            assert row.trial_sd_mm == pytest.approx(fn(sds), rel=1e-12)
    assert table.position_label.iloc[1] == "15, neutral"
    assert table.position_label.iloc[-1] == "Standard Deviation"


def test_sd_percent_of_mean_equals_numpy():
    df = _hand_table()
    table = rep.sd_layout(df, ["joint", "direction"], "value", "sd_percent_of_mean", percent=True)
    row = table[(table.row_type == "position") & (table.position == "45_neutral")].iloc[0]
    v = df[(df.position == "45_neutral") & (df.joint == row.joint) & (df.direction == row.direction)].value
    assert row.sd_percent_of_mean == pytest.approx(100 * np.std(v, ddof=1) / np.mean(v), rel=1e-12)


def test_layouts_match_dissertation_columns(kinematics, specimen_dir):
    facets = rep.trial_facet_metrics(specimen_dir, threshold_mpa=rep.FILM_THRESHOLD_MPA)
    for ours, name in ((rep.translation_sd_table(kinematics), "3.1"), (rep.rotation_sd_table(kinematics), "3.2"),
                       (rep.contact_sd_percent_table(facets), "3.3")):
        published = dissertation_table(name)
        assert list(ours.columns) == list(published.columns)
        keys = [c for c in published.columns[:-1] if c != "position_label"]
        assert sorted(map(tuple, ours[keys].to_numpy())) == sorted(map(tuple, published[keys].to_numpy()))
        cmp = rep.compare_with_dissertation(ours, name)
        assert len(cmp) == len(published) and cmp.phantom.notna().all()
        assert rep.wide_table(ours).shape == (6, 6)


# ----------------------------------------------------------------- kinematics vs phantom truth
def test_recovered_kinematics_match_phantom_truth(specimen_dir):
    recovered = rep.trial_kinematics(specimen_dir, positions=None)
    truth = rep.truth_kinematics(specimen_dir, positions=None)
    errors = rep.truth_error_table(recovered, truth)
    assert len(errors) == len(recovered) == 22 * 12          # 22 trials, 6 PF + 6 TF outcomes
    rot = errors[errors.kind == "rotation"].error.abs()
    trans = errors[errors.kind == "translation"].error.abs()
    # digitiser noise 0.05 mm, MR cube noise 0.15 mm, 20 mm cubes: errors of tenths
    assert rot.max() < 0.7 and trans.max() < 0.6
    assert rot.mean() < 0.3 and trans.mean() < 0.25
    summary = rep.truth_error_summary(errors)
    assert set(summary.columns) >= {"joint", "component", "bias", "rms", "max_abs", "n"}


def test_truth_follows_the_positions(specimen_dir):
    truth = rep.truth_kinematics(specimen_dir, positions=["0_neutral", "30_neutral", "60_neutral"])
    tf = truth[(truth.joint == "tibiofemoral") & (truth.component == "flexion")].set_index("position").value
    pf = truth[(truth.joint == "patellofemoral") & (truth.component == "flexion")].set_index("position").value
    # knee flexion steps of 30 degrees; the phantom's patella flexes 0.7 x the knee
    assert tf["30_neutral"] - tf["0_neutral"] == pytest.approx(30.0, abs=0.5)
    assert tf["60_neutral"] - tf["30_neutral"] == pytest.approx(30.0, abs=0.5)
    assert pf["60_neutral"] - pf["0_neutral"] == pytest.approx(0.7 * 60.0, abs=1.5)


def test_truth_absent_for_real_data(specimen_dir, tmp_path):
    copy = tmp_path / "spec"
    shutil.copytree(specimen_dir, copy, ignore=shutil.ignore_patterns("*.stl"))
    info = json.loads((copy / "specimen.json").read_text())
    info.pop("true_poses")
    info.pop("medial_facet_width_fraction")
    (copy / "specimen.json").write_text(json.dumps(info))
    assert rep.truth_kinematics(copy) is None
    with pytest.raises(InputError, match="medial_facet_width_fraction"):
        rep.trial_facet_metrics(copy)


# -------------------------------------------------------------------------------------- ICC
def test_icc_rows_equal_one_way_anova(kinematics):
    table = rep.icc_table(kinematics)
    row = table[(table.group == "patellofemoral rotations") & (table.outcome == "flexion")].iloc[0]
    sub = kinematics[(kinematics.joint == "patellofemoral") & (kinematics.component == "flexion")]
    y = sub.pivot(index="position", columns="trial", values="value").to_numpy()
    n, k = y.shape
    msb = k * ((y.mean(axis=1) - y.mean()) ** 2).sum() / (n - 1)
    msw = ((y - y.mean(axis=1, keepdims=True)) ** 2).sum() / (n * (k - 1))
    assert row.icc == pytest.approx((msb - msw) / (msb + (k - 1) * msw), rel=1e-9)
    assert row.ci95_low < row.icc < row.ci95_high
    pooled = table[table.outcome == "all"]
    assert pooled.n_targets.tolist() == [12, 12, 12, 12]
    assert pooled.seed_icc.tolist() == [0.98, 0.83, 0.90, 0.97]
    assert list(table.columns) == ["group", "outcome", "targets", "n_targets", "n_trials", "icc",
                                   "ci95_low", "ci95_high", "p", "seed_icc"]


# -------------------------------------------------------------------------------- criteria
def test_criteria_on_the_dissertation_tables_reproduce_its_text():
    t = {n: dissertation_table(n) for n in ("3.1", "3.2", "3.3")}
    c = rep.criteria_table(t["3.1"], t["3.2"], t["3.3"]).set_index("criterion")
    assert (c.value == c.dissertation_value).all()
    # seed 3.1.3: sub-mm translations, sub-degree frontal/transverse rotations, TF flexion 1.6 deg
    assert c.loc["patellofemoral translations: largest mean SD (LM, AP, SI)", "value"] == pytest.approx(0.62)
    assert not c.loc["tibiofemoral flexion: mean SD", "met"]
    area = c.loc["both facets contact area: SD % of mean over facets and positions", "value"]
    assert area == pytest.approx(5.3, abs=0.05)
    assert list(c.reset_index().columns) == ["criterion", "threshold", "unit", "value", "met",
                                            "dissertation_value", "dissertation_met"]


# ------------------------------------------------------------------------------ run, files
def test_run_writes_every_table(specimen_dir, tmp_path):
    raw = specimen_dir.parent.parent
    tables = rep.run(raw, tmp_path)
    expected = {"01_kinematics_trials", "01_facets_trials", "01_table_3_1", "01_table_3_2", "01_table_3_3",
                "01_icc", "01_criteria", "01_compare_3_1", "01_compare_3_2", "01_compare_3_3",
                "01_flexion_facets", "01_trends", "01_threshold_sensitivity", "01_truth_error",
                "01_truth_error_summary"}
    assert set(tables) == expected
    for name in expected:
        assert (tmp_path / f"{name}.csv").is_file() and (tmp_path / f"{name}.json").is_file()
    assert list(tables["01_kinematics_trials"].columns) == ["specimen", "position", "trial", "joint", "kind",
                                                            "component", "jcs_key", "value", "unit"]
    facets = tables["01_facets_trials"]
    assert {"area_mm2", "mean_mpa", "peak_mpa", "force_n"} <= set(facets.columns)
    # boxed division: the facets add up to the total
    wide = facets.set_index(["position", "trial", "facet"]).area_mm2.unstack("facet")
    assert np.allclose(wide.lateral + wide.medial, wide.total)
    flex = tables["01_flexion_facets"]
    assert sorted(flex.flexion_deg.unique()) == [0, 15, 30, 45, 60, 75]
    assert list(tables["01_trends"].columns) == ["statement", "seed_ratio", "phantom_ratio", "same_direction"]
    with pytest.raises(InputError, match="specimen folder not found"):
        rep.run(raw, tmp_path, specimen="specimen_9")


def test_figures_draw(specimen_dir):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    maps = rep.pressure_maps(specimen_dir, 15)
    assert list(maps) == ["er5", "neutral", "ir5"]
    fig = rep.plot_pressure_maps(maps)
    assert len(fig.axes) == 4                                  # three maps + one colour bar
    fig2 = rep.plot_facets_vs_flexion(rep.flexion_facets(rep.trial_facet_metrics(specimen_dir, None)))
    assert len(fig2.axes) == 3
    plt.close("all")
    with pytest.raises(InputError):
        rep.pressure_maps(specimen_dir, 33)


def test_bad_inputs_raise(tmp_path):
    with pytest.raises(InputError, match="specimen.json"):
        layout.read_specimen(tmp_path)
    with pytest.raises(InputError, match="missing columns"):
        rep.sd_layout(pd.DataFrame({"position": ["a"]}), ["joint"], "value", "sd")
    with pytest.raises(InputError):
        rep.position_label("fifteen_sideways")
    with pytest.raises(InputError, match="3.1"):
        rep.compare_with_dissertation(pd.DataFrame(), "4.1")
