"""pfdea.imaging: label maps -> surfaces, split, thickness, landmarks, side check, specimen import.

Real data: the bundled 3D DESS right knee (pymskt; oblique, 0.36 x 0.36 x 0.70 mm). Phantom: the
synthetic knee of pfdea.synth (MR frame = RAS), voxelised here with an oblique grid.
"""
from __future__ import annotations

import json
import struct
import time
import warnings

import numpy as np
import pytest
import trimesh

from pfdea import imaging as im
from pfdea.errors import InputError
from pfdea.imaging import ImagingWarning

sitk = pytest.importorskip("SimpleITK")

DESS = {"femur": 5, "patella": 7, "femoral_cartilage": 1, "patellar_cartilage": 4, "tibia": 6, "fibula": 8}
RAS_TO_LPS = np.diag([-1.0, -1.0, 1.0, 1.0])       # a half turn about z: a rotation, no mirror


def _mean_distance(a, b):
    from pfdea.raycast import closest_point_on_surface

    _, d1, _ = closest_point_on_surface(b, a.vertices)
    _, d2, _ = closest_point_on_surface(a, b.vertices)
    return 0.5 * (d1.mean() + d2.mean())


@pytest.fixture(scope="module")
def dess():
    return im.read_labels(im.dess_knee_path())


