"""Tests of pfdea.sensor: the I-Scan ASCII reader/writer and the seed's boxed facet division.

Genuine exports are written here by hand, line by line, in the layout public parsers of real
I-Scan / F-Scan files agree on (header of KEY value lines, ``ASCII_DATA @@``, ``Frame N,`` blocks,
``B`` for blank sensels, CRLF), never with pfdea's own writer.
"""
import warnings

import numpy as np
import pytest

from pfdea.errors import InputError
from pfdea.sensor import (
    SensorFrames,
    SensorWarning,
    facet_metrics,
    iter_iscan,
    read_iscan,
    write_iscan,
)

# A hand-written export: kPa, cm spacing, CRLF, blank lines, an unknown field, a trailing comma.
HAND_WRITTEN = (
    "DATA_TYPE MOVIE\r\n"
    "SENSOR_TYPE 5051 (2.5K psi)\r\n"
    "ROWS 3\r\n"
    "COLS 4\r\n"
    "ROW_SPACING 0.127 cm\r\n"
    "COL_SPACING 0.05 in\r\n"
    "SENSEL_AREA 0.016129 cm2\r\n"
    "UNITS KPa\r\n"
    "SATURATION_PRESSURE 1500\r\n"
    "\r\n"
    "Frame 1\r\n"
    "0,0,0,0\r\n"
    "0,250.5,300,0\r\n"
    "0,0,120,0,\r\n"
    "\r\n"
    "Frame 2\r\n"
    "0, 10, 0, 0\r\n"
    "0,0,0,0\r\n"
    "1500,0,0,0\r\n"
)


def _write(tmp_path, text, name="film.csv"):
    p = tmp_path / name
    p.write_bytes(text.encode())
    return p


def test_hand_written_file(tmp_path):
    p = _write(tmp_path, HAND_WRITTEN)
    before = p.read_bytes()
    with pytest.warns(SensorWarning, match=r"1 sensels at or above the saturation pressure 1.5 MPa .*Frame 2: 1"):
        f = read_iscan(p)
    assert f.n_saturated.tolist() == [0, 1] and len(f.warnings) == 1  # Frame 2 row 3 reads 1500 kPa = saturation
    assert p.read_bytes() == before  # never modified
    assert f.pressure.shape == (2, 3, 4)
    np.testing.assert_allclose(f.pressure[0, 1], [0, 0.2505, 0.300, 0])
    assert f.pressure[0, 2, 2] == pytest.approx(0.120)
    assert f.pressure[1, 0, 1] == pytest.approx(0.010)
    assert f.pressure[1, 2, 0] == pytest.approx(1.5)
    assert f.spacing_mm == pytest.approx((1.27, 1.27))
    assert f.sensel_area_mm2 == pytest.approx(1.6129)
    assert f.saturation_mpa == pytest.approx(1.5)
    assert f.header["SENSOR_TYPE"] == "5051 (2.5K psi)"
    assert f.header["DATA_TYPE"] == "MOVIE"
    assert f.frame_numbers.tolist() == [1, 2]


def test_missing_optional_fields(tmp_path):
    text = "ROWS 1\nCOLS 2\nROW_SPACING 2 mm\nCOL_SPACING 3 mm\nUNITS psi\nFrame 7\n100,0\n"
    f = read_iscan(_write(tmp_path, text))
    assert f.saturation_mpa is None
    assert f.sensel_area_mm2 == pytest.approx(6.0)
    assert f.pressure[0, 0, 0] == pytest.approx(0.6894757)  # 100 psi = 0.689 MPa
    assert f.frame_numbers.tolist() == [7]


