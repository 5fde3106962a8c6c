"""Plausibility information that pfdea parsed or computed and then ignored (hostile-tester report).

One test per fault: the bad input, and what pfdea now says about it (the words of the error or of
the warning, and the field of the result that records it). The last tests check that the good
inputs (the example phantom specimen, the shipped Lenhart 2015 knee) raise none of the new warnings.

Before the fixes every one of these inputs went through without a word:

==========================================  ==================================================
input                                       before
==========================================  ==================================================
film sensels at SATURATION_PRESSURE         read as measured; saturation parsed, never used
film pressures 2 x SATURATION_PRESSURE      read as measured (physically impossible)
film spacing in cm for a 5051 (12.7 mm)     a 56 cm film, area and force x 100
SENSEL_AREA in the wrong unit               area and force x 100
cube points in metres / inches              a pose in the wrong units, no word
one cube point 12 mm off its face           frame 2.8 deg off (5 mm at 100 mm), RMS unread
noisy cube faces (RMS 0.9 mm)               no word
points that are not on a face (RMS 4 mm)    a pose all the same
bone moved 10 mm off its cartilage          every face clamped at max_mm, silently
another specimen's bone                     plausible-looking thickness, silently
bone in metres (scaled by 1/1000)           every face clamped at max_mm, silently
==========================================  ==================================================
"""
from __future__ import annotations

import warnings

import numpy as np
import pytest

from pfdea import frames
from pfdea.errors import InputError, PfdeaWarning
from pfdea.sensor import SensorWarning, facet_metrics, iter_iscan, read_iscan, write_iscan
from pfdea.thickness import ThicknessWarning, cartilage_thickness