@pytest.fixture(scope="module")
def dess_native(dess):
    """Voxel-scale surfaces (no remeshing) of the labels the done-when names, with reports."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ImagingWarning)
        return im.label_surfaces(dess, {"femoral_cartilage": 1, "patellar_cartilage": 4, "patella": 7},
                                 return_report=True)


@pytest.fixture(scope="module")
def dess_import(tmp_path_factory):
    """The DESS knee imported once (default edge 1 mm), timed: (folder, LabelKnee, seconds)."""
    out = tmp_path_factory.mktemp("dess") / "dess_knee"
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ImagingWarning)
        folder, knee = im.import_labels(im.dess_knee_path(), DESS, "R", out, return_knee=True)
    return folder, knee, time.perf_counter() - t0


# ------------------------------------------------------------------------------------ reading
def test_dess_reads_in_voxel_order_with_the_oblique_lps_affine(dess):
    img = sitk.ReadImage(str(im.dess_knee_path()))
    assert dess.array.shape == img.GetSize() == (384, 384, 160)
    assert dess.labels == tuple(range(1, 11))
    np.testing.assert_allclose(dess.spacing, [0.36458333, 0.36458333, 0.7], atol=1e-6)
    assert np.abs(dess.directions - np.round(dess.directions)).max() > 0.05     # oblique, kept
    for ijk in [(0, 0, 0), (383, 0, 0), (10, 200, 150), (250, 123, 77)]:
        np.testing.assert_allclose(dess.to_lps([ijk])[0], img.TransformIndexToPhysicalPoint(ijk), atol=1e-9)
        assert dess.array[ijk] == img.GetPixel(*ijk)
    assert dess.count(4) == 12658 and dess.count(5) == 1532154 and dess.warnings == ()


@pytest.mark.parametrize("suffix", [".nrrd", ".nhdr", ".nii", ".nii.gz", ".mha", ".mhd"])
def test_every_format_reads_the_same_voxels_at_the_same_place(tmp_path, suffix):
    img = sitk.ReadImage(str(im.dess_knee_path()))[100:140, 60:110, 80:100]
    sitk.WriteImage(img, str(tmp_path / f"crop{suffix}"))
    ref = im.LabelImage.from_array(sitk.GetArrayFromImage(img).transpose(2, 1, 0), np.eye(4))
    out = im.read_labels(tmp_path / f"crop{suffix}")
    assert np.array_equal(out.array, ref.array) and out.labels == ref.labels
    np.testing.assert_allclose(out.to_lps([(3, 4, 5)])[0], img.TransformIndexToPhysicalPoint((3, 4, 5)), atol=1e-4)


def test_a_float_image_of_integer_labels_is_accepted(tmp_path):
    a = np.zeros((5, 6, 7), np.float32)
    a[1:3, 2:4, 3:6] = 4.0
    sitk.WriteImage(sitk.GetImageFromArray(a.transpose(2, 1, 0)), str(tmp_path / "f.mha"))
    img = im.read_labels(tmp_path / "f.mha")
    assert np.issubdtype(img.array.dtype, np.integer) and img.labels == (4,) and img.count(4) == 12


@pytest.mark.parametrize("case, message", [
    ("missing", "not found"), ("suffix", "unsupported label map type"), ("garbage", "cannot be read as NRRD"),
    ("2d", "2-D image"), ("4d", "series of 3 volumes"), ("vector", "3 values per voxel"),
    ("probability", "probability map"), ("negative", "negative labels"),
])
def test_bad_label_maps_are_refused_naming_the_file(tmp_path, case, message):
    path = tmp_path / "seg.nrrd"
    rng = np.random.default_rng(0)
    if case == "suffix":
        path = tmp_path / "seg.png"
        path.write_bytes(b"\x89PNG")
    elif case == "garbage":
        path.write_bytes(b"NRRD0004\nthis is not a header\n\n\x00\x01")
    elif case == "2d":
        sitk.WriteImage(sitk.GetImageFromArray(np.ones((8, 9), np.uint8)), str(path))
    elif case == "4d":
        sitk.WriteImage(sitk.GetImageFromArray(np.ones((3, 4, 5, 6), np.uint8), isVector=False), str(path))
    elif case == "vector":
        sitk.WriteImage(sitk.GetImageFromArray(np.ones((4, 5, 6, 3), np.uint8), isVector=True), str(path))
    elif case == "probability":
        sitk.WriteImage(sitk.GetImageFromArray(rng.random((4, 5, 6)).astype(np.float32)), str(path))
    elif case == "negative":
        sitk.WriteImage(sitk.GetImageFromArray(-np.ones((4, 5, 6), np.int16)), str(path))
    with pytest.raises(InputError, match=message) as err:
        im.read_labels(path)
    assert str(path) in str(err.value)


def test_a_file_in_metres_warns_and_says_so(tmp_path):
    a = np.zeros((6, 6, 6), np.uint8)
    a[2:4, 2:4, 2:4] = 1
    img = sitk.GetImageFromArray(a)
    img.SetSpacing([0.0004, 0.0004, 0.0007])
    sitk.WriteImage(img, str(tmp_path / "m.nrrd"))
    with pytest.warns(ImagingWarning, match="metres"):
        out = im.read_labels(tmp_path / "m.nrrd")
    assert any("metres" in w for w in out.warnings)


def test_nifti_qform_sform_disagreement_and_absence_warn(tmp_path):
    a = np.zeros((6, 7, 8), np.uint8)
    a[2:4, 2:5, 3:6] = 1
    good = im.write_labels(im.LabelImage.from_array(a, np.diag([0.5, 0.5, 1.0, 1.0])), tmp_path / "a.nii")
    assert im.read_labels(good).warnings == ()
    raw = bytearray(good.read_bytes())
    shifted = raw.copy()                                   # sform's x offset (srow_x[3], byte 292) + 5 mm
    shifted[292:296] = struct.pack("<f", struct.unpack("<f", raw[292:296])[0] + 5.0)
    (tmp_path / "b.nii").write_bytes(bytes(shifted))
    with pytest.warns(ImagingWarning, match="qform .* and sform .* disagree"):
        b = im.read_labels(tmp_path / "b.nii")
    assert "origins 5 mm apart" in b.warnings[0] and "ITK used the sform" in b.warnings[0]
    none = raw.copy()
    none[252:256] = struct.pack("<2h", 0, 0)               # qform_code = sform_code = 0
    (tmp_path / "c.nii").write_bytes(bytes(none))
    with pytest.warns(ImagingWarning, match="neither a qform nor an sform"):
        im.read_labels(tmp_path / "c.nii")


# ----------------------------------------------------------------------------------- surfaces
@pytest.mark.parametrize("name", ["femoral_cartilage", "patellar_cartilage", "patella"])
def test_dess_surfaces_hold_voxel_volume_and_centroid(dess_native, name):
    surfaces, reports = dess_native
    mesh, rep = surfaces[name], reports[name]
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    assert abs(rep.volume_error) < 0.03, rep
    assert rep.centroid_error_mm < 0.2, rep
    assert rep.n_dropped_components == 0 and rep.border_faces == ()
    # against ITK's own label statistics (physical size and centroid, LPS), independently of pfdea
    stats = sitk.LabelShapeStatisticsImageFilter()
    stats.Execute(sitk.ReadImage(str(im.dess_knee_path())))
    assert abs(mesh.volume / stats.GetPhysicalSize(rep.label) - 1) < 0.03
    assert np.linalg.norm(mesh.center_mass - np.array(stats.GetCentroid(rep.label))) < 0.2
    print(f"{name}: volume {rep.volume_error:+.2%}, centroid {rep.centroid_error_mm:.3f} mm off")


def test_dess_femur_is_reported_truncated_by_the_field_of_view(dess_import):
    _, knee, _ = dess_import
    rep = knee.reports["femur"]
    assert rep.border_faces == ("j=0 (superior)",)
    assert any("femur (label 5) touches the image border at j=0 (superior)" in w for w in knee.warnings)
    assert knee.surfaces["femur"].is_watertight and abs(rep.volume_error) < 0.01


def test_nifti_ras_with_reordered_flipped_axes_gives_the_same_surfaces(tmp_path):
    img = sitk.ReadImage(str(im.dess_knee_path()))[40:120, 50:180, 60:140]      # around the patella
    sitk.WriteImage(img, str(tmp_path / "knee.nrrd"), True)
    other = sitk.Flip(sitk.PermuteAxes(img, [2, 0, 1]), [True, False, True])     # same physical content
    sitk.WriteImage(other, str(tmp_path / "knee.nii.gz"), True)
    a, b = im.read_labels(tmp_path / "knee.nrrd"), im.read_labels(tmp_path / "knee.nii.gz")
    assert a.shape == (80, 130, 80) and b.shape == (80, 80, 130) and b.warnings == ()
    assert not np.allclose(a.affine, b.affine)
    labels = {"patella": 7, "patellar_cartilage": 4}
    sa, sb = im.label_surfaces(a, labels), im.label_surfaces(b, labels)
    for name in labels:
        assert sb[name].volume > 0
        print(f"NIfTI vs NRRD, {name}: mean distance {_mean_distance(sa[name], sb[name]):.5f} mm")
        assert _mean_distance(sa[name], sb[name]) <= 0.1
        assert abs(sa[name].volume / sb[name].volume - 1) < 1e-3


def test_a_mirroring_affine_still_gives_outward_surfaces():
    i, j, k = np.mgrid[:30, :30, :16]
    blob = (((i - 15) / 10.0) ** 2 + ((j - 15) / 6.0) ** 2 + ((k - 8) / 5.0) ** 2 < 1).astype(np.uint8)
    A = np.diag([0.4, 0.4, 0.8, 1.0])
    M = A.copy()
    M[0, 0] = -0.4                                          # det < 0
    s1 = im.label_surfaces(im.LabelImage.from_array(blob, A), {"b": 1}, smooth=0)["b"]
    s2 = im.label_surfaces(im.LabelImage.from_array(blob, M), {"b": 1}, smooth=0)["b"]
    assert s2.volume > 0 and s2.is_winding_consistent
    assert abs(s1.volume - s2.volume) < 1e-9
    mirrored = s1.vertices * [-1, 1, 1]
    np.testing.assert_allclose(np.sort(mirrored, axis=0), np.sort(s2.vertices, axis=0), atol=1e-9)
    outward = np.einsum("ij,ij->i", s2.face_normals, s2.triangles_center - s2.center_mass)
    assert (outward > 0).mean() > 0.95


def test_pieces_cavities_and_border_are_reported():
    a = np.zeros((30, 30, 20), np.uint8)
    a[3:20, 3:20, 3:15] = 2
    a[8:12, 8:12, 7:10] = 0                                 # a pocket inside
    a[24:27, 24:27, 5:8] = 2                                # a second, small piece
    a[0:5, 22:28, 10:20] = 3                                # touches i=0 and k=19
    img = im.LabelImage.from_array(a, np.diag([0.5, 0.5, 1.0, 1.0]))
    with pytest.warns(ImagingWarning) as rec:
        s, r = im.label_surfaces(img, {"main": 2, "edge": 3}, return_report=True)
    text = " ".join(str(w.message) for w in rec)
    assert "main (label 2) has 2 separate pieces" in text and "27 voxels" in text
    assert r["main"].n_dropped_components == 1 and r["main"].n_cavities_filled == 1
    assert r["main"].cavity_voxels == 48 and s["main"].is_watertight and len(s["main"].split()) == 1
    assert set(r["edge"].border_faces) == {"i=0 (right)", "k=19 (superior)"}
    assert "edge (label 3) touches the image border" in text


def test_an_absent_label_is_named_with_the_labels_present(dess):
    with pytest.raises(InputError, match=r"tibial_plateau \(label 11\) absent.*\[1, 2, 3, 4, 5, 6, 7, 8, 9, 10\]"):
        im.label_surfaces(dess, {"patella": 7, "tibial_plateau": 11})
    with pytest.raises(InputError, match="positive integer"):
        im.label_surfaces(dess, {"patella": 0})


def test_taubin_smoothing_keeps_volume_and_thickness(dess):
    """The numbers label_surfaces' docstring states (patella and its cartilage)."""
    from pfdea.raycast import closest_point_on_surface
    from pfdea.thickness import cartilage_thickness

    labels = {"patella": 7, "patellar_cartilage": 4}
    out = {}
    for smooth in (0, im.DEFAULT_SMOOTH):
        s, r = im.label_surfaces(dess, labels, smooth=smooth, return_report=True)
        art, _ = im.split_by_bone(s["patellar_cartilage"], s["patella"])
        out[smooth] = (art, cartilage_thickness(art, s["patella"]), r)
    (a0, t0, r0), (a1, t1, r1) = out[0], out[im.DEFAULT_SMOOTH]
    assert abs(r1["patellar_cartilage"].volume_error) < 0.01 and abs(r1["patella"].volume_error) < 0.001
    assert abs(r1["patellar_cartilage"].volume_error) <= abs(r0["patellar_cartilage"].volume_error)
    _, _, tri = closest_point_on_surface(a0, a1.triangles_center)
    change = t1 - t0[tri]
    print(f"smoothing: patellar cartilage volume error {r0['patellar_cartilage'].volume_error:+.2%} -> "
          f"{r1['patellar_cartilage'].volume_error:+.2%}, thickness change median {np.median(change):+.3f} mm, "
          f"95th percentile of |change| {np.quantile(np.abs(change), 0.95):.3f} mm")
    assert 0.0 < np.median(change) < 0.06 and np.quantile(np.abs(change), 0.95) < 0.2


