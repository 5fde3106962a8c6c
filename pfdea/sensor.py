"""Pressure-film data: Tekscan I-Scan ASCII exports and the seed's boxed medial/lateral division.

The in-vitro experiments of the dissertation (seed 3.1.2.2-3.1.2.4) measured patellofemoral contact
pressure with a Tekscan K-Scan 5051 film (44 x 44 sensels, 1.27 mm pitch) and processed it in the
I-Scan software. This module reads (and, for the phantom, writes) the I-Scan ASCII export and turns
one film frame into the same per-facet rows as :func:`pfdea.facets.summarize`, so that model and
experiment meet in one table.

File format (what :func:`read_iscan` accepts and :func:`write_iscan` writes)
-----------------------------------------------------------------------------
The layout of a genuine I-Scan / F-Scan ASCII export: a header of ``KEY value`` lines, the line
``ASCII_DATA @@``, then one block per frame, ``Frame N,`` (with its trailing comma) followed by
ROWS lines of COLS comma-separated values::

    DATA_TYPE MOVIE
    VERSION 7.50-07I
    SENSOR_TYPE 5051
    ROWS 3
    COLS 4
    ROW_SPACING 0.1270 cm       # a length with its unit: mm, cm, m or in (words too)
    COL_SPACING 0.1270 cm
    SENSEL_AREA 0.016129 cm2    # optional; default ROW_SPACING x COL_SPACING
    NOISE_THRESHOLD 3
    SECONDS_PER_FRAME 0.01      # optional; SensorFrames.seconds_per_frame
    SATURATION_PRESSURE 1500    # optional; in UNITS unless a unit follows the number
    START_FRAME 1               # optional; with END_FRAME it fixes the number of frames
    END_FRAME 2
    UNITS KPa                   # MPa, kPa, Pa, psi, N/mm^2, N/cm^2, bar, kg/cm^2, mmHg, ...
    MIRROR_ROW 0                # 1: rows were mirrored in I-Scan (see ``mirror`` below)
    MIRROR_COL 0
    ASCII_DATA @@
    Frame 1,
    B,0,0,B
    0,250.5,300,0
    B,0,120,B
    Frame 2,
    ...

``B`` marks a **blank sensel** (cut away or masked in I-Scan, not zero pressure): it reads as NaN
in :attr:`SensorFrames.pressure`, is flagged in :attr:`SensorFrames.blank`, and
:func:`facet_metrics` leaves it out of the area, mean, peak and force. Values are converted from
the file's UNITS to MPa, lengths to mm. The header fields pfdea does not interpret (VERSION,
HARDWARE, CALIBRATION_*, TIME, ...) are kept verbatim in :attr:`SensorFrames.header`; header lines
written ``Name: value`` (COMMENTS:) are kept too. Also read: CRLF, CR or LF line endings, blank
lines, a trailing comma on data rows, ``Frame N`` without the comma, an ``@@`` end-of-data line,
a single frame written straight after ``ASCII_DATA @@`` with no ``Frame`` line, and the older
pfdea layout (no ``ASCII_DATA @@`` line, the header running straight into ``Frame 1``), so films
written by earlier pfdea versions read to the same numbers. Every defect (truncated frame, wrong
row or column count, a non-numeric, non-finite or negative cell, a missing or unknown unit, a
mirrored export read with ``mirror="error"``) raises :class:`~pfdea.errors.InputError` naming the
file and the line.

Plausibility (:class:`SensorWarning`, kept in :attr:`SensorFrames.warnings`)
----------------------------------------------------------------------------
* **Saturation.** A sensel at SATURATION_PRESSURE read the film's ceiling: its true pressure is at
  least that, so peak, mean and force are underestimated; :func:`read_iscan` counts such sensels
  per frame and warns (how many, which frames, the saturation, the file), and
  :func:`facet_metrics` states them for the frame it summarises. A value above
  :data:`OVER_SATURATION_FACTOR` x the saturation is **physically impossible** for the film and
  gets its own, loud warning: the pressures, their UNITS or SATURATION_PRESSURE are wrong. pfdea
  warns rather than refusing the file because it cannot tell which of the two is wrong (a
  mistyped SATURATION_PRESSURE leaves the pressures, hence every result, correct) and because raw
  exports are read-only data that a user should not have to edit to read them.
* **Sensel geometry.** SENSEL_AREA more than 5 % above ROW_SPACING x COL_SPACING (sensels would
  overlap) or below half of it, a pitch under :data:`MIN_PITCH_MM` or over :data:`MAX_PITCH_MM`, a
  film whose side exceeds :data:`MAX_FILM_SIDE_MM` (far larger than a knee), and, for a known
  SENSOR_TYPE (:data:`KNOWN_SENSORS`: the K-Scan 5051), a pitch other than the sensor's or more
  rows/columns than it has. Area and force scale with the sensel area, so each is a warning.

Film orientation convention
---------------------------
A pressure map is indexed ``[row, col]``. The map is the picture of the **posterior (articular)
surface of the patella seen from behind the knee**, as the I-Scan software shows it: row 0 is the
**superior** end and rows run inferiorly; columns run toward the **subject's right**. Hence for a
**right knee the medial edge is at column 0** (low x) and the lateral facet at high columns; a
**left knee mirrors** this (medial at the last column). Film coordinates are in mm: the centre of
sensel ``(r, c)`` is at ``x = (c + 0.5) * col_spacing``, ``y = (r + 0.5) * row_spacing``, ``z = 0``.
An export whose MIRROR_ROW or MIRROR_COL is 1 was flipped in I-Scan: :func:`read_iscan` refuses it
unless told what to do (``mirror="undo"`` flips the mirrored axes back to the sensor's own order,
``mirror="keep"`` uses the map as exported), because a mirrored column axis swaps medial and lateral.
"""
from __future__ import annotations

import re
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation
from pathlib import Path

import numpy as np
import pandas as pd

from pfdea.errors import InputError, PfdeaWarning

__all__ = ["SensorFrames", "SensorWarning", "read_iscan", "iter_iscan", "write_iscan", "facet_metrics",
           "PRESSURE_UNITS_MPA", "LENGTH_UNITS_MM", "AREA_UNITS_MM2", "KNOWN_SENSORS",
           "OVER_SATURATION_FACTOR", "MIN_PITCH_MM", "MAX_PITCH_MM", "MAX_FILM_SIDE_MM"]


class SensorWarning(PfdeaWarning):
    """A film result that may be wrong (contact running under blank sensels, saturated sensels,
    pressures beyond saturation, an implausible sensel size)."""


