"""Tests of pfdea.model: reading a specimen directory, posing from digitised cubes, end to end."""
import json
import shutil

import numpy as np
import pytest

from pfdea.synth import specimens as ph
from pfdea.errors import InputError
from pfdea.frames import invert
from pfdea.model import JointModel, load_position, posed_bodies, read_points


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return ph.write_specimens(tmp_path_factory.mktemp("spec"), seed=5, numbers=(1,), edge_mm=1.5,
                              convergence_edges=())[0]


@pytest.fixture(scope="module")
def model(folder):
    return JointModel.from_directory(folder)


def _rot_err_deg(T):
    return np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1, 1)))


def test_model_parts(model):
    assert model.side == "R" and model.name == "specimen_1"
    p, f = model.patella, model.femur
    assert len(p.facet_labels) == len(p.cartilage.surface.faces)
    area = p.cartilage.surface.area_faces
    assert area[p.facet_labels == "lateral"].sum() > area[p.facet_labels == "medial"].sum()
    # thickness means near the seed's specimen 1 (4.1.2.1): patella 3.6 mm, femur 2.6 mm
    tp = np.average(p.cartilage.thickness, weights=area)
    tf = np.average(f.cartilage.thickness, weights=f.cartilage.surface.area_faces)
    assert tp == pytest.approx(3.6, abs=0.25) and tf == pytest.approx(2.6, abs=0.25)
    # thicker medially (seed Fig. 4.8)
    assert p.cartilage.thickness[p.facet_labels == "medial"].mean() > p.cartilage.thickness[p.facet_labels == "lateral"].mean()
    # articular normals face the femur (posterior of the patella)
    post = model.meshes["patella_cartilage"].center_mass - model.meshes["patella_bone"].center_mass
    assert (p.cartilage.surface.face_normals @ post > 0).mean() > 0.9


def test_specimen_2_thickness():
    s = ph.KneeShape.specimen(2)
    m = JointModel.from_meshes(ph.knee_surfaces(s, 1.5, bone_edge_mm=2.0), ph.landmarks(s))
    tp = np.average(m.patella.cartilage.thickness, weights=m.patella.cartilage.surface.area_faces)
    tf = np.average(m.femur.cartilage.thickness, weights=m.femur.cartilage.surface.area_faces)
    assert tp == pytest.approx(2.8, abs=0.25) and tf == pytest.approx(2.3, abs=0.25)


def test_true_pose_recovered_from_digitizer(folder, model):
    info = json.loads((folder / "specimen.json").read_text())
    worst_t, worst_r = 0.0, 0.0
    for _, _, trial in model.trial_folders():
        pos = load_position(trial)
        poses = posed_bodies(pos["digitizer"], model.blocks_mr)
        truth = info["true_poses"][f"{pos['position']}/trial_{pos['trial']}"]
        for body in ("patella", "tibia"):
            T_true = np.array(truth[f"T_femur_{body}"]).reshape(4, 4)
            E = invert(T_true) @ poses[f"T_femur_{body}"]
            # error at the body's articular region (about 30 mm from the cubes)
            worst_t = max(worst_t, np.linalg.norm(E[:3, 3]))
            worst_r = max(worst_r, _rot_err_deg(E))
    # digitiser noise 0.05 mm, 25-50 points a face, MR block noise 0.15 mm
    assert worst_r < 0.6 and worst_t < 1.0


def test_remount_spread_like_table_3_1(folder):
    info = json.loads((folder / "specimen.json").read_text())
    spreads = []
    for pos in ("15_neutral", "45_neutral"):
        t = np.array([np.array(info["true_poses"][f"{pos}/trial_{k}"]["T_femur_patella"]).reshape(4, 4)[:3, 3]
                      for k in (1, 2, 3)])
        spreads.append(t.std(axis=0, ddof=1).max())
    assert 0.05 < np.mean(spreads) < 2.0   # seed Table 3.1: SDs 0.07-1.18 mm


def test_end_to_end_stresses_and_trends(model):
    from pfdea.contact import Material, solve
    from pfdea.facets import summarize

    info = model.info
    rows = {}
    for pos in ("15_neutral", "15_ir5", "0_er5"):
        T = np.array(info["true_poses"][f"{pos}/trial_1"]["T_femur_patella"]).reshape(4, 4)
        res = solve(model.patella.cartilage.transformed(T), model.femur.cartilage, Material(1.0, 0.42, "linear"))
        rows[pos] = summarize(res, model.patella.facet_labels).set_index("facet")
    for pos, df in rows.items():
        for facet in ("lateral", "medial"):
            assert 0.15 < df.loc[facet, "mean_mpa"] < 1.3, (pos, facet)
            assert df.loc[facet, "peak_mpa"] < 1.6, (pos, facet)
    assert rows["15_ir5"].loc["lateral", "mean_mpa"] > rows["15_neutral"].loc["lateral", "mean_mpa"]
    assert rows["0_er5"].loc["medial", "mean_mpa"] > rows["0_er5"].loc["lateral", "mean_mpa"]


def test_film_lateral_at_ir(folder, model):
    from pfdea.sensor import facet_metrics

    frac = model.info["medial_facet_width_fraction"]
    lat = {}
    for pos in ("15_neutral", "15_ir5"):
        film = load_position(folder / "positions" / pos / "trial_1")["pressure"]
        df = facet_metrics(film, frac, side="R").set_index("facet")
        lat[pos] = df.loc["lateral", "force_n"] / df.loc["total", "force_n"]
    assert lat["15_ir5"] > lat["15_neutral"]


def test_missing_and_bad_files(folder, tmp_path):
    bad = tmp_path / "s"
    shutil.copytree(folder, bad, ignore=shutil.ignore_patterns("positions"))
    (bad / "patella_bone.stl").unlink()
    with pytest.raises(InputError, match="patella_bone.stl"):
        JointModel.from_directory(bad)
    shutil.copy(folder / "patella_bone.stl", bad / "patella_bone.stl")
    (bad / "landmarks.json").write_text("{not json")
    with pytest.raises(InputError, match="landmarks.json"):
        JointModel.from_directory(bad)
    (bad / "landmarks.json").write_text(json.dumps({"femur": {}, "patella": {}}))
    with pytest.raises(InputError, match="missing femur landmarks"):
        JointModel.from_directory(bad)
    csv = tmp_path / "d.csv"
    csv.write_text("body,face,x,y,z\nfemur,q,1,2,3\n")
    with pytest.raises(InputError, match="face labels"):
        read_points(csv)
    csv.write_text("body,face,x,y,z\nfemur,x,1,oops,3\n")
    with pytest.raises(InputError, match="numbers"):
        read_points(csv)
    with pytest.raises(InputError, match="specimen folder not found"):
        JointModel.from_directory(tmp_path / "nowhere")