# -------------------------------------------------------------------------------------- split
def test_split_by_bone_on_the_dess_knee(dess_import):
    from pfdea.mesh import split_femoral_cartilage, split_patellar_cartilage

    _, knee, _ = dess_import
    for body, cart in (("femur", "femoral_cartilage"), ("patella", "patellar_cartilage")):
        solid, bone = knee.surfaces[cart], knee.surfaces[body]
        art, sub, rep = im.split_by_bone(solid, bone, return_report=True)
        assert len(art.faces) + len(sub.faces) == len(solid.faces)
        assert 0.4 < rep.subchondral_area_mm2 / (rep.subchondral_area_mm2 + rep.articular_area_mm2) < 0.6
        # articular normals point away from the bone, subchondral ones into it
        near = rep.articular_faces[rep.distance_mm[rep.articular_faces] < 1.0]      # NaN: far, not measured
        assert np.median(rep.normal_dot[near]) > -0.5
        assert np.median(rep.normal_dot[rep.subchondral_faces]) < -0.95
        assert np.median(rep.distance_mm[rep.subchondral_faces]) < 0.1
        if body == "femur":
            seed_art, _ = split_femoral_cartilage(solid)
        else:
            post = solid.center_mass - bone.center_mass
            seed_art, _ = split_patellar_cartilage(solid, post / np.linalg.norm(post))
        seed = np.zeros(len(solid.faces), bool)
        seed[seed_art.metadata["pfdea_parent_faces"]] = True
        mine = np.zeros(len(solid.faces), bool)
        mine[art.metadata["pfdea_parent_faces"]] = True
        differ = solid.area_faces[seed != mine].sum() / solid.area_faces.sum()
        print(f"{body}: the seed's rule puts {differ:.1%} of the cartilage area on the other side")
        assert differ < 0.05, (body, differ)
    from pfdea.thickness import cartilage_thickness

    t, rep = cartilage_thickness(knee.articular["patella"], knee.surfaces["patella"], return_report=True)
    assert rep.fraction_normals_toward_bone < 0.1 and rep.warnings == ()
    assert 1.0 < np.median(knee.thickness["patella"]) < 1.5 and 1.8 < np.median(knee.thickness["femur"]) < 2.4


