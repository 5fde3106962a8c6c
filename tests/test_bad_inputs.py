"""The table of bad inputs (issue 14): one case per bad or awkward input, each with what must happen.

Every case is a function that gets a fresh ``tmp_path``, builds its input there and makes the one
call under test. It is registered with :func:`case`, which states the outcome:

* ``raises=InputError`` (the default) and ``match``: the exception type and the key words of its
  message (each entry a regular expression that must be found in it, in any order);
* ``warns=SomeWarning`` and ``match``: the call succeeds, issues that warning with those words,
  and the case function may return a callable that checks the result (the field that states it).

To add a case, write one more decorated function in the section it belongs to (meshes, film,
transforms, registration, materials; the data-layout cases go in their own section). Its name is
the test id. Keep each to one bad input.
"""
from __future__ import annotations

import re
import struct
import warnings
from dataclasses import dataclass, field

import numpy as np
import pytest
import trimesh

from pfdea import contact, frames, mesh, registration, sensor
from pfdea.errors import InputError


@dataclass
class Case:
    name: str
    run: callable
    raises: type | None = InputError
    warns: type | None = None
    match: tuple = field(default_factory=tuple)
    note: str = ""  # "before" behaviour, for the issue's closing table


CASES: list[Case] = []


def case(*match, raises=InputError, warns=None, note=""):
    """Register the decorated function as one bad-input case (see the module docstring)."""
    def register(fn):
        CASES.append(Case(fn.__name__, fn, None if warns else raises, warns, tuple(match), note))
        return fn
    return register


# ======================================================================== meshes (pfdea.mesh)
def _box_file(tmp_path, name, extents, **export):
    path = tmp_path / name
    trimesh.creation.box(extents=extents).export(path, **export)
    return path


@case(r"empty\.stl: file is empty")
def mesh_empty_file(tmp_path):
    (tmp_path / "empty.stl").write_bytes(b"")
    mesh.load(tmp_path / "empty.stl")


@case(r"garbage\.stl: ")
def mesh_unreadable_file(tmp_path):
    (tmp_path / "garbage.stl").write_bytes(b"\x00\x01 this is not an stl file" * 3)
    mesh.load(tmp_path / "garbage.stl")


@case(r"missing\.stl: file not found")
def mesh_missing_file(tmp_path):
    mesh.load(tmp_path / "missing.stl")


@case(r"femur\.vtk: unsupported file type", r"\.stl", r"\.ply", r"\.obj")
def mesh_unsupported_suffix(tmp_path):
    (tmp_path / "femur.vtk").write_text("# vtk DataFile Version 3.0\n")
    mesh.load(tmp_path / "femur.vtk")


@case(r"patella_bone\.stl", r"looks like a file in metres", r"units='m'")
def mesh_in_metres_read_as_mm(tmp_path):
    mesh.load(_box_file(tmp_path, "patella_bone.stl", (0.043, 0.035, 0.02)))


@case(r"patella_bone\.stl", r"looks like a file in millimetres", r"units='mm'")
def mesh_in_mm_read_as_metres(tmp_path):
    mesh.load(_box_file(tmp_path, "patella_bone.stl", (43.0, 35.0, 20.0)), units="m")


@case(r"patella_bone\.stl", r"implausible for a human patella", r"centimetres", r"units='cm'",
      note="before: loaded as a 4.3 mm patella")
def mesh_in_centimetres_read_as_mm(tmp_path):
    mesh.load(_box_file(tmp_path, "patella_bone.stl", (4.3, 3.5, 2.0)))


@case(r"patella_cartilage\.stl", r"implausible for a human patella cartilage", r"inches", r"units='in'",
      note="before: loaded as a 1.7 mm cartilage")
def mesh_in_inches_read_as_mm(tmp_path):
    mesh.load(_box_file(tmp_path, "patella_cartilage.stl", (1.65, 1.2, 0.3)))


@case(r"femur_bone\.stl", r"implausible for a human femur", r"centimetres \(138 mm", note="before: a 13.8 mm femur")
def mesh_femur_in_centimetres(tmp_path):
    mesh.load(_box_file(tmp_path, "femur_bone.stl", (8.0, 5.4, 13.8)))