def test_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    pressure = rng.uniform(0, 3, (3, 5, 6)) * (rng.uniform(size=(3, 5, 6)) > 0.4)
    for units in ("MPa", "kPa", "psi"):
        p = tmp_path / f"rt_{units}.csv"
        write_iscan(p, pressure, spacing_mm=(1.27, 1.5), units=units, saturation_mpa=3.5,
                    header={"sensor_type": "custom", "NOTES": "synthetic"})
        f = read_iscan(p)
        tol = 1e-6 * (1.0 if units == "MPa" else 7e-3 if units == "psi" else 1e-3) * 1.01
        np.testing.assert_allclose(f.pressure, pressure, atol=tol, rtol=0)
        assert f.spacing_mm == pytest.approx((1.27, 1.5))
        assert f.sensel_area_mm2 == pytest.approx(1.27 * 1.5)
        assert f.saturation_mpa == pytest.approx(3.5, rel=1e-6)
        assert f.header["SENSOR_TYPE"] == "custom" and f.header["NOTES"] == "synthetic"
        assert f.warnings == () and not f.n_saturated.any()
        # deterministic text: the same call writes the same bytes
        q = tmp_path / "again.csv"
        write_iscan(q, pressure, spacing_mm=(1.27, 1.5), units=units, saturation_mpa=3.5,
                    header={"sensor_type": "custom", "NOTES": "synthetic"})
        assert q.read_bytes() == p.read_bytes()
    assert b"\r" not in p.read_bytes()


def test_write_rejects_bad_input(tmp_path):
    with pytest.raises(InputError, match="non-negative"):
        write_iscan(tmp_path / "x.csv", -np.ones((2, 2)))
    with pytest.raises(InputError, match="unknown pressure unit"):
        write_iscan(tmp_path / "x.csv", np.ones((2, 2)), units="furlong")
    with pytest.raises(InputError, match="reserved"):
        write_iscan(tmp_path / "x.csv", np.ones((2, 2)), header={"ROWS": 3})


GOOD_HEAD = "ROWS 2\nCOLS 3\nROW_SPACING 1.27 mm\nCOL_SPACING 1.27 mm\nUNITS MPa\n"


@pytest.mark.parametrize("text, message", [
    (GOOD_HEAD + "Frame 1\n0,0,0\n", r"line 6: Frame 1 is truncated: 1 of 2 rows"),
    (GOOD_HEAD + "START_FRAME 1\nEND_FRAME 3\nFrame 1\n0,0,0\n0,0,0\n", r"announce 3 frames"),
    (GOOD_HEAD + "Frame 1\n0,0,0\n0,0\n", r"line 8: expected 3 comma-separated values, found 2"),
    (GOOD_HEAD + "Frame 1\n0,0,0\n0,0,0\n1,1,1\n", r"line 9: Frame 1 has more than ROWS = 2"),
    (GOOD_HEAD + "Frame 1\n0,x,0\n0,0,0\n", r"line 7, column 2: 'x' is not a number"),
    (GOOD_HEAD + "Frame 1\n0,0,0\n0,-0.5,0\n", r"line 8, column 2: pressure -0.5 is negative"),
    (GOOD_HEAD + "Frame 1\n0,0,0\n0,nan,0\n", r"line 8, column 2: .* not finite"),
    (GOOD_HEAD.replace("MPa", "Raw"), r"line 5 \(UNITS\): unknown pressure unit 'Raw'"),
    (GOOD_HEAD.replace("1.27 mm\nUNITS", "1.27 furlongs\nUNITS"), r"unknown length unit"),
    (GOOD_HEAD.replace("ROW_SPACING 1.27 mm", "ROW_SPACING 1.27"), r"has no unit"),
    (GOOD_HEAD.replace("COLS 3\n", ""), r"required header field COLS is missing"),
    (GOOD_HEAD, r"no 'ASCII_DATA @@' line and no 'Frame N,' block"),
    (GOOD_HEAD + "ASCII_DATA @@\n", r"no frame data after the header"),
    (GOOD_HEAD + "ASCII_DATA @@\nFrame 1,\n0,B,0\n0,,0\n", r"line 9, column 2: '' is not a number \(a blank sensel is written B\)"),
    (GOOD_HEAD + "ASCII_DATA @@\nhello\n", r"line 7: expected 'Frame N,' or a data row"),
    (GOOD_HEAD + "MIRROR_COL 2\nFrame 1\n0,0,0\n0,0,0\n", r"line 6 \(MIRROR_COL\): expected 0 or 1"),
    (GOOD_HEAD + "ROWS 2\nFrame 1\n0,0,0\n0,0,0\n", r"line 6: header field ROWS given twice \(first on line 1\)"),
    (GOOD_HEAD + "Frame 2\n0,0,0\n0,0,0\nFrame 1\n0,0,0\n0,0,0\n", r"line 9: Frame 1 follows Frame 2"),
    ("0,0,0\n" + GOOD_HEAD, r"line 1: expected a 'NAME value' header line"),
])
def test_malformed_files(tmp_path, text, message):
    p = _write(tmp_path, text, "bad.csv")
    with pytest.raises(InputError, match=message) as err:
        read_iscan(p)
    assert "bad.csv" in str(err.value)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_iscan(tmp_path / "nope.csv")