def test_split_by_bone_refuses_a_far_bone_and_an_open_cartilage():
    bone = trimesh.creation.box(extents=(20.0, 20.0, 10.0))
    cart = trimesh.creation.box(extents=(16.0, 16.0, 2.0))
    cart.apply_translation([0, 0, 20.0])
    with pytest.raises(InputError, match="does not touch this bone"):
        im.split_by_bone(cart, bone)
    sheet = trimesh.Trimesh(cart.vertices, cart.faces[:-2], process=False)
    with pytest.raises(InputError, match="not closed"):
        im.split_by_bone(sheet, bone)


def test_phantom_voxelised_obliquely_gives_back_its_thickness():
    """Round trip: phantom patella + cartilage -> oblique 0.36 x 0.36 x 0.7 mm label map (.nrrd) ->
    surfaces -> label split -> thickness, against the thickness of the phantom's own meshes."""
    import tempfile
    from pathlib import Path

    import open3d as o3d
    from scipy.spatial.transform import Rotation

    from pfdea.mesh import split_patellar_cartilage
    from pfdea.raycast import closest_point_on_surface
    from pfdea.synth.specimens import KneeShape, knee_surfaces
    from pfdea.thickness import cartilage_thickness

    s = knee_surfaces(KneeShape.specimen(1), edge_mm=1.0)
    bone, cart = s["patella_bone"].copy(), s["patella_cartilage"].copy()
    for m in (bone, cart):
        m.apply_transform(RAS_TO_LPS)
    R = Rotation.from_rotvec(np.radians(10.0) * np.array([1.0, 1.0, 0.0]) / np.sqrt(2)).as_matrix()
    spacing = np.array([0.36, 0.36, 0.7])
    local = np.vstack([bone.vertices, cart.vertices]) @ R
    lo = local.min(0) - 2.0
    shape = np.ceil((local.max(0) + 2.0 - lo) / spacing).astype(int) + 1
    A = np.eye(4)
    A[:3, :3], A[:3, 3] = R * spacing, R @ lo
    ijk = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    centres = (ijk @ A[:3, :3].T + A[:3, 3]).astype(np.float32)

    def inside(mesh):
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                            o3d.core.Tensor(mesh.faces.astype(np.uint32)))
        return scene.compute_occupancy(o3d.core.Tensor(centres)).numpy().astype(bool)

    labels = np.zeros(len(centres), np.uint8)
    labels[inside(cart)] = 4
    labels[inside(bone)] = 7
    path = im.write_labels(im.LabelImage.from_array(labels.reshape(shape), A), Path(tempfile.mkdtemp()) / "p.nrrd")
    img = im.read_labels(path)
    np.testing.assert_allclose(img.affine, A, atol=1e-9)
    with pytest.warns(ImagingWarning, match="separate pieces"):    # single voxels cut off the thin rim
        surf = im.label_surfaces(img, {"patella": 7, "patellar_cartilage": 4})
    art, _ = im.split_by_bone(surf["patellar_cartilage"], surf["patella"])
    thick = cartilage_thickness(art, surf["patella"])
    post = cart.center_mass - bone.center_mass
    ref_art, _ = split_patellar_cartilage(cart, post / np.linalg.norm(post))
    ref = cartilage_thickness(ref_art, bone)
    _, dist, tri = closest_point_on_surface(ref_art, art.triangles_center)
    diff = thick - ref[tri]
    print(f"round trip: thickness median |difference| {np.median(np.abs(diff)):.3f} mm, median difference "
          f"{np.median(diff):+.3f} mm, 90th percentile {np.quantile(np.abs(diff), 0.9):.3f} mm")
    assert np.median(dist) < 0.1                            # the same articular surface
    assert np.median(np.abs(diff)) <= 0.2, np.median(np.abs(diff))
    assert abs(np.median(diff)) < 0.1
    assert abs(surf["patellar_cartilage"].volume / cart.volume - 1) < 0.02