@case(r"nan\.obj: 1 vertices have NaN or infinite coordinates")
def mesh_nan_vertex(tmp_path):
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 10 0 0\nv nan 10 0\nv 0 0 10\nf 1 2 3\nf 1 2 4\n")
    mesh.load(tmp_path / "nan.obj")


@case(r"flat\.obj: all 1 faces are degenerate")
def mesh_all_faces_degenerate(tmp_path):
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    mesh.load(tmp_path / "flat.obj")


@case(r"cloud\.ply: not a triangle mesh")
def mesh_point_cloud(tmp_path):
    head = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    (tmp_path / "cloud.ply").write_text(head + "0 0 0\n10 0 0\n0 10 0\n0 0 10\n")
    mesh.load(tmp_path / "cloud.ply")


@case(r"two\.stl: file holds a scene with 2 geometries")
def mesh_two_solids_in_one_file(tmp_path):
    a = trimesh.creation.box(extents=(10.0, 10.0, 10.0)).export(file_type="stl_ascii").replace("solid ", "solid a", 1)
    b = trimesh.creation.box(extents=(5.0, 5.0, 5.0)).export(file_type="stl_ascii").replace("solid ", "solid b", 1)
    (tmp_path / "two.stl").write_text(a + b)
    mesh.load(tmp_path / "two.stl")


@case(r"thing\.ply: unknown units 'inch'", r"'cm'", r"'in'")
def mesh_unknown_units(tmp_path):
    mesh.load(_box_file(tmp_path, "thing.ply", (20.0, 20.0, 20.0)), units="inch")


def _binary_ply(path, vertices, faces):
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(vertices)}\nproperty float x\n"
            f"property float y\nproperty float z\nelement face {len(faces)}\n"
            f"property list uchar int vertex_indices\nend_header\n").encode()
    body = b"".join(struct.pack("<3f", *v) for v in vertices) + b"".join(struct.pack("<B3i", 3, *f) for f in faces)
    path.write_bytes(head + body)
    return path


@case(r"patella_cartilage\.ply: 3 duplicated faces", r"count twice", r"removed", warns=mesh.MeshWarning,
      note="before: loaded; contact area and force doubled on those faces")
def mesh_duplicated_faces_in_file(tmp_path):
    ball = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    path = _binary_ply(tmp_path / "patella_cartilage.ply", ball.vertices, np.vstack([ball.faces, ball.faces[:3]]))
    loaded, report = mesh.load(path, return_report=True)

    def check():
        assert report.n_duplicate_faces_removed == 3 and len(loaded.faces) == len(ball.faces)
    return check


@case(r"3 duplicated faces", r"duplicates='remove'")
def mesh_duplicated_faces_refused(tmp_path):
    ball = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    path = _binary_ply(tmp_path / "patella_cartilage.ply", ball.vertices, np.vstack([ball.faces, ball.faces[:3]]))
    mesh.load(path, duplicates="error")


def _cartilage_shell():
    outer = trimesh.creation.icosphere(subdivisions=3, radius=22.0)
    inner = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    inner.invert()
    return trimesh.util.concatenate([outer, inner])


@case(r"closed cartilage solid", r"3 holes", r"boundary loops of 3, 3, 3 edges", r"fill_holes",
      note="before: taken for an open sheet; 'inside out: fix it with orient_away_from'")
def mesh_closed_cartilage_with_holes(tmp_path):
    shell = _cartilage_shell()
    holed = trimesh.Trimesh(shell.vertices, np.delete(shell.faces, [10, 400, 2000], axis=0), process=False)
    mesh.split_femoral_cartilage(holed)


@case(r"4 duplicated faces", r"remove_duplicate_faces", note="before: taken for an open sheet ('inside out')")
def mesh_closed_cartilage_with_duplicated_faces(tmp_path):
    shell = _cartilage_shell()
    doubled = trimesh.Trimesh(shell.vertices, np.vstack([shell.faces, shell.faces[[1, 2, 3, 4]]]), process=False)
    mesh.split_patellar_cartilage(doubled, axis=[0, 0, 1])


