"""Tests of pfdea.opensim (and pfdea.jam on the 2020 release) on the shipped Lenhart 2015 knee and its
OpenSim JAM simulations (JAM's current models, laws and HDF5 results: tests/test_jam.py).

Independent references: the storage text itself (cells parsed here with plain ``float``), the
model XML (read here with ElementTree), scipy's Rotation for OpenSim's SpatialTransform
convention (body-fixed rotations in order, then translations along the parent axes), and JAM's
own contact outputs (area, force, mean and max pressure, centre of pressure) frame by frame.
"""
import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from pfdea.errors import InputError
from pfdea.jam import (
    ContactModel,
    compare_hit_rules,
    compare_with_jam,
    contact_settings,
    facet_labels,
    relative_errors,
)
from pfdea.opensim import (
    body_transform,
    coordinate_values,
    joint_transform,
    read_model,
    read_storage,
)
from pfdea.paths import knee_geometry_dir

KNEE = knee_geometry_dir()
OSIM = KNEE / "lenhart2015.osim"
STATES = KNEE / "passive_flexion_states.sto"
FORCES = KNEE / "passive_flexion_ForceReporter_forces.sto"
WALK = KNEE / "walking_comak_values.sto"
PF = ("pf_flex_r", "pf_rot_r", "pf_tilt_r", "pf_tx_r", "pf_ty_r", "pf_tz_r")


@pytest.fixture(scope="module")
def model():
    return read_model(OSIM)


@pytest.fixture(scope="module")
def states():
    return read_storage(STATES)


@pytest.fixture(scope="module")
def forces():
    return read_storage(FORCES)


@pytest.fixture(scope="module")
def contact(model):
    return ContactModel(model, KNEE)


def _header_and_rows(path, n_rows):
    """The genuine file's header lines, label line and first data lines (text)."""
    lines = path.read_text().splitlines()
    end = lines.index("endheader")
    return lines[:end + 1], lines[end + 1], lines[end + 2:end + 2 + n_rows]


def _write(tmp_path, name, header, labels, rows):
    path = tmp_path / name
    path.write_text("\n".join(list(header) + [labels] + list(rows)) + "\n")
    return path


# ------------------------------------------------------------------------------------ storage files
def test_read_storage_states_path_style_radians(states):
    assert states.shape == (251, 105)
    assert states.attrs["in_degrees"] is False and states.attrs["column_style"] == "path"
    assert states.attrs["name"] == "States" and states.attrs["header"]["nRows"] == "251"
    assert states.columns[0] == "time" and "/jointset/pf_r/pf_flex_r/value" in states.columns
    # one row checked against the text, cell by cell
    _, labels, rows = _header_and_rows(STATES, 120)
    cells = [float(c) for c in rows[119].split("\t")]
    assert labels.split("\t") == list(states.columns)
    np.testing.assert_array_equal(states.iloc[119].to_numpy(), cells)
    np.testing.assert_allclose(states["time"].to_numpy(), np.arange(251) * 0.01, atol=1e-12)


def test_read_storage_walking_plain_style_degrees():
    walk = read_storage(WALK)
    assert walk.shape == (112, 53) and walk.attrs["in_degrees"] is True
    assert walk.attrs["column_style"] == "plain" and walk.attrs["name"] == "COMAK Model Values"
    _, _, rows = _header_and_rows(WALK, 1)
    assert walk["knee_flex_r"].iloc[0] == float(rows[0].split("\t")[16])
    # knee flexion of walking in degrees: somewhere between -10 and 80
    assert -10 < walk["knee_flex_r"].min() < 10 and 40 < walk["knee_flex_r"].max() < 80


def test_read_storage_forces_keeps_free_text_header(forces):
    assert forces.shape == (251, 623) and forces.attrs["name"] == "ModelForces"
    assert any("generalized force" in line for line in forces.attrs["header_lines"])
    assert forces.attrs["in_degrees"] is False