# ---------------------------------------------------------------------------------- landmarks
def test_patellar_landmarks_on_the_phantom():
    from pfdea.facets import label_facets, patellar_frame
    from pfdea.mesh import split_patellar_cartilage
    from pfdea.synth.specimens import KneeShape, knee_surfaces, landmarks

    shape = KneeShape.specimen(1)
    s = knee_surfaces(shape, edge_mm=1.0)
    truth = landmarks(shape)["patella"]
    post = s["patella_cartilage"].center_mass - s["patella_bone"].center_mass
    art, _ = split_patellar_cartilage(s["patella_cartilage"], post / np.linalg.norm(post))
    on_bone = im.patellar_landmarks(s["patella_bone"], side="R", axes="RAS")
    on_cart = im.patellar_landmarks(s["patella_bone"], side="R", axes="RAS", articular=art)
    d_bone = {k: np.linalg.norm(on_bone[k] - truth[k]) for k in truth}
    d_cart = {k: np.linalg.norm(on_cart[k] - truth[k]) for k in truth}
    print("patellar landmarks, mm from the phantom's: on the articular surface",
          {k: round(float(v), 2) for k, v in d_cart.items()},
          "on the bone", {k: round(float(v), 2) for k, v in d_bone.items()})
    assert max(d_cart.values()) < 3.0, d_cart
    assert max(d_bone.values()) < 7.0, d_bone
    frame = patellar_frame(*(on_cart[k] for k in ("superior", "inferior", "medial", "lateral")), side="R")
    ref = patellar_frame(*(truth[k] for k in ("superior", "inferior", "medial", "lateral")), side="R")
    assert frame[:3, 0] @ ref[:3, 0] > np.cos(np.radians(3.0))
    assert (label_facets(art, frame, "R") == label_facets(art, ref, "R")).mean() > 0.97
    # the same phantom in LPS (a half turn about z) gives the same points, turned
    turned = s["patella_bone"].copy()
    turned.apply_transform(RAS_TO_LPS)
    lps = im.patellar_landmarks(turned, side="R", axes="LPS")
    for k in on_bone:
        np.testing.assert_allclose(lps[k], RAS_TO_LPS[:3, :3] @ on_bone[k], atol=1e-6)


