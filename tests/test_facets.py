"""Facet frame (seed App. B.1.3), facet labels and per-facet summaries."""
import numpy as np
import pandas as pd
import pytest

from pfdea import testing
from pfdea.contact import Material, solve
from pfdea.errors import InputError
from pfdea.facets import FACETS, label_facets, patellar_frame, summarize
from pfdea.frames import is_rigid

# a right patella seen in the anatomical frame: x to the right (lateral), y anterior, z superior
RIGHT = {"sup": [1.0, -1.0, 22.0], "inf": [-0.5, -1.5, -18.0], "med": [-20.0, 2.0, 1.0], "lat": [22.0, 3.0, 0.5]}


def seed_matlab_frame(sup, inf, med, lat):
    """Line-by-line transcription of the seed's MATLAB (App. B.1.3), for comparison."""
    sup, inf, med, lat = map(np.asarray, (sup, inf, med, lat))
    supinf_midpt = (sup + inf) / 2
    medlat_midpt = (med + lat) / 2
    pat_lcs_medlat_vec = lat - medlat_midpt
    pat_lcs_antpost_tempvec = supinf_midpt - medlat_midpt
    pat_lcs_origin = medlat_midpt + np.dot(pat_lcs_antpost_tempvec, pat_lcs_medlat_vec) / np.dot(
        pat_lcs_medlat_vec, pat_lcs_medlat_vec) * pat_lcs_medlat_vec
    pat_lcs_supinf_vec = np.cross(pat_lcs_antpost_tempvec, pat_lcs_medlat_vec)
    pat_lcs_antpost_vec = np.cross(pat_lcs_supinf_vec, pat_lcs_medlat_vec)
    R = np.column_stack([v / np.linalg.norm(v) for v in (pat_lcs_medlat_vec, pat_lcs_antpost_vec, pat_lcs_supinf_vec)])
    return R, pat_lcs_origin


def test_right_frame_equals_the_seed_transcription():
    T = patellar_frame(**RIGHT, side="R")
    R, origin = seed_matlab_frame(**RIGHT)
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], origin, atol=1e-12)
    assert is_rigid(T)
    assert T[0, 0] > 0.9 and T[1, 1] > 0.9 and T[2, 2] > 0.9  # x lateral(right), y anterior, z superior


def test_left_frame_is_the_seed_frame_turned_about_y():
    mirror = np.diag([-1.0, 1.0, 1.0])
    left = {k: mirror @ np.asarray(v) for k, v in RIGHT.items()}
    T = patellar_frame(**left, side="L")
    R, origin = seed_matlab_frame(**left)  # the seed's left frame: x lateral (to -x), z inferior
    np.testing.assert_allclose(T[:3, :3], R @ np.diag([-1.0, 1.0, -1.0]), atol=1e-12)
    np.testing.assert_allclose(T[:3, 3], origin, atol=1e-12)
    assert is_rigid(T) and T[0, 0] > 0.9 and T[2, 2] > 0.9   # still x to the right, z superior


def test_wrong_side_is_refused():
    with pytest.raises(InputError, match="left knee"):
        patellar_frame(**{**RIGHT, "med": RIGHT["lat"], "lat": RIGHT["med"]}, side="R")
    with pytest.raises(InputError, match="right knee"):
        patellar_frame(**RIGHT, side="L")


@pytest.mark.parametrize("kwargs, match", [
    ({**RIGHT, "sup": [1.0, 2.0]}, "sup"),
    ({**RIGHT, "lat": [np.nan, 0, 0]}, "finite"),
    ({**RIGHT, "lat": RIGHT["med"]}, "coincide"),
    ({**RIGHT, "side": "right"}, "side"),
    ({"sup": [0, 0, 10], "inf": [0, 0, -10], "med": [-10, 0, 0], "lat": [10, 0, 0]}, "collinear"),
])
def test_patellar_frame_rejects_bad_input(kwargs, match):
    with pytest.raises(InputError, match=match):
        patellar_frame(**kwargs)


def test_labels_split_at_the_plane_through_sup_inf():
    patella, _ = testing.flat_on_flat(1.0)                 # square in z = -0.5, x, y in [-5, 5]
    T = np.eye(4)
    T[0, 3] = 1.0                                         # division plane x = 1
    labels = label_facets(patella, T, side="R")
    np.testing.assert_array_equal(labels == "lateral", patella.centers[:, 0] > 1.0)
    np.testing.assert_array_equal(label_facets(patella, T, side="L") == "lateral", patella.centers[:, 0] < 1.0)
    with pytest.raises(InputError, match="frame"):
        label_facets(patella, np.diag([1.0, 1, 2, 1]))
    with pytest.raises(InputError, match="articular"):
        label_facets("mesh", np.eye(4))