#: Pressure above this multiple of the file's SATURATION_PRESSURE cannot be a film reading (5 %
#: allows for calibration rounding).
OVER_SATURATION_FACTOR = 1.05
#: Relative tolerance of "at saturation" (values are written rounded to 6 decimals).
_SATURATION_RTOL = 1e-6
#: Sensor types pfdea knows: SENSOR_TYPE (its first word) -> (rows, cols, pitch in mm). The K-Scan
#: 5051 of the seed (3.1.2.2): 44 x 44 sensels at 1.27 mm.
KNOWN_SENSORS = {"5051": (44, 44, 1.27)}
#: Plausible sensel pitch (mm): no pressure film has finer or (for a knee) coarser sensels; outside
#: this a length unit is wrong (a pitch in cm written as mm gives 0.127).
MIN_PITCH_MM, MAX_PITCH_MM = 0.2, 20.0
#: Largest plausible film side (mm) for the patellofemoral joint (the K-Scan 5051 is 55.9 mm square).
MAX_FILM_SIDE_MM = 300.0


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
    "mbar": 1e-4,
    "atm": 0.101325,
    "kgf/cm^2": 0.0980665,
    "kgf/cm2": 0.0980665,
    "kg/cm^2": 0.0980665,
    "kg/cm2": 0.0980665,
    "g/cm^2": 0.0980665e-3,
    "g/cm2": 0.0980665e-3,
    "mmhg": 1.3332236842105263e-4,
}
#: Length unit -> millimetres (exact decimals: lengths are converted without rounding error).
LENGTH_UNITS_MM = {
    "mm": Decimal(1), "millimeter": Decimal(1), "millimeters": Decimal(1), "millimetre": Decimal(1),
    "millimetres": Decimal(1), "milimeters": Decimal(1),
    "cm": Decimal(10), "centimeter": Decimal(10), "centimeters": Decimal(10), "centimetre": Decimal(10),
    "centimetres": Decimal(10),
    "m": Decimal(1000), "meter": Decimal(1000), "meters": Decimal(1000), "metre": Decimal(1000),
    "metres": Decimal(1000),
    "in": Decimal("25.4"), "inch": Decimal("25.4"), "inches": Decimal("25.4"),
}
#: Area unit -> square millimetres (exact decimals).
AREA_UNITS_MM2 = {
    "mm2": Decimal(1), "mm^2": Decimal(1), "sqmm": Decimal(1),
    "cm2": Decimal(100), "cm^2": Decimal(100), "sqcm": Decimal(100),
    "m2": Decimal(10) ** 6, "m^2": Decimal(10) ** 6, "sqm": Decimal(10) ** 6,
    "in2": Decimal("645.16"), "in^2": Decimal("645.16"), "sqin": Decimal("645.16"),
}
#: Header fields :func:`write_iscan` writes itself (a user ``header`` may not set them).
_RESERVED = ("ROWS", "COLS", "ROW_SPACING", "COL_SPACING", "SENSEL_AREA", "UNITS",
             "SATURATION_PRESSURE", "START_FRAME", "END_FRAME", "MIRROR_ROW", "MIRROR_COL", "ASCII_DATA")
#: Order of the header fields in a genuine I-Scan export (written in this order by write_iscan).
ISCAN_HEADER_ORDER = ("DATA_TYPE", "VERSION", "HARDWARE", "MAP_VERSION", "HW_TYPE", "FILENAME", "SENSOR_TYPE",
                      "ROWS", "COLS", "ROW_SPACING", "COL_SPACING", "SENSEL_AREA", "NOISE_THRESHOLD",
                      "SECONDS_PER_FRAME", "MICRO_SECOND", "TIME", "SCALE_FACTOR", "EXPONENT",
                      "SATURATION_PRESSURE", "CALIBRATION_POINT_1", "CALIBRATION_POINT_2",
                      "CALIBRATION_MODE_1", "CALIBRATION_MODE_2", "CALIBRATION_INFO", "SENSITIVITY",
                      "START_FRAME", "END_FRAME", "UNITS", "MIRROR_ROW", "MIRROR_COL")
#: Tekscan K-Scan 5051 sensel pitch (seed 3.1.2.2), the default spacing of a bare array.
TEKSCAN_5051_SPACING_MM = (1.27, 1.27)
#: Cell text of a blank sensel.
BLANK = "B"

_FRAME_RE = re.compile(r"^frame\s+(-?\d+)\s*(?:[,:;].*)?$", re.IGNORECASE)
_NAME_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\s+(.*))?$")
_COLON_RE = re.compile(r"^([A-Za-z_]+(?: [A-Za-z_]+){0,3})\s*:\s*(.*)$")
_ASCII_DATA_RE = re.compile(r"^ascii_data\b", re.IGNORECASE)
_MIRROR_MODES = ("error", "undo", "keep")


@dataclass
class SensorFrames:
    """Pressure frames of one I-Scan export, in MPa and mm.

    Attributes
    ----------
    pressure : ndarray, shape (n_frames, rows, cols)
        Pressure in MPa: finite and non-negative, except NaN at blank sensels.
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
    blank : ndarray of bool, shape of ``pressure``
        Blank sensels (``B`` in the file; NaN in ``pressure``). Default: where ``pressure`` is NaN.
    mirror : (bool, bool)
        MIRROR_ROW and MIRROR_COL as the file states them.
    mirror_handling : str
        ``"none"`` (not mirrored), ``"undone"`` (flipped back, ``mirror="undo"``) or ``"kept"``.
    seconds_per_frame : float or None
        SECONDS_PER_FRAME, when the file gives a number.
    notes : tuple of str
        What the reader did that a user should know (blank sensels, mirroring, a frame subset).
    warnings : tuple of str
        The :class:`SensorWarning` messages issued on reading (saturated sensels, pressures beyond
        saturation, an implausible sensel size; module docstring, "Plausibility").
    """

    pressure: np.ndarray
    spacing_mm: tuple[float, float]
    header: dict = field(default_factory=dict)
    sensel_area_mm2: float = 0.0
    saturation_mpa: float | None = None
    frame_numbers: np.ndarray | None = None
    path: str = ""
    blank: np.ndarray | None = None
    mirror: tuple[bool, bool] = (False, False)
    mirror_handling: str = "none"
    seconds_per_frame: float | None = None
    notes: tuple = ()
    warnings: tuple = ()

    def __post_init__(self):
        self.pressure = np.asarray(self.pressure, dtype=float)
        if self.blank is None:
            self.blank = np.isnan(self.pressure)
        else:
            self.blank = np.asarray(self.blank, dtype=bool)
            if self.blank.shape != self.pressure.shape:
                raise InputError(f"SensorFrames: blank has shape {self.blank.shape}, pressure "
                                 f"{self.pressure.shape}")
        if self.frame_numbers is None:
            self.frame_numbers = np.arange(1, self.pressure.shape[0] + 1)

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(self.pressure.shape[0])

    @property
    def n_blank(self) -> np.ndarray:
        """Blank sensels per frame (int array, one entry per frame)."""
        return self.blank.reshape(self.n_frames, -1).sum(axis=1)

    @property
    def saturated(self) -> np.ndarray:
        """Sensels at or above :attr:`saturation_mpa` (bool, shape of ``pressure``; all False when
        the file gives no saturation)."""
        return _at_saturation(self.pressure, self.blank, self.saturation_mpa)

    @property
    def n_saturated(self) -> np.ndarray:
        """Sensels at or above :attr:`saturation_mpa` per frame (int array, one entry per frame)."""
        return self.saturated.reshape(self.n_frames, -1).sum(axis=1)


# --------------------------------------------------------------------------------------- parsing
def _key(unit: str) -> str:
    return unit.strip().lower().replace(" ", "").replace("²", "^2").replace("sq.", "sq")


def _pressure_factor(unit: str, where: str) -> float:
    key = _key(unit)
    if key not in PRESSURE_UNITS_MPA:
        known = "MPa, kPa, Pa, psi, N/mm^2, N/cm^2, bar, kg/cm^2, mmHg"
        hint = " (raw sensel counts are uncalibrated: export calibrated pressure)" if key == "raw" else ""
        raise InputError(f"{where}: unknown pressure unit {unit!r}{hint}; known: {known}")
    return PRESSURE_UNITS_MPA[key]


