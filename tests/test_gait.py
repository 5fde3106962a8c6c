"""Tests of pfdea.aims.gait (Aim 3): the MR->CT->lab chain against the phantom cohort's true poses,
loading-response time points, kinematics against the generator, tables and their statistics
against independent computations (scipy, pingouin, the dissertation's own tables)."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from scipy import stats as sps

from pfdea import frames
from pfdea.aims import gait
from pfdea.datasets import dissertation_table
from pfdea.errors import InputError

IDS = ("s03",)   # a left OA knee (mirrored geometry; one subject keeps the tests fast)


@pytest.fixture(scope="module")
def cohort(tmp_path_factory):
    from pfdea.synth.cohort import cohort as make_cohort, write_cohort

    c = make_cohort(seed=0, ids=IDS)
    root = write_cohort(tmp_path_factory.mktemp("raw"), cohort_obj=c)
    subjects = {m.id: gait.load_subject(root, m.id, m.group, m.side) for m in c.members}
    regs = {sid: gait.match_subject(s) for sid, s in subjects.items()}
    return {"truth": c, "root": root, "subjects": subjects, "regs": regs}


def _tre(T_est, T_true, points):
    dT = frames.invert(T_true) @ T_est
    return float(np.sqrt(np.mean(np.sum((points @ dT[:3, :3].T + dT[:3, 3] - points) ** 2, axis=1))))


# ------------------------------------------------------------------------------- chain and ICP
def test_icp_recovers_true_T_ct_mr(cohort):
    for m in cohort["truth"].members:
        for body in gait.BODIES:
            reg = cohort["regs"][m.id][body]
            pts = np.asarray(m.mr[f"{body}_bone"].vertices)
            assert _tre(reg.transform, m.T_ct_mr[body], pts) < 1.0, (m.id, body)
            assert frames.rotation_angle_deg(frames.invert(m.T_ct_mr[body]) @ reg.transform) < 2.5
            assert 0.1 < reg.mean_error_mm < 1.5 and reg.rms_error_mm >= reg.mean_error_mm


@pytest.mark.parametrize("use_truth", [True, False])
def test_chain_reproduces_true_T_lab_mr(cohort, use_truth):
    """T_lab_ct (DSX, 0.1 mm / 0.1 deg noise) @ T_ct_mr gives the generator's T_lab_mr: within the
    DSX noise with the true T_ct_mr, within ICP tolerance with the estimated one."""
    truth_T = gait.read_phantom_truth(cohort["root"])
    # DSX noise (0.1 mm, 0.1 deg per axis, about the CT origin) moves the bone up to ~1 mm
    max_rot, max_tre = (0.6, 1.5) if use_truth else (2.5, 2.0)
    for m in cohort["truth"].members:
        s = cohort["subjects"][m.id]
        T_ct_mr = truth_T[m.id] if use_truth else cohort["regs"][m.id]
        poses = gait.lab_poses(s, T_ct_mr)
        assert len(poses) == 3 * len(gait.TIME_POINTS_PCT)
        for pose in poses:
            trial = m.trials[int(pose["trial"].split("_")[1]) - 1]
            i = int(np.flatnonzero(trial.frame == pose["frame"])[0])
            for body in gait.BODIES:
                pts = np.asarray(m.mr[f"{body}_bone"].vertices)
                T_true = trial.truth["T_lab_mr"][body][i]
                assert _tre(pose["T_lab_mr"][body], T_true, pts) < max_tre
                assert frames.rotation_angle_deg(frames.invert(T_true) @ pose["T_lab_mr"][body]) < max_rot


def test_chain_order_matters(cohort):
    """The reversed product (T_ct_mr @ T_lab_ct) is far from the truth: the test can fail."""
    m = cohort["truth"].members[0]
    tr = m.trials[0]
    T_wrong = m.T_ct_mr["femur"] @ tr.T_lab_ct["femur"][tr.heel_contact]
    pts = np.asarray(m.mr["femur_bone"].vertices)
    assert _tre(T_wrong, tr.truth["T_lab_mr"]["femur"][tr.heel_contact], pts) > 10.0


# --------------------------------------------------------------------------- loading response
def test_time_points_inside_each_trial(cohort):
    for s in cohort["subjects"].values():
        for name, (hc, end) in s.events.items():
            f = gait.loading_response_frames(hc, end)
            assert f[0] == hc and f[-1] == end and np.all(np.diff(f) > 0)
            assert np.isin(f, s.trials[name]["frame"]).all()
    for pose in gait.lab_poses(s, cohort["regs"][s.id]):
        hc, end = s.events[pose["trial"]]
        assert hc <= pose["frame"] <= end


def test_loading_response_frames_values_and_errors():
    assert gait.loading_response_frames(0, 4).tolist() == [0, 1, 2, 3, 4]
    assert gait.loading_response_frames(10, 12, [0, 25, 50]).tolist() == [10, 11, 11]
    with pytest.raises(InputError, match="after"):
        gait.loading_response_frames(5, 5)
    with pytest.raises(InputError, match="percents"):
        gait.loading_response_frames(0, 10, [120])


def test_kinematics_follow_the_generator(cohort):
    """PF flexion gained over the loading response = patellar flexion ratio x knee flexion gained."""
    for m in cohort["truth"].members:
        s = cohort["subjects"][m.id]
        kin = gait.subject_kinematics(s, gait.lab_poses(s, cohort["regs"][m.id]))
        for tr in m.trials:
            k = kin[kin.trial == f"trial_{tr.number}"].set_index("time_pct")
            gained = k.loc[100, "flexion_deg"] - k.loc[0, "flexion_deg"]
            knee = tr.truth["knee_flexion_deg"]
            expected = m.shape.patellar_flexion_ratio * (knee[tr.end_loading_response] - knee[tr.heel_contact])
            assert gained == pytest.approx(expected, abs=2.0), (m.id, tr.number)


# --------------------------------------------------------------------------------- DEA outputs
def test_contact_columns_and_trial_average(cohort):
    s = cohort["subjects"]["s03"]
    poses = [p for p in gait.lab_poses(s, cohort["regs"]["s03"]) if p["time_pct"] in (0, 50)]
    facets, maps = gait.subject_contact(s, poses)
    assert list(facets.columns) == ["subject_id", "group", "side", "trial", "time_pct", "frame", "facet",
                                    "area_mm2", "mean_mpa", "peak_mpa", "force_n", "n_faces",
                                    "n_over_thickness"]
    assert len(facets) == 3 * 2 * 3 and sorted(maps) == [0, 50]
    assert maps[50].shape == (s.model.patella.cartilage.n_faces,)
    avg = gait.average_trials(facets)
    assert len(avg) == 2 * 3 and (avg.n_trials == 3).all()
    lat50 = facets[(facets.time_pct == 50) & (facets.facet == "lateral")]
    got = avg[(avg.time_pct == 50) & (avg.facet == "lateral")]
    assert got.peak_mpa.item() == pytest.approx(lat50.peak_mpa.mean())
    # the trial-averaged map's peak cannot exceed the mean of the trial peaks
    assert maps[50].max() <= facets[(facets.time_pct == 50) & (facets.facet == "total")].peak_mpa.mean() + 1e-9
    out = gait.outcome_table(avg)
    assert list(out.columns) == ["subject_id", "group", "side", "time_pct"] + [m[0] for m in gait.OUTCOMES]
    assert out.ratio_peak_stress.to_numpy() == pytest.approx(
        (out.lateral_peak_stress / out.medial_peak_stress).to_numpy())


def test_read_trial_and_events_reject_bad_input(tmp_path, cohort):
    src = cohort["root"] / "s03" / "dsx" / "trial_1.csv"
    df = pd.read_csv(src)
    df.loc[0, "t00"] = 2.0
    bad = tmp_path / "trial_1.csv"
    df.to_csv(bad, index=False)
    with pytest.raises(InputError, match="not rigid"):
        gait.read_trial(bad)
    ev = tmp_path / "events.json"
    ev.write_text(json.dumps({"trials": {"trial_1": {"heel_contact": 9, "end_loading_response": 3}}}))
    with pytest.raises(InputError, match="before or at heel contact"):
        gait.read_events(ev)


# ------------------------------------------------------------------------------- statistics
def _synthetic_outcomes(seed=0):
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(11):
        group = "control" if i < 6 else "oa"
        for t in gait.TIME_POINTS_PCT:
            lat = np.exp(rng.normal(0.8 + 0.004 * t + (0.3 if group == "oa" else 0.0), 0.3))
            med = np.exp(rng.normal(0.3, 0.3))
            rows.append({"subject_id": f"x{i:02d}", "group": group, "side": "R", "time_pct": t, "facet": "lateral",
                         "mean_mpa": lat, "peak_mpa": 3 * lat})
            rows.append({"subject_id": f"x{i:02d}", "group": group, "side": "R", "time_pct": t, "facet": "medial",
                         "mean_mpa": med, "peak_mpa": 2.5 * med})
    return gait.outcome_table(pd.DataFrame(rows))


def test_anova_group_effect_equals_oneway_on_subject_means():
    out = _synthetic_outcomes()
    table = gait.anova_table(out, log=True)
    assert set(table.Source) == {"group", "time_pct", "Interaction"}
    row = table[(table.measure == "lateral_mean_stress") & (table.Source == "group")]
    means = np.log(out.lateral_mean_stress).groupby(out.subject_id).mean()
    grp = out.groupby("subject_id").group.first()
    F, p = sps.f_oneway(means[grp == "control"], means[grp == "oa"])
    assert row.F.item() == pytest.approx(F, rel=1e-9) and row.p_unc.item() == pytest.approx(p, rel=1e-9)
    assert (row.DF1.item(), row.DF2.item()) == (1, 9)
    post = gait.posthoc_table(out)
    assert set(post.Contrast) == {"time_pct", "group", "time_pct * group"}


def test_effect_sizes_layout_and_pooled_d_matches_pingouin():
    out = _synthetic_outcomes(1)
    # constant over time within each subject: the time-averaged group SD is the sample SD
    flat = out.copy()
    for m in [m[0] for m in gait.OUTCOMES]:
        flat[m] = flat.groupby("subject_id")[m].transform("first")
    es = gait.effect_size_table(flat)
    assert list(es.columns) == ["measure", "facet", "metric", "unit", "control_n", "control_mean", "control_sd",
                                "oa_n", "oa_mean", "oa_sd", "cohens_d", "cohens_d_pooled"]
    assert es.measure.tolist() == dissertation_table("5.4").measure.tolist()
    first = flat[flat.time_pct == 0]
    for r in es.itertuples():
        x = first.loc[first.group == "control", r.measure]
        y = first.loc[first.group == "oa", r.measure]
        assert r.cohens_d_pooled == pytest.approx(pg.compute_effsize(x, y, eftype="cohen"), rel=1e-9)
        assert r.cohens_d == pytest.approx((x.mean() - y.mean()) / np.sqrt((x.var() + y.var()) / 2), rel=1e-9)


def test_normality_table():
    nt = gait.normality_table(_synthetic_outcomes())
    assert len(nt) == 6 * 5 and (nt.n == 11).all()
    r = nt.iloc[0]
    x = _synthetic_outcomes().query("time_pct == 0").lateral_mean_stress
    assert r.p_log == pytest.approx(sps.shapiro(np.log(x)).pvalue)


def test_outcome_table_refuses_zero_medial_stress():
    avg = pd.DataFrame({"subject_id": "a", "group": "oa", "side": "R", "time_pct": 0,
                        "facet": ["lateral", "medial"], "mean_mpa": [2.0, 0.0], "peak_mpa": [6.0, 0.0]})
    with pytest.raises(InputError, match="no medial contact"):
        gait.outcome_table(avg)


def test_group_tests_match_scipy():
    rng = np.random.default_rng(3)
    subj = pd.DataFrame({"group": ["control"] * 6 + ["oa"] * 5, "female": [1, 1, 0, 0, 0, 0, 1, 1, 0, 0, 0],
                         "age": rng.normal(68, 6, 11), "height": rng.normal(175, 8, 11),
                         "weight": rng.normal(80, 10, 11), "bmi": rng.normal(25, 3, 11)})
    t = gait.demographics_table(subj).set_index("measure")
    assert t.index.tolist() == dissertation_table("5.2").measure.tolist()
    age = sps.ttest_ind(subj.age[:6], subj.age[6:], equal_var=True).pvalue
    assert t.loc["age", "p_value"] == pytest.approx(age, rel=1e-9)
    assert t.loc["female", "p_value"] == pytest.approx(
        sps.chi2_contingency([[2, 4], [2, 3]], correction=False).pvalue)
    assert t.loc["female", "control_percent"] == pytest.approx(100 * 2 / 6)


def test_registration_summary_from_table_d1():
    """Recomputed by hand from D.1's rows; the femur average is Table 5.1's printed 0.74 (the
    patella's 0.72 does not follow from D.1, whose patella mean is 0.75: see data/raw/dissertation)."""
    d1 = dissertation_table("D.1")
    s = gait.registration_summary(d1).set_index("bone")
    for bone in ("patella", "femur"):
        x = d1.loc[d1.bone == bone, "avg_error_mm"].to_numpy()
        assert s.loc[bone, "avg_error_mm"] == pytest.approx(x.sum() / 11)
        assert s.loc[bone, "rmse_mm"] == pytest.approx(np.sqrt(((x - x.mean()) ** 2).sum() / 10))
    assert round(s.loc["femur", "avg_error_mm"], 2) == dissertation_table("5.1").set_index("bone").loc["femur", "avg_error_mm"]
    assert s.loc["both", "n"] == 22
