"""Tests of pfdea.jam: OpenSim JAM's current models (variable thickness, non-lumped and nonlinear
contact), JAM's HDF5 results, and the COMAK walking run of smith2019 reproduced frame by frame.

Independent references: JAM's own outputs (area, force, mean and max pressure, centre of pressure
of the walking run, frame by frame), analytic thickness on a flat plate pair, the closed forms of
the lumped laws (``K d / h``, ``-K ln(1 - d / h)``) and of two linear springs in series, scipy's
``brentq`` root of the nonlinear layer equation, and files written here with h5py.
"""
import shutil

import h5py
import numpy as np
import pytest
import trimesh
from scipy.optimize import brentq

from pfdea.contact import Material, solve
from pfdea.datasets import data_path
from pfdea.errors import InputError
from pfdea.jam import (
    JAM_CONSISTENCY_TOL,
    ContactModel,
    JamWarning,
    LayeredMaterial,
    compare_with_jam,
    contact_settings,
    read_jam_h5,
    relative_errors,
    shipped_contact_model,
)
from pfdea.opensim import read_model
from pfdea.paths import knee_geometry_dir
from pfdea.thickness import cartilage_thickness

KNEE = knee_geometry_dir()
RESOURCES = data_path("jam_resources")
WALK_H5 = RESOURCES / "smith2019_walking_0.h5"
K_5_045 = 0.55 * 5.0 / (1.45 * 0.1)      # JAM's aggregate modulus at E = 5 MPa, nu = 0.45


@pytest.fixture(scope="module")
def smith():
    return shipped_contact_model("smith2019")


@pytest.fixture(scope="module")
def lenhart():
    return shipped_contact_model("lenhart2015")


@pytest.fixture(scope="module")
def walk():
    return read_jam_h5(WALK_H5)


@pytest.fixture(scope="module")
def walk_cmp(walk, smith):
    with pytest.warns(JamWarning, match=r"on 1 frame\(s\) \[1\] JAM's two meshes"):
        return compare_with_jam(walk.states, walk.forces, smith, None)


# ------------------------------------------------------------------------------------ thickness rule
def _plate(z, x0, size=1.0, up=True):
    """One triangle at height z (normal +z when ``up``)."""
    v = np.array([[x0, 0, z], [x0 + size, 0, z], [x0, size, z]], dtype=float)
    return v, (np.array([0, 1, 2]) if up else np.array([0, 2, 1]))


def test_jam_thickness_rule_clamps_as_jams_code_does():
    """Faces 2 mm above the bone, 0.5 mm (below min), 15 mm (above max) and off the bone (no hit)."""
    bone = trimesh.Trimesh([[-5, -5, 0], [25, -5, 0], [25, 25, 0], [-5, 25, 0]], [[0, 1, 2], [0, 2, 3]],
                           process=False)
    heights_x = [(2.0, 0.0), (0.5, 3.0), (15.0, 6.0), (2.0, 60.0), (7.5, 9.0)]
    verts, faces = [], []
    for k, (z, x0) in enumerate(heights_x):
        v, f = _plate(z, x0)
        verts.append(v)
        faces.append(f + 3 * k)
    cart = trimesh.Trimesh(np.vstack(verts), np.vstack(faces), process=False)
    h, report = cartilage_thickness(cart, bone, method="jam", min_mm=1.0, max_mm=10.0, return_report=True,
                                    check_plausible=False, check_normals=False)
    np.testing.assert_allclose(h, [2.0, 1.0, 1.0, 1.0, 7.5], atol=1e-9)
    assert report.clamped_low.tolist() == [1] and report.clamped_high.tolist() == [2]
    assert report.ray_fallback.tolist() == [3]
    # pfdea's own ray rule lowers the long ray to the maximum instead (and measures the missing one)
    own = cartilage_thickness(cart, bone, method="ray", min_mm=1.0, max_mm=10.0, ray_max_mm=50.0,
                              check_plausible=False, check_normals=False)
    assert own[2] == pytest.approx(10.0) and own[3] > 1.0


