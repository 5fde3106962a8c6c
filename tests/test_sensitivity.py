"""pfdea.aims.sensitivity: Appendix C material sweeps, model variants and the kinematic Monte Carlo.

Checked on a coarse (2 mm) phantom specimen written to a temporary folder, against independent
references: the aggregate modulus written out by hand, a direct pfdea.contact.solve of the posed
cartilage, numpy percentiles, and the sign of the contact force when the patella is pushed into
the femur.
"""
import json

import numpy as np
import pandas as pd
import pytest

from pfdea.aims import sensitivity as sens
from pfdea.contact import Material, solve
from pfdea.errors import InputError
from pfdea.frames import is_rigid

POSITIONS = ["0_neutral", "15_ir5"]


@pytest.fixture(scope="module")
def raw(phantom_raw_2mm):
    return phantom_raw_2mm


@pytest.fixture(scope="module")
def model(raw):
    return sens.load_specimen(raw)


@pytest.fixture(scope="module")
def poses(model):
    return sens.position_poses(model, POSITIONS)


@pytest.fixture(scope="module")
def sweep(model, poses):
    return sens.material_sweep(model, poses, E_values=[0.5, 1.0, 2.0, 4.0], nu_values=[0.3, 0.42, 0.45, 0.49])


def _hand_K(E, nu):
    return (1 - nu) * E / ((1 + nu) * (1 - 2 * nu))


def test_poses_are_rigid_and_give_contact(model, poses):
    for position, T in poses.items():
        assert is_rigid(T), position
        res = sens.solve_pose(model, T)
        assert res.force_n > 10 and res.area_mm2 > 50, position


def test_stress_exactly_proportional_to_E_linear_law(sweep):
    e = sweep[sweep.parameter == "E"]
    for (position, facet), g in e.groupby(["position", "facet"]):
        g = g.sort_values("E_mpa")
        ref = g[g.E_mpa == 1.0].iloc[0]
        assert ref.force_n > 0
        for metric in ("mean_mpa", "peak_mpa", "force_n"):
            np.testing.assert_allclose(g[metric].to_numpy(), g.E_mpa.to_numpy() * ref[metric], rtol=1e-12, atol=0)
        # contact is geometric: the same faces carry springs whatever E is
        assert (g.area_mm2 == ref.area_mm2).all() and (g.n_faces == ref.n_faces).all()
    lin = sens.linearity_in_E(sweep)
    stress = lin[lin.metric != "area_mm2"]
    assert (stress.r2 > 1 - 1e-12).all()
    assert (stress.ratio_rel_spread.abs() < 1e-12).all()
    assert np.allclose(stress.intercept, 0.0, atol=1e-9 * stress.slope_per_mpa.abs().max())
    assert (lin[lin.metric == "area_mm2"].slope_per_mpa == 0).all()


def test_log_law_also_scales_with_E(model, poses):
    T = poses["0_neutral"]
    a = sens.facet_summary(model, sens.solve_pose(model, T, Material(E=1.0, law="log")))
    b = sens.facet_summary(model, sens.solve_pose(model, T, Material(E=3.0, law="log")))
    np.testing.assert_allclose(b.force_n, 3 * a.force_n, rtol=1e-12)


def test_stress_monotone_in_nu_as_K_predicts(sweep):
    poi = sens.poisson_effect(sweep)
    for (_, _, metric), g in poi.groupby(["position", "facet", "metric"]):
        g = g.sort_values("nu")
        K_rel = _hand_K(1.0, g.nu.to_numpy()) / _hand_K(1.0, 0.42)
        np.testing.assert_allclose(g.relative.to_numpy(), K_rel, rtol=1e-12)
        assert np.all(np.diff(g.value.to_numpy()) > 0), metric
    assert poi.rel_minus_K.abs().max() < 1e-12
    # the non-linearity of Figure C.2: the step 0.45 -> 0.49 outweighs 0.30 -> 0.42
    g = poi[(poi.metric == "mean_mpa") & (poi.facet == "total") & (poi.position == "0_neutral")].set_index("nu")
    assert g.value[0.49] - g.value[0.45] > g.value[0.42] - g.value[0.30]