def _to_mpa(values: np.ndarray, factor: float) -> np.ndarray:
    """Values in a unit -> MPa; divides by the exact integer when the unit is MPa / 10^k (kPa, Pa)."""
    inverse = 1.0 / factor
    if factor < 1.0 and inverse == round(inverse):
        return values / round(inverse)
    return values * factor if factor != 1.0 else values


def _split_value(text: str, where: str) -> tuple[str, str]:
    parts = text.split(None, 1)
    if not parts:
        raise InputError(f"{where}: value is missing")
    return parts[0], (parts[1].strip() if len(parts) > 1 else "")


def _number_with_unit(text: str, where: str, kind=float):
    """Split ``'0.127 cm'`` into (0.127, 'cm'), the number parsed by ``kind`` (float or Decimal);
    the unit is '' when absent."""
    number, unit = _split_value(text, where)
    try:
        value = kind(number)
    except (ValueError, InvalidOperation):
        raise InputError(f"{where}: {number!r} is not a number") from None
    if not (value.is_finite() if isinstance(value, Decimal) else np.isfinite(value)):    # also sNaN
        raise InputError(f"{where}: value {number!r} is not finite")
    return value, unit


def _length_mm(text: str, where: str) -> float:
    value, unit = _number_with_unit(text, where, Decimal)
    if not unit:
        raise InputError(f"{where}: spacing {text!r} has no unit (mm, cm, m or in)")
    if _key(unit) not in LENGTH_UNITS_MM:
        raise InputError(f"{where}: unknown length unit {unit!r} (mm, cm, m or in)")
    if value <= 0:
        raise InputError(f"{where}: spacing must be positive, got {value}")
    return float(value * LENGTH_UNITS_MM[_key(unit)])


def _area_mm2(text: str, where: str) -> float:
    value, unit = _number_with_unit(text, where, Decimal)
    if not unit:
        raise InputError(f"{where}: sensel area {text!r} has no unit (mm2, cm2 or in2)")
    if _key(unit) not in AREA_UNITS_MM2:
        raise InputError(f"{where}: unknown area unit {unit!r} (mm2, cm2, m2 or in2)")
    if value <= 0:
        raise InputError(f"{where}: sensel area must be positive, got {value}")
    return float(value * AREA_UNITS_MM2[_key(unit)])


def _positive_int(text: str, where: str) -> int:
    try:
        value = int(text.split()[0].rstrip(",")) if text.split() else None
    except ValueError:
        value = None
    if value is None or value <= 0:
        raise InputError(f"{where}: expected a positive integer, got {text!r}")
    return value


def _flag(text: str, where: str) -> bool:
    word = text.strip().split()[0].lower() if text.strip() else ""
    if word in ("0", "false", "no", "off"):
        return False
    if word in ("1", "true", "yes", "on"):
        return True
    raise InputError(f"{where}: expected 0 or 1, got {text!r}")


def _lines(path: Path) -> Iterator[tuple[int, str]]:
    """(line number, text) of a file, any line ending; UTF-8 (BOM dropped) or Windows-1252 text."""
    lineno = 0
    with open(path, "rb") as fh:
        for raw in fh:
            raw = raw.rstrip(b"\r\n")
            for piece in raw.split(b"\r") if b"\r" in raw else (raw,):
                lineno += 1
                try:
                    text = piece.decode("utf-8")
                except UnicodeDecodeError:
                    text = piece.decode("cp1252", errors="replace")
                if lineno == 1:
                    text = text.lstrip("\ufeff")
                yield lineno, text


def _parse_rows(rows: list[tuple[int, str]], n_cols: int, path: str) -> tuple[np.ndarray, np.ndarray]:
    """Data lines of one frame (line number, text) -> (values, blank) arrays of shape (rows, cols)."""
    cells = []
    for lineno, text in rows:
        parts = [c.strip() for c in text.split(",")]
        if len(parts) == n_cols + 1 and parts[-1] == "":
            parts.pop()  # one trailing comma, as some exports write
        if len(parts) != n_cols:
            raise InputError(f"{path}, line {lineno}: expected {n_cols} comma-separated values, "
                             f"found {len(parts)}")
        cells.append(parts)
    text = np.array(cells, dtype=object)
    blank = (text == BLANK) | (text == BLANK.lower())
    if blank.any():
        text[blank] = "0"
    try:
        values = text.astype(float)
    except ValueError:
        for (lineno, _), parts in zip(rows, cells):
            for col, cell in enumerate(parts):
                if cell in (BLANK, BLANK.lower()):
                    continue
                try:
                    float(cell)
                except ValueError:
                    hint = " (a blank sensel is written B)" if cell == "" else ""
                    raise InputError(f"{path}, line {lineno}, column {col + 1}: "
                                     f"{cell!r} is not a number{hint}") from None
        raise  # pragma: no cover  (every unparsable cell is caught above)
    bad = ~blank & (~np.isfinite(values) | (values < 0))
    if bad.any():
        r, c = np.argwhere(bad)[0]
        kind = "not finite" if not np.isfinite(values[r, c]) else "negative"
        raise InputError(f"{path}, line {rows[r][0]}, column {c + 1}: pressure {cells[r][c]} "
                         f"is {kind}")
    values[blank] = np.nan
    return values, blank


@dataclass
class _Header:
    name: str
    fields: dict
    lines: dict
    n_rows: int
    n_cols: int
    spacing: tuple
    factor: float
    area: float
    saturation: float | None
    mirror: tuple
    seconds_per_frame: float | None
    expected_frames: int | None
    start_frame: int


def _header_line(stripped: str):
    """(KEY, value) of a header line: ``KEY value``, ``KEY: value`` or ``Some name: value``."""
    first = stripped.split(None, 1)[0]
    if re.fullmatch(r"[A-Z_][A-Z0-9_]*:?", first):  # an I-Scan field name (COMMENTS: too)
        rest = stripped[len(first):].strip()
        return first.rstrip(":"), rest
    m = _COLON_RE.match(stripped)
    if m:
        return re.sub(r"\s+", "_", m.group(1).strip()).upper(), m.group(2).strip()
    m = _NAME_RE.match(stripped)
    if m:
        return m.group(1).upper(), (m.group(2) or "").strip()
    return None


