"""Faults of genuine OpenSim files: headers that disagree with their tables, and JAM's dynamic-MRI poses.

JAM's dynamic-MRI body-transform files (shipped in ``pfdea/data/jam_dynamic_mri``) declare
``nRows=48`` and hold 60 rows; pfdea reads the rows present and says so (a ``StorageWarning``, kept
in ``attrs["warnings"]``), and still refuses files that are broken (ragged rows, text cells).
Independent references: the file text itself (split and parsed here with plain ``float``), the
SHA-256 digests recorded in the folder's SOURCE.md, numpy for rigidity, and the shipped Lenhart 2015
knee (its cartilage surfaces, via scipy's cKDTree) for where the measured poses put the bones.
"""
import hashlib
import re
import warnings

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from pfdea.datasets import data_path
from pfdea.errors import InputError, PfdeaWarning
from pfdea.jam import ContactModel
from pfdea.opensim import (
    BodyTransforms,
    StorageWarning,
    read_body_transforms,
    read_model,
    read_storage,
)
from pfdea.paths import knee_geometry_dir

MRI = data_path("jam_dynamic_mri")
CONDITIONS = ("passive", "inertia", "elastic")
BODIES = ("femur_distal_r", "tibia_proximal_r", "patella_r")
STATES = knee_geometry_dir() / "passive_flexion_states.sto"


def _mri(condition):
    return MRI / f"{condition}_body_transformations.sto"


def _text_table(path):
    """Header lines, labels and the data cells of a storage file, parsed here independently."""
    lines = path.read_text().splitlines()
    end = lines.index("endheader")
    labels = lines[end + 1].split("\t")
    rows = [[float(c) for c in line.split("\t")] for line in lines[end + 2:] if line.strip()]
    return lines[:end + 1], labels, np.array(rows)


def _quiet_read(path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StorageWarning)
        return read_body_transforms(path, **kw)


def _write(tmp_path, name, lines):
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n")
    return path


# ------------------------------------------------------------------------------ shipped copies
def test_shipped_files_match_the_digests_of_their_source_note():
    note = (MRI / "SOURCE.md").read_text()
    rows = re.findall(r"^\| `([^`]+)` \|[^|]*\| `([0-9a-f]{64})` \|$", note, flags=re.MULTILINE)
    assert {name for name, _ in rows} == {f"{c}_body_transformations.sto" for c in CONDITIONS} | {
        "LICENSE-jam-resources-Apache-2.0.txt"}
    for name, digest in rows:
        assert hashlib.sha256((MRI / name).read_bytes()).hexdigest() == digest, name
    assert "Apache License" in (MRI / "LICENSE-jam-resources-Apache-2.0.txt").read_text()


# ---------------------------------------------------------------- header counts vs the table
@pytest.mark.parametrize("condition", CONDITIONS)
def test_genuine_file_with_nrows_48_reads_its_60_rows_with_a_warning(condition):
    path = _mri(condition)
    header, labels, cells = _text_table(path)
    assert "nRows=48" in header and len(cells) == 60          # the quirk, as the text says
    with pytest.warns(StorageWarning) as record:
        table = read_storage(path)
    assert table.shape == (60, 49) and table.columns.tolist() == labels
    np.testing.assert_array_equal(table.to_numpy(), cells)
    (note,) = table.attrs["warnings"]
    assert str(path) in note and "nRows=48" in note and "60 data rows" in note
    assert [str(w.message) for w in record] == [note]
    assert issubclass(record[0].category, PfdeaWarning)


def test_declared_rows_more_than_present_reads_present_rows_with_warning(tmp_path):
    lines = STATES.read_text().splitlines()
    end = lines.index("endheader")
    path = _write(tmp_path, "cut.sto", lines[:end + 2 + 3])  # header says nRows=251; 3 rows kept
    with pytest.warns(StorageWarning, match=r"header nRows=251 but the file holds 3 data rows") as record:
        table = read_storage(path)
    assert len(table) == 3 and len(record) == 1
    assert table.attrs["warnings"] == [str(record[0].message)] and str(path) in table.attrs["warnings"][0]
    expected = [float(c) for c in lines[end + 4].split("\t")]
    np.testing.assert_array_equal(table.iloc[2].to_numpy(), expected)


def test_declared_columns_disagreeing_is_read_with_warning(tmp_path):
    lines = STATES.read_text().splitlines()
    end = lines.index("endheader")
    lines = [line.replace("nColumns=105", "nColumns=104").replace("nRows=251", "nRows=2")
             for line in lines[:end + 4]]
    path = _write(tmp_path, "cols.sto", lines)
    with pytest.warns(StorageWarning, match=r"header nColumns=104 but the file holds 105 columns"):
        table = read_storage(path)
    assert table.shape == (2, 105) and len(table.attrs["warnings"]) == 1


def test_consistent_file_has_no_warning():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        table = read_storage(STATES)
    assert table.attrs["warnings"] == []