def test_dess_landmarks_are_anatomical(dess_import):
    from pfdea.facets import patellar_frame
    from pfdea.frames import anatomical_frame

    folder, knee, _ = dess_import
    lm = json.loads((folder / "landmarks.json").read_text())
    fem, pat = ({k: np.asarray(v) for k, v in lm[b].items()} for b in ("femur", "patella"))
    right = np.array([-1.0, 0, 0])                          # LPS: the subject's right is -x
    assert (fem["lateral_epicondyle"] - fem["medial_epicondyle"]) @ right > 60       # right knee: lateral = right
    assert (pat["lateral"] - pat["medial"]) @ right > 25
    assert pat["superior"][2] - pat["inferior"][2] > 25
    T = anatomical_frame("femur", fem, side="R")
    assert T[:3, 0] @ right > 0.95 and T[:3, 2] @ [0, 0, 1] > 0.99
    P = patellar_frame(pat["superior"], pat["inferior"], pat["medial"], pat["lateral"], side="R")
    assert P[:3, 2] @ [0, 0, 1] > 0.8
    assert any("shaft axis is taken along the image's superior direction" in w for w in knee.warnings)


# ----------------------------------------------------------------------------------- the side
def test_a_left_knee_declared_right_is_refused(dess, dess_import):
    mirrored = im.LabelImage.from_array(dess.array, np.diag([-1.0, 1, 1, 1]) @ dess.affine)   # a left knee
    assert im.check_side(dess, DESS, "R")["side_found"] == "R"
    with pytest.raises(InputError, match="fibula .* lies 31 mm to the subject's left .* left knee.*side='L'"):
        im.check_side(mirrored, DESS, "R")
    with pytest.warns(ImagingWarning, match="left knee"):
        im.check_side(mirrored, DESS, "R", on_mismatch="warn")
    assert im.check_side(mirrored, DESS, "L")["side_found"] == "L"
    # without a fibula: the trochlea's lateral facet stands more anterior (a weaker cue: warns only)
    femur = dess_import[1].surfaces["femur"]
    flipped = femur.copy()
    flipped.apply_transform(np.diag([-1.0, 1, 1, 1]))
    assert im.check_side(dess, {"femur": 5}, "R", femur=femur)["side_found"] == "R"
    with pytest.warns(ImagingWarning, match="trochlea's more anterior facet is on the subject's left"):
        assert im.check_side(mirrored, {"femur": 5}, "R", femur=flipped)["side_found"] == "L"