@case(r"orient_away_from", r"cannot orient", r"fill_holes", note="before: flipped it; the same error again")
def mesh_orient_a_holed_solid(tmp_path):
    shell = _cartilage_shell()
    holed = trimesh.Trimesh(shell.vertices, np.delete(shell.faces, [10, 2000], axis=0), process=False)
    mesh.orient_away_from(holed, trimesh.creation.icosphere(radius=18.0))


@case(r"patella: 3 faces and 0\.6 mm\^2 is too small for a knee cartilage", r"min_area_mm2=0",
      note="before: a 0.6 mm^2 contact without comment")
def mesh_three_face_cartilage(tmp_path):
    tiny = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 0.4, 0], [1, 0.4, 0], [0.5, 0.8, 0]],
                           [[0, 1, 2], [1, 3, 2], [2, 3, 4]], process=False)
    mesh.check_cartilage_size(tiny, "patella")


@case(r"patella: 3 faces and 0\.6 mm\^2 is too small for a knee cartilage", r"min_area_mm2=0",
      note="before: contact.solve gave a 0.6 mm^2 contact without comment")
def contact_three_face_cartilage(tmp_path):
    from pfdea.contact import Cartilage

    tiny = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 0.4, 0], [1, 0.4, 0], [0.5, 0.8, 0]],
                           [[0, 1, 2], [1, 3, 2], [2, 3, 4]], process=False)
    Cartilage(tiny, [2.0, 2.0, 2.0], name="patella")


@case(r"mesh: mesh has no faces")
def mesh_without_faces(tmp_path):
    mesh.check_mesh(trimesh.Trimesh(), "mesh")


# ======================================================================== film (pfdea.sensor)
_HEAD = "ROWS 2\nCOLS 3\nROW_SPACING 0.1270 cm\nCOL_SPACING 0.1270 cm\nUNITS MPa\nASCII_DATA @@\n"


def _film(tmp_path, text, name="pressure.csv"):
    path = tmp_path / name
    path.write_bytes(text.encode())
    return sensor.read_iscan(path)


@case(r"pressure\.csv: no such file")
def film_missing_file(tmp_path):
    sensor.read_iscan(tmp_path / "pressure.csv")


@case(r"pressure\.csv: file is empty")
def film_empty_file(tmp_path):
    _film(tmp_path, "")


@case(r"pressure\.csv: no 'ASCII_DATA @@' line and no 'Frame N,' block", r"truncated")
def film_header_only(tmp_path):
    _film(tmp_path, _HEAD.replace("ASCII_DATA @@\n", ""))


@case(r"pressure\.csv, line 7: Frame 1 is truncated: 1 of 2 rows")
def film_truncated_frame(tmp_path):
    _film(tmp_path, _HEAD + "Frame 1,\n0,0,0\n")


@case(r"line 9: expected 3 comma-separated values, found 2")
def film_short_row(tmp_path):
    _film(tmp_path, _HEAD + "Frame 1,\n0,0,0\n0,0\n")


@case(r"line 9, column 2: 'x' is not a number")
def film_text_cell(tmp_path):
    _film(tmp_path, _HEAD + "Frame 1,\n0,B,0\n0,x,0\n")


@case(r"line 9, column 2: pressure -0\.5 is negative")
def film_negative_cell(tmp_path):
    _film(tmp_path, _HEAD + "Frame 1,\n0,0,0\n0,-0.5,0\n")


@case(r"line 9, column 3: pressure nan is not finite")
def film_nan_cell(tmp_path):
    _film(tmp_path, _HEAD + "Frame 1,\n0,0,0\n0,0,nan\n")


@case(r"line 5 \(UNITS\): unknown pressure unit 'Raw'", r"uncalibrated")
def film_raw_units(tmp_path):
    _film(tmp_path, _HEAD.replace("MPa", "Raw") + "Frame 1,\n0,0,0\n0,0,0\n")


@case(r"line 3 \(ROW_SPACING\): spacing '0.1270' has no unit")
def film_spacing_without_unit(tmp_path):
    _film(tmp_path, _HEAD.replace("0.1270 cm\nCOL", "0.1270\nCOL") + "Frame 1,\n0,0,0\n0,0,0\n")