def _hand_map():
    """5 x 6 map (1 mm sensels); loaded columns 1..4, so the box spans x = 1..5 mm."""
    p = np.zeros((5, 6))
    p[1, 1:5] = [1.0, 2.0, 3.0, 4.0]
    p[2, 1:5] = [0.5, 0.0, 2.0, 6.0]
    p[3, 2] = 0.05  # below a 0.1 MPa threshold
    return p


def test_facet_metrics_hand_computed_right_knee():
    p = _hand_map()
    # box x = 1..5 mm (width 4); medial fraction 0.4 -> line at x = 1 + 1.6 = 2.6 mm, medial at
    # low x for a right knee: columns 1 (x=1.5) and 2 (x=2.5) are medial.
    df = facet_metrics(p, 0.4, side="R", threshold_mpa=0.1, spacing_mm=(1.0, 1.0)).set_index("facet")
    med, lat, tot = df.loc["medial"], df.loc["lateral"], df.loc["total"]
    # medial sensels: 1.0 (r1c1), 2.0 (r1c2), 0.5 (r2c1)
    assert med.area_mm2 == 3 and med.force_n == pytest.approx(3.5)
    assert med.mean_mpa == pytest.approx(3.5 / 3) and med.peak_mpa == 2.0
    assert med.cop_x == pytest.approx((1.0 * 1.5 + 2.0 * 2.5 + 0.5 * 1.5) / 3.5)
    assert med.cop_y == pytest.approx((1.0 * 1.5 + 2.0 * 1.5 + 0.5 * 2.5) / 3.5)
    # lateral sensels: 3, 4 (row 1), 2, 6 (row 2)
    assert lat.area_mm2 == 4 and lat.force_n == pytest.approx(15.0) and lat.peak_mpa == 6.0
    assert lat.cop_x == pytest.approx((3 * 3.5 + 4 * 4.5 + 2 * 3.5 + 6 * 4.5) / 15)
    assert tot.area_mm2 == 7 and tot.force_n == pytest.approx(18.5)
    assert tot.mean_mpa == pytest.approx(18.5 / 7)
    assert (df.cop_z == 0).all()
    assert list(df.columns) == ["area_mm2", "mean_mpa", "peak_mpa", "force_n", "cop_x", "cop_y", "cop_z"]


def test_facet_metrics_threshold_and_area():
    p = _hand_map()
    df = facet_metrics(p, 0.4, spacing_mm=(1.27, 1.27)).set_index("facet")  # threshold 0
    assert df.loc["total", "area_mm2"] == pytest.approx(8 * 1.27 ** 2)  # the 0.05 sensel counts
    assert df.loc["total", "force_n"] == pytest.approx(18.55 * 1.27 ** 2)


def test_facet_metrics_left_mirrors_right():
    p = _hand_map()
    right = facet_metrics(p, 0.4, side="R", threshold_mpa=0.1, spacing_mm=(1.0, 1.0)).set_index("facet")
    left = facet_metrics(p[:, ::-1], 0.4, side="L", threshold_mpa=0.1,
                         spacing_mm=(1.0, 1.0)).set_index("facet")
    cols = ["area_mm2", "mean_mpa", "peak_mpa", "force_n", "cop_y"]
    np.testing.assert_allclose(left[cols].to_numpy(), right[cols].to_numpy())
    np.testing.assert_allclose(left.cop_x, 6.0 - right.cop_x)  # film width 6 mm
    # the same map read as a left knee swaps which side is medial
    swapped = facet_metrics(p, 0.6, side="L", threshold_mpa=0.1, spacing_mm=(1.0, 1.0)).set_index("facet")
    assert swapped.loc["lateral", "force_n"] == pytest.approx(right.loc["medial", "force_n"])


