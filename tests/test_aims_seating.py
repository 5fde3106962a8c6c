"""pfdea.aims.seating: Aim 2 and the Appendix C Monte Carlo in load-driven mode.

Checked on coarse (3 mm) phantom specimens against independent references: a direct
pfdea.contact.solve at the seated pose, the rig loads and the tendon summed by hand, the
kinematic-only functions of pfdea.aims.validation and pfdea.aims.sensitivity (the kinematic mode
must reproduce them exactly), and numpy percentiles.
"""
import numpy as np
import pandas as pd
import pytest

from pfdea.aims import seating, sensitivity, validation
from pfdea.contact import solve
from pfdea.equilibrium import RIG_MUSCLES, rig_direction
from pfdea.errors import InputError

POSITIONS = ["0_neutral", "15_ir5", "30_neutral", "0_varus5"]


@pytest.fixture(scope="module")
def raw2():
    """Phantom specimens 1 and 2 at a 3 mm edge (the agreement statistics need two specimens): the example's."""
    from pfdea.synth.example import example_raw_dir

    return example_raw_dir()


@pytest.fixture(scope="module")
def driven(raw2):
    return seating.load_driven_table(raw2, (1, 2), POSITIONS, progress=False)


@pytest.fixture(scope="module")
def pose1(raw2):
    model = validation.load_specimen(raw2 / "specimens" / "specimen_1")
    pose = validation.position_pose(model, raw2 / "specimens" / "specimen_1" / "positions" / "15_ir5")
    return model, pose


def test_every_seating_converges_within_the_tolerance(driven):
    s = driven[3]
    assert len(s) == 2 * len(POSITIONS) * 2
    assert s.converged.all()
    assert (s.residual_pct <= 0.1).all()
    assert (s.tension_n > 0).all()
    # translation-only keeps the measured rotation
    tr = s[s["mode"] == "seated_translation"]
    assert np.allclose(tr[["d_flexion_deg", "d_spin_deg", "d_tilt_deg"]], 0.0, atol=1e-9)
    assert (s[s["mode"] == "seated_all"].frame_moved_deg > 0.1).all()


def test_seated_rows_are_the_contact_at_the_seated_pose(driven):
    """Recompute the seated facet rows with pfdea.contact.solve at the stored seated pose."""
    table, _, models, s = driven
    row = s[(s.specimen == "specimen_2") & (s.position == "15_ir5") & (s["mode"] == "seated_all")].iloc[0]
    model = models[2]
    res = solve(model.patella.cartilage.transformed(np.asarray(row.T_seated)), model.femur.cartilage,
                validation.BASE_MATERIAL, method="ray")
    mine = validation.model_rows(res, model).set_index("facet")
    got = table[(table.specimen == "specimen_2") & (table.position == "15_ir5") & (table.method == "seated_all")
                & (table.source == "model")].set_index("facet")
    for col in validation.METRIC_COLUMNS:
        assert np.allclose(got.loc[mine.index, col], mine[col], rtol=1e-6, atol=1e-9), col   # pose stored to 1e-9
    assert res.force_n == pytest.approx(row.force_n, rel=1e-6)


def test_seated_contact_balances_rig_loads_and_tendon_summed_by_hand(pose1):
    """Contact force + the three rig cables + the tendon (its tension along the seated tendon line) = 0."""
    from pfdea.equilibrium import contact_wrench, patellar_poles, tibial_tuberosity
    from pfdea.frames import anatomical_frame

    model, pose = pose1
    s, info = seating.seat_pose(model, pose["T_femur_patella"], pose["T_femur_tibia"], "translation")
    assert info["converged"]
    R_f = anatomical_frame("femur", model.landmarks["femur"], side=model.side)[:3, :3]
    cables = sum(m.force_n * (R_f @ rig_direction(m, model.side)) for m in RIG_MUSCLES)
    pf = anatomical_frame("patella", model.landmarks["patella"], side=model.side)
    inferior = patellar_poles(model.patella.bone, pf)[1]
    T = s.patella.T_pose
    tib = pose["T_femur_tibia"][:3, :3] @ tibial_tuberosity(model.tibia.bone, model.landmarks["tibia"], model.side) \
        + pose["T_femur_tibia"][:3, 3]
    u = tib - (T[:3, :3] @ inferior + T[:3, 3])
    tendon = info["tension_n"] * u / np.linalg.norm(u)
    F_c, _ = contact_wrench(s.result, s.center)
    total = F_c + cables + tendon
    assert np.linalg.norm(total) <= 1e-3 * np.linalg.norm(cables + tendon)
    # the tendon keeps its length at the measured pose
    g = seating.tendon_geometry(model, pose["T_femur_patella"], pose["T_femur_tibia"])
    assert np.linalg.norm(u) == pytest.approx(g["length_mm"], abs=1e-3)