@pytest.mark.parametrize("case, message", [
    ("ragged", r"line 10: 48 cells but 49 column labels \(ragged row\)"),
    ("cut_last_line", r"line 67: 20 cells but 49 column labels \(ragged row\)"),
    ("text_cell", r"line 12, column 'patella_r_T14': 'x0.07' is not a number"),
    ("bad_nrows", r"line 2: header nRows='forty' is not an integer"),
])
def test_broken_dynamic_mri_files_are_still_refused(tmp_path, case, message):
    lines = _mri("passive").read_text().splitlines()
    labels = lines[6].split("\t")
    if case == "ragged":
        lines[9] = lines[9].rsplit("\t", 1)[0]
    elif case == "cut_last_line":
        lines[-1] = "\t".join(lines[-1].split("\t")[:20])
    elif case == "text_cell":
        cells = lines[11].split("\t")
        cells[labels.index("patella_r_T14")] = "x0.07"
        lines[11] = "\t".join(cells)
    elif case == "bad_nrows":
        lines[1] = "nRows=forty"
    path = _write(tmp_path, f"{case}.sto", lines)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", StorageWarning)
        with pytest.raises(InputError, match=message) as err:
            read_body_transforms(path)
        with pytest.raises(InputError, match=message):
            read_storage(path)
    assert str(path) in str(err.value)


# --------------------------------------------------------------------------- body transforms
@pytest.mark.parametrize("condition", CONDITIONS)
def test_body_transforms_are_rigid_mm_and_one_per_row(condition):
    path = _mri(condition)
    with pytest.warns(StorageWarning, match="nRows=48"):
        poses = read_body_transforms(path)
    _, labels, cells = _text_table(path)
    assert isinstance(poses, BodyTransforms) and poses.bodies == BODIES
    assert poses.n_frames == len(cells) == 60 and poses.warnings and "nRows=48" in poses.warnings[0]
    np.testing.assert_array_equal(poses.time, np.arange(1, 61))
    for body in BODIES:
        T = poses[body]
        assert T.shape == (60, 4, 4)
        # row-major T<m><n>, translations metres -> mm, rotations as written
        for m in range(4):
            for n in range(4):
                column = cells[:, labels.index(f"{body}_T{m + 1}{n + 1}")]
                np.testing.assert_array_equal(T[:, m, n], column * (1000.0 if n == 3 and m < 3 else 1.0))
        R = T[:, :3, :3]
        err = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max()
        assert err < 1e-5 and err == pytest.approx(poses.orthonormality[body])
        assert np.all(np.linalg.det(R) > 0.9999)
        np.testing.assert_array_equal(T[:, 3], np.tile([0.0, 0, 0, 1], (60, 1)))
        # mm: body origins about 0.1 m from the scanner's origin, as in metres x 1000
        assert 20 < np.linalg.norm(T[:, :3, 3], axis=1).min() and np.linalg.norm(T[:, :3, 3], axis=1).max() < 250


def test_orthonormalize_makes_relative_poses_pass_strict_checks():
    raw = _quiet_read(_mri("passive"))
    exact = _quiet_read(_mri("passive"), orthonormalize=True)
    assert raw.orthonormality["tibia_proximal_r"] > 1e-6           # as written: not within 1e-6
    for body in BODIES:
        R = exact[body][:, :3, :3]
        assert np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max() < 1e-12
        assert np.abs(R - raw[body][:, :3, :3]).max() < 1e-5
        np.testing.assert_array_equal(exact[body][:, :3, 3], raw[body][:, :3, 3])
    T = exact.relative("femur_distal_r", "tibia_proximal_r")
    expected = np.linalg.inv(exact["femur_distal_r"]) @ exact["tibia_proximal_r"]
    np.testing.assert_allclose(T, expected, atol=1e-9)


def test_non_rigid_frame_names_body_frame_and_time(tmp_path):
    lines = _mri("passive").read_text().splitlines()
    labels = lines[6].split("\t")
    cells = lines[7 + 5].split("\t")                     # frame 5 (time 6)
    k = labels.index("patella_r_T11")
    cells[k] = repr(float(cells[k]) * 1.01)
    lines[7 + 5] = "\t".join(cells)
    path = _write(tmp_path, "scaled.sto", lines)
    with pytest.raises(InputError, match=r"body 'patella_r', frame 5 \(time 6\) is not a rigid transform: "
                                         r"rotation part is not orthonormal") as err:
        _quiet_read(path)
    assert str(path) in str(err.value)