def test_facet_metrics_sensorframes_and_extent(tmp_path):
    p = _hand_map()
    path = tmp_path / "f.csv"
    write_iscan(path, np.stack([np.zeros_like(p), p]), spacing_mm=(1.0, 1.0))
    frames = read_iscan(path)
    a = facet_metrics(frames, 0.4, threshold_mpa=0.1, frame_index=1)
    b = facet_metrics(p, 0.4, threshold_mpa=0.1, spacing_mm=(1.0, 1.0))
    np.testing.assert_allclose(a.drop(columns="facet").to_numpy(), b.drop(columns="facet").to_numpy())
    empty = facet_metrics(frames, 0.4, frame_index=0).set_index("facet")
    assert (empty.area_mm2 == 0).all() and empty.cop_x.isna().all()
    # explicit patella edges x = 0..6: line at 0.5 * 6 = 3 mm -> columns 0..2 medial
    c = facet_metrics(p, 0.5, threshold_mpa=0.1, spacing_mm=(1.0, 1.0), extent_mm=(6, 0)).set_index("facet")
    assert c.loc["medial", "force_n"] == pytest.approx(3.5)
    assert isinstance(frames, SensorFrames) and frames.n_frames == 2


@pytest.mark.parametrize("kwargs, message", [
    ({"medial_fraction": 1.2}, "medial_fraction"),
    ({"medial_fraction": 0.4, "side": "right"}, "side"),
    ({"medial_fraction": 0.4, "threshold_mpa": -1}, "threshold"),
    ({"medial_fraction": 0.4, "frame_index": 5}, "frame_index"),
])
def test_facet_metrics_rejects_bad_arguments(tmp_path, kwargs, message):
    path = tmp_path / "f.csv"
    write_iscan(path, _hand_map())
    with pytest.raises(InputError, match=message):
        facet_metrics(read_iscan(path), **kwargs)
    with pytest.raises(InputError, match="2-D"):
        facet_metrics(np.zeros((2, 2, 2)), 0.4)


# ------------------------------------------------------------------ genuine I-Scan exports
def genuine_export(frames, *, sensor="5051", row_spacing="0.1270 cm", col_spacing="0.1270 cm",
                   sensel_area="0.016129 cm2", units="MPa", mirror=(0, 0), eol="\r\n", trailing_comma=False,
                   cell=lambda v: f"{v:g}", saturation="2.5"):
    """The text of an I-Scan ASCII movie, every header field of a real export, in its order.

    ``frames``: list of (rows, cols) arrays of values in ``units``; NaN cells are written ``B``;
    ``saturation``: SATURATION_PRESSURE, in ``units`` (keep it above the values: a film cannot read
    beyond it, and pfdea warns when a file says otherwise).
    """
    rows, cols = np.shape(frames[0])
    head = [
        "DATA_TYPE MOVIE", "VERSION 7.60-13I", "HARDWARE 7.60-13I", "MAP_VERSION 7.60-13I", "HW_TYPE 10",
        r"FILENAME C:\Tekscan\I-Scan\Movies\knee 3\45_neutral.fsx", f"SENSOR_TYPE {sensor}",
        f"ROWS {rows}", f"COLS {cols}", f"ROW_SPACING {row_spacing}", f"COL_SPACING {col_spacing}",
        f"SENSEL_AREA {sensel_area}", "NOISE_THRESHOLD 3", "SECONDS_PER_FRAME 0.01", "MICRO_SECOND 10000",
        "TIME Wed Mar 15 10:42:17 2017", "SCALE_FACTOR 1", "EXPONENT 1", f"SATURATION_PRESSURE {saturation}",
        "CALIBRATION_POINT_1 444.82 N 41093 raw, 212 sensels", "CALIBRATION_POINT_2 889.64 N 80514 raw, 250 sensels",
        "CALIBRATION_MODE_1 Power law", "CALIBRATION_MODE_2 Power law", "CALIBRATION_INFO Two point",
        "SENSITIVITY Default", "START_FRAME 1", f"END_FRAME {len(frames)}", f"UNITS {units}",
        f"MIRROR_ROW {mirror[0]}", f"MIRROR_COL {mirror[1]}", "ASCII_DATA @@",
    ]
    body = []
    for i, frame in enumerate(frames, start=1):
        body.append(f"Frame {i},")
        for row in np.asarray(frame, dtype=float):
            body.append(",".join("B" if np.isnan(v) else cell(v) for v in row) + ("," if trailing_comma else ""))
        body.append("")
    return eol.join(head + body) + eol