def test_kinematic_mode_is_the_validation_study(raw2, driven):
    table = driven[0]
    ref = validation.validation_table(raw2, (1, 2), ("ray",), POSITIONS, progress=False)
    kin = table[table.method == "kinematic"].drop(columns=["contact_method"]).reset_index(drop=True)
    pd.testing.assert_frame_equal(kin.drop(columns="method"), ref.drop(columns="method"))
    # the film rows of every mode are the same film
    film = table[table.source == "film"]
    for mode, g in film.groupby("method"):
        assert np.array_equal(g.mean_mpa.to_numpy(), film[film.method == "kinematic"].mean_mpa.to_numpy()), mode


def test_agreement_by_mode_uses_the_kinematic_statistics(raw2, driven):
    table = driven[0]
    _, _, agree = seating.agreement_by_mode(table)
    ref = validation.agreement(validation.facet_comparison(
        validation.validation_table(raw2, (1, 2), ("ray",), POSITIONS, progress=False)))
    mine = agree[agree.method == "kinematic"].set_index("key").value
    theirs = ref.set_index("key").value
    assert np.allclose(mine.loc[theirs.index], theirs, rtol=1e-12, equal_nan=True)
    assert set(agree.method) == {"kinematic", "seated_translation", "seated_all"}
    summary = seating.agreement_summary(agree)
    r = summary.set_index("key")
    k, s = r.loc["spec1_ratio_mean_pearson_r", "kinematic"], r.loc["spec1_ratio_mean_pearson_r", "seated_all"]
    assert r.loc["spec1_ratio_mean_pearson_r", "better_seated_all"] == bool(s > k)
    width = {m: r.loc["spec2_ratio_peak_ba_upper", m] - r.loc["spec2_ratio_peak_ba_lower", m]
             for m in ("seated_translation", "kinematic")}
    assert r.loc["spec2_ratio_peak_ba_upper", "better_seated_translation"] == bool(
        width["seated_translation"] < width["kinematic"])


def test_map_summary_pairs_positions(driven, raw2):
    _, results, models, _ = driven
    maps = validation.map_comparison(results, models, raw2)[0]
    summ = seating.map_summary(maps).set_index("mode")
    k = maps[maps.method == "kinematic"].set_index(["specimen", "position"])
    a = maps[maps.method == "seated_all"].set_index(["specimen", "position"])
    assert summ.loc["seated_all", "dice_change_mean"] == pytest.approx(float((a.dice - k.dice.reindex(a.index)).mean()))
    assert summ.loc["kinematic", "map_r_mean"] == pytest.approx(float(k.map_r.mean()))