@case(r"required header field COLS is missing")
def film_missing_cols(tmp_path):
    _film(tmp_path, _HEAD.replace("COLS 3\n", "") + "Frame 1,\n0,0,0\n0,0,0\n")


@case(r"START_FRAME 1 \.\. END_FRAME 3 announce 3 frames, the file holds 2", r"truncated")
def film_movie_missing_frames(tmp_path):
    _film(tmp_path, "START_FRAME 1\nEND_FRAME 3\n" + _HEAD + "Frame 1,\n0,0,0\n0,0,0\nFrame 2,\n0,0,0\n0,0,0\n")


@case(r"Frame 1 follows Frame 2", r"must increase")
def film_frames_out_of_order(tmp_path):
    _film(tmp_path, _HEAD + "Frame 2,\n0,0,0\n0,0,0\nFrame 1,\n0,0,0\n0,0,0\n")


@case(r"MIRROR_COL = 1", r"swaps medial and lateral", r"mirror='undo'", r"mirror='keep'",
      note="before: MIRROR_COL ignored; medial and lateral silently swapped")
def film_mirrored_columns(tmp_path):
    _film(tmp_path, "MIRROR_ROW 0\nMIRROR_COL 1\n" + _HEAD + "Frame 1,\n0,0,0\n0,0,0\n")


@case(r"frames \[7\] are not in the file")
def film_frame_not_in_file(tmp_path):
    path = tmp_path / "pressure.csv"
    path.write_text(_HEAD + "Frame 1,\n0,0,0\n0,0,0\n")
    sensor.read_iscan(path, frames=7)


@case(r"blank sensels \('B'\) border loaded sensels", r"underestimated", warns=sensor.SensorWarning,
      note="before: 'B' was 'not a number'")
def film_contact_under_blank_sensels(tmp_path):
    frames_ = _film(tmp_path, _HEAD + "Frame 1,\nB,0,0\n1.5,0.5,0\n")
    df = sensor.facet_metrics(frames_, 0.5)

    def check():
        assert df.attrs["n_blank_sensels"] == 1 and df.set_index("facet").loc["total", "area_mm2"] == pytest.approx(
            2 * 1.27 ** 2)
    return check


@case(r"facet_metrics: medial_fraction must lie in \(0, 1\)")
def film_bad_medial_fraction(tmp_path):
    sensor.facet_metrics(np.zeros((3, 3)), 1.5)


# ======================================================================== transforms (pfdea.frames)
@case(r"T_lab_ct", r"not orthonormal", r"scale or shear")
def transform_scaled(tmp_path):
    frames.check_rigid(np.diag([1.1, 1.0, 1.0, 1.0]), "T_lab_ct")


@case(r"T_ct_mr", r"reflection")
def transform_reflected(tmp_path):
    frames.check_rigid(np.diag([1.0, 1.0, -1.0, 1.0]), "T_ct_mr")


@case(r"T", r"last row")
def transform_bad_last_row(tmp_path):
    T = np.eye(4)
    T[3, 0] = 1.0
    frames.check_rigid(T, "T")


@case(r"T", r"NaN or inf")
def transform_nan(tmp_path):
    T = np.eye(4)
    T[0, 3] = np.nan
    frames.check_rigid(T, "T")


@case(r"t00\.\.t33\[1\]", r"not orthonormal")
def transform_non_rigid_row_major_rows(tmp_path):
    rows = np.tile(np.eye(4).ravel(), (3, 1))
    rows[1, 0] = 2.0
    frames.from_row_major(rows, "t00..t33")


# ======================================================================== registration
@case(r"implausible registration", r"mean surface error", r"max_mean_error_mm=2", warns=registration.RegistrationWarning,
      note="before: fitness 1.00 at a 9.7 mm mean error, no comment")
def registration_unrelated_shapes(tmp_path):
    ellipsoid = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    ellipsoid.vertices *= [24.0, 16.0, 10.0]
    box = trimesh.creation.box(extents=(30.0, 60.0, 20.0))
    reg = registration.icp(box, ellipsoid, max_dist_mm=30.0, n_samples=1000, max_iter=30)

    def check():
        assert reg.fitness > 0.99 and not reg.plausible and reg.warnings
    return check