def test_jam_thickness_differs_from_pfdeas_nearest_rule_where_documented(lenhart):
    """The current Lenhart model's femur (JAM's rule, 1-10 mm, on the subchondral patch) vs pfdea's nearest rule."""
    from pfdea.mesh import load

    bone = load(KNEE / "lenhart2015-R-femur-subchondral-bone.stl", units="m")
    report = lenhart.thickness_reports["target"]
    jam = lenhart.target.thickness
    np.testing.assert_array_equal(jam, report.thickness)
    near = cartilage_thickness(lenhart.target.surface, bone, method="nearest", min_mm=1.0, max_mm=10.0,
                               check_plausible=False)
    assert jam.mean() == pytest.approx(1.962, abs=0.002) and near.mean() == pytest.approx(2.580, abs=0.002)
    special = np.zeros(len(jam), bool)
    special[report.ray_fallback] = special[report.clamped_high] = True
    assert report.n_fallback == 2782 and report.n_clamped_high == 1720
    assert (jam[special] == 1.0).all()
    # elsewhere a ray is never shorter than the nearest distance
    assert (jam[~special] >= near[~special] - 1e-9).all()


# ------------------------------------------------------------------------------------ laws
def test_lumped_nonlinear_law_is_the_seeds_log_law(tmp_path):
    text = (RESOURCES / "lenhart2015.osim").read_text()
    lumped = text.replace("<use_lumped_contact_model>false</use_lumped_contact_model>",
                          "<use_lumped_contact_model>true</use_lumped_contact_model>")
    assert lumped != text
    (tmp_path / "lumped.osim").write_text(lumped)
    s = contact_settings(read_model(tmp_path / "lumped.osim"))
    assert (s.formulation, s.lumped) == ("nonlinear", True)
    assert s.material == Material(E=5.0, nu=0.45, law="log")
    d = np.linspace(0.0, 0.98, 50) * 4.0
    np.testing.assert_allclose(s.material.stress(d, 4.0), -K_5_045 * np.log(1 - d / 4.0), rtol=1e-12, atol=1e-15)
    # the non-lumped law with equal layers is the same law
    _, p = LayeredMaterial(5.0, 0.45, 5.0, 0.45, "nonlinear").spring_stress(d, 1.5, 2.5)
    np.testing.assert_allclose(p, s.material.stress(d, 4.0), rtol=1e-12, atol=1e-12)
    # and so is its tangent continuation past LOG_LAW_LIMIT
    far = np.array([3.99, 4.5, 6.0])
    np.testing.assert_allclose(LayeredMaterial(5.0, 0.45, 5.0, 0.45, "nonlinear").spring_stress(far, 1.5, 2.5)[1],
                               s.material.stress(far, 4.0), rtol=1e-10)


def test_non_lumped_linear_is_two_springs_in_series_and_lumped_when_equal(smith, walk):
    rng = np.random.default_rng(3)
    d, hc, ht = rng.uniform(0, 2, 200), rng.uniform(1, 4, 200), rng.uniform(1, 4, 200)
    h, p = LayeredMaterial(5.0, 0.45, 12.0, 0.3, "linear").spring_stress(d, hc, ht)
    kc, kt = K_5_045 / hc, 0.7 * 12.0 / (1.3 * 0.4) / ht
    np.testing.assert_allclose(p, kc * kt / (kc + kt) * d, rtol=1e-12)
    np.testing.assert_allclose(h, hc + ht)
    # on a real walking pose with JAM's variable thickness: equal layers give the lumped result
    T = smith.pose(walk.states.iloc[60])
    lumped = smith.solve(T=T)
    layered = smith.with_material(LayeredMaterial(5.0, 0.45, 5.0, 0.45, "linear")).solve(T=T)
    assert lumped.in_contact.sum() > 100
    np.testing.assert_allclose(layered.stress, lumped.stress, rtol=1e-12, atol=1e-14)