def test_coordinate_values_maps_both_styles(states, model):
    coords = coordinate_values(states, model)
    assert list(coords.columns[:1]) == ["time"] and len(coords.columns) == 1 + 52
    np.testing.assert_array_equal(coords["pf_tx_r"], states["/jointset/pf_r/pf_tx_r/value"])
    walk = coordinate_values(read_storage(WALK), model)
    assert set(walk.columns) == set(coords.columns)
    bad = pd.DataFrame({"/jointset/knee_r/pf_flex_r/value": [0.0]})
    with pytest.raises(InputError, match="puts 'pf_flex_r' in joint 'knee_r'"):
        coordinate_values(bad, model)


def _to_plain_degrees(model, header, labels, rows):
    """Rewrite genuine path-style radian rows as plain-style degree rows (rotational coordinates x 180/pi)."""
    names = labels.split("\t")
    keep = [0] + [i for i, n in enumerate(names) if n.endswith("/value")]
    new_labels = ["time"] + [names[i].split("/")[3] for i in keep[1:]]
    new_rows = []
    for row in rows:
        cells = row.split("\t")
        out = [cells[0]]
        for i, coord in zip(keep[1:], new_labels[1:]):
            v = float(cells[i])
            out.append(repr(float(np.degrees(v))) if model.coordinates[coord].motion_type == "rotational" else repr(v))
        new_rows.append("\t".join(out))
    new_header = [h.replace("inDegrees=no", "inDegrees=yes").replace("nColumns=105", f"nColumns={len(new_labels)}")
                  .replace("nRows=251", f"nRows={len(rows)}") for h in header]
    return new_header, "\t".join(new_labels), new_rows


def test_plain_degrees_and_path_radians_give_the_same_poses(tmp_path, model, states):
    header, labels, rows = _header_and_rows(STATES, 251)
    picks = [0, 60, 130, 200, 250]
    h2, l2, r2 = _to_plain_degrees(model, header, labels, [rows[i] for i in picks])
    plain = read_storage(_write(tmp_path, "cut_plain_deg.mot", h2, l2, r2))
    assert plain.attrs["in_degrees"] is True and plain.attrs["column_style"] == "plain"
    T_deg = joint_transform(model, "pf_r", plain)
    T_rad = joint_transform(model, "pf_r", states.iloc[picks])
    np.testing.assert_allclose(T_deg, T_rad, atol=1e-9)
    # the same through body_transform, and with the flag overridden the poses change
    np.testing.assert_allclose(body_transform(model, "femur_distal_r", "patella_r", plain), T_rad, atol=1e-9)
    assert not np.allclose(joint_transform(model, "pf_r", plain, in_degrees=False), T_rad, atol=1e-3)


def test_whitespace_separated_storage_and_nan_spellings(tmp_path):
    path = _write(tmp_path, "blank.mot", ["Coordinates", "version=1", "inDegrees=yes", "endheader"],
                  "time   knee_flex_r   value", ["0.0   10.5   -nan(ind)", "0.1   11.0   1.#QNAN", "0.2 12 inf"])
    t = read_storage(path)
    assert t.columns.tolist() == ["time", "knee_flex_r", "value"] and t.attrs["in_degrees"] is True
    assert np.isnan(t["value"].iloc[:2]).all() and t["value"].iloc[2] == np.inf


@pytest.mark.parametrize("case, message", [
    ("no_endheader", r"no 'endheader' line"),
    ("ragged", r"line 11: 104 cells but 105 column labels \(ragged row\)"),
    ("text_cell", r"line 12, column '/jointset/pf_r/pf_flex_r/value': 'abc' is not a number"),
    ("degrees", r"inDegrees='maybe'; expected yes or no"),
    ("duplicate", r"duplicate column labels \['time'\]"),
    ("no_labels", r"no column labels after 'endheader'"),
])
def test_malformed_storage_files_name_file_and_line(tmp_path, case, message):
    # (a header nRows / nColumns that disagrees with the table is read with a warning:
    # tests/test_faults_opensim.py)
    header, labels, rows = _header_and_rows(STATES, 3)
    header = [h.replace("nRows=251", "nRows=3") for h in header]
    if case == "no_endheader":
        header = header[:-1]
    elif case == "ragged":
        rows[1] = rows[1].rsplit("\t", 1)[0]
    elif case == "text_cell":
        cells = rows[2].split("\t")
        cells[labels.split("\t").index("/jointset/pf_r/pf_flex_r/value")] = "abc"
        rows[2] = "\t".join(cells)
    elif case == "degrees":
        header = [h.replace("inDegrees=no", "inDegrees=maybe") for h in header]
    elif case == "duplicate":
        labels = labels.replace("/jointset/gnd_pelvis/pelvis_tilt/value", "time", 1)
    elif case == "no_labels":
        labels, rows = "", []
    path = _write(tmp_path, f"{case}.sto", header, labels, rows)
    with pytest.raises(InputError, match=message) as err:
        read_storage(path)
    assert str(path) in str(err.value)