def test_model_variants_laws_and_methods(model, poses):
    v = sens.model_variants(model, {"0_neutral": poses["0_neutral"]})
    assert set(v.variant) == set(sens.VARIANTS)
    t = v[v.facet == "total"].set_index("variant")
    # same springs per method: the log law only raises each spring's stress
    for method in ("ray", "seed"):
        assert t.loc[f"log_{method}", "area_mm2"] == t.loc[f"linear_{method}", "area_mm2"]
        assert t.loc[f"log_{method}", "mean_mpa"] > t.loc[f"linear_{method}", "mean_mpa"]
    assert t.loc["linear_seed", "area_mm2"] != t.loc["linear_ray", "area_mm2"]
    with pytest.raises(InputError, match="variants"):
        sens.model_variants(model, poses, ["linear_ray", "cubic_ray"])


def test_perturbation_is_a_rigid_motion_about_the_centre():
    c = np.array([3.0, -2.0, 5.0])
    assert np.array_equal(sens.perturbation([0, 0, 0], [0, 0, 0], c), np.eye(4))
    d = sens.perturbation([0.0, 0.0, 0.0], [10.0, -5.0, 20.0], c)
    assert is_rigid(d)
    np.testing.assert_allclose(d @ np.r_[c, 1.0], np.r_[c, 1.0], atol=1e-12)   # centre stays put
    axes = np.array([[0.0, 1, 0], [-1, 0, 0], [0, 0, 1]])   # columns: x = -y, y = +x, z = z
    d = sens.perturbation([2.0, 0.0, 0.0], [0.0, 0.0, 0.0], c, axes)
    np.testing.assert_allclose(d[:3, 3], 2.0 * axes[:, 0])
    with pytest.raises(InputError, match="axes"):
        sens.perturbation([0, 0, 0], [0, 0, 0], c, np.diag([1.0, 2.0, 1.0]))


