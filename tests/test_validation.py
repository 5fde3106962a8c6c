"""Tests of pfdea.aims.validation: the shared "solve one position" step, the sensel-grid resampling and
the map metrics (Aim 2, seed chapter 4)."""
import json

import numpy as np
import pandas as pd
import pytest
import trimesh

from pfdea.aims import validation as v
from pfdea.contact import Cartilage, Material, solve
from pfdea.errors import InputError
from pfdea.frames import rotation_angle_deg


@pytest.fixture(scope="module")
def raw(phantom_raw_2mm):
    return phantom_raw_2mm


@pytest.fixture(scope="module")
def model(raw):
    return v.load_specimen(raw / "specimens" / "specimen_1")


def _flat_pair(z_gap=0.5, n=8):
    """A flat patellar grid (normal -z) 0.5 mm into a flat femur (normal +z): uniform stress."""
    xs = np.linspace(-5, 5, n + 1)
    X, Y = np.meshgrid(xs, xs)
    verts = np.c_[X.ravel(), Y.ravel(), np.full(X.size, -z_gap)]
    idx = np.arange(X.size).reshape(X.shape)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.r_[np.c_[a, c, b], np.c_[a, d, c]]           # wound for normal -z
    pat = trimesh.Trimesh(verts, faces, process=False)
    sq = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    fem = trimesh.Trimesh(20 * sq, [[0, 1, 2], [0, 2, 3]], process=False)
    patella = Cartilage(pat, np.full(len(faces), 2.0), min_area_mm2=0, min_faces=0)
    femur = Cartilage(fem, [2.0, 2.0], min_area_mm2=0, min_faces=0)
    return patella, femur


def test_resampling_conserves_force_flat():
    patella, femur = _flat_pair()
    res = solve(patella, femur, Material())
    assert res.force_n > 0
    T = np.eye(4)
    T[:2, 3] = [27.94, 27.94]   # centre of the 44 x 44 film at the sheet's centre
    geom = v.FilmGeometry(T)
    grid = v.model_to_sensel_grid(res, patella, geom)
    assert grid.shape == (44, 44)
    assert grid.sum() * geom.sensel_area_mm2 == pytest.approx(res.force_n, rel=1e-9)
    # uniform stress K d / h: interior sensels see it (faces are smaller than sensels, area-averaged)
    K = Material().K
    assert grid.max() < 2.5 * K * 0.5 / 4.0
    assert (grid > 0).sum() * geom.sensel_area_mm2 == pytest.approx(100.0, rel=0.35)


def test_resampling_projection_on_tilted_sheet():
    patella, femur = _flat_pair()
    res = solve(patella, femur, Material())
    from pfdea.frames import rotation
    T = np.eye(4)
    T[:2, 3] = 27.94
    T = T @ rotation("x", 30.0)       # the film plane tilted 30 degrees to the sheet
    grid = v.model_to_sensel_grid(res, patella, v.FilmGeometry(T))
    assert grid.sum() * 1.6129 == pytest.approx(res.force_n * np.cos(np.radians(30)), rel=1e-9)
    grid_u = v.model_to_sensel_grid(res, patella, v.FilmGeometry(T, projected=False))
    assert grid_u.sum() * 1.6129 == pytest.approx(res.force_n, rel=1e-9)


def test_resampling_rejects_mismatched_mesh(model):
    patella, femur = _flat_pair()
    res = solve(patella, femur, Material())
    with pytest.raises(InputError, match="not the same mesh"):
        v.model_to_sensel_grid(res, model)


def test_dice_and_map_correlation():
    rng = np.random.default_rng(0)
    a = rng.uniform(0, 1, (44, 44)) * (rng.uniform(size=(44, 44)) > 0.5)
    assert v.dice(a > 0, a > 0) == 1.0
    assert v.map_metrics(a, a)["dice"] == 1.0
    assert v.map_correlation(a, a) == pytest.approx(1.0)
    assert v.dice(a > 0, np.zeros_like(a, bool)) == 0.0
    b = np.zeros((2, 2), bool)
    b[0, 0] = True
    c = b.copy()
    c[0, 1] = True
    assert v.dice(b, c) == pytest.approx(2 * 1 / 3)
    with pytest.raises(InputError):
        v.dice(b, np.zeros((3, 3)))