def test_storage_missing_or_empty(tmp_path):
    with pytest.raises(InputError, match="no such storage file"):
        read_storage(tmp_path / "nope.sto")
    (tmp_path / "empty.sto").write_text("\n\n")
    with pytest.raises(InputError, match="file is empty"):
        read_storage(tmp_path / "empty.sto")


def test_storage_without_indegrees_needs_the_flag(tmp_path, model):
    path = _write(tmp_path, "nodeg.mot", ["x", "endheader"], "time\t" + "\t".join(PF), ["0\t0\t0\t0\t0.05\t0\t0"])
    table = read_storage(path)
    assert table.attrs["in_degrees"] is None
    with pytest.raises(InputError, match="does not say whether its angles are in degrees"):
        joint_transform(model, "pf_r", table)
    assert joint_transform(model, "pf_r", table, in_degrees=False)[0, 0, 3] == pytest.approx(50.0)


# ------------------------------------------------------------------------------------ model and joints
def test_model_reads_joints_and_contact_settings(model):
    xml = ET.parse(OSIM).getroot()
    defaults = {c.get("name"): float(c.findtext("default_value")) for c in xml.iter("Coordinate")}
    assert {n: c.default_value for n, c in model.coordinates.items()} == defaults
    pf = model.joints["pf_r"]
    assert (pf.kind, pf.parent_body, pf.child_body, pf.frames) == ("CustomJoint", "femur_distal_r", "patella_r", {})
    assert [a.coordinates for a in pf.axes] == [(c,) for c in PF]
    assert [a.function_kind for a in pf.axes] == ["LinearFunction"] * 6
    np.testing.assert_array_equal([a.axis for a in pf.axes], [[0, 0, 1], [1, 0, 0], [0, 1, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    s = contact_settings(model, "pf_contact")
    assert (s.casting.mesh_file, s.target.mesh_file) == ("lenhart2015-R-patella-cartilage.stl",
                                                         "lenhart2015-R-femur-cartilage.stl")
    assert (s.casting.body, s.target.body) == ("patella_r", "femur_distal_r")
    assert s.E_mpa == pytest.approx(10.0) and s.nu == pytest.approx(0.45)
    assert s.casting.thickness_mm == pytest.approx(3.0) and s.target.thickness_mm == pytest.approx(3.0)
    assert (s.min_proximity_mm, s.max_proximity_mm, s.formulation, s.lumped) == (0.0, pytest.approx(20.0),
                                                                                "linear", True)
    # JAM's K = (1 - nu) E / ((1 + nu)(1 - 2 nu)) with the mean E and nu
    assert s.material.K == pytest.approx(0.55 * 10.0 / (1.45 * 0.1))
    with pytest.raises(InputError, match="no Smith2018ArticularContactForce named 'xx'"):
        contact_settings(model, "xx")


def test_joint_transform_default_pose(model):
    T = joint_transform(model, "pf_r")
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-15)
    expected = [1000 * model.coordinates[c].default_value for c in ("pf_tx_r", "pf_ty_r", "pf_tz_r")]
    np.testing.assert_allclose(T[:3, 3], expected)
    np.testing.assert_allclose(T[:3, 3], [53.0, 5.0, 4.0])
    np.testing.assert_allclose(joint_transform(model, "knee_r"), np.eye(4), atol=1e-15)


@pytest.mark.parametrize("coord, axis, sign", [("pf_flex_r", "z", -1.0), ("pf_rot_r", "x", 1.0),
                                               ("pf_tilt_r", "y", 1.0)])
def test_joint_transform_single_coordinate(model, coord, axis, sign):
    q = {c: 0.0 for c in PF}
    q[coord] = 0.4
    T = joint_transform(model, "pf_r", q)
    R = Rotation.from_euler(axis, sign * 0.4).as_matrix()
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-14)
    np.testing.assert_allclose(T[:3, 3], 0.0, atol=1e-14)
    q = {c: 0.0 for c in PF}
    q["pf_ty_r"] = 0.012
    np.testing.assert_allclose(joint_transform(model, "pf_r", q)[:3, 3], [0, 12.0, 0], atol=1e-12)


def test_joint_transform_composed_follows_opensim_convention(model, states):
    row = states.iloc[237]
    v = {c: row[f"/jointset/pf_r/{c}/value"] for c in PF}
    T = joint_transform(model, "pf_r", row)
    # body-fixed (intrinsic) Z-X-Y: rotation1 about z by -pf_flex, rotation2 about x, rotation3 about y
    R = Rotation.from_euler("ZXY", [-v["pf_flex_r"], v["pf_rot_r"], v["pf_tilt_r"]]).as_matrix()
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-12)
    # translations along the parent axes, metres -> mm, not rotated by the joint's rotation
    np.testing.assert_allclose(T[:3, 3], [1000 * v["pf_tx_r"], 1000 * v["pf_ty_r"], 1000 * v["pf_tz_r"]], atol=1e-9)
    # the space-fixed reading of the same angles is a different rotation here (the test can tell)
    R_space = Rotation.from_euler("zxy", [-v["pf_flex_r"], v["pf_rot_r"], v["pf_tilt_r"]]).as_matrix()
    assert np.abs(R_space - T[:3, :3]).max() > 1e-3
    # T maps child (patella) points into the parent (femur) frame
    p = np.array([1.0, -2.0, 3.0])
    np.testing.assert_allclose(T[:3, :3] @ p + T[:3, 3], R @ p + T[:3, 3])


