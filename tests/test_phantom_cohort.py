"""Tests of pfdea.synth.cohort: the synthetic gait cohort of Aim 3 (seed chapter 5, App. D)."""
import json

import numpy as np
import pandas as pd
import pytest
import trimesh

from pfdea import frames
from pfdea.synth import specimens as phantom
from pfdea.synth import cohort as pc
from pfdea.mesh import load

IDS = ["s04", "s03"]          # a right-knee control and a left-knee OA subject


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    root = tmp_path_factory.mktemp("cohort")
    c = pc.cohort(seed=3, ids=IDS)
    return c, pc.write_cohort(root, seed=3, cohort_obj=c)


def _files(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_group_sizes_and_tables_5_2_5_3():
    t = pc.subjects_table(0)
    assert t.group.value_counts().to_dict() == {"control": 6, "oa": 5}
    assert t.id.tolist() == list(pc.CONTROL_IDS + pc.OA_IDS)
    assert t.groupby("group").female.sum().to_dict() == {"control": 2, "oa": 2}
    assert set(t.side) == {"R", "L"}
    assert (t.womac_total == t.womac_physical_function + t.womac_pain + t.womac_stiffness).all()
    np.testing.assert_allclose(t.total_rom, t.flexion_rom + t.extension_rom, atol=0.051)
    np.testing.assert_allclose(t.bmi, t.weight / (t.height / 100) ** 2, atol=0.051)
    # the transcribed dissertation tables are the independent reference
    from pfdea.datasets import dissertation_table
    ref = pd.concat([dissertation_table("5.2"), dissertation_table("5.3")]).dropna(subset=["control_mean"])
    for _, r in ref.iterrows():
        for group in ("control", "oa"):
            x = t.loc[t.group == group, r.measure]
            mean, sd = r[f"{group}_mean"], r[f"{group}_sd"]
            assert abs(x.mean() - mean) <= 0.25 * sd, (r.measure, group)
            # WOMAC total = sum of integer sub-scores: its printed SDs (1.8 of 6 scores with mean
            # 0.7; 4.7) are out of reach of independent sub-scores; checked for the mean only
            if r.measure != "womac_total":
                assert 0.6 * sd <= x.std() <= 1.4 * sd, (r.measure, group, x.std(), sd)


def test_layout_and_meshes(written):
    c, root = written
    t = pd.read_csv(root / "subjects.csv", dtype={"id": str})
    assert t.id.tolist() == IDS
    meta = json.loads((root / "phantom.json").read_text())
    assert meta["synthetic"] is True and set(meta["truth"]) == set(IDS)
    for sid in IDS:
        d = root / sid
        for name in pc.MR_MESHES:
            m = load(d / "mr" / f"{name}.stl")
            assert m.is_watertight and m.is_winding_consistent and m.volume > 0, (sid, name)
        for name in pc.CT_MESHES:
            assert load(d / "ct" / f"{name}.stl").is_watertight
        # a patella about 45 mm wide
        width = np.ptp(load(d / "mr" / "patella_bone.stl").vertices[:, 0])
        assert 38 < width < 52
        for f in ("landmarks_mr.json", "landmarks_ct.json"):
            lm = json.loads((d / f).read_text())
            assert len(set(lm["femur"]) & set(pc.FEMUR_LANDMARKS)) == 7
            assert len(set(lm["patella"]) & set(pc.PATELLA_LANDMARKS)) == 6
            for body, keys in frames.LANDMARK_KEYS.items():
                if body != "tibia":
                    assert set(keys) <= set(lm[body])
        assert sorted(p.name for p in (d / "dsx").iterdir()) == ["events.json", "trial_1.csv",
                                                                "trial_2.csv", "trial_3.csv"]
    total = sum(p.stat().st_size for p in root.rglob("*") if p.is_file())
    assert total < 2 * 8e6   # modest: under 8 MB a subject


def test_determinism(written, tmp_path):
    c, root = written
    # a fresh build of one subject alone equals it built beside another (own random stream)
    again = pc.write_cohort(tmp_path, seed=3, ids=["s03"])
    assert _files(again / "s03") == _files(root / "s03")
    assert len(_files(root / "s03")) == 12
    meta = [json.loads((d / "phantom.json").read_text())["truth"]["s03"] for d in (root, again)]
    assert meta[0] == meta[1]
    other = pc.cohort(seed=4, ids=["s04"])
    assert not np.allclose(other["s04"].T_ct_mr["femur"], c["s04"].T_ct_mr["femur"])


def test_ct_is_mr_moved_rigidly_plus_noise(written):
    from pfdea.registration import landmark_transform
    c, root = written
    for s in c.members:
        for body in pc.BODIES:
            mr = load(root / s.id / "mr" / f"{body}_bone.stl")
            ct = load(root / s.id / "ct" / f"{body}_bone.stl")
            assert len(mr.faces) != len(ct.faces)           # another triangulation
            T_true = frames.check_rigid(s.T_ct_mr[body])
            # surface distance of the truly moved MR bone to the CT bone: segmentation noise only
            d = trimesh.proximity.closest_point(ct, frames.apply(T_true, mr.vertices[::5]))[1]
            rms = np.sqrt(np.mean(d ** 2))
            assert 0.2 < rms < 1.2, (s.id, body, rms)
            # the landmarks read from the files recover T_ct_mr to about a millimetre
            lm_mr = json.loads((root / s.id / "landmarks_mr.json").read_text())[body]
            lm_ct = json.loads((root / s.id / "landmarks_ct.json").read_text())[body]
            T = landmark_transform([lm_mr[k] for k in lm_mr], [lm_ct[k] for k in lm_mr])
            err = np.linalg.norm(frames.apply(T, mr.vertices) - frames.apply(T_true, mr.vertices), axis=1)
            assert err.mean() < 1.5, (s.id, body, err.mean())
            assert frames.rotation_angle_deg(T @ frames.invert(T_true)) < 4.0


def _read_trial(path):
    df = pd.read_csv(path)
    cols = [f"t{i}{j}" for i in range(4) for j in range(4)]
    return {b: g.sort_values("frame") for b, g in df.groupby("body")}, cols


def test_dsx_rigid_and_events(written):
    c, root = written
    for sid in IDS:
        events = json.loads((root / sid / "dsx" / "events.json").read_text())
        assert events["frame_rate_hz"] == 100.0
        for k in (1, 2, 3):
            bodies, cols = _read_trial(root / sid / "dsx" / f"trial_{k}.csv")
            assert set(bodies) == {"femur", "patella"}
            for g in bodies.values():
                frame = g.frame.to_numpy()
                assert (np.diff(frame) == 1).all()
                np.testing.assert_allclose(g.time_s, frame / 100.0)
                for row in g[cols].to_numpy():
                    frames.check_rigid(frames.from_row_major(row), tol=1e-6)
            ev = events["trials"][f"trial_{k}"]
            assert frame[0] < ev["heel_contact"] < ev["end_loading_response"] < frame[-1]
            assert 10 <= ev["end_loading_response"] - ev["heel_contact"] <= 22   # 0.1-0.2 s


def _lateral_articular_thickness(subject):
    """Mean and minimum distance of the lateral half of the patellar articular surface to the bone."""
    cart, bone = subject.mr["patella_cartilage"], subject.mr["patella_bone"]
    d = trimesh.proximity.closest_point(bone, cart.vertices)[1]
    lm = subject.landmarks_mr["patella"]
    centre_x = (lm["medial"][0] + lm["lateral"][0]) / 2
    lateral_sign = np.sign(lm["lateral"][0] - lm["medial"][0])
    lateral = (cart.vertices[:, 0] - centre_x) * lateral_sign > 4.0
    articular = d > 0.05          # bone-side vertices lie on the bone
    sel = d[lateral & articular]
    return sel.mean(), sel.min()


def test_oa_has_thinner_partly_missing_lateral_cartilage(written):
    c, _ = written
    ctrl_mean, _ = _lateral_articular_thickness(c["s04"])
    oa_mean, oa_min = _lateral_articular_thickness(c["s03"])
    assert oa_mean < 0.8 * ctrl_mean
    assert oa_min < 1.0


def _pf_angles(subject, trial):
    """PF joint angles per frame from the DSX transforms and the true MR->CT chain (as the pipeline
    does), with the noise-free phantom landmarks (picking noise alone tilts a frame by ~2 deg)."""
    lm = phantom.landmarks(subject.shape)
    T_fem = frames.anatomical_frame("femur", lm["femur"], side=subject.side)
    T_pat = frames.anatomical_frame("patella", lm["patella"], side=subject.side)
    out = []
    for i in range(len(trial.frame)):
        Tf = frames.chain(trial.T_lab_ct["femur"][i], subject.T_ct_mr["femur"]) @ T_fem
        Tp = frames.chain(trial.T_lab_ct["patella"][i], subject.T_ct_mr["patella"]) @ T_pat
        out.append(frames.joint_angles(Tf, Tp, joint="PF", side=subject.side))
    return pd.DataFrame(out)


def test_group_kinematics_echo_chapter_5(written):
    c, _ = written
    ctrl, oa = c["s04"], c["s03"]            # right control, left OA: side conventions included
    tilt = {}
    for s in (ctrl, oa):
        tilts = []
        for tr in s.trials:
            a = _pf_angles(s, tr)
            lr = slice(tr.heel_contact, tr.end_loading_response + 1)
            assert a.flexion_deg.iloc[tr.end_loading_response] > a.flexion_deg.iloc[tr.heel_contact] + 10
            tilts.append(a.tilt_deg.iloc[lr].mean())
        tilt[s.group] = np.mean(tilts)
    assert tilt["oa"] < tilt["control"] - 2.0      # OA more medially tilted
    # OA: more internal rotation early in the loading response
    early = {s.group: np.mean([tr.truth["femoral_internal_rotation_deg"][tr.heel_contact + 2]
                               for tr in s.trials]) for s in (ctrl, oa)}
    assert early["oa"] > early["control"] + 2.0


def test_patella_pose_matches_phantom_pf_pose():
    shape = phantom.KneeShape()
    lm = phantom.landmarks(shape)["patella"]
    for flexion, rotation in ((20.0, 0.0), (35.0, 4.0)):
        ref = phantom.pf_pose(shape, flexion, "neutral", perturb={"rotation": rotation})
        mine = pc.patella_pose(shape, pc.seat_axis(shape), (lm["medial"] + lm["lateral"]) / 2,
                                lm["superior"] - lm["inferior"], flexion, rotation, 0.0, ref["depth_mm"])
        np.testing.assert_allclose(mine, ref["T_femur_patella"], atol=1e-9)


def test_unknown_subject_rejected():
    with pytest.raises(ValueError, match="unknown subjects"):
        pc.cohort(seed=5, ids=["s99"])


# ----------------------------------------------------------------------------- symptoms (issue 24)
def test_symptom_rule_keeps_table_5_3_group_means():
    """At the groups' mean severities the rule's expected scores are Table 5.3's means (the
    transcribed table, an independent reference), and a large cohort's group means follow."""
    from pfdea.datasets import dissertation_table
    ref = dissertation_table("5.3").set_index("measure")
    sev = pc.SYMPTOM_RULE["severity"]
    expected = pc.symptom_means([sev["control"]["mean"], sev["oa"]["mean"]])
    for k in ("womac_pain", "womac_stiffness", "womac_physical_function", "adls"):
        np.testing.assert_allclose(expected[k], [ref.loc[k, "control_mean"], ref.loc[k, "oa_mean"]], atol=1e-5)
    # WOMAC total = sum of the sub-scores (its printed means, 0.7 and 6.6, are not their sums' 0.8, 6.6)
    np.testing.assert_allclose(expected.womac_total, expected[["womac_pain", "womac_stiffness",
                                                               "womac_physical_function"]].sum(axis=1))
    big = pc.cohort_table(0, 2011)
    for k in ("womac_pain", "womac_stiffness", "adls"):
        for g in ("control", "oa"):
            x = big.loc[big.group == g, k]
            assert abs(x.mean() - ref.loc[k, f"{g}_mean"]) < 4 * x.std() / np.sqrt(len(x)), (k, g)


def test_scores_regressed_on_the_latent_severity_recover_the_rule():
    """The generator's test: regressing each score on the generator's own severity recovers the
    rule's slope within its 95 % CI (HC3: the Poisson / gamma noise grows with the mean), for the
    default 11 and, without selection, for 2000 extra subjects (the pooled slope, and the coverage
    over 10 blocks of 200); a slope 20 % off is outside the pooled CI."""
    from pfdea.stats import regression
    rules = pc.SYMPTOM_RULE["scores"]
    t = pc.cohort_table(0, severity=True)                # the 11 of data/raw (seed 0)
    for k in pc.SYMPTOM_SCORES:
        fit = regression(t, k, "severity", cov_type="HC3").term("severity")
        assert fit.ci_low <= rules[k]["slope"] <= fit.ci_high, (k, fit.estimate)
    extra = pc.cohort_table(0, 2011, severity=True).iloc[11:]     # one draw each, no selection
    covered = 0
    for k in pc.SYMPTOM_SCORES:
        fit = regression(extra, k, "severity", cov_type="HC3").term("severity")
        assert fit.ci_low <= rules[k]["slope"] <= fit.ci_high, (k, fit.estimate, rules[k]["slope"])
        assert not fit.ci_low <= 0.8 * rules[k]["slope"] <= fit.ci_high, k
        for b in range(10):
            f = regression(extra.iloc[200 * b:200 * (b + 1)], k, "severity", cov_type="HC3").term("severity")
            covered += f.ci_low <= rules[k]["slope"] <= f.ci_high
    assert covered >= 0.85 * 10 * len(pc.SYMPTOM_SCORES)


def test_severity_is_stated_and_shapes_the_knee(written):
    c, root = written
    doc = json.loads((root / "phantom.json").read_text())
    assert doc["parameters"]["symptom_rule"] == json.loads(json.dumps(pc.SYMPTOM_RULE))
    sev = pc.latent_severity(3)
    subjects = pd.read_csv(root / "subjects.csv")
    assert "severity" not in subjects.columns          # a real cohort has no such column
    for sid in IDS:
        s = doc["truth"][sid]["severity"]
        assert s == pytest.approx(sev[sid], abs=1e-9) and c[sid].severity == pytest.approx(s, abs=1e-9)
        thinning = doc["truth"][sid]["shape"]["superolateral_thinning"]
        assert abs(thinning - float(pc.severity_thinning(s))) <= 0.02 + 1e-12
    # OA more severe than control, and the OA knee thinner laterally (the severity drives both)
    assert sev["s03"] > sev["s04"]