def _said(call, *args, **kwargs):
    """(result, the texts of the pfdea warnings the call issued)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = call(*args, **kwargs)
    return result, [str(w.message) for w in caught if issubclass(w.category, PfdeaWarning)]


def _has(texts, pattern):
    import re

    return any(re.search(pattern, t) for t in texts)


def _film_map(peak=1.0):
    """A 44 x 44 K-Scan 5051 frame with a smooth loaded patch of the given peak (MPa)."""
    r, c = np.mgrid[0:44, 0:44]
    p = np.clip(1.0 - ((r - 22) / 8.0) ** 2 - ((c - 22) / 10.0) ** 2, 0.0, None)
    return np.round(peak * p, 4)


# ======================================================================== 1. pressure film
def test_film_sensels_at_saturation_are_counted_and_stated(tmp_path):
    p = tmp_path / "pressure.csv"
    frame1, frame2 = _film_map(1.0), np.minimum(_film_map(2.0), 1.6)     # frame 2 saturates at 1.6 MPa
    n_sat = int((frame2 >= 1.6).sum())
    write_iscan(p, np.stack([frame1, frame2]), saturation_mpa=1.6, header={"SENSOR_TYPE": "5051"})
    with pytest.warns(SensorWarning) as caught:
        film = read_iscan(p)
    text = " ".join(str(w.message) for w in caught)
    assert f"{n_sat} sensels at or above the saturation pressure 1.6 MPa" in text
    assert "in 1 of 2 frames (Frame 2: " in text and str(p) in text and "underestimated" in text
    assert film.n_saturated.tolist() == [0, n_sat] and len(film.warnings) == 1   # recorded in the result
    # the summary of the saturated frame says so too (peak and force are lower bounds)
    with pytest.warns(SensorWarning, match=rf"Frame 2\): {n_sat} loaded sensels at or above the saturation"):
        df = facet_metrics(film, 0.45, frame_index=1)
    assert df.attrs["n_saturated_sensels"] == n_sat and df.attrs["saturation_mpa"] == 1.6
    assert any("lower bounds" in w for w in df.attrs["warnings"])
    # the unsaturated frame stays quiet
    with warnings.catch_warnings():
        warnings.simplefilter("error", PfdeaWarning)
        quiet = facet_metrics(film, 0.45, frame_index=0)
    assert quiet.attrs["n_saturated_sensels"] == 0 and quiet.attrs["warnings"] == []


def test_film_pressures_beyond_saturation_are_called_impossible(tmp_path):
    """3.2 MPa on a film whose saturation is 1.6 MPa cannot be a reading: warned loudly (not refused:
    pfdea cannot tell whether the pressures or SATURATION_PRESSURE are wrong, see pfdea.sensor)."""
    p = tmp_path / "pressure.csv"
    write_iscan(p, _film_map(3.2), saturation_mpa=1.6, header={"SENSOR_TYPE": "5051"})
    film, said = _said(read_iscan, p)
    assert _has(said, r"IMPOSSIBLE PRESSURES: \d+ sensels read more than 1.05 x the saturation pressure 1.6 MPa "
                      r".*up to 3.2 MPa \(2 x\)")
    assert any("IMPOSSIBLE" in w for w in film.warnings)
    df, said = _said(facet_metrics, film, 0.45)
    assert _has(said, "IMPOSSIBLE PRESSURES") and df.attrs["n_above_saturation"] > 0
    # streamed: the first such frame warns, and a summary follows at the end of a movie
    q = tmp_path / "movie.csv"
    write_iscan(q, np.stack([_film_map(3.2)] * 3), saturation_mpa=1.6)
    streamed, said = _said(lambda: list(iter_iscan(q)))
    assert all(any("IMPOSSIBLE" in w for w in f.warnings) for f in streamed)
    assert _has(said, "3 of 3 frames have IMPOSSIBLE PRESSURES")
    # a bare array is checked against a saturation given to facet_metrics
    _, said = _said(facet_metrics, _film_map(3.2), 0.45, saturation_mpa=1.6)
    assert _has(said, "IMPOSSIBLE PRESSURES")


def test_film_of_absurd_size_or_sensel_area_is_stated(tmp_path):
    p = tmp_path / "pressure.csv"
    write_iscan(p, _film_map(1.0), spacing_mm=(12.7, 12.7), saturation_mpa=1.6, header={"SENSOR_TYPE": "5051"})
    with pytest.warns(SensorWarning) as caught:
        film = read_iscan(p)                               # a 5051 pitch written in cm for mm: 12.7 mm
    text = " ".join(str(w.message) for w in caught)
    assert "SENSOR_TYPE 5051 has a 1.27 mm pitch, but the file's spacing is 12.7 x 12.7 mm" in text
    assert "the film measures 558.8 x 558.8 mm" in text and "far larger than a patellofemoral joint" in text
    assert len(film.warnings) == 2
    # SENSEL_AREA in the wrong unit (cm2 written for mm2): area and force would be 100 x
    text = p.read_text().replace("ROW_SPACING 1.2700 cm", "ROW_SPACING 0.1270 cm").replace(
        "COL_SPACING 1.2700 cm", "COL_SPACING 0.1270 cm")          # the 5051 pitch, SENSEL_AREA left at 1.6129 cm2
    assert "SENSEL_AREA 1.612900 cm2" in text
    p.write_text(text)
    with pytest.warns(SensorWarning, match=r"SENSEL_AREA 161.29 mm2 is 100 x ROW_SPACING x COL_SPACING"):
        film = read_iscan(p)
    df = facet_metrics(film, 0.45)      # recorded with the summary it makes wrong (warned once, on reading)
    assert any("SENSEL_AREA" in w for w in df.attrs["warnings"])
    with pytest.warns(SensorWarning, match="SENSEL_AREA"):  # an area given to facet_metrics itself is judged too
        facet_metrics(_film_map(1.0), 0.45, sensel_area_mm2=161.29)
    # a pitch finer than any film (cm written as mm) for an unknown sensor type
    q = tmp_path / "fine.csv"
    q.write_text("ROWS 2\nCOLS 2\nROW_SPACING 0.127 mm\nCOL_SPACING 0.127 mm\nUNITS MPa\nASCII_DATA @@\n"
                 "Frame 1,\n0,1\n1,0\n")
    with pytest.warns(SensorWarning, match=r"sensel spacing 0.127 x 0.127 mm is outside the plausible 0.2-20 mm"):
        read_iscan(q)


# ======================================================================== 2. registration cubes
def _cube(noise_mm=0.02, seed=3):
    T = frames.from_rt(frames.rotation([1, 2, 3], 35)[:3, :3], [250.0, -170.0, 440.0])
    return T, frames.digitized_cube_faces(T, edge_mm=20.0, n_per_face=30, noise_mm=noise_mm, seed=seed)


@pytest.mark.parametrize("factor, unit", [(1e-3, "metres"), (1 / 25.4, "inches")])
def test_cube_points_in_metres_or_inches_are_refused(factor, unit):
    _, faces = _cube()
    with pytest.raises(InputError, match=rf"points span at most .* across a face, but a face of the 20 mm "
                                         rf"registration cube spans about 20 mm: they look like {unit}"):
        frames.block_frame(*[f * factor for f in faces])
    # a cube of another size is accepted when its edge is given
    T = frames.block_frame(*[f * factor for f in faces], block_size_mm=20.0 * factor)
    assert frames.is_rigid(T)


def test_cube_outlier_is_found_reported_and_can_be_dropped():
    T_true, (fx, fy, fz) = _cube()
    fz = fz.copy()
    fz[7] += 12.0 * T_true[:3, 2]                          # one point 12 mm off face z (a slip of the probe)
    fit, said = _said(frames.block_frame, fx, fy, fz, return_fit=True)
    assert _has(said, r"block_frame\(face_z_pts\): 1 of 30 points lie 12 mm off the face's plane \(outliers; "
                      r"point indices 7\)")
    assert _has(said, r"face_z_pts\): plane-fit RMS 2.11 mm")          # the residual that nobody read
    assert fit.n_outliers == (0, 0, 1) and fit.outliers[2].tolist() == [7] and list(fit.warnings) == said
    tilt = frames.rotation_angle_deg(frames.invert(T_true) @ fit.transform)
    assert tilt > 2.0                                       # what used to come back silently (2.8 degrees)
    with pytest.warns(frames.FrameWarning, match="left out of the fit"):
        fixed = frames.block_fit(fx, fy, fz, drop_outliers=True)
    assert fixed.dropped_outliers and np.linalg.norm(fixed.transform[:3, 3] - T_true[:3, 3]) < 0.05
    # the bare 4x4 is unchanged by the checks: the same numbers as the fit's
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", frames.FrameWarning)
        np.testing.assert_array_equal(frames.block_frame(fx, fy, fz), fit.transform)


def test_cube_plane_fit_residual_is_read():
    _, noisy = _cube(noise_mm=0.8)
    with pytest.warns(frames.FrameWarning, match=r"plane-fit RMS 0\.\d+ mm exceeds 0.5 mm"):
        fit = frames.block_fit(*noisy, name="digitizer.csv body 'femur'")
    assert fit.rms_mm.max() > 0.5 and all("digitizer.csv body 'femur'" in w for w in fit.warnings)
    _, scattered = _cube(noise_mm=4.0)
    with pytest.raises(InputError, match=r"face_[xyz]_pts\): the points do not lie on one flat face: RMS"):
        frames.block_frame(*scattered)


# ======================================================================== 3. cartilage thickness
@pytest.fixture(scope="module")
def patella():
    from pfdea.synth.example import example_model

    body = example_model().patella
    return body.articular, body.bone


def _mean_normal(surface):
    n = surface.face_normals.mean(axis=0)
    return n / np.linalg.norm(n)


def test_thickness_of_a_bone_moved_off_its_cartilage_is_flagged(patella):
    articular, bone = patella
    moved = bone.copy()
    moved.apply_translation(-10.0 * _mean_normal(articular))       # 10 mm away from the cartilage
    with pytest.warns(ThicknessWarning, match=r"cartilage_thickness\(specimen_1 patella\): implausible thickness: "
                                              r"\d+% of the faces \(\d+ of \d+\) clamp at max_mm=10 mm"):
        h, report = cartilage_thickness(articular, moved, return_report=True, name="specimen_1 patella")
    assert report.n_clamped_high > 0.9 * len(h) and len(report.warnings) == 1
    assert "look unregistered" in report.warnings[0] and "same segmentation" in report.warnings[0]


def test_thickness_on_another_specimens_bone_is_flagged(patella):
    from pfdea.mesh import load
    from pfdea.synth.example import example_specimen_dir

    articular, _ = patella
    other = load(example_specimen_dir().parent / "specimen_2" / "patella_bone.stl")
    with pytest.warns(ThicknessWarning, match=r"of the articular normals point toward the bone.*look unregistered"):
        _, report = cartilage_thickness(articular, other, return_report=True)
    assert report.fraction_normals_toward_bone > 0.15 and report.warnings


def test_thickness_on_a_bone_in_metres_is_flagged(patella):
    from pfdea.synth.example import example_model

    femur = example_model().femur
    in_metres = femur.bone.copy()
    in_metres.apply_scale(1e-3)                    # a bone STL in metres read as mm: a speck at the origin
    with pytest.warns(ThicknessWarning, match=r"100% of the faces .* clamp at max_mm=10 mm.*median thickness"):
        cartilage_thickness(femur.articular, in_metres, method="ray")
    # the patella's speck lies behind its articular surface: refused, and the message now names the
    # registration before the orientation
    articular, bone = patella
    in_metres = bone.copy()
    in_metres.apply_scale(1e-3)
    with pytest.raises(InputError, match=r"point toward the bone.*first check the registration: the bone lies "
                                         r"\d+(\.\d+)? mm \(median\).*probably not registered"):
        cartilage_thickness(articular, in_metres)


def test_thickness_of_a_scaled_bone_is_flagged():
    from pfdea.synth.example import example_model

    femur = example_model().femur
    small = femur.bone.copy()
    c = small.centroid
    small.apply_translation(-c)
    small.apply_scale(0.8)                          # a bone 20 % too small (wrong scan scale)
    small.apply_translation(c)
    with pytest.warns(ThicknessWarning, match=r"clamp at max_mm=10 mm.*look unregistered"):
        _, report = cartilage_thickness(femur.articular, small, return_report=True)
    assert report.warnings


# ======================================================================== good inputs: no new warning
def test_example_specimen_gives_no_plausibility_warning():
    """The example phantom specimen (pfdea.synth.example): its model (thickness of both bodies), every
    trial's film (read, streamed, summarised) and cube poses raise no pfdea warning."""
    from pfdea.model import JointModel, load_position, posed_bodies
    from pfdea.synth.example import example_specimen_dir

    with warnings.catch_warnings():
        warnings.simplefilter("error", PfdeaWarning)
        model = JointModel.from_directory(example_specimen_dir())
        fraction = model.info["medial_facet_width_fraction"]
        trials = model.trial_folders()
        assert len(trials) > 10
        for _, _, folder in trials:
            inputs = load_position(folder)
            film = inputs["pressure"]
            assert film.warnings == () and film.saturation_mpa == pytest.approx(1.6)
            df = facet_metrics(film, fraction, side=model.side, threshold_mpa=0.05)
            assert df.attrs["warnings"] == [] and df.attrs["n_saturated_sensels"] == 0
            assert all(f.warnings == () for f in iter_iscan(folder / "pressure.csv"))
            assert {"T_lab_femur", "T_lab_patella"} <= set(posed_bodies(inputs["digitizer"], model.blocks_mr))
        for table in (model.blocks_mr, load_position(trials[0][2])["digitizer"]):
            for body, g in table.groupby("body"):
                fit = frames.block_fit(*[g.loc[g.face == f, ["x", "y", "z"]].to_numpy() for f in "xyz"])
                assert fit.warnings == () and fit.n_outliers == (0, 0, 0) and fit.rms_mm.max() < 0.2
        for body in (model.patella, model.femur):
            _, report = cartilage_thickness(body.articular, body.bone, return_report=True)
            assert report.warnings == () and report.n_clamped_high == 0


def test_lenhart_knee_thickness_gives_no_plausibility_warning():
    """The real knee shipped with pfdea, as the notebooks and pfdea.testing compute it (ray, 1-10 mm)."""
    from pfdea.mesh import load
    from pfdea.paths import knee_geometry_dir

    def part(name):
        return load(knee_geometry_dir() / f"lenhart2015-R-{name}.stl", units="m")

    with warnings.catch_warnings():
        warnings.simplefilter("error", PfdeaWarning)
        for cartilage, bone in (("patella-cartilage", "patella-bone"), ("femur-cartilage", "femur-subchondral-bone")):
            for ray_miss in ("nearest", "min"):
                _, report = cartilage_thickness(part(cartilage), part(bone), method="ray", min_mm=1.0, max_mm=10.0,
                                                ray_miss=ray_miss, return_report=True)
                assert report.warnings == ()