def test_joint_with_offset_frame_and_body_chain(model):
    q = {"hip_flex_r": 0.5, "hip_add_r": -0.1, "hip_rot_r": 0.2}
    T = joint_transform(model, "hip_r", q)
    xml = ET.parse(OSIM).getroot()
    hip = next(j for j in xml.iter("CustomJoint") if j.get("name") == "hip_r")
    offset = [float(x) for x in hip.find("frames/PhysicalOffsetFrame/translation").text.split()]
    R = Rotation.from_euler("ZXY", [0.5, -0.1, 0.2]).as_matrix()
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], 1000 * np.array(offset), atol=1e-9)   # MultiplierFunction x Constant 0
    # pelvis <- femur_distal_r goes through hip_r and the weld joint's offset frame
    weld = next(j for j in xml.iter("WeldJoint") if j.get("name") == "femur_femur_distal_r")
    w = [float(x) for x in weld.find("frames/PhysicalOffsetFrame/translation").text.split()]
    T_chain = body_transform(model, "pelvis", "femur_distal_r", q)
    np.testing.assert_allclose(T_chain[:3, 3], T[:3, 3] + R @ (1000 * np.array(w)), atol=1e-9)
    # and back: patella in the pelvis frame is the chain times pf_r; the inverse direction inverts it
    pq = dict(q, **{c: 0.1 for c in PF})
    T_pp = body_transform(model, "pelvis", "patella_r", pq)
    np.testing.assert_allclose(T_pp, T_chain @ joint_transform(model, "pf_r", pq), atol=1e-9)
    np.testing.assert_allclose(body_transform(model, "patella_r", "pelvis", pq) @ T_pp, np.eye(4), atol=1e-9)