def _interpret_header(name: str, header: dict, lines: dict) -> _Header:
    def where(key):
        return f"{name}, line {lines[key]} ({key})"

    for key in ("ROWS", "COLS", "ROW_SPACING", "COL_SPACING", "UNITS"):
        if key not in header:
            raise InputError(f"{name}: required header field {key} is missing")
    n_rows = _positive_int(header["ROWS"], where("ROWS"))
    n_cols = _positive_int(header["COLS"], where("COLS"))
    spacing = (_length_mm(header["ROW_SPACING"], where("ROW_SPACING")),
               _length_mm(header["COL_SPACING"], where("COL_SPACING")))
    factor = _pressure_factor(header["UNITS"], where("UNITS"))
    if header.get("SENSEL_AREA", ""):
        area = _area_mm2(header["SENSEL_AREA"], where("SENSEL_AREA"))
    else:
        area = spacing[0] * spacing[1]
    saturation = None
    if header.get("SATURATION_PRESSURE", ""):
        value, unit = _number_with_unit(header["SATURATION_PRESSURE"], where("SATURATION_PRESSURE"))
        if value <= 0:
            raise InputError(f"{where('SATURATION_PRESSURE')}: must be positive, got {value}")
        saturation = value * (_pressure_factor(unit, where("SATURATION_PRESSURE")) if unit else factor)
    mirror = tuple(_flag(header[k], where(k)) if header.get(k, "") else False
                   for k in ("MIRROR_ROW", "MIRROR_COL"))
    spf = None
    if header.get("SECONDS_PER_FRAME", ""):
        try:
            spf = float(header["SECONDS_PER_FRAME"].split()[0])
        except ValueError:
            spf = None  # kept verbatim in the header; not needed for pressure
        if spf is not None and not (np.isfinite(spf) and spf > 0):
            raise InputError(f"{where('SECONDS_PER_FRAME')}: must be a positive number of seconds, "
                             f"got {header['SECONDS_PER_FRAME']!r}")
    expected, start = None, 1
    if header.get("START_FRAME", ""):
        start = _positive_int(header["START_FRAME"], where("START_FRAME"))
    if header.get("START_FRAME", "") and header.get("END_FRAME", ""):
        end = _positive_int(header["END_FRAME"], where("END_FRAME"))
        expected = end - start + 1
        if expected < 1:
            raise InputError(f"{where('END_FRAME')}: END_FRAME {end} is before START_FRAME {start}")
    return _Header(name, header, lines, n_rows, n_cols, spacing, factor, area, saturation, mirror, spf,
                   expected, start)


def _scan(path, mirror: str):
    """Open an export: (interpreted header, generator of (number, line, rows) frame blocks)."""
    path = Path(path)
    name = str(path)
    if mirror not in _MIRROR_MODES:
        raise InputError(f"read_iscan({name}): mirror={mirror!r}; use one of {_MIRROR_MODES}")
    if not path.is_file():
        raise InputError(f"{name}: no such file")
    if path.stat().st_size == 0:
        raise InputError(f"{name}: file is empty (no header, no frames)")
    lines = _lines(path)
    header: dict[str, str] = {}
    header_line: dict[str, int] = {}
    first_block = None  # the line that ended the header: ("ascii", lineno) or ("frame", number, lineno)
    for lineno, line in lines:
        stripped = line.strip()
        if not stripped:
            continue
        if _ASCII_DATA_RE.match(stripped):
            first_block = ("ascii", lineno)
            break
        m = _FRAME_RE.match(stripped)
        if m:
            first_block = ("frame", int(m.group(1)), lineno)
            break
        parsed = _header_line(stripped)
        if parsed is None:
            raise InputError(f"{name}, line {lineno}: expected a 'NAME value' header line, "
                             f"'ASCII_DATA @@' or 'Frame N,', found {stripped[:40]!r}")
        key, value = parsed
        if key in header:
            if key in _RESERVED or key in ("SECONDS_PER_FRAME",):
                raise InputError(f"{name}, line {lineno}: header field {key} given twice "
                                 f"(first on line {header_line[key]})")
            header[key] = f"{header[key]} | {value}"  # free text (COMMENTS...): keep both
            continue
        header[key] = value
        header_line[key] = lineno
    info = _interpret_header(name, header, header_line)
    if first_block is None:
        raise InputError(f"{name}: no 'ASCII_DATA @@' line and no 'Frame N,' block found "
                         f"(empty or truncated export)")

    def blocks():
        current = None
        if first_block[0] == "frame":
            current = (first_block[1], first_block[2], [])
        after_ascii = first_block[0] == "ascii"
        for lineno, line in lines:
            stripped = line.strip()
            if not stripped or stripped == "@@":
                continue
            m = _FRAME_RE.match(stripped)
            if m:
                if current is not None:
                    yield current
                current = (int(m.group(1)), lineno, [])
                continue
            if current is None:
                if after_ascii and (stripped[0].isdigit() or stripped[0] in "B.-+b"):
                    # a single frame written straight after ASCII_DATA @@, without a Frame line
                    current = (info.start_frame, first_block[1], [])
                else:
                    raise InputError(f"{name}, line {lineno}: expected 'Frame N,' or a data row after "
                                     f"'ASCII_DATA @@', found {stripped[:40]!r}")
            current[2].append((lineno, stripped))
        if current is not None:
            yield current

    return info, blocks()


def _frame_values(info: _Header, number: int, lineno: int, rows, mirror: str):
    if len(rows) < info.n_rows:
        raise InputError(f"{info.name}, line {lineno}: Frame {number} is truncated: {len(rows)} of "
                         f"{info.n_rows} rows")
    if len(rows) > info.n_rows:
        raise InputError(f"{info.name}, line {rows[info.n_rows][0]}: Frame {number} has more than "
                         f"ROWS = {info.n_rows} rows")
    values, blank = _parse_rows(rows, info.n_cols, info.name)
    values = _to_mpa(values, info.factor)
    if mirror == "undo":
        for axis, flipped in enumerate(info.mirror):
            if flipped:
                values, blank = np.flip(values, axis), np.flip(blank, axis)
    return values, blank


def _check_mirror(info: _Header, mirror: str) -> str:
    if not any(info.mirror):
        return "none"
    which = " and ".join(k for k, f in zip(("MIRROR_ROW", "MIRROR_COL"), info.mirror) if f)
    if mirror == "error":
        swap = ("swaps medial and lateral" if info.mirror[1] else "swaps superior and inferior")
        raise InputError(f"{info.name}: {which} = 1: the map was mirrored in I-Scan, which {swap}; "
                         f"re-export it unmirrored, or read it with mirror='undo' (flip it back to the "
                         f"sensor's own order) or mirror='keep' (use it as exported)")
    return "undone" if mirror == "undo" else "kept"


def _notes(info: _Header, blank: np.ndarray, handling: str, subset: bool) -> tuple:
    notes = []
    per_frame = blank.reshape(len(blank), -1).sum(axis=1) if len(blank) else np.zeros(0, int)
    if per_frame.any():
        counts = np.unique(per_frame)
        text = (f"{int(counts[0])}" if len(counts) == 1 else f"{int(counts.min())}-{int(counts.max())}")
        notes.append(f"{text} blank sensels ('B') per frame of {info.n_rows * info.n_cols}: NaN in "
                     f"pressure, excluded from contact area, mean, peak and force")
    if handling != "none":
        which = " and ".join(k for k, f in zip(("MIRROR_ROW", "MIRROR_COL"), info.mirror) if f)
        notes.append(f"{which} = 1 in the file: " + ("flipped back to the sensor's own order"
                                                       if handling == "undone" else "map used as exported"))
    if subset:
        notes.append("a subset of the file's frames was read (frames=...)")
    return tuple(notes)


def _at_saturation(pressure, blank, saturation, factor: float | None = None) -> np.ndarray:
    """Sensels at or above the saturation (``factor`` None) or above ``factor`` x saturation."""
    if saturation is None:
        return np.zeros(np.shape(pressure), dtype=bool)
    used = np.where(blank, -np.inf, pressure)
    if factor is None:
        return used >= saturation * (1.0 - _SATURATION_RTOL)
    return used > factor * saturation