def test_summarize_sums_means_peaks_and_centre_of_pressure():
    patella, femur = testing.flat_on_flat(1.0, femur_thickness=lambda c: 2.0 + 0.1 * c[:, 0])
    res = solve(patella, femur, Material())
    labels = np.where(patella.centers[:, 0] > 0, "lateral", "medial")
    table = summarize(res, labels)
    assert list(table.facet) == list(FACETS)
    assert list(table.columns) == ["facet", "area_mm2", "mean_mpa", "peak_mpa", "force_n", "cop_x", "cop_y", "cop_z",
                                   "n_faces", "n_over_thickness", "n_beyond_search"]
    row = table.set_index("facet")
    for col in ("area_mm2", "force_n", "n_faces"):
        assert row.loc["total", col] == pytest.approx(row.loc["lateral", col] + row.loc["medial", col])
    lat = labels == "lateral"
    assert row.loc["lateral", "mean_mpa"] == pytest.approx(res.stress[lat].mean())
    assert row.loc["medial", "peak_mpa"] == pytest.approx(res.stress[~lat].max())
    assert row.loc["total", "area_mm2"] == pytest.approx(100.0)
    # stiffer (thinner) medial side: centre of pressure shifted medially, on the plane z = -0.5
    w = res.stress * res.areas
    assert row.loc["total", "cop_x"] == pytest.approx((w * patella.centers[:, 0]).sum() / w.sum())
    assert row.loc["total", "cop_x"] < 0 and row.loc["total", "cop_z"] == pytest.approx(-0.5)
    # expressed in another frame
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 3.0]
    moved = summarize(res, labels, frame=T).set_index("facet")
    assert moved.loc["total", "cop_y"] == pytest.approx(row.loc["total", "cop_y"] - 2.0)


def test_summarize_without_contact_is_nan_free():
    patella, femur = testing.flat_on_flat(2.0, depth_mm=-1.0)   # 1 mm apart
    res = solve(patella, femur, Material())
    table = summarize(res, np.full(patella.n_faces, "medial"))
    assert not table.isna().any().any()
    assert (table[["area_mm2", "mean_mpa", "peak_mpa", "force_n", "cop_x", "cop_y", "cop_z", "n_faces"]] == 0).all().all()


@pytest.mark.parametrize("labels, match", [(["medial"], "shape"), (None, "unknown")])
def test_summarize_rejects_bad_labels(labels, match):
    patella, femur = testing.flat_on_flat(2.0)
    res = solve(patella, femur, Material())
    if labels is None:
        labels = np.full(patella.n_faces, "middle")
    with pytest.raises(InputError, match=match):
        summarize(res, labels)
    with pytest.raises(InputError, match="ContactResult"):
        summarize(pd.DataFrame(), labels)


def test_lenhart_facets(lenhart):
    patella, femur, T = lenhart
    v = patella.surface.vertices                        # OpenSim patella frame: y superior, z to the right
    sup, inf, med, lat = v[v[:, 1].argmax()], v[v[:, 1].argmin()], v[v[:, 2].argmin()], v[v[:, 2].argmax()]
    frame = patellar_frame(sup, inf, med, lat, side="R")
    labels = label_facets(patella, frame, side="R")
    lateral_area = patella.areas[labels == "lateral"].sum() / patella.areas.sum()
    assert 0.35 < lateral_area < 0.75
    posed = patella.transformed(T)
    table = summarize(solve(posed, femur, Material()), labels, frame=T @ frame).set_index("facet")
    assert table.loc["total", "force_n"] > 0 and not table.isna().any().any()


def test_summarize_counts_over_thickness_and_beyond_search_springs_per_facet():
    # a flat patella 5 mm into the femoral layer (h = 4 mm: every spring over-compressed), and the
    # same 12 mm deep with a 10 mm search: every spring is beyond the search and missing
    patella, femur = testing.flat_on_flat(2.0, depth_mm=5.0)
    labels = np.where(patella.centers[:, 0] > 1.0, "lateral", "medial")
    n_lat = int((labels == "lateral").sum())
    row = summarize(solve(patella, femur, Material()), labels).set_index("facet")
    assert row.loc["lateral", "n_over_thickness"] == n_lat
    assert row.loc["medial", "n_over_thickness"] == patella.n_faces - n_lat
    assert row.loc["total", "n_over_thickness"] == patella.n_faces
    assert (row["n_beyond_search"] == 0).all()
    deep, femur = testing.flat_on_flat(2.0, depth_mm=12.0)
    with pytest.warns(UserWarning, match="max_depth_mm"):
        res = solve(deep, femur, Material())
    row = summarize(res, labels).set_index("facet")
    assert row.loc["lateral", "n_beyond_search"] == n_lat
    assert row.loc["total", "n_beyond_search"] == patella.n_faces
    assert (row["n_over_thickness"] == 0).all() and (row["n_faces"] == 0).all()