def test_joint_transform_errors(model):
    with pytest.raises(InputError, match="no joint named 'nope'"):
        joint_transform(model, "nope")
    with pytest.raises(InputError, match=r"no value given for coordinate\(s\) \['pf_tz_r'\]"):
        joint_transform(model, "pf_r", {c: 0.0 for c in PF[:5]})
    with pytest.raises(InputError, match="function type SimmSpline is not supported"):
        joint_transform(model, "knee_l", {"knee_flex_l": 0.3})
    with pytest.raises(InputError, match="NaN or infinite"):
        joint_transform(model, "pf_r", dict({c: 0.0 for c in PF}, pf_rot_r=np.nan))
    with pytest.raises(InputError, match="no body named 'tibia_x'"):
        body_transform(model, "tibia_x", "patella_r")


def test_read_model_errors(tmp_path):
    with pytest.raises(InputError, match="no such model file"):
        read_model(tmp_path / "none.osim")
    (tmp_path / "bad.osim").write_text("<OpenSimDocument><Model>")
    with pytest.raises(InputError, match="not a well-formed XML"):
        read_model(tmp_path / "bad.osim")
    (tmp_path / "empty.osim").write_text("<OpenSimDocument/>")
    with pytest.raises(InputError, match="no <Model> element"):
        read_model(tmp_path / "empty.osim")


def test_contact_model_needs_the_model_meshes(model, tmp_path):
    with pytest.raises(InputError, match="'lenhart2015-R-tibia-cartilage.stl'.*is not in this folder"):
        ContactModel(model, KNEE, force="tf_contact")
    with pytest.raises(InputError, match="is not a folder"):
        ContactModel(model, tmp_path / "missing")


# ------------------------------------------------------------------------------------ pfdea vs JAM
def test_pfdea_matches_jam_on_passive_flexion_frames(states, forces, contact):
    frames = [0, 25, 50, 100, 150, 175, 200, 210, 230, 242, 250]
    cmp = compare_with_jam(states.iloc[frames], forces.iloc[frames], contact, KNEE)
    assert len(cmp) == len(frames) and (cmp["jam_area_mm2"] > 0).all()
    err = relative_errors(cmp)
    assert (err.abs() < 0.005).all().all(), err.abs().max()
    # centre of pressure (patella frame, mm) within 0.01 mm of JAM's
    cop = cmp[["cop_x_mm", "cop_y_mm", "cop_z_mm"]].to_numpy()
    jam = cmp[["jam_cop_x_mm", "jam_cop_y_mm", "jam_cop_z_mm"]].to_numpy()
    assert np.abs(cop - jam).max() < 0.01
    # JAM's mean is the plain mean over contacting faces: the area-weighted one differs measurably
    assert (np.abs(cmp["mean_area_weighted_mpa"] / cmp["jam_mean_mpa"] - 1) > 0.005).any()
    # the force is the magnitude of the vector, below the scalar sum of p A
    assert (cmp["force_n"] < cmp["force_sum_n"]).all()


def test_compare_with_jam_needs_no_particular_file_style(tmp_path, model, states, forces, contact):
    """Plain-style degree states (a COMAK/IK-style table) of the same frames give the same comparison."""
    picks = [5, 120, 249]
    header, labels, rows = _header_and_rows(STATES, 251)
    h2, l2, r2 = _to_plain_degrees(model, header, labels, [rows[i] for i in picks])
    plain = read_storage(_write(tmp_path, "plain.sto", h2, l2, r2))
    a = compare_with_jam(plain, forces.iloc[picks], contact, KNEE)
    b = compare_with_jam(states.iloc[picks], forces.iloc[picks], contact, KNEE)
    cols = ["area_mm2", "force_n", "mean_mpa", "max_mpa", "jam_area_mm2", "jam_force_n"]
    np.testing.assert_allclose(a[cols].to_numpy(), b[cols].to_numpy(), rtol=1e-9)


def test_compare_with_jam_refuses_mismatched_files(states, forces, contact):
    with pytest.raises(InputError, match="the frames differ"):
        compare_with_jam(states.iloc[:3], forces.iloc[1:4], contact, KNEE)
    no_pf = forces.drop(columns=[c for c in forces.columns if c.startswith("pf_contact")]).iloc[:2]
    with pytest.raises(InputError, match="no JAM contact outputs of 'pf_contact'"):
        compare_with_jam(states.iloc[:2], no_pf, contact, KNEE)