def bordered(rows, cols, seed, border=1):
    """A map with a blank border ``border`` sensels wide and a smooth loaded patch inside."""
    rng = np.random.default_rng(seed)
    r, c = np.mgrid[0:rows, 0:cols]
    patch = np.clip(1.5 - ((r - rows / 2) / (rows / 4)) ** 2 - ((c - cols / 2) / (cols / 4)) ** 2, 0, None)
    p = np.round(patch * rng.uniform(0.8, 1.2, (rows, cols)), 4)
    p[:border], p[-border:], p[:, :border], p[:, -border:] = np.nan, np.nan, np.nan, np.nan
    return p


@pytest.mark.parametrize("rows, cols, spacing, spacing_mm, sensor", [
    (44, 44, "0.1270 cm", 1.27, "5051"),        # K-Scan 5051 (the seed's film)
    (26, 52, "0.1270 cm", 1.27, "rectangular"),  # a rectangular sensor
    (44, 44, "0.2540 cm", 2.54, "coarse"),       # 2.54 mm pitch
    (11, 11, "0.0500 in", 1.27, "5051"),        # spacing in inches
])
def test_genuine_export_sizes_blank_borders_two_frames_crlf(tmp_path, rows, cols, spacing, spacing_mm, sensor):
    f1, f2 = bordered(rows, cols, 1), bordered(rows, cols, 2)
    p = tmp_path / "film.csv"
    p.write_bytes(genuine_export([f1, f2], row_spacing=spacing, col_spacing=spacing, sensor=sensor,
                                 sensel_area=f"{spacing_mm ** 2 / 100:.6f} cm2").encode("cp1252"))
    assert b"\r\n" in p.read_bytes() and b"Frame 2,\r\n" in p.read_bytes()
    f = read_iscan(p)
    assert f.pressure.shape == (2, rows, cols) and f.frame_numbers.tolist() == [1, 2]
    assert f.spacing_mm == (spacing_mm, spacing_mm)  # exact: lengths are converted without rounding
    np.testing.assert_array_equal(f.blank[0], np.isnan(f1))
    np.testing.assert_array_equal(np.isnan(f.pressure), f.blank)
    np.testing.assert_array_equal(f.pressure[0][~f.blank[0]], f1[~np.isnan(f1)])  # MPa: values as written
    np.testing.assert_array_equal(f.pressure[1][~f.blank[1]], f2[~np.isnan(f2)])
    n_border = 2 * rows + 2 * cols - 4
    assert f.n_blank.tolist() == [n_border, n_border]
    assert any(f"{n_border} blank sensels" in note for note in f.notes)
    assert f.seconds_per_frame == 0.01 and f.saturation_mpa == 2.5 and f.mirror == (False, False)
    assert f.header["CALIBRATION_POINT_1"] == "444.82 N 41093 raw, 212 sensels"
    assert f.header["FILENAME"].endswith(r"knee 3\45_neutral.fsx")
    # frame by frame: the same numbers, one frame at a time, and a chosen frame
    one_by_one = list(iter_iscan(p))
    assert [g.frame_numbers.tolist() for g in one_by_one] == [[1], [2]]
    for g, i in zip(one_by_one, range(2)):
        np.testing.assert_array_equal(g.pressure[0], f.pressure[i])
        np.testing.assert_array_equal(g.blank[0], f.blank[i])
    second = read_iscan(p, frames=2)
    np.testing.assert_array_equal(second.pressure, f.pressure[1:]) and second.frame_numbers.tolist() == [2]


