"""Pressure-film data: Tekscan I-Scan ASCII exports and the seed's boxed medial/lateral division.

The in-vitro experiments of the dissertation (seed 3.1.2.2-3.1.2.4) measured patellofemoral contact
pressure with a Tekscan K-Scan 5051 film (44 x 44 sensels, 1.27 mm pitch) and processed it in the
I-Scan software. This module reads (and, for the phantom, writes) the I-Scan ASCII export and turns
one film frame into the same per-facet rows as :func:`pfdea.facets.summarize`, so that model and
experiment meet in one table.

File format (what :func:`read_iscan` accepts and :func:`write_iscan` writes)
--------------------------------------------------------------------------
A header of ``NAME value`` lines, then one block per frame::

    ROWS 3
    COLS 4
    ROW_SPACING 0.127 cm        # a length with its unit: mm, cm, m or in
    COL_SPACING 0.127 cm
    SENSEL_AREA 0.016129 cm2    # optional; default ROW_SPACING x COL_SPACING
    UNITS KPa                   # MPa, kPa, Pa, psi, N/mm^2, N/cm^2, bar, ...
    SATURATION_PRESSURE 1500    # optional; in UNITS unless a unit follows the number
    START_FRAME 1               # optional; with END_FRAME it fixes the number of frames
    END_FRAME 1
    Frame 1
    0,0,0,0
    0,250.5,300,0
    0,0,120,0

Blank lines and CRLF line endings are accepted anywhere; unknown header fields are kept verbatim in
:attr:`SensorFrames.header`. Every defect (truncated frame, wrong row or column count, a non-numeric
or negative cell, a missing or unknown unit) raises :class:`~pfdea.errors.InputError` naming the file
and the line.

Film orientation convention
---------------------------
A pressure map is indexed ``[row, col]``. The map is the picture of the **posterior (articular)
surface of the patella seen from behind the knee**, as the I-Scan software shows it: row 0 is the
**superior** end and rows run inferiorly; columns run toward the **subject's right**. Hence for a
**right knee the medial edge is at column 0** (low x) and the lateral facet at high columns; a
**left knee mirrors** this (medial at the last column). Film coordinates are in mm: the centre of
sensel ``(r, c)`` is at ``x = (c + 0.5) * col_spacing``, ``y = (r + 0.5) * row_spacing``, ``z = 0``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pfdea.errors import InputError

__all__ = ["SensorFrames", "read_iscan", "write_iscan", "facet_metrics", "PRESSURE_UNITS_MPA"]

#: Pressure unit (lower case, spaces removed) -> factor converting it to MPa.
PRESSURE_UNITS_MPA = {
    "mpa": 1.0,
    "n/mm^2": 1.0,
    "n/mm2": 1.0,
    "kpa": 1e-3,
    "pa": 1e-6,
    "n/m^2": 1e-6,
    "n/m2": 1e-6,
    "n/cm^2": 1e-2,
    "n/cm2": 1e-2,
    "gpa": 1e3,
    "psi": 6.894757293168361e-3,
    "ksi": 6.894757293168361,
    "bar": 0.1,
    "atm": 0.101325,
    "kgf/cm^2": 0.0980665,
    "kgf/cm2": 0.0980665,
    "mmhg": 1.3332236842105263e-4,
}
_LENGTH_UNITS_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4, "inch": 25.4, "inches": 25.4}
_AREA_UNITS_MM2 = {
    "mm2": 1.0, "mm^2": 1.0, "sqmm": 1.0,
    "cm2": 100.0, "cm^2": 100.0, "sqcm": 100.0,
    "m2": 1e6, "m^2": 1e6,
    "in2": 645.16, "in^2": 645.16, "sqin": 645.16,
}
#: Header fields :func:`write_iscan` writes itself (a user ``header`` may not override them).
_RESERVED = ("ROWS", "COLS", "ROW_SPACING", "COL_SPACING", "SENSEL_AREA", "UNITS",
             "SATURATION_PRESSURE", "START_FRAME", "END_FRAME")
#: Tekscan K-Scan 5051 sensel pitch (seed 3.1.2.2), the default spacing of a bare array.
TEKSCAN_5051_SPACING_MM = (1.27, 1.27)

_FRAME_RE = re.compile(r"^frame\s+(-?\d+)\s*:?\s*$", re.IGNORECASE)
_NAME_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\s+(.*))?$")


@dataclass
class SensorFrames:
    """Pressure frames of one I-Scan export, in MPa and mm.

    Attributes
    ----------
    pressure : ndarray, shape (n_frames, rows, cols)
        Pressure in MPa, non-negative, finite.
    spacing_mm : tuple of float
        (row spacing, column spacing) in mm.
    header : dict of str -> str
        Every header field, verbatim (values as written, units included).
    sensel_area_mm2 : float
        Area of one sensel (SENSEL_AREA, or row x column spacing when absent).
    saturation_mpa : float or None
        SATURATION_PRESSURE in MPa, or None when the file gives none.
    frame_numbers : ndarray of int
        The ``Frame N`` numbers, in file order.
    path : str
        The file read ("" for frames built in memory).
    """

    pressure: np.ndarray
    spacing_mm: tuple[float, float]
    header: dict = field(default_factory=dict)
    sensel_area_mm2: float = 0.0
    saturation_mpa: float | None = None
    frame_numbers: np.ndarray | None = None
    path: str = ""

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.pressure.shape[0])


# --------------------------------------------------------------------------------------- parsing
def _key(unit: str) -> str:
    return unit.strip().lower().replace(" ", "").replace("²", "^2")


def _pressure_factor(unit: str, where: str) -> float:
    key = _key(unit)
    if key not in PRESSURE_UNITS_MPA:
        known = "MPa, kPa, Pa, psi, N/mm^2, N/cm^2, bar, kgf/cm^2, mmHg"
        hint = " (raw sensel counts are uncalibrated: export calibrated pressure)" if key == "raw" else ""
        raise InputError(f"{where}: unknown pressure unit {unit!r}{hint}; known: {known}")
    return PRESSURE_UNITS_MPA[key]


def _number_with_unit(text: str, where: str) -> tuple[float, str]:
    """Split ``'0.127 cm'`` into (0.127, 'cm'); the unit is '' when absent."""
    parts = text.split(None, 1)
    if not parts:
        raise InputError(f"{where}: value is missing")
    try:
        value = float(parts[0])
    except ValueError:
        raise InputError(f"{where}: {parts[0]!r} is not a number") from None
    if not np.isfinite(value):
        raise InputError(f"{where}: value {parts[0]!r} is not finite")
    return value, (parts[1].strip() if len(parts) > 1 else "")


def _length_mm(text: str, where: str) -> float:
    value, unit = _number_with_unit(text, where)
    if not unit:
        raise InputError(f"{where}: spacing {text!r} has no unit (mm, cm, m or in)")
    if _key(unit) not in _LENGTH_UNITS_MM:
        raise InputError(f"{where}: unknown length unit {unit!r} (mm, cm, m or in)")
    if value <= 0:
        raise InputError(f"{where}: spacing must be positive, got {value}")
    return value * _LENGTH_UNITS_MM[_key(unit)]


def _area_mm2(text: str, where: str) -> float:
    value, unit = _number_with_unit(text, where)
    if not unit:
        raise InputError(f"{where}: sensel area {text!r} has no unit (mm2, cm2 or in2)")
    key = _key(unit).replace("sq.", "sq")
    if key not in _AREA_UNITS_MM2:
        raise InputError(f"{where}: unknown area unit {unit!r} (mm2, cm2, m2 or in2)")
    if value <= 0:
        raise InputError(f"{where}: sensel area must be positive, got {value}")
    return value * _AREA_UNITS_MM2[key]


def _positive_int(text: str, where: str) -> int:
    try:
        value = int(text.split()[0]) if text.split() else None
    except ValueError:
        value = None
    if value is None or value <= 0:
        raise InputError(f"{where}: expected a positive integer, got {text!r}")
    return value


def _parse_rows(rows: list[tuple[int, str]], n_cols: int, path: str) -> np.ndarray:
    """Parse the data lines of one frame (line number, text) into a (rows, cols) float array."""
    cells = []
    for lineno, text in rows:
        parts = [c.strip() for c in text.split(",")]
        if len(parts) == n_cols + 1 and parts[-1] == "":
            parts.pop()  # one trailing comma, as some exports write
        if len(parts) != n_cols:
            raise InputError(f"{path}, line {lineno}: expected {n_cols} comma-separated values, "
                             f"found {len(parts)}")
        cells.append(parts)
    try:
        values = np.array(cells, dtype=float)
    except ValueError:
        for (lineno, _), parts in zip(rows, cells):
            for col, cell in enumerate(parts):
                try:
                    float(cell)
                except ValueError:
                    raise InputError(f"{path}, line {lineno}, column {col + 1}: "
                                     f"{cell!r} is not a number") from None
        raise  # pragma: no cover  (every unparsable cell is caught above)
    bad = ~np.isfinite(values) | (values < 0)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        kind = "not finite" if not np.isfinite(values[r, c]) else "negative"
        raise InputError(f"{path}, line {rows[r][0]}, column {c + 1}: pressure {cells[r][c]} "
                         f"is {kind}")
    return values


def read_iscan(path) -> SensorFrames:
    """Read a Tekscan I-Scan ASCII export into pressure frames in MPa.

    The file is opened read-only and never modified. See the module docstring for the format.

    Parameters
    ----------
    path : str or Path
        The export (``.csv``/``.asf``/``.txt``).

    Returns
    -------
    SensorFrames
        ``.pressure`` (frames x rows x cols, MPa), ``.spacing_mm`` (row, col), ``.header``,
        ``.sensel_area_mm2``, ``.saturation_mpa`` (None when absent), ``.frame_numbers``.

    Raises
    ------
    InputError
        Missing file or required field (ROWS, COLS, ROW_SPACING, COL_SPACING, UNITS), unknown unit,
        truncated frame, wrong row or column count, non-numeric, non-finite or negative cell,
        frame numbers out of order or disagreeing with START_FRAME/END_FRAME.

    Examples
    --------
    >>> import tempfile, os, numpy as np
    >>> from pfdea.sensor import read_iscan, write_iscan
    >>> p = os.path.join(tempfile.mkdtemp(), "film.csv")
    >>> write_iscan(p, np.array([[0.0, 0.5], [1.0, 0.25]]), units="kPa")
    >>> frames = read_iscan(p)
    >>> frames.pressure.shape, float(frames.pressure[0, 1, 0]), frames.spacing_mm
    ((1, 2, 2), 1.0, (1.27, 1.27))
    """
    path = Path(path)
    name = str(path)
    if not path.is_file():
        raise InputError(f"{name}: no such file")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")

    header: dict[str, str] = {}
    header_line: dict[str, int] = {}
    frames: list[tuple[int, int, list[tuple[int, str]]]] = []  # (frame number, line, data rows)
    for lineno, line in enumerate(lines, start=1):
        stripped = line.strip()
        if not stripped:
            continue
        m = _FRAME_RE.match(stripped)
        if m:
            frames.append((int(m.group(1)), lineno, []))
            continue
        if frames:
            frames[-1][2].append((lineno, stripped))
            continue
        m = _NAME_RE.match(stripped)
        if not m:
            raise InputError(f"{name}, line {lineno}: expected a 'NAME value' header line or "
                             f"'Frame N', found {stripped[:40]!r}")
        key = m.group(1).upper()
        if key in header:
            raise InputError(f"{name}, line {lineno}: header field {key} given twice")
        header[key] = (m.group(2) or "").strip()
        header_line[key] = lineno

    def where(key):
        return f"{name}, line {header_line[key]} ({key})"

    for key in ("ROWS", "COLS", "ROW_SPACING", "COL_SPACING", "UNITS"):
        if key not in header:
            raise InputError(f"{name}: required header field {key} is missing")
    n_rows = _positive_int(header["ROWS"], where("ROWS"))
    n_cols = _positive_int(header["COLS"], where("COLS"))
    spacing = (_length_mm(header["ROW_SPACING"], where("ROW_SPACING")),
               _length_mm(header["COL_SPACING"], where("COL_SPACING")))
    factor = _pressure_factor(header["UNITS"], where("UNITS"))
    if "SENSEL_AREA" in header:
        area = _area_mm2(header["SENSEL_AREA"], where("SENSEL_AREA"))
    else:
        area = spacing[0] * spacing[1]
    saturation = None
    if header.get("SATURATION_PRESSURE", ""):
        value, unit = _number_with_unit(header["SATURATION_PRESSURE"], where("SATURATION_PRESSURE"))
        if value <= 0:
            raise InputError(f"{where('SATURATION_PRESSURE')}: must be positive, got {value}")
        saturation = value * (_pressure_factor(unit, where("SATURATION_PRESSURE")) if unit else factor)

    if not frames:
        raise InputError(f"{name}: no 'Frame N' block found (empty or truncated export)")
    numbers = np.array([f[0] for f in frames])
    for (number, lineno, _), previous in zip(frames[1:], numbers[:-1]):
        if number <= previous:
            raise InputError(f"{name}, line {lineno}: Frame {number} follows Frame {previous} "
                             f"(frame numbers must increase)")
    if "START_FRAME" in header and "END_FRAME" in header:
        start = _positive_int(header["START_FRAME"], where("START_FRAME"))
        end = _positive_int(header["END_FRAME"], where("END_FRAME"))
        expected = end - start + 1
        if expected != len(frames):
            raise InputError(f"{name}: START_FRAME {start} .. END_FRAME {end} announce {expected} "
                             f"frames, the file holds {len(frames)} (truncated export?)")

    pressure = np.empty((len(frames), n_rows, n_cols))
    for i, (number, lineno, rows) in enumerate(frames):
        if len(rows) < n_rows:
            raise InputError(f"{name}, line {lineno}: Frame {number} is truncated: {len(rows)} of "
                             f"{n_rows} rows")
        if len(rows) > n_rows:
            raise InputError(f"{name}, line {rows[n_rows][0]}: Frame {number} has more than "
                             f"ROWS = {n_rows} rows")
        pressure[i] = _parse_rows(rows, n_cols, name)
    pressure *= factor
    return SensorFrames(pressure=pressure, spacing_mm=spacing, header=header,
                        sensel_area_mm2=float(area), saturation_mpa=saturation,
                        frame_numbers=numbers, path=name)


# --------------------------------------------------------------------------------------- writing
def _fmt(value: float) -> str:
    return f"{value:.6f}".rstrip("0").rstrip(".") if value else "0"


def write_iscan(path, pressure, spacing_mm=TEKSCAN_5051_SPACING_MM, units="MPa",
                saturation_mpa=None, header=None) -> None:
    """Write pressure frames (MPa) as an I-Scan ASCII export that :func:`read_iscan` reads back.

    The text is deterministic: LF line endings, fixed field order, values in ``units`` rounded to
    6 decimals (trailing zeros dropped), spacing written in mm.

    Parameters
    ----------
    path : str or Path
        File to write (parent folders are created).
    pressure : array_like, shape (rows, cols) or (frames, rows, cols)
        Pressure in MPa, finite and non-negative.
    spacing_mm : (float, float)
        (row, column) sensel spacing in mm; default the K-Scan 5051 pitch 1.27 mm.
    units : str
        Unit of the values in the file (any of :data:`PRESSURE_UNITS_MPA`, e.g. "MPa", "kPa", "psi").
    saturation_mpa : float, optional
        Written as SATURATION_PRESSURE (in ``units``).
    header : dict, optional
        Extra ``NAME value`` fields written after the standard ones, in the dict's order (names are
        upper-cased; the standard names are reserved).

    Examples
    --------
    >>> import tempfile, os, numpy as np
    >>> p = os.path.join(tempfile.mkdtemp(), "film.csv")
    >>> write_iscan(p, np.zeros((2, 3, 3)), header={"SENSOR_TYPE": "5051"})
    >>> open(p).read().splitlines()[:3]
    ['ROWS 3', 'COLS 3', 'ROW_SPACING 1.27 mm']
    """
    frames = np.asarray(pressure, dtype=float)
    if frames.ndim == 2:
        frames = frames[None]
    if frames.ndim != 3 or min(frames.shape) == 0:
        raise InputError(f"write_iscan({path}): pressure must be (rows, cols) or (frames, rows, "
                         f"cols), got shape {np.shape(pressure)}")
    if not np.isfinite(frames).all() or (frames < 0).any():
        raise InputError(f"write_iscan({path}): pressure must be finite and non-negative")
    spacing = tuple(float(s) for s in spacing_mm)
    if len(spacing) != 2 or min(spacing) <= 0:
        raise InputError(f"write_iscan({path}): spacing_mm must be two positive lengths, "
                         f"got {spacing_mm!r}")
    factor = _pressure_factor(str(units), f"write_iscan({path}) units")
    lines = [f"ROWS {frames.shape[1]}", f"COLS {frames.shape[2]}",
             f"ROW_SPACING {_fmt(spacing[0])} mm", f"COL_SPACING {_fmt(spacing[1])} mm",
             f"SENSEL_AREA {_fmt(spacing[0] * spacing[1])} mm2", f"UNITS {units}"]
    if saturation_mpa is not None:
        if not np.isfinite(saturation_mpa) or saturation_mpa <= 0:
            raise InputError(f"write_iscan({path}): saturation_mpa must be positive, "
                             f"got {saturation_mpa!r}")
        lines.append(f"SATURATION_PRESSURE {_fmt(saturation_mpa / factor)}")
    lines += ["START_FRAME 1", f"END_FRAME {frames.shape[0]}"]
    for key, value in (header or {}).items():
        key_u, value = str(key).upper(), str(value)
        if key_u in _RESERVED or not re.fullmatch(r"[A-Z_][A-Z0-9_]*", key_u):
            raise InputError(f"write_iscan({path}): header name {key!r} is reserved or not a "
                             f"NAME (letters, digits, underscore)")
        if "\n" in value or "\r" in value:
            raise InputError(f"write_iscan({path}): header value of {key!r} contains a line break")
        lines.append(f"{key_u} {value}".rstrip())
    values = np.round(frames / factor, 6) + 0.0  # + 0.0 turns -0.0 into 0.0
    for i, frame in enumerate(values, start=1):
        lines.append(f"Frame {i}")
        lines.extend(",".join(_fmt(v) for v in row) for row in frame.tolist())
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="\n", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")


# --------------------------------------------------------------------------------------- facets
def _frame_arrays(frame, spacing_mm, sensel_area_mm2, frame_index):
    if isinstance(frame, SensorFrames):
        if not -frame.n_frames <= frame_index < frame.n_frames:
            raise InputError(f"facet_metrics: frame_index {frame_index} out of range for "
                             f"{frame.n_frames} frames of {frame.path or 'SensorFrames'}")
        pressure = frame.pressure[frame_index]
        spacing = frame.spacing_mm if spacing_mm is None else spacing_mm
        area = frame.sensel_area_mm2 if sensel_area_mm2 is None else sensel_area_mm2
    else:
        pressure = np.asarray(frame, dtype=float)
        if pressure.ndim != 2:
            raise InputError(f"facet_metrics: frame must be a 2-D pressure map (rows x cols) or "
                             f"SensorFrames, got shape {pressure.shape}")
        spacing = TEKSCAN_5051_SPACING_MM if spacing_mm is None else spacing_mm
        area = sensel_area_mm2
    spacing = tuple(float(s) for s in spacing)
    if len(spacing) != 2 or min(spacing) <= 0:
        raise InputError(f"facet_metrics: spacing_mm must be two positive lengths, got {spacing!r}")
    area = spacing[0] * spacing[1] if area is None else float(area)
    if not area > 0:
        raise InputError(f"facet_metrics: sensel_area_mm2 must be positive, got {area!r}")
    if not np.isfinite(pressure).all() or (pressure < 0).any():
        raise InputError("facet_metrics: pressure map must be finite and non-negative (MPa)")
    return pressure, spacing, area


def facet_metrics(frame, medial_fraction, side="R", threshold_mpa=0.0, *, spacing_mm=None,
                  sensel_area_mm2=None, frame_index=0, extent_mm=None) -> pd.DataFrame:
    """Per-facet contact area, mean and peak pressure of one film frame, by the seed's boxed division.

    The seed (3.1.2.4, Figure 3.3) divides the I-Scan map into a medial and a lateral "box": the
    medial and lateral facet widths were measured with a caliper (edge of the patellar cartilage to
    the median ridge), their ratio to the total patellar width gives ``medial_fraction``, and this
    ratio places the division line. Here the box is the bounding box of the loaded sensels
    (pressure > ``threshold_mpa``) in the medial-lateral (column) direction; the line is drawn at
    ``medial_fraction`` of the box width **measured from its medial edge**. A sensel whose centre
    lies on the medial side of the line is medial, every other loaded sensel lateral. Orientation:
    columns run toward the subject's right, so the medial edge is the low-x edge for ``side="R"``
    and the high-x edge for ``side="L"`` (see the module docstring).

    Parameters
    ----------
    frame : SensorFrames or array_like (rows, cols)
        A file read by :func:`read_iscan` (``frame_index`` picks the frame; its spacing and sensel
        area are used), or a pressure map in MPa (``spacing_mm`` default 1.27 x 1.27 mm).
    medial_fraction : float
        Medial facet width / total patellar width, in (0, 1).
    side : {"R", "L"}
        Knee side.
    threshold_mpa : float
        A sensel is loaded when its pressure is strictly above this (the noise threshold).
    spacing_mm : (float, float), optional
        (row, column) spacing in mm; overrides the SensorFrames' spacing.
    sensel_area_mm2 : float, optional
        Area of one sensel; default row x column spacing (or the file's SENSEL_AREA).
    frame_index : int
        Frame of a SensorFrames to use.
    extent_mm : (float, float), optional
        Film x of the two patellar edges (any order) to use instead of the loaded bounding box,
        for users who marked the patella outline on the film.

    Returns
    -------
    DataFrame
        Rows ``lateral``, ``medial``, ``total``; columns ``facet, area_mm2, mean_mpa`` (mean over
        loaded sensels), ``peak_mpa, force_n`` (sum of pressure x sensel area), ``cop_x, cop_y,
        cop_z`` (force-weighted centre of pressure in film mm; z = 0). A facet without loaded
        sensels has area, mean, peak and force 0 and a NaN centre of pressure (undefined).

    Examples
    --------
    >>> import numpy as np
    >>> p = np.zeros((3, 4)); p[1, :] = [1.0, 1.0, 2.0, 2.0]
    >>> df = facet_metrics(p, medial_fraction=0.5, side="R", spacing_mm=(1.0, 1.0))
    >>> df.set_index("facet").loc["medial", ["area_mm2", "mean_mpa", "force_n", "cop_x"]].tolist()
    [2.0, 1.0, 2.0, 1.0]
    """
    pressure, (dy, dx), area = _frame_arrays(frame, spacing_mm, sensel_area_mm2, frame_index)
    if side not in ("R", "L"):
        raise InputError(f"facet_metrics: side must be 'R' or 'L', got {side!r}")
    try:
        fraction = float(medial_fraction)
    except (TypeError, ValueError):
        raise InputError(f"facet_metrics: medial_fraction must be a number, got "
                         f"{medial_fraction!r}") from None
    if not 0.0 < fraction < 1.0:
        raise InputError(f"facet_metrics: medial_fraction must lie in (0, 1), got {medial_fraction!r}")
    if not np.isfinite(threshold_mpa) or threshold_mpa < 0:
        raise InputError(f"facet_metrics: threshold_mpa must be >= 0, got {threshold_mpa!r}")

    loaded = pressure > threshold_mpa
    n_rows, n_cols = pressure.shape
    x = (np.arange(n_cols) + 0.5) * dx
    y = (np.arange(n_rows) + 0.5) * dy
    xx, yy = np.meshgrid(x, y)
    if extent_mm is not None:
        lo, hi = sorted(float(e) for e in extent_mm)
        if not hi > lo:
            raise InputError(f"facet_metrics: extent_mm must be two different x values, got {extent_mm!r}")
    elif loaded.any():
        cols = np.flatnonzero(loaded.any(axis=0))
        lo, hi = cols[0] * dx, (cols[-1] + 1) * dx
    else:
        lo = hi = 0.0
    if side == "R":
        medial = loaded & (xx < lo + fraction * (hi - lo))
    else:
        medial = loaded & (xx > hi - fraction * (hi - lo))
    masks = {"lateral": loaded & ~medial, "medial": medial, "total": loaded}

    rows = []
    for facet, mask in masks.items():
        p = pressure[mask]
        force = float(p.sum() * area)
        if p.size:
            cop = (float((p * xx[mask]).sum() / p.sum()), float((p * yy[mask]).sum() / p.sum()), 0.0)
        else:
            cop = (np.nan, np.nan, np.nan)
        rows.append({"facet": facet, "area_mm2": float(p.size * area),
                     "mean_mpa": float(p.mean()) if p.size else 0.0,
                     "peak_mpa": float(p.max()) if p.size else 0.0, "force_n": force,
                     "cop_x": cop[0], "cop_y": cop[1], "cop_z": cop[2]})
    return pd.DataFrame(rows)