def test_zero_perturbation_monte_carlo_reproduces_unperturbed(model, poses):
    mc = sens.kinematic_monte_carlo(model, poses, sd_mm=0.0, sd_deg=0.0, n_draws=3, seed=5)
    for position, T in poses.items():
        # independent route: transform the cartilage and call contact.solve directly
        res = solve(model.patella.cartilage.transformed(T), model.femur.cartilage, Material(E=1.0, nu=0.42))
        g = mc[(mc.position == position) & (mc.facet == "total")]
        assert len(g) == 4
        # equal up to rounding: the zero perturbation is composed into the pose (last-bit changes)
        for column, value in (("force_n", res.force_n), ("area_mm2", res.area_mm2), ("peak_mpa", res.peak_mpa)):
            np.testing.assert_allclose(g[column], value, rtol=1e-9, atol=0)
    bands = sens.confidence_bands(mc)
    np.testing.assert_allclose(bands.lower, bands.nominal, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(bands.upper, bands.nominal, rtol=1e-9, atol=1e-12)


def test_monte_carlo_reproducible_with_seed(model, poses):
    one = {"15_ir5": poses["15_ir5"]}
    a = sens.kinematic_monte_carlo(model, one, 0.7, 0.9, n_draws=6, seed=11)
    b = sens.kinematic_monte_carlo(model, one, 0.7, 0.9, n_draws=6, seed=11)
    c = sens.kinematic_monte_carlo(model, one, 0.7, 0.9, n_draws=6, seed=12)
    pd.testing.assert_frame_equal(a, b)
    assert not np.allclose(a.force_n, c.force_n)
    d = sens.draw_perturbations(4000, [0.1, 0.4, 0.7], 0.9, seed=3)
    np.testing.assert_allclose(d[["dx_mm", "dy_mm", "dz_mm", "rx_deg"]].std(), [0.1, 0.4, 0.7, 0.9], rtol=0.05)
    # common random numbers: two precisions with one seed are the same errors scaled
    lo = sens.draw_perturbations(5, 0.1, 0.4, seed=3)
    hi = sens.draw_perturbations(5, 0.7, 0.9, seed=3)
    np.testing.assert_allclose(hi.dx_mm * 0.1, lo.dx_mm * 0.7)


def test_confidence_bands_against_numpy():
    rng = np.random.default_rng(0)
    v = rng.normal(2.0, 0.3, 50)
    mc = pd.DataFrame({"position": "p", "facet": "total", "draw": np.arange(-1, 50),
                       "area_mm2": 1.0, "mean_mpa": np.r_[2.0, v], "peak_mpa": 1.0, "force_n": 1.0})
    b = sens.confidence_bands(mc).set_index("metric").loc["mean_mpa"]
    assert b.lower == pytest.approx(np.percentile(v, 2.5)) and b.upper == pytest.approx(np.percentile(v, 97.5))
    assert b.lower_pct == pytest.approx(100 * (np.percentile(v, 2.5) - 2.0) / 2.0)
    with pytest.raises(InputError, match="draw -1"):
        sens.confidence_bands(mc[mc.draw >= 0])
    with pytest.raises(InputError, match="level"):
        sens.confidence_bands(mc, level=1.5)


def test_pose_sensitivity_signs(model, poses):
    s = sens.pose_sensitivity(model, {"0_neutral": poses["0_neutral"]}, step_mm=0.25, step_deg=0.5)
    tot = s[(s.facet == "total")].set_index(["metric", "axis"]).pct_per_unit
    # y is anterior: moving the patella away from the femur unloads it
    assert tot["force_n", "dy_mm"] < -20 and tot["area_mm2", "dy_mm"] < 0
    d = sens.displacement_sensitivity(s)
    row = d[(d.facet == "total") & (d.metric == "force_n")].iloc[0]
    assert row.max_pct_per_mm >= abs(tot["force_n", "dy_mm"])
    assert row.pct_at_error_mm == pytest.approx(0.1 * row.max_pct_per_mm)


def test_bad_inputs(model, poses, raw):
    with pytest.raises(InputError, match="specimen folder"):
        sens.load_specimen(raw, "specimen_9")
    with pytest.raises(InputError, match="not found"):
        sens.position_pose(model, "95_neutral")
    with pytest.raises(InputError, match="nu_values"):
        sens.material_sweep(model, poses, [1.0], [0.5])
    with pytest.raises(InputError, match="E_values"):
        sens.material_sweep(model, poses, [0.0], [0.42])
    with pytest.raises(InputError, match="n_draws"):
        sens.draw_perturbations(0)
    with pytest.raises(InputError, match="sd_mm"):
        sens.draw_perturbations(3, sd_mm=-0.1)
    with pytest.raises(InputError, match="poses"):
        sens.kinematic_monte_carlo(model, {}, n_draws=2)


def test_run_writes_tables_with_provenance(raw, tmp_path):
    tables = sens.run(raw, tmp_path, positions=["30_neutral"], mc_positions=["30_neutral"], n_draws=3,
                      E_values=[1.0, 2.0], nu_values=[0.42, 0.45], with_table_c=False)
    assert set(tables) == {"05_material_sweep", "05_linearity_E", "05_poisson_effect", "05_model_variants",
                           "05_kinematic_mc", "05_kinematic_bands", "05_ratio_bands", "05_pose_sensitivity",
                           "05_displacement_sensitivity", "05_published_comparison", "05_table_c"}
    for name, df in tables.items():
        assert (tmp_path / f"{name}.csv").exists()
        meta = json.loads((tmp_path / f"{name}.json").read_text())
        assert meta["rows"] == len(df) and meta["parameters"]["n_draws"] == 3
    assert set(zip(tables["05_kinematic_bands"].scenario, tables["05_kinematic_bands"].method)) == {
        ("lower", "ray"), ("upper", "ray"), ("lower", "seed"), ("upper", "seed")}
    pub = tables["05_published_comparison"]
    assert pub.consistent.iloc[:2].all()


def test_table_c_layout_and_pearson(raw):
    from scipy import stats
    from pfdea.aims.validation import validation_table

    positions = ["0_neutral", "15_ir5", "0_er5", "15_neutral"]
    t = sens.table_c(raw, specimens=(1,), positions=positions, progress=False)
    published = __import__("pfdea.datasets", fromlist=["x"]).dissertation_table("C")
    assert set(t.ratio_of) == set(published.ratio_of) and (t.n == 4).all()
    rows = validation_table(raw, specimens=(1,), methods=("ray",), positions=positions, progress=False)
    f = rows[rows.facet != "total"].set_index(["source", "position", "facet"]).mean_mpa
    ratio = {s: [f[s, p, "lateral"] / f[s, p, "medial"] for p in positions] for s in ("model", "film")}
    r = stats.pearsonr(ratio["model"], ratio["film"])[0]
    assert t.set_index("ratio_of").loc["mean_stress", "r"] == pytest.approx(r)