def test_hit_rules_differ_only_by_grazing_or_back_facing_hits(states, contact):
    frames = [0, 150, 209, 230, 242]
    per_frame, per_face = compare_hit_rules(contact, states, frames=frames)
    assert (per_frame["n_faces_differ"] == per_frame[["n_grazing", "n_back_facing", "n_other"]].sum(axis=1)).all()
    assert (per_frame["n_other"] == 0).all()
    # a grazing first hit faces the patella but within the facing rule's threshold of perpendicular
    graze = per_face[per_face.reason == "grazing"]
    assert ((graze.n_dot >= -0.7) & (graze.n_dot < 0)).all() and (graze.depth_facing_mm == 0).all()
    # the rules' area difference is exactly the area of the differing faces that only "first" keeps
    for _, row in per_frame.iterrows():
        faces = per_face[(per_face.frame == row.frame) & (per_face.depth_facing_mm == 0)].face.to_numpy()
        assert row.d_area_mm2 == pytest.approx(contact.casting.areas[faces].sum(), abs=1e-9)


def test_facet_labels_split_the_patella(contact):
    labels = facet_labels(contact)
    assert labels.shape == (contact.casting.n_faces,)
    z = contact.casting.centers[:, 2]   # OpenSim z: to the subject's right, lateral for this right knee
    assert z[labels == "lateral"].mean() > z[labels == "medial"].mean()
    share = contact.casting.areas[labels == "lateral"].sum() / contact.casting.areas.sum()
    assert 0.3 < share < 0.8
    with pytest.raises(InputError, match="side='X'"):
        facet_labels(contact, side="X")


def test_coordinate_values_converts_angles_only(model, states):
    deg = coordinate_values(states, model, angles="deg")
    assert deg.attrs["in_degrees"] is True
    np.testing.assert_allclose(deg["knee_flex_r"], np.degrees(states["/jointset/knee_r/knee_flex_r/value"]))
    np.testing.assert_array_equal(deg["pf_tx_r"], states["/jointset/pf_r/pf_tx_r/value"])  # metres untouched
    back = coordinate_values(deg, model, angles="rad")
    np.testing.assert_allclose(back["pf_flex_r"], states["/jointset/pf_r/pf_flex_r/value"], atol=1e-15)
    with pytest.raises(InputError, match="pass the model"):
        coordinate_values(states, angles="deg")


def test_run_on_walking_frames_splits_the_patella_into_facets(contact):
    walk = read_storage(WALK)
    labels = facet_labels(contact)
    run = contact.run(walk, facets=labels, frames=[0, 20, 79, 100])
    assert run["frame"].tolist() == [0, 20, 79, 100]
    np.testing.assert_allclose(run.lateral_area_mm2 + run.medial_area_mm2, run.area_mm2, rtol=1e-12)
    np.testing.assert_allclose(run.lateral_force_n + run.medial_force_n, run.force_sum_n, rtol=1e-12)
    assert (run[["lateral_peak_mpa", "medial_peak_mpa"]].max(axis=1) == run.max_mpa).all()
    # the lateral centre of pressure lies on the lateral side of the patella (OpenSim z to the right)
    lat = run.lateral_cop_z_mm.dropna()
    assert len(lat) and (lat > contact.casting.centers[labels == "medial", 2].mean()).all()
    with pytest.raises(InputError, match="facets: shape"):
        contact.run(walk, facets=labels[:10], frames=[0])
    with pytest.raises(InputError, match="frames: positions"):
        contact.run(walk, frames=[500])


def test_run_gives_what_solve_gives_frame_by_frame(states, contact):
    frames = [3, 140, 245]
    run = contact.run(states, frames=frames)
    for k, i in enumerate(frames):
        one = contact.frame_stats(contact.solve(states.iloc[i]))
        for col, value in one.items():
            assert run[col].iloc[k] == pytest.approx(value, rel=1e-9, abs=1e-9), (i, col)