def _per_frame(counts: np.ndarray, numbers) -> str:
    hit = [(int(n), int(c)) for n, c in zip(numbers, counts) if c]
    text = ", ".join(f"Frame {n}: {c}" for n, c in hit[:5])
    return text + (f", and {len(hit) - 5} more frames" if len(hit) > 5 else "")


def _saturation_messages(where: str, pressure, blank, numbers, saturation, n_total=None) -> list:
    """Warnings on sensels at/above saturation and beyond OVER_SATURATION_FACTOR x saturation."""
    if saturation is None or not len(pressure):
        return []
    n_frames = len(pressure) if n_total is None else n_total
    at = _at_saturation(pressure, blank, saturation).reshape(len(pressure), -1).sum(axis=1)
    over_mask = _at_saturation(pressure, blank, saturation, OVER_SATURATION_FACTOR)
    over = over_mask.reshape(len(pressure), -1).sum(axis=1)
    messages = []
    if at.any():
        messages.append(
            f"{where}: {int(at.sum())} sensels at or above the saturation pressure {saturation:.6g} MPa "
            f"(SATURATION_PRESSURE) in {int((at > 0).sum())} of {n_frames} frames ({_per_frame(at, numbers)}): the "
            f"film saturated there, so their true pressure is unknown (at least the saturation); peak pressure, "
            f"mean pressure and force are underestimated")
    if over.any():
        peak = float(np.max(np.where(over_mask, pressure, 0.0)))
        messages.append(
            f"{where}: IMPOSSIBLE PRESSURES: {int(over.sum())} sensels read more than {OVER_SATURATION_FACTOR:g} x "
            f"the saturation pressure {saturation:.6g} MPa (SATURATION_PRESSURE), up to {peak:.6g} MPa "
            f"({peak / saturation:.3g} x), in {int((over > 0).sum())} of {n_frames} frames "
            f"({_per_frame(over, numbers)}); a film cannot read beyond its saturation, so the pressures, their "
            f"UNITS or SATURATION_PRESSURE are wrong: every result from this file is unreliable until the export "
            f"is checked")
    return messages


def _geometry_messages(where: str, n_rows: int, n_cols: int, spacing, area: float, sensor_type) -> list:
    """Warnings on an implausible sensel area, pitch or film size (module docstring)."""
    messages = []
    cell = spacing[0] * spacing[1]
    ratio = area / cell
    if ratio > 1.05 or ratio < 0.5:
        messages.append(
            f"{where}: SENSEL_AREA {area:.6g} mm2 is {ratio:.3g} x ROW_SPACING x COL_SPACING ({spacing[0]:g} x "
            f"{spacing[1]:g} mm = {cell:.6g} mm2); I-Scan writes the pitch cell's area, so one of them (or its unit) "
            f"is wrong: contact area and force scale with the sensel area")
    if min(spacing) < MIN_PITCH_MM or max(spacing) > MAX_PITCH_MM:
        messages.append(
            f"{where}: sensel spacing {spacing[0]:g} x {spacing[1]:g} mm is outside the plausible "
            f"{MIN_PITCH_MM:g}-{MAX_PITCH_MM:g} mm of a pressure film: is the length unit of ROW_SPACING / "
            f"COL_SPACING right (cm or mm)?")
    height, width = n_rows * spacing[0], n_cols * spacing[1]
    if max(height, width) > MAX_FILM_SIDE_MM:
        messages.append(
            f"{where}: the film measures {height:.4g} x {width:.4g} mm ({n_rows} x {n_cols} sensels), far larger "
            f"than a patellofemoral joint (more than {MAX_FILM_SIDE_MM:g} mm): is the spacing's unit right?")
    key = str(sensor_type or "").split()[0] if str(sensor_type or "").split() else ""
    if key in KNOWN_SENSORS:
        rows, cols, pitch = KNOWN_SENSORS[key]
        if any(abs(s - pitch) > 0.01 * pitch for s in spacing):
            messages.append(
                f"{where}: SENSOR_TYPE {key} has a {pitch:g} mm pitch, but the file's spacing is {spacing[0]:g} x "
                f"{spacing[1]:g} mm: the spacing (or its unit) or the sensor type is wrong")
        if n_rows > rows or n_cols > cols:
            messages.append(
                f"{where}: SENSOR_TYPE {key} has {rows} x {cols} sensels, the file {n_rows} x {n_cols}: not an "
                f"export of this sensor")
    return messages


def _warn_all(messages, stacklevel: int = 3) -> None:
    for message in messages:
        warnings.warn(message, SensorWarning, stacklevel=stacklevel)


def _frames_wanted(frames):
    if frames is None:
        return None
    if isinstance(frames, (int, np.integer)) and not isinstance(frames, bool):
        return {int(frames)}
    try:
        wanted = {int(f) for f in frames}
    except (TypeError, ValueError):
        raise InputError(f"read_iscan: frames={frames!r} must be a frame number or a list of frame "
                         f"numbers (the N of 'Frame N')") from None
    if not wanted:
        raise InputError("read_iscan: frames=[] selects no frame")
    return wanted


def _check_order(info: _Header, numbers: list, last_line: int):
    if len(numbers) >= 2 and numbers[-1] <= numbers[-2]:
        raise InputError(f"{info.name}, line {last_line}: Frame {numbers[-1]} follows Frame {numbers[-2]} "
                         f"(frame numbers must increase)")


def iter_iscan(path, mirror: str = "error", frames=None) -> Iterator[SensorFrames]:
    """Read an I-Scan ASCII export frame by frame: one single-frame :class:`SensorFrames` at a time.

    The file is streamed (memory holds one frame), so long movies can be processed without
    loading them whole. Same format, checks and ``mirror`` rule as :func:`read_iscan`; the check
    that the file holds START_FRAME..END_FRAME frames runs when the last frame has been read.

    Parameters
    ----------
    path : str or Path
    mirror : {"error", "undo", "keep"}
        See :func:`read_iscan`.
    frames : int or sequence of int, optional
        Frame numbers (the N of ``Frame N``) to yield; default every frame.

    Yields
    ------
    SensorFrames
        ``pressure`` of shape (1, rows, cols); ``frame_numbers`` holds the frame's number.

    Examples
    --------
    >>> import tempfile, os, numpy as np
    >>> p = os.path.join(tempfile.mkdtemp(), "movie.csv")
    >>> write_iscan(p, np.arange(12.0).reshape(3, 2, 2))
    >>> [(int(f.frame_numbers[0]), float(f.pressure.max())) for f in iter_iscan(p)]
    [(1, 3.0), (2, 7.0), (3, 11.0)]
    """
    info, blocks = _scan(path, mirror)
    handling = _check_mirror(info, mirror)
    wanted = _frames_wanted(frames)
    geometry = _header_messages(info)
    _warn_all(geometry)
    numbers = []
    saturated = {"at": [], "over": []}  # frame numbers, for the one summary warning at the end
    for number, lineno, rows in blocks:
        numbers.append(number)
        _check_order(info, numbers, lineno)
        if wanted is not None and number not in wanted:
            if len(rows) != info.n_rows:  # structure is still checked; the values are not parsed
                _frame_values(info, number, lineno, rows, mirror)
            continue
        values, blank = _frame_values(info, number, lineno, rows, mirror)
        found = _saturation_messages(info.name, values[None], blank[None], [number], info.saturation, n_total=1)
        for message in found:
            kind = "over" if "IMPOSSIBLE" in message else "at"
            if not saturated[kind]:  # the first such frame warns; the others are summed up at the end
                _warn_all([message + "; later frames of this file are counted in their SensorFrames.warnings and "
                                     "summed up when the file has been read to its end"])
            saturated[kind].append(number)
        yield SensorFrames(pressure=values[None], spacing_mm=info.spacing, header=dict(info.fields),
                           sensel_area_mm2=float(info.area), saturation_mpa=info.saturation,
                           frame_numbers=np.array([number]), path=info.name, blank=blank[None],
                           mirror=info.mirror, mirror_handling=handling,
                           seconds_per_frame=info.seconds_per_frame,
                           notes=_notes(info, blank[None], handling, wanted is not None),
                           warnings=tuple(geometry + found))
    _check_complete(info, numbers, wanted)
    n_read = len(numbers) if wanted is None else len(wanted)
    for kind, what in (("at", "sensels at or above the saturation pressure"),
                       ("over", "IMPOSSIBLE PRESSURES beyond the saturation pressure")):
        if len(saturated[kind]) > 1:
            shown = ", ".join(str(n) for n in saturated[kind][:10]) + (", ..." if len(saturated[kind]) > 10 else "")
            _warn_all([f"{info.name}: {len(saturated[kind])} of {n_read} frames have {what} "
                       f"{info.saturation:.6g} MPa (Frames {shown}); see each frame's SensorFrames.warnings"])