HAND_GENUINE = genuine_export(
    [np.array([[np.nan, np.nan, np.nan, np.nan, np.nan],
               [np.nan, 0.0, 150.0, 0.0, np.nan],
               [np.nan, 200.0, 400.0, 250.0, np.nan],
               [np.nan, 0.0, 50.0, 0.0, np.nan]]),
     np.array([[np.nan, np.nan, np.nan, np.nan, np.nan],
               [np.nan, 0.0, 0.0, 0.0, np.nan],
               [np.nan, 0.0, 1000.0, 0.0, np.nan],
               [np.nan, 0.0, 0.0, 0.0, np.nan]])],
    units="kPa", row_spacing="1.0 mm", col_spacing="1.0 mm", sensel_area="1.0 mm2", trailing_comma=True,
    sensor="custom 1 mm", saturation="2500")


def test_genuine_hand_values_units_and_facet_metrics_ignore_blanks(tmp_path):
    p = tmp_path / "hand.csv"
    p.write_text(HAND_GENUINE, newline="")
    assert b"Frame 1,\r\nB,B,B,B,B,\r\n" in p.read_bytes()
    f = read_iscan(p)
    np.testing.assert_allclose(f.pressure[0, 2, 1:4], [0.2, 0.4, 0.25])  # kPa -> MPa
    assert f.saturation_mpa == pytest.approx(2.5)  # SATURATION_PRESSURE is in UNITS (kPa)
    assert f.blank[0, 0].all() and f.blank[0, :, 0].all() and not f.blank[0, 1:, 1:4].any()
    # a right knee, medial fraction 0.5: loaded box = columns 1..3 (x = 1..4 mm), line at x = 2.5:
    # medial = column 1 (x 1.5) -> 0.2; lateral = columns 2, 3 -> 0.15, 0.4, 0.05, 0.25. Blanks count nowhere.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        df = facet_metrics(f, 0.5, side="R").set_index("facet")
    med, lat, tot = df.loc["medial"], df.loc["lateral"], df.loc["total"]
    assert med.area_mm2 == 1.0 and med.mean_mpa == pytest.approx(0.2) and med.peak_mpa == pytest.approx(0.2)
    assert lat.area_mm2 == 4.0 and lat.force_n == pytest.approx(0.85) and lat.peak_mpa == pytest.approx(0.4)
    assert tot.area_mm2 == 5.0 and tot.mean_mpa == pytest.approx(1.05 / 5) and np.isfinite(df.to_numpy()[:, :4].astype(float)).all()
    assert df.attrs["n_blank_sensels"] == 11  # top row and both side columns
    # the contact touches the blank border (row 3 col 2 = 0.05 next to B): said, and warned
    assert df.attrs["n_blank_next_to_contact"] > 0 and df.attrs["warnings"]
    assert any(issubclass(w.category, SensorWarning) and "under them" in str(w.message) for w in caught)
    # frame 2: one loaded sensel away from the border: no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        df2 = facet_metrics(f, 0.5, frame_index=1).set_index("facet")
    assert df2.loc["total", "area_mm2"] == 1.0 and df2.loc["total", "peak_mpa"] == pytest.approx(1.0)
    assert df2.attrs["n_blank_next_to_contact"] == 0 and df2.attrs["warnings"] == []
    # a NaN map in memory is the same as the file's blanks
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SensorWarning)
        again = facet_metrics(f.pressure[0], 0.5, spacing_mm=(1.0, 1.0)).set_index("facet")
    np.testing.assert_allclose(again.drop(columns=["cop_x", "cop_y", "cop_z"]).to_numpy(),
                               df.drop(columns=["cop_x", "cop_y", "cop_z"]).to_numpy())