@case(r"collinear or coincident", r"at least 3 non-collinear")
def registration_collinear_landmarks(tmp_path):
    line = [[0, 0, 0], [1, 1, 1.0], [2, 2, 2], [3, 3, 3]]
    registration.landmark_transform(line, line)


@case(r"icp\(init\)", r"reflection")
def registration_reflected_init(tmp_path):
    ball = trimesh.creation.icosphere(radius=10.0)
    registration.icp(ball, ball, init=np.diag([1.0, 1.0, -1.0, 1.0]))


# ======================================================================== materials (pfdea.contact)
@case(r"Material: E=-1 MPa must be > 0")
def material_negative_modulus(tmp_path):
    contact.Material(E=-1)


@case(r"Material: nu=0\.5 must satisfy 0 < nu < 0\.5")
def material_incompressible(tmp_path):
    contact.Material(nu=0.5)


@case(r"Material: law='cubic'")
def material_unknown_law(tmp_path):
    contact.Material(law="cubic")


@case(r"Material: E='1' must be a number")
def material_text_modulus(tmp_path):
    contact.Material(E="1")


@case(r"Material: E=1e\+308 MPa is beyond any material", r"Pa instead of MPa",
      note="issue 27, before: infinite force")
def material_absurd_modulus(tmp_path):
    contact.Material(E=1e308)


# ======================================================================== contact (pfdea.contact), issue 27
@case(r"patella: the surface's winding is inconsistent", r"edges are shared by two faces wound the same way",
      r"fix_winding", note="issue 27, before: half the area silently")
def cartilage_inconsistent_winding(tmp_path):
    ball = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    faces = ball.faces.copy()
    faces[: len(faces) // 2] = faces[: len(faces) // 2, ::-1]
    contact.Cartilage(trimesh.Trimesh(ball.vertices, faces, process=False), np.ones(len(faces)), name="patella")


def _pushed_through(depth_mm):
    """A flat patellar sheet (normal -z) and a flat femoral sheet (normal +z), the patella lowered by depth_mm."""
    femur = trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(
        np.array([[-15, -15, 0], [15, -15, 0], [15, 15, 0], [-15, 15, 0]], float),
        np.array([[0, 1, 2], [0, 2, 3]]), max_edge=1.0))
    patella = femur.copy()
    patella.invert()
    patella.apply_translation([0.0, 0.0, 1.0 - depth_mm])         # 1 mm apart, then pushed down by depth
    kw = dict(min_area_mm2=0, min_faces=0)
    return (contact.Cartilage(patella, np.full(len(patella.faces), 1.5), name="patella", **kw),
            contact.Cartilage(femur, np.full(len(femur.faces), 1.5), name="femur", **kw))


@case(r"no contact found, but the patella lies behind the femoral cartilage surface", r"pushed through each other",
      r"status = 'interpenetrating'", raises=None, warns=contact.ContactWarning,
      note="issue 27, before: area 0 and force 0 without a word")
def contact_pushed_through_beyond_search(tmp_path):
    patella, femur = _pushed_through(40.0)                             # 39 mm through, search reaches 20 mm
    result = contact.solve(patella, femur, contact.Material(), max_depth_mm=10.0)

    def check():
        assert result.area_mm2 == 0 and result.status == "interpenetrating" and result.gap_mm < -10
        assert result.warnings
    return check


@case(r"solve_trajectory: 1 of 3 frames \(frames 1\) have no contact because the patella lies behind",
      r"swapped body labels", raises=None, warns=contact.ContactWarning,
      note="issue 27, before: a trajectory frame pushed through read as area 0 and force 0")
def trajectory_frame_pushed_through(tmp_path):
    patella, femur = _pushed_through(0.0)                              # 1 mm apart
    T = np.repeat(np.eye(4)[None], 3, axis=0)
    T[0, 2, 3] = -1.5                                                  # 0.5 mm into the layers: contact
    T[1, 2, 3] = -40.0                                                 # 39 mm through: beyond the search
    run = contact.solve_trajectory(patella, femur, contact.Material(), T)

    def check():
        assert run.frames.n_faces.tolist()[1:] == [0, 0] and run.frames.n_faces[0] > 0
        assert len(run.warnings) == 1                                  # frame 2 (apart) says nothing
    return check