def _header_messages(info: _Header) -> list:
    return _geometry_messages(info.name, info.n_rows, info.n_cols, info.spacing, float(info.area),
                              info.fields.get("SENSOR_TYPE"))


def _check_complete(info: _Header, numbers: list, wanted):
    if not numbers:
        raise InputError(f"{info.name}: no frame data after the header (empty or truncated export)")
    if info.expected_frames is not None and info.expected_frames != len(numbers):
        raise InputError(f"{info.name}: START_FRAME {info.start_frame} .. END_FRAME "
                         f"{info.start_frame + info.expected_frames - 1} announce {info.expected_frames} "
                         f"frames, the file holds {len(numbers)} (truncated export?)")
    if wanted is not None:
        missing = sorted(wanted - set(numbers))
        if missing:
            raise InputError(f"{info.name}: frames {missing} are not in the file (it holds Frame "
                             f"{numbers[0]} .. Frame {numbers[-1]})")


def read_iscan(path, mirror: str = "error", frames=None) -> SensorFrames:
    """Read a Tekscan I-Scan ASCII export into pressure frames in MPa.

    The file is opened read-only and never modified. See the module docstring for the format;
    :func:`iter_iscan` reads a long movie one frame at a time.

    Parameters
    ----------
    path : str or Path
        The export (``.csv``/``.asf``/``.txt``).
    mirror : {"error", "undo", "keep"}
        What to do with an export whose MIRROR_ROW or MIRROR_COL is 1 (mirrored in I-Scan):
        refuse it (default), flip the mirrored axes back (``"undo"``), or use the map as exported
        (``"keep"``). Files that are not mirrored read the same with every choice.
    frames : int or sequence of int, optional
        Frame numbers (the N of ``Frame N``) to read; default every frame. The other frames are
        checked for their row count but their values are not parsed.

    Returns
    -------
    SensorFrames
        ``.pressure`` (frames x rows x cols, MPa, NaN at blank sensels), ``.blank``,
        ``.spacing_mm`` (row, col), ``.header``, ``.sensel_area_mm2``, ``.saturation_mpa`` (None
        when absent), ``.frame_numbers``, ``.mirror``, ``.seconds_per_frame``, ``.notes``,
        ``.warnings``; ``.n_saturated`` counts the saturated sensels per frame.

    Raises
    ------
    InputError
        Missing file or required field (ROWS, COLS, ROW_SPACING, COL_SPACING, UNITS), unknown unit,
        truncated frame, wrong row or column count, non-numeric, non-finite or negative cell,
        frame numbers out of order or disagreeing with START_FRAME/END_FRAME, a mirrored export
        with ``mirror="error"``, requested frames that are not in the file.

    Warns
    -----
    SensorWarning
        Sensels at or above SATURATION_PRESSURE (per frame), pressures beyond
        :data:`OVER_SATURATION_FACTOR` x saturation (impossible), an implausible sensel area, pitch
        or film size (module docstring, "Plausibility"); the messages are kept in ``.warnings``.

    Examples
    --------
    >>> import tempfile, os, numpy as np
    >>> from pfdea.sensor import read_iscan, write_iscan
    >>> p = os.path.join(tempfile.mkdtemp(), "film.csv")
    >>> write_iscan(p, np.array([[np.nan, 0.5], [1.0, 0.25]]), units="kPa")   # NaN: a blank sensel
    >>> frames = read_iscan(p)
    >>> frames.pressure.shape, float(frames.pressure[0, 1, 0]), frames.spacing_mm, int(frames.n_blank[0])
    ((1, 2, 2), 1.0, (1.27, 1.27), 1)

    A sensel at the film's saturation is counted and stated:

    >>> import warnings
    >>> write_iscan(p, np.array([[0.5, 1.6], [1.0, 0.25]]), saturation_mpa=1.6)
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")
    ...     frames = read_iscan(p)
    >>> int(frames.n_saturated[0]), "1 sensels at or above the saturation pressure 1.6 MPa" in frames.warnings[0]
    (1, True)
    """
    info, blocks = _scan(path, mirror)
    handling = _check_mirror(info, mirror)
    wanted = _frames_wanted(frames)
    numbers, pressure, blanks = [], [], []
    for number, lineno, rows in blocks:
        numbers.append(number)
        _check_order(info, numbers, lineno)
        if wanted is not None and number not in wanted:
            if len(rows) != info.n_rows:
                _frame_values(info, number, lineno, rows, mirror)
            continue
        values, blank = _frame_values(info, number, lineno, rows, mirror)
        pressure.append(values)
        blanks.append(blank)
    _check_complete(info, numbers, wanted)
    kept = [n for n in numbers if wanted is None or n in wanted]
    shape = (0, info.n_rows, info.n_cols)
    pressure = np.stack(pressure) if pressure else np.empty(shape)
    blank = np.stack(blanks) if blanks else np.zeros(shape, dtype=bool)
    messages = _header_messages(info) + _saturation_messages(info.name, pressure, blank, kept, info.saturation)
    _warn_all(messages, stacklevel=3)
    return SensorFrames(pressure=pressure, spacing_mm=info.spacing, header=info.fields,
                        sensel_area_mm2=float(info.area), saturation_mpa=info.saturation,
                        frame_numbers=np.array(kept), path=info.name, blank=blank,
                        mirror=info.mirror, mirror_handling=handling,
                        seconds_per_frame=info.seconds_per_frame,
                        notes=_notes(info, blank, handling, wanted is not None),
                        warnings=tuple(messages))


# --------------------------------------------------------------------------------------- writing
def _fmt(value: float) -> str:
    return f"{value:.6f}".rstrip("0").rstrip(".") if value else "0"


def _exact(value: float) -> Decimal:
    """The shortest decimal that reads back as this float (``repr``), as an exact Decimal."""
    return Decimal(repr(float(value)))