@pytest.mark.parametrize("units, factor", [
    ("MPa", 1.0), ("KPa", 1e-3), ("Pa", 1e-6), ("PSI", 0.006894757293168361), ("N/cm^2", 0.01),
    ("N/cm2", 0.01), ("N/mm²", 1.0), ("kg/cm^2", 0.0980665), ("Bar", 0.1), ("mmHg", 101325 / 760 / 1e6),
])
def test_pressure_units_convert_to_mpa(tmp_path, units, factor):
    values = np.array([[0.0, 12.5], [100.0, 3.0]])
    p = tmp_path / "u.csv"
    p.write_text(genuine_export([values], units=units, saturation="1000"))
    f = read_iscan(p)
    np.testing.assert_allclose(f.pressure[0], values * factor, rtol=1e-12)
    assert f.saturation_mpa == pytest.approx(1000 * factor)


def test_mirrored_exports_refused_or_honoured(tmp_path):
    m = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, np.nan]])
    for mirror, flip in (((0, 1), lambda a: a[:, ::-1]), ((1, 0), lambda a: a[::-1]), ((1, 1), lambda a: a[::-1, ::-1])):
        p = tmp_path / f"m{mirror[0]}{mirror[1]}.csv"
        p.write_text(genuine_export([m], mirror=mirror, saturation="10"))
        with pytest.raises(InputError, match=r"m\d\d\.csv: MIRROR_.* = 1: the map was mirrored in I-Scan.*mirror='undo'"):
            read_iscan(p)
        with pytest.raises(InputError, match="MIRROR_"):
            next(iter_iscan(p))
        kept = read_iscan(p, mirror="keep")
        np.testing.assert_array_equal(kept.pressure[0], m)
        undone = read_iscan(p, mirror="undo")
        np.testing.assert_array_equal(undone.pressure[0], flip(m))
        np.testing.assert_array_equal(undone.blank[0], np.isnan(flip(m)))
        assert undone.mirror == tuple(bool(x) for x in mirror) and undone.mirror_handling == "undone"
        assert kept.mirror_handling == "kept" and any("MIRROR" in n for n in kept.notes)
    with pytest.raises(InputError, match="mirror="):
        read_iscan(p, mirror="flip")


def test_genuine_variants_single_frame_end_marker_and_colon_fields(tmp_path):
    text = ("DATA_TYPE FRAME\nCOMMENTS: specimen 3, 45 deg\nFirst name: Jane\nROWS 2\nCOLS 2\n"
            "ROW_SPACING 1.27 millimeters\nCOL_SPACING 0.127 centimeters\nUNITS MPa\n"
            "ASCII_DATA @@\n0.5,B,\n0,1.25,\n@@\n")
    p = tmp_path / "single.csv"
    p.write_text(text)
    f = read_iscan(p)
    assert f.frame_numbers.tolist() == [1] and f.spacing_mm == (1.27, 1.27)
    np.testing.assert_array_equal(f.blank[0], [[False, True], [False, False]])
    assert f.pressure[0, 1, 1] == 1.25
    assert f.header["COMMENTS"] == "specimen 3, 45 deg" and f.header["FIRST_NAME"] == "Jane"


def test_frames_selection_and_streaming(tmp_path):
    movie = [np.full((3, 3), float(k)) for k in range(5)]
    p = tmp_path / "movie.csv"
    p.write_text(genuine_export(movie, saturation="5"))
    sub = read_iscan(p, frames=[2, 4])
    assert sub.frame_numbers.tolist() == [2, 4] and sub.pressure[:, 0, 0].tolist() == [1.0, 3.0]
    assert any("subset" in n for n in sub.notes)
    assert [float(g.pressure.max()) for g in iter_iscan(p, frames=[5])] == [4.0]
    with pytest.raises(InputError, match=r"frames \[9\] are not in the file \(it holds Frame 1 .. Frame 5\)"):
        read_iscan(p, frames=9)
    with pytest.raises(InputError, match="frames="):
        read_iscan(p, frames="all")
    # a truncated movie is caught, also when streaming (after the last frame)
    q = tmp_path / "cut.csv"
    q.write_text(genuine_export(movie, saturation="5").replace("END_FRAME 5", "END_FRAME 6"))
    with pytest.raises(InputError, match="announce 6 frames, the file holds 5"):
        read_iscan(q)
    with pytest.raises(InputError, match="announce 6 frames"):
        list(iter_iscan(q))