@case(r"no contact found, but the patella lies behind", raises=None, warns=contact.ContactWarning)
def contact_separated_is_not_flagged(tmp_path):
    """The counter-case: a patella 1 mm above the femur is 'separated', and says nothing."""
    import warnings as w

    patella, femur = _pushed_through(0.0)
    with w.catch_warnings():
        w.simplefilter("error", contact.ContactWarning)
        result = contact.solve(patella, femur, contact.Material())
    assert result.status == "separated" and abs(result.gap_mm - 1.0) < 1e-9 and not result.warnings
    patella, femur = _pushed_through(40.0)
    contact.solve(patella, femur, contact.Material())                  # and the pushed-through one warns


# ======================================================================== data layout (pfdea.layout)
# (cases for missing trials, position folder names, subjects.csv cells, DSX units: added with layout.py)
@case(r"trial_1\.csv: the patella pose jumps at 1 frame", r"not motion", raises=None,
      warns=__import__("pfdea.layout", fromlist=["LayoutWarning"]).LayoutWarning,
      note="issue 27, before: a pose 40 mm off its neighbours read as motion")
def dsx_pose_jump(tmp_path):
    import pandas as pd

    from pfdea.layout import read_dsx_trial

    # a smooth walk (10 mm and 1 degree a frame), one patella frame 40 mm off its neighbours
    rows = []
    for f in range(30):
        for body in ("femur", "patella"):
            T = frames.rotation("z", 1.0 * f)
            T[:3, 3] = [10.0 * f, 500.0 + (40.0 if body == "patella" else 0.0), 900.0]
            if body == "patella" and f == 15:
                T[0, 3] += 40.0
            rows.append({"frame": f, "time_s": f / 100, "body": body,
                         **{f"t{i}{j}": T[i, j] for i in range(4) for j in range(4)}})
    pd.DataFrame(rows).to_csv(tmp_path / "trial_1.csv", index=False)
    trial = read_dsx_trial(tmp_path / "trial_1.csv")

    def check():
        assert len(trial["warnings"]) == 1 and "patella" in trial["warnings"][0] and "[15]" in trial["warnings"][0]
    return check


# ======================================================================== the test
@pytest.mark.parametrize("c", CASES, ids=[c.name for c in CASES])
def test_bad_input(c, tmp_path):
    if c.warns is not None:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check = c.run(tmp_path)
        messages = [str(w.message) for w in caught if issubclass(w.category, c.warns)]
        assert messages, f"{c.name}: no {c.warns.__name__} was issued"
        for pattern in c.match:
            assert any(re.search(pattern, m) for m in messages), f"{c.name}: {pattern!r} not in {messages}"
        if callable(check):
            check()
        return
    with pytest.raises(c.raises) as err:
        c.run(tmp_path)
    for pattern in c.match:
        assert re.search(pattern, str(err.value)), f"{c.name}: {pattern!r} not in {str(err.value)!r}"


def test_the_table_covers_the_issue():
    """Each family of the issue is in the table (a case removed by mistake fails here)."""
    names = {c.name for c in CASES}
    for needed in ("mesh_empty_file", "mesh_unreadable_file", "mesh_in_metres_read_as_mm", "mesh_nan_vertex",
                   "mesh_in_centimetres_read_as_mm", "mesh_in_inches_read_as_mm", "mesh_duplicated_faces_in_file",
                   "mesh_closed_cartilage_with_holes", "mesh_three_face_cartilage", "transform_scaled",
                   "transform_reflected", "transform_non_rigid_row_major_rows", "material_negative_modulus",
                   "film_truncated_frame", "film_mirrored_columns", "registration_unrelated_shapes",
                   "material_absurd_modulus", "cartilage_inconsistent_winding", "contact_pushed_through_beyond_search",
                   "dsx_pose_jump", "trajectory_frame_pushed_through"):
        assert needed in names
    assert all(c.match for c in CASES), "every case asserts key words of its message"