def test_solve_position_on_phantom(raw, model):
    folder = raw / "specimens" / "specimen_1"
    info = json.loads((folder / "specimen.json").read_text())
    for pos in ("0_neutral", "15_ir5"):
        res, rows = v.solve_position(model, folder / "positions" / pos, method="ray")
        assert list(rows.columns) == ["specimen", "position", "trial", "method", "source", "facet",
                                      "area_mm2", "mean_mpa", "peak_mpa", "force_n"]
        assert set(rows.source) == {"model", "film"} and len(rows) == 6
        m = rows[rows.source == "model"].set_index("facet")
        f = rows[rows.source == "film"].set_index("facet")
        # stresses in the physiological range of Tables 4.1/4.2 (0.1 - 1.5 MPa)
        assert ((m.loc[["lateral", "medial"], "mean_mpa"] > 0.05) & (m.loc[["lateral", "medial"], "mean_mpa"] < 1.5)).all()
        assert (m.peak_mpa < 2.5).all() and (f.peak_mpa <= 1.6 + 1e-9).all()
        assert f.loc["total", "force_n"] > 20
        # the model force is the phantom's target (the pose was solved for it), within the cube noise
        target = info["true_poses"][f"{pos}/trial_1"]["target_force_n"]
        assert m.loc["total", "force_n"] == pytest.approx(target, rel=0.35)
        assert res.force_n == pytest.approx(m.loc["total", "force_n"])
        # the pose recovered from the cubes matches the phantom's true pose
        pose = v.position_pose(model, folder / "positions" / pos)
        true = np.array(info["true_poses"][f"{pos}/trial_1"]["T_femur_patella"]).reshape(4, 4)
        err = np.linalg.inv(true) @ pose["T_femur_patella"]
        assert rotation_angle_deg(err) < 0.5
        assert np.linalg.norm(pose["T_femur_patella"][:3, 3] - true[:3, 3]) < 1.0


def test_phantom_film_geometry_overlaps_film(raw, model):
    """The resampled model map sits where the phantom's film sees the contact (Dice well above the
    value of a shifted map)."""
    folder = raw / "specimens" / "specimen_1" / "positions" / "15_ir5"
    res, _ = v.solve_position(model, folder, film=False)
    geom = v.film_geometry(model)
    assert geom.source == "specimen.json"
    grid = v.model_to_sensel_grid(res, model, geom)
    film = v.position_pose(model, folder)["pressure"].pressure[0]
    thr = 0.03
    d = v.dice(grid > thr, film > thr)
    assert d > 0.7
    assert v.dice(np.roll(grid, 8, axis=1) > thr, film > thr) < d - 0.2
    assert v.map_correlation(grid, film, thr) > 0.6
    # force conservation on the real mesh: unprojected resampling keeps the whole DEA force
    import dataclasses
    g_u = dataclasses.replace(geom, projected=False)
    assert v.model_to_sensel_grid(res, model, g_u).sum() * geom.sensel_area_mm2 == pytest.approx(res.force_n, rel=1e-9)


def test_validation_table_and_statistics(raw):
    t = v.validation_table(raw, specimens=(1,), positions=["0_er5", "0_ir5"], progress=False)
    assert len(t) == 2 * 2 * 2 * 3
    comp = v.facet_comparison(t)
    assert list(comp.columns) == ["specimen", "position", "method", "facet", "exp_mean_mpa", "dea_mean_mpa",
                                  "exp_peak_mpa", "dea_peak_mpa"]
    assert comp.position.tolist()[:4] == ["0_er5", "0_er5", "0_ir5", "0_ir5"]
    lm = v.lateral_medial(comp)
    row = comp[(comp.position == "0_ir5") & (comp.method == "ray")].set_index("facet")
    assert lm[(lm.position == "0_ir5") & (lm.method == "ray")].dea_mean_ratio.item() == pytest.approx(
        row.loc["lateral", "dea_mean_mpa"] / row.loc["medial", "dea_mean_mpa"])
    # internal rotation loads the lateral facet more than external rotation does (seed Figure 4.16)
    r = lm[lm.method == "ray"].set_index("position")
    assert r.loc["0_ir5", "dea_mean_ratio"] > r.loc["0_er5", "dea_mean_ratio"]
    assert r.loc["0_ir5", "exp_mean_ratio"] > r.loc["0_er5", "exp_mean_ratio"]


def test_agreement_reproduces_published_recomputation():
    from pfdea.datasets import dissertation_table
    from pfdea.stats import pearson

    t = pd.concat([dissertation_table("4.1"), dissertation_table("4.2")]).assign(method="seed")
    a = v.agreement(t).set_index("key").value
    t1 = dissertation_table("4.1")
    lat = t1[t1.facet == "lateral"]
    assert a["spec1_lateral_peak_pearson_r"] == pytest.approx(pearson(lat.exp_peak_mpa, lat.dea_peak_mpa)[0])
    with pytest.raises(InputError, match="two specimens"):
        v.agreement(t[t.specimen == 1])


def test_convergence_change():
    s = pd.DataFrame({"edge_mm": [2.0, 1.0, 0.5], "method": "ray", "facet": "total",
                      "mean_mpa": [1.0, 1.1, 1.1], "peak_mpa": [2.0, 2.0, 1.8], "force_n": [1.0, 1.0, 1.0]})
    c = v.convergence_change(s)
    assert c.from_mm.tolist() == [2.0, 1.0] and c.to_mm.tolist() == [1.0, 0.5]
    assert c.avg_stress_change_pct.tolist() == pytest.approx([5.0, 5.0])


def test_bad_inputs(tmp_path, model):
    with pytest.raises(InputError, match="no trial_<k> folders"):
        v.resolve_trial(tmp_path)
    with pytest.raises(InputError, match="specimen folder not found"):
        v.validation_table(tmp_path, specimens=(1,), progress=False)
    with pytest.raises(InputError):
        v.FilmGeometry(np.diag([1.0, 1.0, -1.0, 1.0]))