def test_writer_writes_the_genuine_layout_and_reads_back_exactly(tmp_path):
    rng = np.random.default_rng(5)
    pressure = np.round(rng.uniform(0, 3, (2, 6, 7)), 6)
    pressure[:, 0, :] = np.nan
    p = tmp_path / "w.csv"
    write_iscan(p, pressure, saturation_mpa=3.5, header={"SENSOR_TYPE": "5051", "NOISE_THRESHOLD": 3, "TRIAL": 2},
                newline="\r\n")
    lines = p.read_bytes().decode().split("\r\n")
    order = [ln.split()[0] for ln in lines[:lines.index("ASCII_DATA @@")]]
    assert order == ["DATA_TYPE", "SENSOR_TYPE", "ROWS", "COLS", "ROW_SPACING", "COL_SPACING", "SENSEL_AREA",
                     "NOISE_THRESHOLD", "SATURATION_PRESSURE", "START_FRAME", "END_FRAME", "UNITS",
                     "MIRROR_ROW", "MIRROR_COL", "TRIAL"]
    assert "ROW_SPACING 0.1270 cm" in lines and "SENSEL_AREA 0.016129 cm2" in lines
    i = lines.index("Frame 1,")
    assert lines[i + 1] == ",".join(["B"] * 7) and lines.index("Frame 2,") == i + 8
    f = read_iscan(p)
    np.testing.assert_array_equal(f.pressure, pressure)  # bit for bit, NaN at the blanks
    assert f.spacing_mm == (1.27, 1.27) and f.sensel_area_mm2 == 1.6129


OLD_PFDEA_LAYOUT = ("ROWS 2\nCOLS 3\nROW_SPACING 1.27 mm\nCOL_SPACING 1.27 mm\nSENSEL_AREA 1.6129 mm2\nUNITS MPa\n"
                    "SATURATION_PRESSURE 1.6\nSTART_FRAME 1\nEND_FRAME 1\nSENSOR_TYPE 5051\nSYNTHETIC true\n"
                    "Frame 1\n0,0.031373,0\n0.25,1.6,0.043922\n")


def test_old_pfdea_films_read_to_the_same_numbers_as_the_new_layout(tmp_path):
    old = tmp_path / "old.csv"
    old.write_text(OLD_PFDEA_LAYOUT)
    with pytest.warns(SensorWarning, match="1 sensels at or above the saturation pressure 1.6 MPa"):
        a = read_iscan(old)          # its 1.6 MPa sensel is at the film's saturation
    new = tmp_path / "new.csv"
    write_iscan(new, a.pressure, saturation_mpa=a.saturation_mpa, header={"SENSOR_TYPE": "5051", "SYNTHETIC": "true"})
    assert "ASCII_DATA @@" in new.read_text() and "Frame 1," in new.read_text()
    with pytest.warns(SensorWarning, match="saturation"):
        b = read_iscan(new)
    np.testing.assert_array_equal(a.pressure, b.pressure)
    np.testing.assert_array_equal(a.pressure[0], [[0, 0.031373, 0], [0.25, 1.6, 0.043922]])
    assert (a.spacing_mm, a.sensel_area_mm2, a.saturation_mpa) == (b.spacing_mm, b.sensel_area_mm2, b.saturation_mpa)
    assert not a.blank.any() and a.notes == ()


def test_write_iscan_refuses_inf_and_bad_newline(tmp_path):
    with pytest.raises(InputError, match="NaN marks a blank"):
        write_iscan(tmp_path / "x.csv", np.array([[np.inf, 0.0]]))
    with pytest.raises(InputError, match="newline"):
        write_iscan(tmp_path / "x.csv", np.zeros((2, 2)), newline="\r")
    with pytest.raises(InputError, match="reserved"):
        write_iscan(tmp_path / "x.csv", np.zeros((2, 2)), header={"MIRROR_COL": 1})