@pytest.mark.parametrize("case, message", [
    ("missing", r"body 'patella_r' lacks columns \['patella_r_T44'\]"),
    ("foreign", r"column 'knee_flex_r' is not a body-transform column"),
    ("no_time", r"no 'time' column"),
    ("units", r"units='cm': use 'm' or 'mm'"),
])
def test_malformed_transform_tables_are_refused(tmp_path, case, message):
    header, labels, cells = _text_table(_mri("passive"))
    header = [h.replace("nRows=48", "nRows=2") for h in header]
    units = "m"
    if case == "missing":
        keep = [i for i, lab in enumerate(labels) if lab != "patella_r_T44"]
    elif case == "foreign":
        labels = labels + ["knee_flex_r"]
        cells = np.column_stack([cells, np.zeros(len(cells))])
        keep = list(range(len(labels)))
    elif case == "no_time":
        labels = ["frame"] + labels[1:]
        keep = list(range(len(labels)))
    else:
        keep, units = list(range(len(labels))), "cm"
    header = [h.replace("nColumns=49", f"nColumns={len(keep)}") for h in header]
    rows = ["\t".join(repr(float(v)) for v in row[keep]) for row in cells[:2]]
    path = _write(tmp_path, f"{case}.sto", header + ["\t".join(labels[i] for i in keep)] + rows)
    with pytest.raises(InputError, match=message):
        read_body_transforms(path, units=units)


def test_translations_already_in_mm(tmp_path):
    header, labels, cells = _text_table(_mri("passive"))
    cells = cells[:3].copy()
    for body in BODIES:
        for m in (1, 2, 3):
            cells[:, labels.index(f"{body}_T{m}4")] *= 1000.0
    header = [h.replace("nRows=48", "nRows=3") for h in header]
    rows = ["\t".join(repr(float(v)) for v in row) for row in cells]
    path = _write(tmp_path, "mm.sto", header + ["\t".join(labels)] + rows)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mm = read_body_transforms(path, units="mm")
    assert mm.warnings == ()
    np.testing.assert_allclose(mm["patella_r"], _quiet_read(_mri("passive"))["patella_r"][:3], rtol=1e-12)


# --------------------------------------------------------------- the poses on the shipped knee
@pytest.fixture(scope="module")
def cartilage():
    knee = knee_geometry_dir()
    model = ContactModel(read_model(knee / "lenhart2015.osim"), knee)
    return model.casting.surface.vertices, cKDTree(model.target.surface.vertices)


def _flexion(T):
    """Body-fixed Z-X-Y angles of the model's CustomJoints; flexion is minus the Z angle."""
    return -Rotation.from_matrix(T[:, :3, :3]).as_euler("ZXY", degrees=True)[:, 0]


@pytest.mark.parametrize("condition, flex_range", [("passive", (9, 47)), ("inertia", (2, 49)),
                                                   ("elastic", (5, 52))])
def test_measured_poses_are_in_the_models_body_frames(condition, flex_range):
    poses = _quiet_read(_mri(condition), orthonormalize=True)
    T_ft = poses.relative("femur_distal_r", "tibia_proximal_r")
    flex = _flexion(T_ft)
    assert flex_range[0] - 1 < flex.min() < flex_range[0] + 1 and flex_range[1] - 1 < flex.max() < flex_range[1] + 1
    # the knee joint's origins coincide in the model; measured, the tibia origin stays near the femur's
    assert np.linalg.norm(T_ft[:, :3, 3], axis=1).max() < 10.0


@pytest.mark.parametrize("condition, gap_mm", [("passive", (0.5, 2.5)), ("inertia", (0.0, 2.0))])
def test_measured_patella_sits_on_the_femoral_cartilage(cartilage, condition, gap_mm):
    patella, femur = cartilage
    T = _quiet_read(_mri(condition), orthonormalize=True).relative("femur_distal_r", "patella_r")
    gaps = np.array([femur.query(patella @ t[:3, :3].T + t[:3, 3])[0].min() for t in T])
    assert gap_mm[0] <= gaps.min() and gaps.max() <= gap_mm[1]
    dist = np.linalg.norm(T[:, :3, 3], axis=1)            # patella origin from the femur origin
    assert 45 < dist.min() and dist.max() < 60


def test_elastic_file_patella_track_leaves_the_femur(cartilage):
    """The data quirk SOURCE.md states: the elastic file's patella poses are not anatomical."""
    patella, femur = cartilage
    T = _quiet_read(_mri("elastic"), orthonormalize=True).relative("femur_distal_r", "patella_r")
    gaps = np.array([femur.query(patella @ t[:3, :3].T + t[:3, 3])[0].min() for t in T])
    assert gaps[:5].max() < 1.0 and gaps[20:].min() > 20.0 and gaps.max() > 40.0
    tilt = Rotation.from_matrix(T[:, :3, :3]).as_euler("ZXY", degrees=True)[:, 2]
    assert np.abs(tilt[:5]).max() < 5 and np.abs(tilt).max() > 150


def test_storage_warning_reaches_a_contact_run(tmp_path):
    knee = knee_geometry_dir()
    lines = STATES.read_text().splitlines()
    end = lines.index("endheader")
    path = _write(tmp_path, "cut.sto", lines[:end + 2 + 2])       # nRows=251, 2 rows
    with pytest.warns(StorageWarning):
        states = read_storage(path)
    run = ContactModel(read_model(knee / "lenhart2015.osim"), knee).run(states)
    assert len(run) == 2 and run.attrs["warnings"][0] == states.attrs["warnings"][0]