# --------------------------------------------------------------------------------- the import
def test_dess_import_is_a_specimen_that_pfdea_solves(dess_import):
    from pfdea.contact import Material, solve
    from pfdea.layout import read_specimen
    from pfdea.model import JointModel

    folder, knee, seconds = dess_import
    print(f"DESS import: {seconds:.1f} s ({ {k: round(v, 1) for k, v in knee.seconds.items()} })")
    assert seconds < 60
    info = json.loads((folder / "specimen.json").read_text())
    assert info["side"] == "R" and info["landmarks"] == "automatic"
    assert info["source"]["sha256"] == "d6307205761bd0197545b6f3d265a71fb410948f9c96f8a72e1fc1e14b7ba246"
    assert info["labels"] == DESS and info["settings"]["edge_mm"] == 1.0
    assert info["warnings"] == knee.warnings and len(info["warnings"]) >= 2
    assert info["surfaces"]["patella"]["centroid_error_mm"] < 0.2
    spec = read_specimen(folder)
    assert sorted(spec.meshes) == ["femur_bone", "femur_cartilage", "patella_bone", "patella_cartilage", "tibia_bone"]
    model = JointModel.from_directory(folder)
    assert model.side == "R" and model.patella.cartilage.surface.is_winding_consistent
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = solve(model.patella.cartilage, model.femur.cartilage, Material(), method="ray")
    # at the MRI pose the cartilages just touch (no load): a sliver of contact, a few hundredths of a newton
    print(f"MRI pose: area {result.area_mm2:.2f} mm2, force {result.force_n:.4f} N")
    assert 0 <= result.area_mm2 < 20 and 0 <= result.force_n < 0.5
    # pushed 0.5 mm further onto the femur (along the patella's posterior direction) it carries load
    push = np.eye(4)
    post = model.patella.cartilage.surface.center_mass - model.patella.bone.center_mass
    push[:3, 3] = 0.5 * post / np.linalg.norm(post)
    pushed = solve(model.patella.cartilage.transformed(push), model.femur.cartilage, Material(), method="ray")
    print(f"0.5 mm deeper: area {pushed.area_mm2:.1f} mm2, force {pushed.force_n:.2f} N")
    assert pushed.area_mm2 > result.area_mm2 + 20 and pushed.force_n > 1.0