def test_monte_carlo_uses_the_same_draws_and_the_kinematic_function(pose1):
    model, pose = pose1
    poses, tibias = {"15_ir5": pose["T_femur_patella"]}, {"15_ir5": pose["T_femur_tibia"]}
    mc = seating.monte_carlo(model, poses, tibias, 0.7, 0.9, n_draws=4, seed=3, dofs=["all"])
    draws = sensitivity.draw_perturbations(4, 0.7, 0.9, seed=3).set_index("draw")
    for mode, g in mc.groupby("mode"):
        t = g[(g.facet == "total") & (g.draw >= 0)].set_index("draw")
        assert np.allclose(t[list(sensitivity.PERTURBATION_AXES)], draws), mode
    kin = sensitivity.kinematic_monte_carlo(model, poses, 0.7, 0.9, 4, 3)
    mine = mc[mc["mode"] == "kinematic"].reset_index(drop=True)
    assert np.allclose(mine.mean_mpa, kin.mean_mpa) and np.allclose(mine.force_n, kin.force_n)
    # all six DOFs free: every perturbed start is seated back to the nominal equilibrium
    seated = mc[(mc["mode"] == "seated_all") & (mc.facet == "total")]
    assert seated.converged.all()
    assert seated.to_nominal_mm.max() < 0.1 and seated.to_nominal_deg.max() < 0.2
    assert (seated[seated.draw >= 0].moved_mm > 0).all()


def test_bands_per_mode_are_numpy_percentiles():
    rng = np.random.default_rng(0)
    rows = []
    for mode in ("kinematic", "seated_all"):
        v = rng.normal(1.0, 0.1 if mode == "kinematic" else 0.01, 40)
        for d in range(-1, 40):
            rows.append({"mode": mode, "position": "p", "facet": "total", "draw": d, "converged": d != 7,
                         "area_mm2": 1.0, "mean_mpa": 1.0 if d < 0 else v[d], "peak_mpa": 1.0, "force_n": 1.0})
    mc = pd.DataFrame(rows)
    b = seating.mode_bands(mc)
    m = b[b.metric == "mean_mpa"].set_index("mode")
    for mode in ("kinematic", "seated_all"):
        v = mc[(mc["mode"] == mode) & (mc.draw >= 0) & mc.converged].mean_mpa
        lo, hi = np.quantile(v, [0.025, 0.975])
        assert m.loc[mode, "lower_pct"] == pytest.approx(100 * (lo - 1.0))
        assert m.loc[mode, "upper_pct"] == pytest.approx(100 * (hi - 1.0))
        assert m.loc[mode, "n_failed"] == 1 and m.loc[mode, "n_draws"] == 39
    s = seating.band_summary(b).set_index("mode")
    assert s.loc["seated_all", "width_vs_kinematic"] == pytest.approx(
        s.loc["seated_all", "width_pct"] / s.loc["kinematic", "width_pct"])
    assert s.loc["seated_all", "width_vs_kinematic"] < 0.5


def test_a_failed_seating_is_a_row_not_an_exception(pose1):
    model, pose = pose1
    T = pose["T_femur_patella"].copy()
    T[:3, 3] += 60.0 * np.array([0.0, 1.0, 0.0])       # 60 mm anterior: no contact within reach
    s, info = seating.seat_pose(model, T, pose["T_femur_tibia"], "translation")
    assert s is None and not info["converged"]
    assert "no contact" in info["error"]


def test_bad_input_is_refused(raw2, pose1):
    model, pose = pose1
    with pytest.raises(InputError, match="dofs"):
        seating.mode_name("rotation")
    with pytest.raises(InputError, match="unknown parameters"):
        seating.build(raw2, {"n_draw": 3})
    with pytest.raises(InputError, match="tibia"):
        seating.tendon_geometry(model, pose["T_femur_patella"], None)
    with pytest.raises(InputError, match="tibia_poses"):
        seating.seated_monte_carlo(model, {"p": pose["T_femur_patella"]}, {}, n_draws=1)
    with pytest.raises(InputError, match="specimen folder"):
        seating.load_driven_table(raw2, (7,), POSITIONS, progress=False)
    with pytest.raises(InputError, match="scenario"):
        seating.study_tables({}, raw2, {"scenario": "worst"})


def test_study_tables_save_with_provenance(raw2, tmp_path):
    import json

    st = seating.study_tables({"07_demo": pd.DataFrame({"a": [1.0]})}, raw2, {"positions": POSITIONS, "n_draws": 5})
    out = st.save(tmp_path)
    meta = json.loads(out["07_demo"].with_suffix(".json").read_text())
    text = json.dumps(meta)
    assert '"n_draws": 5' in text and "0.7" in text and "07_load_driven" in text