def _decimal_text(value: Decimal, min_places: int = 4) -> str:
    text = format(value.normalize(), "f")
    whole, _, frac = text.partition(".")
    return f"{whole}.{frac.ljust(min_places, '0')}"


def write_iscan(path, pressure, spacing_mm=TEKSCAN_5051_SPACING_MM, units="MPa",
                saturation_mpa=None, header=None, newline="\n") -> None:
    """Write pressure frames (MPa) as a Tekscan I-Scan ASCII export (genuine layout).

    The layout is that of a real export (module docstring): the header fields in I-Scan's order
    (those given in ``header`` that I-Scan knows go to their place, others follow MIRROR_COL),
    spacing in cm and sensel area in cm2, ``ASCII_DATA @@``, then ``Frame N,`` and ROWS lines of
    COLS values per frame, a blank sensel (NaN) written ``B``. The text is deterministic: fixed
    field order, values in ``units`` rounded to 6 decimals (trailing zeros dropped), lengths exact;
    :func:`read_iscan` gives back exactly these values (and, in MPa, exactly the rounded input).

    Parameters
    ----------
    path : str or Path
        File to write (parent folders are created).
    pressure : array_like, shape (rows, cols) or (frames, rows, cols)
        Pressure in MPa: non-negative, NaN for a blank sensel; no inf.
    spacing_mm : (float, float)
        (row, column) sensel spacing in mm; default the K-Scan 5051 pitch 1.27 mm.
    units : str
        Unit of the values in the file (any of :data:`PRESSURE_UNITS_MPA`, e.g. "MPa", "kPa", "psi").
    saturation_mpa : float, optional
        Written as SATURATION_PRESSURE (in ``units``).
    header : dict, optional
        Further ``NAME value`` fields (names are upper-cased; ROWS, COLS, the spacings,
        SENSEL_AREA, UNITS, SATURATION_PRESSURE, START_FRAME, END_FRAME, MIRROR_ROW/COL are reserved).
        DATA_TYPE defaults to ``MOVIE``.
    newline : {"\\n", "\\r\\n"}
        Line ending (I-Scan on Windows writes CRLF).

    Examples
    --------
    >>> import tempfile, os, numpy as np
    >>> p = os.path.join(tempfile.mkdtemp(), "film.csv")
    >>> write_iscan(p, np.zeros((2, 3, 3)), header={"SENSOR_TYPE": "5051"})
    >>> lines = open(p).read().splitlines()
    >>> lines[:5], lines[lines.index("ASCII_DATA @@") + 1]
    (['DATA_TYPE MOVIE', 'SENSOR_TYPE 5051', 'ROWS 3', 'COLS 3', 'ROW_SPACING 0.1270 cm'], 'Frame 1,')
    """
    frames = np.asarray(pressure, dtype=float)
    if frames.ndim == 2:
        frames = frames[None]
    if frames.ndim != 3 or min(frames.shape) == 0:
        raise InputError(f"write_iscan({path}): pressure must be (rows, cols) or (frames, rows, "
                         f"cols), got shape {np.shape(pressure)}")
    blank = np.isnan(frames)
    if np.isinf(frames).any() or (frames[~blank] < 0).any():
        raise InputError(f"write_iscan({path}): pressure must be finite and non-negative "
                         f"(NaN marks a blank sensel)")
    spacing = tuple(float(s) for s in spacing_mm)
    if len(spacing) != 2 or not all(np.isfinite(s) and s > 0 for s in spacing):
        raise InputError(f"write_iscan({path}): spacing_mm must be two positive lengths, "
                         f"got {spacing_mm!r}")
    if newline not in ("\n", "\r\n"):
        raise InputError(f"write_iscan({path}): newline must be '\\n' or '\\r\\n', got {newline!r}")
    factor = _pressure_factor(str(units), f"write_iscan({path}) units")
    fields = {"DATA_TYPE": "MOVIE"}
    extra = {}
    for key, value in (header or {}).items():
        key_u, value = str(key).upper(), str(value)
        if key_u in _RESERVED or not re.fullmatch(r"[A-Z_][A-Z0-9_]*", key_u):
            raise InputError(f"write_iscan({path}): header name {key!r} is reserved or not a "
                             f"NAME (letters, digits, underscore)")
        if "\n" in value or "\r" in value:
            raise InputError(f"write_iscan({path}): header value of {key!r} contains a line break")
        (fields if key_u in ISCAN_HEADER_ORDER else extra)[key_u] = value
    rows_mm, cols_mm = _exact(spacing[0]), _exact(spacing[1])
    fields.update({
        "ROWS": str(frames.shape[1]), "COLS": str(frames.shape[2]),
        "ROW_SPACING": f"{_decimal_text(rows_mm / 10)} cm", "COL_SPACING": f"{_decimal_text(cols_mm / 10)} cm",
        "SENSEL_AREA": f"{_decimal_text(rows_mm * cols_mm / 100, 6)} cm2",
        "START_FRAME": "1", "END_FRAME": str(frames.shape[0]), "UNITS": str(units),
        "MIRROR_ROW": "0", "MIRROR_COL": "0"})
    if saturation_mpa is not None:
        if not np.isfinite(saturation_mpa) or saturation_mpa <= 0:
            raise InputError(f"write_iscan({path}): saturation_mpa must be positive, "
                             f"got {saturation_mpa!r}")
        fields["SATURATION_PRESSURE"] = _fmt(saturation_mpa / factor)
    lines = [f"{k} {fields[k]}".rstrip() for k in ISCAN_HEADER_ORDER if k in fields]
    lines += [f"{k} {v}".rstrip() for k, v in extra.items()]
    lines.append("ASCII_DATA @@")
    values = np.round(np.where(blank, 0.0, frames) / factor, 6) + 0.0  # + 0.0 turns -0.0 into 0.0
    for i, (frame, hole) in enumerate(zip(values.tolist(), blank), start=1):
        lines.append(f"Frame {i},")
        lines.extend(",".join(BLANK if b else _fmt(v) for v, b in zip(row, brow))
                     for row, brow in zip(frame, hole.tolist()))
        lines.append("")
    from pfdea.outputs import write_atomic

    # atomic (temporary name, then rename); like any exporter it writes the path it is given, as before
    write_atomic(path, newline.join(lines) + newline, check_owner=False)


# --------------------------------------------------------------------------------------- facets
def _frame_arrays(frame, spacing_mm, sensel_area_mm2, frame_index):
    if isinstance(frame, SensorFrames):
        if not -frame.n_frames <= frame_index < frame.n_frames:
            raise InputError(f"facet_metrics: frame_index {frame_index} out of range for "
                             f"{frame.n_frames} frames of {frame.path or 'SensorFrames'}")
        pressure = frame.pressure[frame_index]
        blank = frame.blank[frame_index]
        spacing = frame.spacing_mm if spacing_mm is None else spacing_mm
        area = frame.sensel_area_mm2 if sensel_area_mm2 is None else sensel_area_mm2
    else:
        pressure = np.asarray(frame, dtype=float)
        if pressure.ndim != 2:
            raise InputError(f"facet_metrics: frame must be a 2-D pressure map (rows x cols) or "
                             f"SensorFrames, got shape {pressure.shape}")
        blank = np.isnan(pressure)
        spacing = TEKSCAN_5051_SPACING_MM if spacing_mm is None else spacing_mm
        area = sensel_area_mm2
    spacing = tuple(float(s) for s in spacing)
    if len(spacing) != 2 or min(spacing) <= 0:
        raise InputError(f"facet_metrics: spacing_mm must be two positive lengths, got {spacing!r}")
    area = spacing[0] * spacing[1] if area is None else float(area)
    if not area > 0:
        raise InputError(f"facet_metrics: sensel_area_mm2 must be positive, got {area!r}")
    used = pressure[~blank]
    if not np.isfinite(used).all() or (used < 0).any():
        raise InputError("facet_metrics: pressure map must be finite and non-negative (MPa; NaN "
                         "marks a blank sensel)")
    return pressure, blank, spacing, area