def test_import_rewrites_its_own_files_but_never_a_users(dess_import, tmp_path, monkeypatch):
    from pfdea.outputs import is_ours

    folder, knee, _ = dess_import
    assert all(is_ours(p) for p in folder.glob("*.stl")) and is_ours(folder / "specimen.json")
    monkeypatch.setattr(im, "knee_from_labels", lambda *args, **kwargs: knee)      # the knee made once
    out = im.import_labels(im.dess_knee_path(), DESS, "R", tmp_path / "spec")
    assert (out / "landmarks.json").read_bytes() == (folder / "landmarks.json").read_bytes()
    im.import_labels(im.dess_knee_path(), DESS, "R", out)                         # its own files: replaced
    (out / "landmarks.json").write_text("{}\n")                                   # now the user's own
    before = (out / "patella_bone.stl").read_bytes()
    with pytest.raises(InputError, match="was not written by pfdea"):
        im.import_labels(im.dess_knee_path(), DESS, "R", out)
    assert (out / "landmarks.json").read_text() == "{}\n" and (out / "patella_bone.stl").read_bytes() == before


def test_import_needs_the_four_labels(tmp_path):
    with pytest.raises(InputError, match=r"missing \['patellar_cartilage'\]"):
        im.import_labels(im.dess_knee_path(), {"femur": 5, "patella": 7, "femoral_cartilage": 1}, "R", tmp_path)
    with pytest.raises(InputError, match=r"fibula \(label 12\) absent"):
        im.import_labels(im.dess_knee_path(), {**DESS, "fibula": 12}, "R", tmp_path)
    with pytest.raises(InputError, match="side"):
        im.import_labels(im.dess_knee_path(), DESS, "right", tmp_path)


def test_cli_import_labels(tmp_path, capsys):
    """``pfdea import-labels`` writes the specimen layout that JointModel.from_directory reads; a bad
    --labels pair is refused with its text."""
    from pfdea import cli
    from pfdea.model import JointModel

    assert cli.main(["import-labels", str(im.dess_knee_path()), "--labels", "femur=5,patella=x",
                     "--side", "R", "--out", str(tmp_path / "bad")]) == 2
    assert "'patella=x' must be NAME=INTEGER" in capsys.readouterr().err
    full = im.read_labels(im.dess_knee_path())                  # at half the in-plane resolution (quick)
    half = im.write_labels(im.LabelImage.from_array(full.array[::2, ::2], full.affine @ np.diag([2, 2, 1, 1])),
                           tmp_path / "half.nrrd")
    out = tmp_path / "dess"
    assert cli.main(["import-labels", str(half), "--labels",
                     "femur=5,femoral_cartilage=1,patella=7,patellar_cartilage=4,tibia=6,fibula=8",
                     "--side", "R", "--out", str(out), "--edge-mm", "2.0"]) == 0
    printed = capsys.readouterr().out
    assert f"wrote specimen {out}" in printed and "truncated by the field of view" in printed
    model = JointModel.from_directory(out)
    assert model.side == "R" and model.info["cartilage_split"] == "bone" and model.info["landmarks"] == "automatic"