def test_nonlinear_solve_satisfies_its_equation_on_every_face(lenhart, walk):
    unequal = LayeredMaterial(5.0, 0.45, 10.0, 0.40, "nonlinear")
    for model in (lenhart, lenhart.with_material(unequal)):
        res = model.solve(T=model.pose(walk.states.iloc[45]))
        on = np.flatnonzero(res.stress > 0)
        assert len(on) > 100 and not res.over_thickness.any()
        hc, ht = model.casting.thickness[on], model.target.thickness[res.partner[on]]
        dc, dt = model.material.layer_depths(res.stress[on], hc, ht)
        assert np.abs(dc + dt - res.depth[on]).max() < 1e-9
        # an independent root finder on a sample of faces
        Kc, Kt = model.material.K_casting, model.material.K_target
        for i in on[:: max(1, len(on) // 25)]:
            hci, hti, di = model.casting.thickness[i], model.target.thickness[res.partner[i]], res.depth[i]
            root = brentq(lambda q: hci * (1 - np.exp(-q / Kc)) + hti * (1 - np.exp(-q / Kt)) - di, 0.0, 1e4,
                          xtol=1e-14, rtol=1e-14)
            assert res.stress[i] == pytest.approx(root, rel=1e-10)


def test_layered_material_through_solve_and_trajectory(lenhart, walk):
    run = lenhart.run(walk.states, frames=[10, 45, 80])
    for k, i in enumerate([10, 45, 80]):
        one = lenhart.frame_stats(lenhart.solve(walk.states.iloc[i]))
        assert run["force_n"].iloc[k] == pytest.approx(one["force_n"], rel=1e-9)
        assert run["max_mpa"].iloc[k] == pytest.approx(one["max_mpa"], rel=1e-9)
    with pytest.raises(InputError, match="material: expected"):
        solve(lenhart.casting, lenhart.target, object())
    with pytest.raises(InputError, match="formulation"):
        LayeredMaterial(5.0, 0.45, 5.0, 0.45, "cubic")
    with pytest.raises(InputError, match="nu"):
        LayeredMaterial(5.0, 0.5, 5.0, 0.45)


# ------------------------------------------------------------------------------------ models
def test_shipped_models_carry_the_settings_of_their_files(smith, lenhart):
    s = smith.settings
    assert (s.formulation, s.lumped, s.E_mpa, s.nu) == ("linear", True, 5.0, 0.45)
    assert (s.casting.min_thickness_mm, s.casting.max_thickness_mm) == (2.0, 10.0)
    assert (s.target.min_thickness_mm, s.target.max_thickness_mm) == (1.0, 20.0)
    assert smith.material == Material(E=5.0, nu=0.45, law="linear")
    assert isinstance(lenhart.material, LayeredMaterial) and lenhart.material.law == "log"
    assert sorted(smith.stand_ins) == ["smith2019-R-femur-bone.stl", "smith2019-R-femur-cartilage.stl",
                                       "smith2019-R-patella-bone.stl", "smith2019-R-patella-cartilage.stl"]
    assert set(smith.mesh_paths) == {"casting", "target", "casting_back", "target_back"}
    old = shipped_contact_model("lenhart2015_2020")
    assert (old.casting.thickness == 3.0).all() and old.settings.E_mpa == 10.0
    with pytest.raises(InputError, match="shipped models are"):
        shipped_contact_model("lenhart2099")


def test_models_pfdea_cannot_reproduce_are_refused_with_the_reason(tmp_path):
    text = (RESOURCES / "smith2019.osim").read_text()
    (tmp_path / "smith2019.osim").write_text(text)
    # the back mesh is missing (the folder holds the cartilage only)
    for name in ("smith2019-R-patella-cartilage.stl", "smith2019-R-femur-cartilage.stl"):
        shutil.copy(KNEE / name.replace("smith2019", "lenhart2015"), tmp_path / name)
    with pytest.raises(InputError, match="smith2019-R-patella-bone.stl.*back mesh.*variable thickness"):
        ContactModel(tmp_path / "smith2019.osim")
    # variable thickness without a mesh_back_file
    no_back = text.replace("<mesh_back_file>smith2019-R-patella-bone.stl</mesh_back_file>", "<mesh_back_file />")
    (tmp_path / "no_back.osim").write_text(no_back)
    with pytest.raises(InputError, match="names no mesh_back_file"):
        ContactModel(tmp_path / "no_back.osim")
    # another contact formulation under the same name
    start = text.index('<Smith2018ArticularContactForce name="pf_contact">')
    end = text.index("</Smith2018ArticularContactForce>", start)
    other = (text[:start] + text[start:end].replace("Smith2018ArticularContactForce", "ElasticFoundationForce")
             + "</ElasticFoundationForce>" + text[end + len("</Smith2018ArticularContactForce>"):])
    (tmp_path / "other.osim").write_text(other)
    with pytest.raises(InputError, match="is a ElasticFoundationForce.*another contact formulation"):
        ContactModel(tmp_path / "other.osim")
    # a positive min_proximity
    start = text.index('<Smith2018ArticularContactForce name="pf_contact">')
    minp = text[:start] + text[start:].replace("<min_proximity>0</min_proximity>", "<min_proximity>0.001</min_proximity>", 1)
    assert minp != text
    (tmp_path / "minp.osim").write_text(minp)
    with pytest.raises(InputError, match="min_proximity"):
        ContactModel(tmp_path / "minp.osim", KNEE, mesh_files={"smith2019-R-patella-cartilage.stl": "x"})
    with pytest.raises(InputError, match=r"mesh_files\['smith2019-R-patella-bone.stl'\]"):
        ContactModel(tmp_path / "smith2019.osim", mesh_files={"smith2019-R-patella-bone.stl": tmp_path / "none.stl"})


# ------------------------------------------------------------------------------------ HDF5 results
def test_read_jam_h5_reads_the_walking_run(walk):
    assert walk.model_name == "smith2019" and len(walk.states) == 101
    assert walk.states.attrs["in_degrees"] is True and walk.states.attrs["column_style"] == "plain"
    with h5py.File(WALK_H5, "r") as f:
        np.testing.assert_array_equal(walk.states["pf_tx_r"], f["smith2019/coordinateset/pf_tx_r/value"][()])
        force = f["smith2019/forceset/Smith2018ArticularContactForce/pf_contact/patella_cartilage/total_contact_force"][()]
    np.testing.assert_array_equal(walk.forces["pf_contact.patella_cartilage.total.contact_force_y"], force[:, 1])
    assert set(walk.contact_meshes["pf_contact"]) == {"patella_cartilage", "femur_cartilage"}
    assert walk.convergence.shape == (122, 4) and set(walk.convergence["converged"]) == {0.0, 1.0}


def test_walking_run_reproduced_frame_by_frame(walk, walk_cmp):
    check = walk.consistency(casting="patella_cartilage", target="femur_cartilage")
    assert check.loc[~check.consistent, "frame"].tolist() == [1]     # the meshes' forces disagree by 30 %
    assert check["force_difference"].abs()[check.consistent].max() < JAM_CONSISTENCY_TOL
    np.testing.assert_array_equal(walk_cmp["jam_consistent"], check["consistent"])
    assert any("jam_consistent" in w for w in walk_cmp.attrs["warnings"])
    err = relative_errors(walk_cmp)
    good = err.loc[check.loc[check.consistent, "frame"]]
    assert len(good) == 100 and (good.abs() < 0.005).all().all(), good.abs().max()
    cop = walk_cmp.loc[check.consistent, ["cop_x_mm", "cop_y_mm", "cop_z_mm"]].to_numpy()
    jam = walk_cmp.loc[check.consistent, ["jam_cop_x_mm", "jam_cop_y_mm", "jam_cop_z_mm"]].to_numpy()
    assert np.abs(cop - jam).max() < 0.01
    # the inconsistent frame is not what its pose gives: JAM's area there is 17 times pfdea's
    assert err.loc[1, "area_mm2"] < -0.9


def _write_walk_copy(path, src, keep, group="subject01", drop=None, reshape=None):
    """A JAM-layout copy of the walking file: rows ``keep``, model group renamed, datasets dropped/reshaped."""
    with h5py.File(src, "r") as f, h5py.File(path, "w") as g:
        g["time"] = f["time"][()][keep]
        for name in f["smith2019/coordinateset"]:
            if name.startswith(("pf_", "knee_")):
                g[f"{group}/coordinateset/{name}/value"] = f[f"smith2019/coordinateset/{name}/value"][()][keep]
        base = "forceset/Smith2018ArticularContactForce/pf_contact"
        for mesh in ("patella_cartilage", "femur_cartilage"):
            for key in f[f"smith2019/{base}/{mesh}"]:
                if key.startswith("total_"):
                    data = f[f"smith2019/{base}/{mesh}/{key}"][()][keep]
                    if reshape and key == reshape:
                        data = data[:, 0]
                    if drop != key:
                        g[f"{group}/{base}/{mesh}/{key}"] = data
    return path


def test_the_same_code_reads_another_walking_file_of_the_layout(tmp_path, smith, walk_cmp):
    keep = np.arange(0, 101, 7)
    copy = read_jam_h5(_write_walk_copy(tmp_path / "walk.h5", WALK_H5, keep))
    assert copy.model_name == "subject01" and copy.convergence is None and len(copy.states) == len(keep)
    cmp = compare_with_jam(copy.states, copy.forces, smith, None)
    cols = ["area_mm2", "force_n", "mean_mpa", "max_mpa", "jam_area_mm2", "jam_force_n", "jam_max_mpa"]
    np.testing.assert_allclose(cmp[cols].to_numpy(), walk_cmp.iloc[keep][cols].to_numpy(), rtol=1e-9)
    assert copy.consistency()["converged"].isna().all()


def test_files_that_are_not_jams_layout_are_refused(tmp_path):
    (tmp_path / "text.h5").write_text("time,value\n0,1\n")
    with pytest.raises(InputError, match="not an HDF5 file"):
        read_jam_h5(tmp_path / "text.h5")
    with pytest.raises(InputError, match="no such file"):
        read_jam_h5(tmp_path / "none.h5")
    with h5py.File(tmp_path / "notime.h5", "w") as g:
        g["smith2019/coordinateset/pf_tx_r/value"] = np.zeros(3)
    with pytest.raises(InputError, match="no 'time' dataset"):
        read_jam_h5(tmp_path / "notime.h5")
    with h5py.File(tmp_path / "nomodel.h5", "w") as g:
        g["time"] = np.arange(3.0)
        g["comak/time"] = np.arange(3.0)
    with pytest.raises(InputError, match="one model group holding 'coordinateset' and 'forceset'"):
        read_jam_h5(tmp_path / "nomodel.h5")
    keep = np.arange(5)
    with pytest.raises(InputError, match="total_max_pressure'? dataset|no 'total_max_pressure'"):
        read_jam_h5(_write_walk_copy(tmp_path / "drop.h5", WALK_H5, keep, drop="total_max_pressure"))
    with pytest.raises(InputError, match=r"total_contact_force: shape \(5,\), expected \(5, 3\)"):
        read_jam_h5(_write_walk_copy(tmp_path / "shape.h5", WALK_H5, keep, reshape="total_contact_force"))
    path = _write_walk_copy(tmp_path / "short.h5", WALK_H5, keep)
    with h5py.File(path, "a") as g:
        del g["subject01/coordinateset/pf_tx_r/value"]
        g["subject01/coordinateset/pf_tx_r/value"] = np.zeros(4)
    with pytest.raises(InputError, match=r"pf_tx_r/value: shape \(4,\)"):
        read_jam_h5(path)
    with h5py.File(tmp_path / "noforces.h5", "w") as g:
        g["time"] = np.arange(3.0)
        g["m/coordinateset/pf_tx_r/value"] = np.zeros(3)
        g.create_group("m/forceset")
    with pytest.raises(InputError, match="no JAM contact outputs"):
        read_jam_h5(tmp_path / "noforces.h5")


def test_shipped_files_match_the_digests_of_their_source_note():
    import hashlib
    import re

    note = (RESOURCES / "SOURCE.md").read_text()
    rows = re.findall(r"^\| `([^`]+)` \|[^|]*\| `([0-9a-f]{64})` \|$", note, flags=re.MULTILINE)
    assert {name for name, _ in rows} == {"smith2019.osim", "lenhart2015.osim", "smith2019_walking_0.h5",
                                          "LICENSE-jam-resources-Apache-2.0.txt"}
    for name, digest in rows:
        assert hashlib.sha256((RESOURCES / name).read_bytes()).hexdigest() == digest, name