def facet_metrics(frame, medial_fraction, side="R", threshold_mpa=0.0, *, spacing_mm=None,
                  sensel_area_mm2=None, frame_index=0, extent_mm=None, saturation_mpa=None) -> pd.DataFrame:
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
        area are used), or a pressure map in MPa (``spacing_mm`` default 1.27 x 1.27 mm). Blank
        sensels (``B`` in the file, NaN in an array) are never loaded: they count in no area, mean,
        peak, force or bounding box.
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
    saturation_mpa : float, optional
        The film's saturation pressure (MPa); default the SensorFrames' SATURATION_PRESSURE (none
        for a bare array: then saturation is not checked).

    Returns
    -------
    DataFrame
        Rows ``lateral``, ``medial``, ``total``; columns ``facet, area_mm2, mean_mpa`` (mean over
        loaded sensels), ``peak_mpa, force_n`` (sum of pressure x sensel area), ``cop_x, cop_y,
        cop_z`` (force-weighted centre of pressure in film mm; z = 0). A facet without loaded
        sensels has area, mean, peak and force 0 and a NaN centre of pressure (undefined).
        ``df.attrs`` holds ``n_blank_sensels``, ``n_blank_next_to_contact`` (blank sensels that
        border a loaded one: the contact may continue under them; a :class:`SensorWarning` is
        issued), ``saturation_mpa``, ``n_saturated_sensels`` (loaded sensels at or above the
        saturation: peak, mean and force are then lower bounds; warned),
        ``n_above_saturation`` (beyond :data:`OVER_SATURATION_FACTOR` x saturation: impossible;
        warned) and ``warnings`` (the messages, with those of the file's sensel geometry).

    Examples
    --------
    >>> import numpy as np
    >>> p = np.zeros((3, 4)); p[1, :] = [1.0, 1.0, 2.0, 2.0]
    >>> df = facet_metrics(p, medial_fraction=0.5, side="R", spacing_mm=(1.0, 1.0))
    >>> df.set_index("facet").loc["medial", ["area_mm2", "mean_mpa", "force_n", "cop_x"]].tolist()
    [2.0, 1.0, 2.0, 1.0]
    """
    pressure, blank, (dy, dx), area = _frame_arrays(frame, spacing_mm, sensel_area_mm2, frame_index)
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

    loaded = ~blank & (pressure > threshold_mpa)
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
    df = pd.DataFrame(rows)
    _state_blanks(df, blank, loaded, frame)
    _state_saturation(df, pressure, blank, loaded, frame, frame_index, saturation_mpa, threshold_mpa)
    _state_geometry(df, frame, pressure.shape, (dy, dx), area)
    return df


def _frame_label(frame, frame_index) -> str:
    if isinstance(frame, SensorFrames):
        return f"{frame.path or 'SensorFrames'}, Frame {int(frame.frame_numbers[frame_index])}"
    return "pressure map"


def _state_saturation(df, pressure, blank, loaded, frame, frame_index, saturation_mpa, threshold_mpa) -> None:
    """Record (and warn about) saturated and impossible sensels of the frame in ``df.attrs``."""
    if saturation_mpa is None and isinstance(frame, SensorFrames):
        saturation_mpa = frame.saturation_mpa
    if saturation_mpa is not None:
        saturation_mpa = float(saturation_mpa)
        if not (np.isfinite(saturation_mpa) and saturation_mpa > 0):
            raise InputError(f"facet_metrics: saturation_mpa must be a positive pressure (MPa), got {saturation_mpa!r}")
    at = loaded & _at_saturation(pressure, blank, saturation_mpa)
    over = loaded & _at_saturation(pressure, blank, saturation_mpa, OVER_SATURATION_FACTOR)
    df.attrs["saturation_mpa"] = saturation_mpa
    df.attrs["n_saturated_sensels"] = int(at.sum())
    df.attrs["n_above_saturation"] = int(over.sum())
    if saturation_mpa is None:
        return
    where = f"facet_metrics({_frame_label(frame, frame_index)})"
    messages = []
    if at.any():
        messages.append(f"{where}: {int(at.sum())} loaded sensels at or above the saturation pressure "
                        f"{saturation_mpa:.6g} MPa: their true pressure is unknown (at least the saturation), so "
                        f"peak pressure, mean pressure and force are underestimated (lower bounds)")
    if over.any():
        messages.append(f"{where}: IMPOSSIBLE PRESSURES: {int(over.sum())} loaded sensels read more than "
                        f"{OVER_SATURATION_FACTOR:g} x the saturation pressure {saturation_mpa:.6g} MPa (up to "
                        f"{float(pressure[over].max()):.6g} MPa); the pressures, their units or the saturation are "
                        f"wrong, and so is this summary")
    if threshold_mpa >= saturation_mpa:
        messages.append(f"{where}: threshold_mpa={threshold_mpa:g} is at or above the saturation pressure "
                        f"{saturation_mpa:.6g} MPa: no sensel below saturation can count as loaded")
    df.attrs["warnings"].extend(messages)
    _warn_all(messages, stacklevel=4)


def _state_geometry(df, frame, shape, spacing, area) -> None:
    """Record the sensel-geometry findings; warn about those the reader has not warned about."""
    is_film = isinstance(frame, SensorFrames)
    where = (frame.path or "SensorFrames") if is_film else "facet_metrics(pressure map)"
    sensor_type = frame.header.get("SENSOR_TYPE") if is_film else None
    messages = _geometry_messages(where, shape[0], shape[1], spacing, area, sensor_type)
    df.attrs["warnings"].extend(messages)
    _warn_all([m for m in messages if not (is_film and m in frame.warnings)], stacklevel=4)


def _state_blanks(df: pd.DataFrame, blank: np.ndarray, loaded: np.ndarray, frame) -> None:
    """Record the blank sensels in ``df.attrs``; warn when contact reaches them."""
    edge = np.zeros_like(loaded)  # loaded sensels' 4-neighbours
    edge[1:] |= loaded[:-1]
    edge[:-1] |= loaded[1:]
    edge[:, 1:] |= loaded[:, :-1]
    edge[:, :-1] |= loaded[:, 1:]
    touching = int((blank & edge).sum())
    df.attrs["n_blank_sensels"] = int(blank.sum())
    df.attrs["n_blank_next_to_contact"] = touching
    df.attrs["warnings"] = []
    if touching:
        where = getattr(frame, "path", "") or "pressure map"
        message = (f"facet_metrics({where}): {touching} blank sensels ('B') border loaded sensels; the "
                   f"contact may run on under them, so area and force may be underestimated")
        df.attrs["warnings"].append(message)
        warnings.warn(message, SensorWarning, stacklevel=3)
