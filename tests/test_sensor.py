"""Tests of pfdea.sensor: the I-Scan ASCII reader/writer and the seed's boxed facet division."""
import numpy as np
import pytest

from pfdea.errors import InputError
from pfdea.sensor import SensorFrames, facet_metrics, read_iscan, write_iscan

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
    f = read_iscan(p)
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
        write_iscan(p, pressure, spacing_mm=(1.27, 1.5), units=units, saturation_mpa=2.5,
                    header={"sensor_type": "5051", "NOTES": "synthetic"})
        f = read_iscan(p)
        tol = 1e-6 * (1.0 if units == "MPa" else 7e-3 if units == "psi" else 1e-3) * 1.01
        np.testing.assert_allclose(f.pressure, pressure, atol=tol, rtol=0)
        assert f.spacing_mm == pytest.approx((1.27, 1.5))
        assert f.sensel_area_mm2 == pytest.approx(1.27 * 1.5)
        assert f.saturation_mpa == pytest.approx(2.5, rel=1e-6)
        assert f.header["SENSOR_TYPE"] == "5051" and f.header["NOTES"] == "synthetic"
        # deterministic text: the same call writes the same bytes
        q = tmp_path / "again.csv"
        write_iscan(q, pressure, spacing_mm=(1.27, 1.5), units=units, saturation_mpa=2.5,
                    header={"sensor_type": "5051", "NOTES": "synthetic"})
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
    (GOOD_HEAD, r"no 'Frame N' block"),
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
