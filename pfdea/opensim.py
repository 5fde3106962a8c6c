"""OpenSim files without OpenSim: storage tables, models and CustomJoint poses.

pfdea reads the files of an OpenSim / OpenSim JAM simulation directly, so that its contact model can
run on the same knee, in the same motion, as the tool the field already uses, and be compared with
it frame by frame (:mod:`pfdea.jam`, which builds on this module):

* :func:`read_storage` reads ``.sto`` / ``.mot`` tables (header up to ``endheader``, ``inDegrees``,
  either column style: ``/jointset/<joint>/<coord>/value`` or the plain ``pf_flex_r``), and
  :func:`read_body_transforms` the ``<body>_T11`` .. ``<body>_T44`` tables of measured or simulated
  body poses (JAM's ``input_transforms_file``, e.g. the dynamic-MRI poses shipped in
  ``pfdea/data/jam_dynamic_mri``).
* :func:`read_model` reads the bodies, joints (CustomJoint, WeldJoint, PinJoint, SliderJoint), their
  coordinates and offset frames, and keeps the contact geometry and contact forces as
  :class:`Component` records (XML, parsed with :mod:`xml.etree.ElementTree`; nothing in the file is
  evaluated); :func:`pfdea.jam.contact_settings` interprets JAM's.
* :func:`joint_transform` rebuilds ``T_parent_child`` (mm) of a joint from coordinate values, and
  :func:`body_transform` the transform between any two bodies linked by joints.

OpenSim conventions used (OpenSim 4 ``CustomJoint`` / ``SpatialTransform``, Simbody's
``MobilizedBody::FunctionBased``): the joint maps child-frame points into the parent frame; of its
six ``TransformAxis`` the three rotations are applied first, in order, each about its axis in the
frame already rotated by the previous ones (a body-fixed sequence, ``R = R1 R2 R3``); the three
translations then move the child origin along the *parent* offset frame's axes.  The joint's
parent and child offset frames (``PhysicalOffsetFrame``: a translation and body-fixed X-Y-Z Euler
angles) are applied on either side: ``T_parentbody_childbody = T_pb_F X_FM(q) inv(T_cb_M)``.

Units: OpenSim files are in SI (m, rad or deg, Pa); everything pfdea returns is in mm, MPa and N
(architecture: docs/architecture.md).

Examples
--------
>>> from pfdea.opensim import read_model, joint_transform
>>> from pfdea.paths import knee_geometry_dir
>>> model = read_model(knee_geometry_dir() / "lenhart2015.osim")
>>> T = joint_transform(model, "pf_r", {"pf_flex_r": 0, "pf_rot_r": 0, "pf_tilt_r": 0,
...                                      "pf_tx_r": 0.053, "pf_ty_r": 0.005, "pf_tz_r": 0.004})
>>> T[:3, 3].round(3).tolist()
[53.0, 5.0, 4.0]
"""
from __future__ import annotations

import math
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pfdea import _checks
from pfdea.errors import InputError, PfdeaWarning

__all__ = [
    "BodyTransforms",
    "Component",
    "Coordinate",
    "Joint",
    "OffsetFrame",
    "OsimModel",
    "StorageWarning",
    "TransformAxis",
    "body_transform",
    "coordinate_values",
    "joint_transform",
    "read_body_transforms",
    "read_model",
    "read_storage",
]

_M_TO_MM = 1000.0

# ================================================================================================
# storage files (.sto / .mot)
# ================================================================================================
_NAN_SPELLINGS = re.compile(r"^[+-]?(nan(\((ind|snan|qnan)\))?|1\.#(qnan|ind|snan))$", re.IGNORECASE)
_INF_SPELLINGS = re.compile(r"^([+-]?)(inf|infinity|1\.#inf)$", re.IGNORECASE)
_YES = ("yes", "true")
_NO = ("no", "false")


class StorageWarning(PfdeaWarning):
    """A storage file was read, but it disagrees with itself (e.g. its header's ``nRows`` is not the
    number of rows it holds).  The text is also kept in the table's ``attrs["warnings"]``.

    Examples
    --------
    >>> from pfdea.errors import PfdeaWarning
    >>> issubclass(StorageWarning, PfdeaWarning)
    True
    """


def _cell_value(text: str) -> float:
    """One storage cell as a float; NaN/inf also in the spellings C runtimes print ("-nan(ind)")."""
    try:
        return float(text)
    except ValueError:
        pass
    if _NAN_SPELLINGS.match(text):
        return float("nan")
    m = _INF_SPELLINGS.match(text)
    if m:
        return float("-inf") if m.group(1) == "-" else float("inf")
    raise ValueError(text)


def _header_int(path, header, key, line_of):
    value = header[key]
    try:
        return int(value)
    except ValueError:
        raise InputError(f"{path}, line {line_of[key]}: header {key}={value!r} is not an integer") from None


def read_storage(path) -> pd.DataFrame:
    """Read an OpenSim storage table (``.sto`` / ``.mot``) into a DataFrame, header kept.

    The file is a header (a name line, ``key=value`` lines such as ``inDegrees=yes``,
    ``nRows=``, ``nColumns=``, and any free text) ending with a line ``endheader``, then one line
    of column labels and one line per row.  Cells are separated by tabs (or by runs of blanks
    when the label line holds no tab).  Both column styles of OpenSim 4 are read as they are:
    ``/jointset/<joint>/<coord>/value`` (states files) and plain coordinate names such as
    ``pf_flex_r`` (IK / COMAK tables); :func:`coordinate_values` maps either to coordinate names.

    Parameters
    ----------
    path : str or pathlib.Path

    Returns
    -------
    pandas.DataFrame
        One column per label (``time`` first as in the file), float values in the file's units.
        ``df.attrs`` holds ``path``, ``name`` (the first header line), ``header`` (dict of the
        ``key=value`` lines), ``header_lines`` (every header line), ``in_degrees`` (``True`` /
        ``False`` from ``inDegrees``, ``None`` when the file does not say), ``column_style``
        (``"path"``, ``"plain"`` or ``"mixed"``) and ``warnings`` (list of str, empty when the file
        agrees with itself).  ``NaN`` cells (also written ``-nan(ind)`` etc.) are kept as NaN:
        OpenSim writes them for undefined outputs.

    Raises
    ------
    InputError
        Naming the file and the line: unreadable or empty file, no ``endheader``, no column
        labels, duplicate labels, a row with a different number of cells than labels (ragged),
        a cell that is not a number, ``inDegrees`` other than yes/no, ``nRows`` / ``nColumns``
        that are not integers.

    Warns
    -----
    StorageWarning
        When the header's ``nRows`` or ``nColumns`` disagrees with what the file holds: the rows
        and columns present are read (every row is still checked cell by cell, so a cut-off last
        line is refused as ragged) and the warning, naming the file, the declared and the found
        count, is also kept in ``attrs["warnings"]``.  Genuine files do this: JAM's dynamic-MRI
        body transforms declare ``nRows=48`` and hold 60 rows.

    Examples
    --------
    >>> from pfdea.opensim import read_storage
    >>> from pfdea.paths import knee_geometry_dir
    >>> walk = read_storage(knee_geometry_dir() / "walking_comak_values.sto")
    >>> walk.shape, walk.attrs["in_degrees"], walk.attrs["column_style"]
    ((112, 53), True, 'plain')
    >>> round(float(walk["knee_flex_r"].iloc[0]), 3)
    -3.748
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such storage file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: cannot be read as a text storage file ({err})") from None
    lines = text.splitlines()
    if not any(line.strip() for line in lines):
        raise InputError(f"{path}: file is empty")
    end = next((i for i, line in enumerate(lines) if line.strip().lower() == "endheader"), None)
    if end is None:
        raise InputError(f"{path}: no 'endheader' line; an OpenSim storage file has a header ending with "
                         f"'endheader' before its column labels")
    header_lines = lines[:end]
    header: dict[str, str] = {}
    line_of: dict[str, int] = {}
    name = ""
    for i, line in enumerate(header_lines):
        stripped = line.strip()
        if "=" in stripped:
            key, value = stripped.split("=", 1)
            header[key.strip()] = value.strip()
            line_of[key.strip()] = i + 1
        elif i == 0:
            name = stripped
    in_degrees = None
    if "inDegrees" in header:
        flag = header["inDegrees"].lower()
        if flag not in _YES + _NO:
            raise InputError(f"{path}, line {line_of['inDegrees']}: inDegrees={header['inDegrees']!r}; "
                             f"expected yes or no")
        in_degrees = flag in _YES
    k = end + 1
    while k < len(lines) and not lines[k].strip():
        k += 1
    if k >= len(lines):
        raise InputError(f"{path}: no column labels after 'endheader' (line {end + 1})")
    label_line = lines[k].rstrip()
    tabbed = "\t" in label_line

    def split(line):
        return [c.strip() for c in line.rstrip().split("\t")] if tabbed else line.split()

    labels = split(label_line)
    if any(not lab for lab in labels):
        raise InputError(f"{path}, line {k + 1}: empty column label in {labels}")
    dupes = sorted({lab for lab in labels if labels.count(lab) > 1})
    if dupes:
        raise InputError(f"{path}, line {k + 1}: duplicate column labels {dupes}")
    rows = []
    for j in range(k + 1, len(lines)):
        if not lines[j].strip():
            continue
        cells = split(lines[j])
        if len(cells) != len(labels):
            raise InputError(f"{path}, line {j + 1}: {len(cells)} cells but {len(labels)} column labels "
                             f"(ragged row)")
        try:
            rows.append(np.array(cells, dtype=np.float64))
        except ValueError:
            values = []
            for lab, cell in zip(labels, cells):
                try:
                    values.append(_cell_value(cell))
                except ValueError:
                    raise InputError(f"{path}, line {j + 1}, column {lab!r}: {cell!r} is not a number") from None
            rows.append(np.array(values))
    data = np.vstack(rows) if rows else np.zeros((0, len(labels)))
    notes = []
    for key, found, what in (("nColumns", len(labels), "columns"), ("nRows", len(data), "data rows")):
        if key in header:
            declared = _header_int(path, header, key, line_of)
            if declared != found:
                notes.append(f"{path}, line {line_of[key]}: header {key}={declared} but the file holds {found} "
                             f"{what}; read the {found} {what} present")
    for note in notes:
        warnings.warn(note, StorageWarning, stacklevel=2)
    df = pd.DataFrame(data, columns=labels)
    others = [lab for lab in labels if lab != "time"]
    n_path = sum(lab.startswith("/") for lab in others)
    style = "path" if others and n_path == len(others) else ("plain" if n_path == 0 else "mixed")
    df.attrs.update({"path": str(path), "name": name, "header": header, "header_lines": list(header_lines),
                     "in_degrees": in_degrees, "column_style": style, "warnings": notes})
    return df


_PATH_VALUE = re.compile(r"^/jointset/([^/]+)/([^/]+)/value$")


def coordinate_values(table: pd.DataFrame, model: OsimModel | None = None, angles: str = "stored") -> pd.DataFrame:
    """Coordinate values of a storage table, one column per coordinate name.

    ``/jointset/<joint>/<coord>/value`` columns become ``<coord>`` (speeds and other outputs are
    dropped); plain columns are kept by name.

    Parameters
    ----------
    table : pandas.DataFrame
        From :func:`read_storage`.
    model : OsimModel, optional
        Keep only this model's coordinates, and check that each path-style column names the
        joint that owns the coordinate.
    angles : {"stored", "deg", "rad"}
        ``"stored"``: values as in the file (``attrs["in_degrees"]`` says how angles are stored);
        ``"deg"`` / ``"rad"``: rotational coordinates converted (needs ``model`` and a table whose
        header says ``inDegrees``); translations stay in metres.  ``attrs["in_degrees"]`` of the
        result follows.

    Returns
    -------
    pandas.DataFrame
        ``time`` (when the table has it) and the coordinate columns; attrs copied from ``table``.

    Raises
    ------
    InputError
        Not a DataFrame; a coordinate given twice with different values; a path-style column
        whose joint does not own the coordinate in ``model``.

    Examples
    --------
    >>> import pandas as pd
    >>> from pfdea.opensim import coordinate_values
    >>> t = pd.DataFrame({"time": [0.0], "/jointset/pf_r/pf_flex_r/value": [0.1],
    ...                   "/jointset/pf_r/pf_flex_r/speed": [2.0]})
    >>> coordinate_values(t).columns.tolist()
    ['time', 'pf_flex_r']
    """
    if not isinstance(table, pd.DataFrame):
        raise InputError(f"table: expected a pandas.DataFrame (from read_storage), got {type(table).__name__}")
    if angles not in ("stored", "deg", "rad"):
        raise InputError(f"angles={angles!r}: use 'stored', 'deg' or 'rad'")
    source = table.attrs.get("path", "table")
    convert = None
    if angles != "stored":
        if model is None:
            raise InputError(f"coordinate_values(angles={angles!r}): pass the model (it says which coordinates "
                             f"are angles)")
        stored_deg = _degrees_flag(table, None)
        convert = None if stored_deg == (angles == "deg") else (np.degrees if angles == "deg" else np.radians)
    out: dict[str, np.ndarray] = {}
    for col in table.columns:
        if col == "time":
            continue
        m = _PATH_VALUE.match(str(col))
        if m:
            joint, coord = m.groups()
            if model is not None and coord in model.coordinates and model.coordinates[coord].joint != joint:
                raise InputError(f"{source}: column {col!r} puts {coord!r} in joint {joint!r}, but the model "
                                 f"has it in {model.coordinates[coord].joint!r}")
        elif str(col).startswith("/"):
            continue
        else:
            coord = str(col)
        if model is not None and coord not in model.coordinates:
            continue
        values = table[col].to_numpy(dtype=float)
        if convert is not None and model.coordinates[coord].motion_type == "rotational":
            values = convert(values)
        if coord in out and not np.array_equal(out[coord], values, equal_nan=True):
            raise InputError(f"{source}: coordinate {coord!r} appears in two columns with different values")
        out[coord] = values
    df = pd.DataFrame(out, index=table.index)
    if "time" in table.columns:
        df.insert(0, "time", table["time"].to_numpy(dtype=float))
    df.attrs.update(table.attrs)
    if angles != "stored":
        df.attrs["in_degrees"] = angles == "deg"
    return df


_TRANSFORM_LABEL = re.compile(r"^(.+)_T([1-4])([1-4])$")
_UNIT_TO_MM = {"m": _M_TO_MM, "mm": 1.0}


@dataclass(frozen=True)
class BodyTransforms:
    """Body poses over time, from :func:`read_body_transforms`.

    Attributes
    ----------
    path : str
        The file read.
    time : ndarray, shape (n_frames,)
        The file's ``time`` column as written (the dynamic-MRI files number their frames 1..60 there:
        frame numbers, not seconds).
    poses : dict of str -> ndarray, shape (n_frames, 4, 4)
        Per body, in file order, ``T_ground_body``: body-frame points (mm) to the file's ground
        frame (mm), ``p_ground = T @ p_body``.
    units : str
        The translation units of the file (``"m"`` or ``"mm"``); ``poses`` are in mm either way.
    orthonormality : dict of str -> float
        Per body, the largest ``max |R^T R - I|`` over the frames, as written in the file (before
        any ``orthonormalize``).
    warnings : tuple of str
        The storage warnings of the file (e.g. a header ``nRows`` that disagrees with the rows).
    """

    path: str
    time: np.ndarray
    poses: dict
    units: str = "m"
    orthonormality: dict = field(default_factory=dict)
    warnings: tuple = ()

    @property
    def bodies(self) -> tuple:
        """The bodies, in file order."""
        return tuple(self.poses)

    @property
    def n_frames(self) -> int:
        """Number of frames (rows) read."""
        return len(self.time)

    def __getitem__(self, body: str) -> np.ndarray:
        if body not in self.poses:
            raise InputError(f"{self.path}: no body {body!r}; the file has {list(self.poses)}")
        return self.poses[body]

    def relative(self, to_body: str, from_body: str) -> np.ndarray:
        """``T_<to_body>_<from_body>`` per frame (mm): ``inv(T_ground_to) @ T_ground_from``.

        Examples
        --------
        >>> import warnings
        >>> from pfdea.datasets import data_path
        >>> with warnings.catch_warnings():
        ...     warnings.simplefilter("ignore")          # the genuine header says nRows=48
        ...     poses = read_body_transforms(data_path("jam_dynamic_mri", "passive_body_transformations.sto"))
        >>> T_femur_patella = poses.relative("femur_distal_r", "patella_r")
        >>> T_femur_patella.shape, round(float(np.linalg.norm(T_femur_patella[0, :3, 3])), 1)
        ((60, 4, 4), 54.6)
        """
        T_g_to, T_g_from = self[to_body], self[from_body]
        R = np.swapaxes(T_g_to[:, :3, :3], 1, 2)
        out = np.zeros_like(T_g_from)
        out[:, :3, :3] = R @ T_g_from[:, :3, :3]
        out[:, :3, 3] = np.einsum("nij,nj->ni", R, T_g_from[:, :3, 3] - T_g_to[:, :3, 3])
        out[:, 3, 3] = 1.0
        return out


def read_body_transforms(path, units: str = "m", tol: float = 1e-5, orthonormalize: bool = False) -> BodyTransforms:
    """Read a table of 4x4 body poses (``<body>_T11`` .. ``<body>_T44`` columns) into mm transforms.

    The table is an OpenSim storage file (read with :func:`read_storage`, so a header ``nRows``
    that disagrees with the rows present gives a :class:`StorageWarning`, kept in ``warnings``)
    with a ``time`` column and, per body, sixteen columns ``<body>_T<m><n>``: the element of row
    ``m``, column ``n`` of the body's 4x4 homogeneous transform (row-major, 1-based), as OpenSim
    JAM's ``JointMechanicsTool`` writes them (``write_transforms_file``) and reads them
    (``input_transforms_file``).  JAM's dynamic-MRI files (``pfdea/data/jam_dynamic_mri``) are such
    tables for ``femur_distal_r``, ``tibia_proximal_r`` and ``patella_r``.

    Frame convention: each transform is ``T_ground_body`` (column vectors, ``p_ground = T @ p_body``):
    it maps points given in the body's frame (the frame of that body in the ``.osim`` model, where its
    meshes are) into the ground frame of the file.  The files do not say it themselves; this reading is
    JAM's: ``JointMechanicsTool`` documents ``input_transforms_file`` as "the 4 x 4 transformation
    matrices for each body in the ground reference frame" and poses the model by giving each body a
    ground joint whose rotation is ``R[m, n] = <body>_T<m+1><n+1>`` and whose translation is
    ``<body>_T14, _T24, _T34`` (metres).  The data agree: the last row is ``0 0 0 1`` and the
    translations (about 0.1 m) are where a body origin lies in an image volume, not offsets between
    bones.  For the dynamic-MRI files ground is the scanner (image) frame, which is not fixed to any
    bone (the femur moves in it); use :meth:`BodyTransforms.relative` for one bone in another's frame.

    Parameters
    ----------
    path : str or pathlib.Path
    units : {"m", "mm"}
        Units of the translations ``T14, T24, T34`` in the file (OpenSim files are in metres).
    tol : float
        Tolerance on ``max |R^T R - I|`` and on the last row (``pfdea._checks.rigid_problem``).  The
        default, 1e-5, admits the genuine dynamic-MRI files, whose rotations are orthonormal to
        3.7e-6 (tibia) as written.
    orthonormalize : bool
        ``False`` (default): the rotations are returned as written.  ``True``: after the check, each
        rotation is replaced by the nearest rotation (SVD), so that the poses, and products of them
        (:meth:`BodyTransforms.relative`), pass pfdea's 1e-6 rigidity checks (e.g.
        :meth:`pfdea.jam.ContactModel.solve` with ``T=``); ``orthonormality`` still reports the file's values.

    Returns
    -------
    BodyTransforms
        ``time``, ``poses`` (body -> (n_frames, 4, 4) ``T_ground_body`` in mm), ``orthonormality``,
        ``warnings``.

    Raises
    ------
    InputError
        Everything :func:`read_storage` refuses (ragged rows, cells that are not numbers, ...), and,
        naming the file: no ``time`` column, no rows, a column that is not ``<body>_T<m><n>``, a body
        missing some of its sixteen columns, ``units`` other than m/mm, or a transform that is not
        rigid (the body, the frame index and its time, and what is wrong).

    Examples
    --------
    >>> from pfdea.datasets import data_path
    >>> from pfdea.opensim import read_body_transforms
    >>> import warnings
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")          # the genuine header says nRows=48
    ...     poses = read_body_transforms(data_path("jam_dynamic_mri", "passive_body_transformations.sto"))
    >>> poses.bodies, poses.n_frames
    (('femur_distal_r', 'tibia_proximal_r', 'patella_r'), 60)
    >>> poses.warnings[0].split(": ", 1)[1]
    'header nRows=48 but the file holds 60 data rows; read the 60 data rows present'
    >>> poses["patella_r"][0, :3, 3].round(1).tolist()     # T_ground_patella_r, mm
    [74.1, 106.6, 110.7]
    """
    if units not in _UNIT_TO_MM:
        raise InputError(f"units={units!r}: use 'm' or 'mm' (the units of the file's translations)")
    tol = _checks.finite_number(tol, "tol", positive=True)
    table = read_storage(path)
    where = table.attrs["path"]
    if "time" not in table.columns:
        raise InputError(f"{where}: no 'time' column; a body-transform table has 'time' and <body>_T11 .. _T44")
    if len(table) == 0:
        raise InputError(f"{where}: no data rows")
    columns: dict[str, dict] = {}
    for col in table.columns:
        if col == "time":
            continue
        m = _TRANSFORM_LABEL.match(str(col))
        if m is None:
            raise InputError(f"{where}: column {col!r} is not a body-transform column (<body>_T<m><n>, m, n in 1..4)")
        body, i, j = m.group(1), int(m.group(2)) - 1, int(m.group(3)) - 1
        columns.setdefault(body, {})[(i, j)] = col
    if not columns:
        raise InputError(f"{where}: no <body>_T<m><n> columns")
    scale = _UNIT_TO_MM[units]
    time = table["time"].to_numpy(dtype=float)
    poses, ortho = {}, {}
    for body, cells in columns.items():
        missing = [f"{body}_T{i + 1}{j + 1}" for i in range(4) for j in range(4) if (i, j) not in cells]
        if missing:
            raise InputError(f"{where}: body {body!r} lacks columns {missing}")
        T = np.empty((len(table), 4, 4))
        for (i, j), col in cells.items():
            T[:, i, j] = table[col].to_numpy(dtype=float)
        try:
            _checks.rigid_stack(T, f"{where}: body {body!r}", tol)
        except InputError:                            # say which frame, at what time, and what is wrong
            bad = [(k, p) for k in range(len(T)) if (p := _checks.rigid_problem(T[k], tol)) is not None]
            k, problem = bad[0]
            more = f"; {len(bad) - 1} more frames of this body are not" if len(bad) > 1 else ""
            raise InputError(f"{where}: body {body!r}, frame {k} (time {time[k]:g}) is not a rigid transform: "
                             f"{problem}{more}") from None
        R = T[:, :3, :3]
        ortho[body] = float(np.max(np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3))))
        if orthonormalize:
            U, _, Vt = np.linalg.svd(R)
            T[:, :3, :3] = U @ Vt                     # det +1: the check above refused reflections
        T[:, :3, 3] *= scale
        poses[body] = T
    return BodyTransforms(path=where, time=time, poses=poses, units=units, orthonormality=ortho,
                          warnings=tuple(table.attrs["warnings"]))


# ================================================================================================
# model (.osim)
# ================================================================================================
class _Function:
    """A TransformAxis function of coordinate values (arrays broadcast over frames)."""

    kind = "function"

    def __call__(self, args, where):  # pragma: no cover - abstract
        raise NotImplementedError


@dataclass(frozen=True)
class _Constant(_Function):
    value: float
    kind: str = "Constant"

    def __call__(self, args, where):
        return np.full(np.shape(args[0]) if args else (), self.value, dtype=float)


@dataclass(frozen=True)
class _Linear(_Function):
    slope: float
    intercept: float
    kind: str = "LinearFunction"

    def __call__(self, args, where):
        if len(args) != 1:
            raise InputError(f"{where}: LinearFunction takes one coordinate, the axis lists {len(args)}")
        return self.slope * np.asarray(args[0], dtype=float) + self.intercept


@dataclass(frozen=True)
class _Multiplier(_Function):
    inner: _Function
    scale: float
    kind: str = "MultiplierFunction"

    def __call__(self, args, where):
        return self.scale * self.inner(args, where)


@dataclass(frozen=True)
class _Unsupported(_Function):
    kind: str

    def __call__(self, args, where):
        raise InputError(f"{where}: function type {self.kind} is not supported by pfdea.opensim "
                         f"(supported: LinearFunction, Constant, MultiplierFunction)")


def _floats(text, n, where):
    try:
        values = [float(v) for v in (text or "").split()]
    except ValueError:
        raise InputError(f"{where}: {text!r} is not a list of numbers") from None
    if n is not None and len(values) != n:
        raise InputError(f"{where}: expected {n} numbers, got {text!r}")
    if not all(math.isfinite(v) for v in values):
        raise InputError(f"{where}: non-finite value in {text!r}")
    return values


def _parse_function(elem, where) -> _Function:
    if elem.tag == "function":  # OpenSim 3 style wrapper
        children = list(elem)
        if len(children) != 1:
            raise InputError(f"{where}: <function> should hold exactly one function element")
        elem = children[0]
    if elem.tag == "Constant":
        return _Constant(_floats(elem.findtext("value"), 1, f"{where} Constant value")[0])
    if elem.tag == "LinearFunction":
        a, b = _floats(elem.findtext("coefficients"), 2, f"{where} LinearFunction coefficients")
        return _Linear(a, b)
    if elem.tag == "MultiplierFunction":
        inner = elem.find("function")
        if inner is None or len(list(inner)) != 1:
            raise InputError(f"{where}: MultiplierFunction without its inner <function>")
        scale = _floats(elem.findtext("scale", "1"), 1, f"{where} MultiplierFunction scale")[0]
        return _Multiplier(_parse_function(next(iter(inner)), where), scale)
    return _Unsupported(elem.tag)


@dataclass(frozen=True)
class TransformAxis:
    """One of a CustomJoint's six spatial axes: ``value = function(coordinates)`` about/along ``axis``.

    Attributes
    ----------
    name : str
        ``rotation1``..``rotation3``, ``translation1``..``translation3``.
    axis : (3,) numpy.ndarray
        Unit axis (rotations: in the frame rotated by the previous rotations; translations: in
        the parent offset frame).
    coordinates : tuple of str
        Coordinates the function takes (empty for a constant axis).
    function_kind : str
        ``LinearFunction``, ``Constant``, ``MultiplierFunction`` or the unsupported type's name.
    """

    name: str
    axis: np.ndarray
    coordinates: tuple
    function: _Function = field(repr=False)

    @property
    def function_kind(self) -> str:
        return self.function.kind

    @property
    def is_rotation(self) -> bool:
        return self.name.startswith("rotation")


@dataclass(frozen=True)
class OffsetFrame:
    """A ``PhysicalOffsetFrame``: ``T_parent_frame`` from a translation (mm) and body-fixed XYZ angles (rad)."""

    name: str
    parent: str
    translation_mm: np.ndarray
    orientation_rad: np.ndarray

    @property
    def T_parent_frame(self) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = _body_xyz(self.orientation_rad)
        T[:3, 3] = self.translation_mm
        return T


@dataclass(frozen=True)
class Coordinate:
    """A generalized coordinate of a joint.

    ``motion_type`` is ``"rotational"`` (only in rotation axes: an angle, radians or degrees as the
    storage says), ``"translational"`` (only in translation axes: metres), ``"coupled"`` (both:
    never converted, as OpenSim does) or ``"unused"``.
    """

    name: str
    joint: str
    default_value: float
    range: tuple
    motion_type: str
    locked: bool
    clamped: bool


@dataclass(frozen=True)
class Joint:
    """A joint of the model.

    Attributes
    ----------
    name, kind : str
        ``kind`` is the XML element (``CustomJoint``, ``WeldJoint``, ``PinJoint``, ``SliderJoint``,
        or another type, which :func:`joint_transform` refuses).
    parent_frame, child_frame : str
        The socket paths as written (a body such as ``/bodyset/femur_distal_r``, ``/ground``, or an
        offset frame of this joint by name).
    parent_body, child_body : str
        The bodies those frames are attached to (``ground`` for the ground).
    frames : dict of str -> OffsetFrame
        The joint's own offset frames.
    axes : tuple of TransformAxis
        Six for a CustomJoint, empty otherwise.
    coordinates : tuple of str
        The joint's coordinates in file order.
    """

    name: str
    kind: str
    parent_frame: str
    child_frame: str
    parent_body: str
    child_body: str
    frames: dict
    axes: tuple
    coordinates: tuple
    reverse: bool = False


@dataclass(frozen=True)
class Component:
    """A model component pfdea reads but does not interpret here: its XML type, name and properties.

    ``properties`` maps each child element that holds text (a property such as ``<mesh_file>`` or
    ``<elastic_modulus>``) to its stripped text, as written in the file (SI units).  Contact
    geometry and contact forces are kept this way; :mod:`pfdea.jam` turns JAM's into settings.
    """

    kind: str
    name: str
    properties: Mapping = field(repr=False)


@dataclass(frozen=True)
class OsimModel:
    """What pfdea reads from a ``.osim`` file (see :func:`read_model`)."""

    path: str
    name: str
    bodies: tuple
    joints: dict
    coordinates: dict
    contact_meshes: dict = field(repr=False)
    contact_forces: dict = field(repr=False)

    def joint_of_body(self, body: str) -> Joint | None:
        """The joint whose child is ``body`` (``None`` for the ground)."""
        for joint in self.joints.values():
            if joint.child_body == body:
                return joint
        return None

    def default_coordinates(self) -> dict:
        """Every coordinate's ``default_value`` (SI units: rad, m)."""
        return {name: c.default_value for name, c in self.coordinates.items()}


def _body_xyz(angles) -> np.ndarray:
    """Body-fixed X-Y-Z Euler angles (rad) -> rotation matrix ``Rx(a) Ry(b) Rz(c)``."""
    out = np.eye(3)
    for axis, angle in zip(np.eye(3), angles):
        out = out @ _rodrigues(axis, np.asarray(angle, dtype=float))
    return out


def _rodrigues(unit_axis, angles) -> np.ndarray:
    """Rotation matrices about a unit axis, broadcast over ``angles`` (shape ``angles.shape + (3, 3)``)."""
    k = np.asarray(unit_axis, dtype=float)
    th = np.asarray(angles, dtype=float)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    s, c = np.sin(th)[..., None, None], np.cos(th)[..., None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def _bool(text, where):
    flag = (text or "").strip().lower()
    if flag in _YES:
        return True
    if flag in _NO or flag == "":
        return False
    raise InputError(f"{where}: {text!r} is not true/false")


def _vec3(elem, tag, where, default=None):
    text = elem.findtext(tag)
    if text is None:
        if default is None:
            raise InputError(f"{where}: missing <{tag}>")
        return np.asarray(default, dtype=float)
    return np.asarray(_floats(text, 3, f"{where} <{tag}>"))


def _number(elem, tag, where, default=None):
    text = elem.findtext(tag)
    if text is None:
        if default is None:
            raise InputError(f"{where}: missing <{tag}>")
        return float(default)
    return _floats(text, 1, f"{where} <{tag}>")[0]


def _objects(model_elem, set_tag):
    found = model_elem.find(f"{set_tag}/objects")
    return list(found) if found is not None else []


def _socket_body(ref: str, frames: dict, where: str, depth: int = 0) -> tuple[str, np.ndarray]:
    """(body name, T_body_frame in mm) of a socket path inside one joint."""
    if depth > 16:
        raise InputError(f"{where}: offset frames nest too deep (a cycle?)")
    ref = ref.strip()
    if ref in ("/ground", "ground"):
        return "ground", np.eye(4)
    if ref.startswith("/bodyset/") and ref.count("/") == 2:
        return ref.split("/")[2], np.eye(4)
    if "/" not in ref and ref in frames:
        frame = frames[ref]
        body, T = _socket_body(frame.parent, frames, where, depth + 1)
        return body, T @ frame.T_parent_frame
    raise InputError(f"{where}: frame {ref!r} is not a body (/bodyset/<name>), the ground or an offset frame "
                     f"of this joint; pfdea.opensim does not resolve other frame paths")


def _is_contact_force(tag: str) -> bool:
    """Is a ForceSet entry a contact force (JAM's or another formulation)?"""
    return "Contact" in tag or tag in ("ElasticFoundationForce", "HuntCrossleyForce")


def _component(elem) -> Component:
    props = {child.tag: (child.text or "").strip() for child in elem if len(child) == 0}
    return Component(kind=elem.tag, name=elem.get("name") or "", properties=props)


def read_model(path) -> OsimModel:
    """Read the bodies, joints, coordinates and contact definitions of an OpenSim ``.osim`` file.

    Parsed with :mod:`xml.etree.ElementTree`; nothing in the file is evaluated or executed.  Joints
    of any type are listed; their offset frames and (CustomJoint) ``SpatialTransform`` axes and
    functions are read now, and an unsupported function type is reported only when a transform
    needs it (:func:`joint_transform`).  Lengths are converted to mm.  Contact geometry (every
    ``ContactGeometrySet`` entry) and contact forces (``ForceSet`` entries whose type names a
    contact, e.g. ``Smith2018ArticularContactForce``) are kept as :class:`Component` records in
    ``contact_meshes`` / ``contact_forces``; :func:`pfdea.jam.contact_settings` reads JAM's.

    Parameters
    ----------
    path : str or pathlib.Path or OsimModel
        The ``.osim`` file; a model already read is returned as it is, so that every function taking
        a model takes either.

    Returns
    -------
    OsimModel

    Raises
    ------
    InputError
        Neither a path nor an OsimModel, a missing or unparsable file, no ``<Model>``, a joint whose socket frames cannot be resolved,
        malformed numbers.

    Examples
    --------
    >>> from pfdea.opensim import read_model
    >>> from pfdea.paths import knee_geometry_dir
    >>> m = read_model(knee_geometry_dir() / "lenhart2015.osim")
    >>> j = m.joints["pf_r"]
    >>> j.parent_body, j.child_body, [a.name for a in j.axes][:3]
    ('femur_distal_r', 'patella_r', ['rotation1', 'rotation2', 'rotation3'])
    >>> m.coordinates["pf_flex_r"].motion_type, m.coordinates["pf_tx_r"].motion_type
    ('rotational', 'translational')
    """
    if isinstance(path, OsimModel):
        return path
    if not isinstance(path, (str, Path)):
        raise InputError(f"model: expected an OsimModel (read_model) or a path to a .osim file, "
                         f"got {type(path).__name__}")
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such model file")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        raise InputError(f"{path}: not a well-formed XML model file ({err})") from None
    model_elem = root if root.tag == "Model" else root.find("Model")
    if model_elem is None:
        raise InputError(f"{path}: no <Model> element (not an OpenSim model file)")
    where_model = str(path)
    bodies = tuple(b.get("name") for b in _objects(model_elem, "BodySet"))

    joints: dict[str, Joint] = {}
    coords: dict[str, Coordinate] = {}
    for elem in _objects(model_elem, "JointSet"):
        name = elem.get("name")
        where = f"{where_model}: joint {name!r}"
        frames = {}
        frames_elem = elem.find("frames")
        for fe in (list(frames_elem) if frames_elem is not None else []):
            fname = fe.get("name")
            frames[fname] = OffsetFrame(
                name=fname, parent=(fe.findtext("socket_parent") or "").strip(),
                translation_mm=_M_TO_MM * _vec3(fe, "translation", f"{where} frame {fname!r}", (0, 0, 0)),
                orientation_rad=_vec3(fe, "orientation", f"{where} frame {fname!r}", (0, 0, 0)))
        parent_ref = (elem.findtext("socket_parent_frame") or "").strip()
        child_ref = (elem.findtext("socket_child_frame") or "").strip()
        if not parent_ref or not child_ref:
            raise InputError(f"{where}: missing socket_parent_frame / socket_child_frame")
        parent_body = _socket_body(parent_ref, frames, where)[0]
        child_body = _socket_body(child_ref, frames, where)[0]
        coord_names = []
        ce = elem.find("coordinates")
        for c in (list(ce) if ce is not None else []):
            coord_names.append(c.get("name"))
        axes = []
        st = elem.find("SpatialTransform")
        if st is not None:
            for ax in st.findall("TransformAxis"):
                aname = ax.get("name")
                awhere = f"{where} {aname}"
                vec = _vec3(ax, "axis", awhere)
                norm = float(np.linalg.norm(vec))
                if norm < 1e-12:
                    raise InputError(f"{awhere}: zero-length axis")
                used = tuple((ax.findtext("coordinates") or "").split())
                fn_elem = next((ch for ch in ax if ch.tag not in ("coordinates", "axis")), None)
                if fn_elem is None:
                    function = _Constant(0.0) if not used else _Unsupported("missing function")
                else:
                    function = _parse_function(fn_elem, awhere)
                axes.append(TransformAxis(aname, vec / norm, used, function))
            order = [a.name for a in axes]
            expected = ["rotation1", "rotation2", "rotation3", "translation1", "translation2", "translation3"]
            if order != expected:
                raise InputError(f"{where}: SpatialTransform axes {order}; expected {expected}")
        joint = Joint(name=name, kind=elem.tag, parent_frame=parent_ref, child_frame=child_ref,
                      parent_body=parent_body, child_body=child_body, frames=frames, axes=tuple(axes),
                      coordinates=tuple(coord_names), reverse=_bool(elem.findtext("reverse"), f"{where} reverse"))
        joints[name] = joint
        for c in (list(ce) if ce is not None else []):
            cname = c.get("name")
            cwhere = f"{where} coordinate {cname!r}"
            if joint.kind == "CustomJoint":
                rot = any(cname in a.coordinates for a in axes if a.is_rotation)
                tra = any(cname in a.coordinates for a in axes if not a.is_rotation)
                motion = {(True, False): "rotational", (False, True): "translational",
                          (True, True): "coupled", (False, False): "unused"}[(rot, tra)]
            elif joint.kind == "PinJoint":
                motion = "rotational"
            elif joint.kind == "SliderJoint":
                motion = "translational"
            else:
                motion = (c.findtext("motion_type") or "unknown").strip().lower()
            rng = tuple(_floats(c.findtext("range") or "0 0", 2, f"{cwhere} range"))
            if cname in coords:
                raise InputError(f"{where}: coordinate {cname!r} also belongs to joint {coords[cname].joint!r}")
            coords[cname] = Coordinate(name=cname, joint=name, default_value=_number(c, "default_value", cwhere, 0.0),
                                       range=rng, motion_type=motion,
                                       locked=_bool(c.findtext("locked"), f"{cwhere} locked"),
                                       clamped=_bool(c.findtext("clamped"), f"{cwhere} clamped"))

    meshes = {elem.get("name"): _component(elem) for elem in _objects(model_elem, "ContactGeometrySet")}
    forces = {elem.get("name"): _component(elem) for elem in _objects(model_elem, "ForceSet")
              if _is_contact_force(elem.tag)}
    return OsimModel(path=str(path), name=model_elem.get("name") or "", bodies=bodies, joints=joints,
                     coordinates=coords, contact_meshes=meshes, contact_forces=forces)


# ================================================================================================
# poses
# ================================================================================================
def _lookup(coords, name, model, joint):
    """Values of coordinate ``name`` from a mapping / Series / DataFrame, either column style."""
    for key in (name, f"/jointset/{joint}/{name}/value"):
        if isinstance(coords, pd.DataFrame):
            if key in coords.columns:
                return coords[key].to_numpy(dtype=float)
        elif key in coords:
            return np.asarray(coords[key], dtype=float)
    return None


def _degrees_flag(coords, in_degrees):
    if in_degrees is not None:
        if not isinstance(in_degrees, (bool, np.bool_)):
            raise InputError(f"in_degrees={in_degrees!r}: use True, False or None")
        return bool(in_degrees)
    attrs = getattr(coords, "attrs", None)
    if isinstance(attrs, dict) and "in_degrees" in attrs:
        flag = attrs["in_degrees"]
        if flag is None:
            raise InputError(f"{attrs.get('path', 'coords')}: the storage does not say whether its angles are in "
                             f"degrees (no inDegrees in its header); pass in_degrees=True or False")
        return bool(flag)
    return False


def _joint_values(model: OsimModel, joint: Joint, coords, degrees: bool) -> dict:
    """Coordinate name -> values (SI: rad, m) for the joint's coordinates."""
    out = {}
    missing = []
    for name in joint.coordinates:
        if coords is None:
            values = np.asarray(model.coordinates[name].default_value, dtype=float)
        else:
            values = _lookup(coords, name, model, joint.name)
            if values is None:
                missing.append(name)
                continue
            if degrees and model.coordinates[name].motion_type == "rotational":
                values = np.radians(values)
        if not np.isfinite(values).all():
            raise InputError(f"joint {joint.name!r}: coordinate {name!r} has NaN or infinite values")
        out[name] = values
    if missing:
        raise InputError(f"joint {joint.name!r}: no value given for coordinate(s) {missing} "
                         f"(pass coords=None for the model's default pose)")
    return out


def _joint_transform(model: OsimModel, joint: Joint, coords, degrees: bool) -> np.ndarray:
    """(..., 4, 4) T_parentbody_childbody for one joint; the leading shape follows the coordinate arrays."""
    if joint.reverse:
        raise InputError(f"joint {joint.name!r}: reverse joints are not supported")
    values = _joint_values(model, joint, coords, degrees)
    shape = np.broadcast_shapes(*[np.shape(v) for v in values.values()]) if values else ()
    X = np.broadcast_to(np.eye(4), shape + (4, 4)).copy()
    if joint.kind == "CustomJoint":
        R = np.broadcast_to(np.eye(3), shape + (3, 3)).copy()
        p = np.zeros(shape + (3,))
        for ax in joint.axes:
            where = f"{model.path}: joint {joint.name!r} {ax.name}"
            unknown = [c for c in ax.coordinates if c not in values]
            if unknown:
                raise InputError(f"{where}: uses coordinate(s) {unknown} that the joint does not define")
            args = [np.broadcast_to(values[c], shape) for c in ax.coordinates]
            if not args:
                args = [np.zeros(shape)]
            q = np.broadcast_to(ax.function(args, where), shape)
            if ax.is_rotation:
                R = R @ _rodrigues(ax.axis, q)
            else:
                p = p + _M_TO_MM * q[..., None] * ax.axis
        X[..., :3, :3] = R
        X[..., :3, 3] = p
    elif joint.kind == "PinJoint":
        (q,) = values.values()
        X[..., :3, :3] = _rodrigues([0.0, 0.0, 1.0], np.broadcast_to(q, shape))
    elif joint.kind == "SliderJoint":
        (q,) = values.values()
        X[..., 0, 3] = _M_TO_MM * np.broadcast_to(q, shape)
    elif joint.kind != "WeldJoint":
        raise InputError(f"{model.path}: joint {joint.name!r} is a {joint.kind}; pfdea.opensim rebuilds "
                         f"CustomJoint, WeldJoint, PinJoint and SliderJoint poses only")
    where = f"{model.path}: joint {joint.name!r}"
    _, T_pb_F = _socket_body(joint.parent_frame, joint.frames, where)
    _, T_cb_M = _socket_body(joint.child_frame, joint.frames, where)
    return T_pb_F @ X @ _invert(T_cb_M)


def _invert(T):
    out = np.array(T, dtype=float, copy=True)
    R = np.swapaxes(T[..., :3, :3], -1, -2)
    out[..., :3, :3] = R
    out[..., :3, 3] = -(R @ T[..., :3, 3, None])[..., 0]
    return out


def _coords_arg(coords):
    if coords is None or isinstance(coords, (Mapping, pd.Series, pd.DataFrame)):
        return coords
    raise InputError(f"coords: expected a mapping of coordinate values, a pandas Series/DataFrame or None, "
                     f"got {type(coords).__name__}")


def joint_transform(model, joint: str, coords=None, in_degrees: bool | None = None) -> np.ndarray:
    """``T_parent_child`` (mm) of one joint: child-body points into the parent-body frame.

    Parameters
    ----------
    model : OsimModel or path
    joint : str
        Joint name, e.g. ``"pf_r"``.
    coords : mapping, pandas.Series, pandas.DataFrame or None
        Coordinate values in the storage's units (translations in m; angles in rad, or deg when
        ``in_degrees``), keyed by coordinate name or ``/jointset/<joint>/<coord>/value``.  A
        DataFrame (e.g. :func:`read_storage`) gives one transform per row.  ``None``: the model's
        default pose (each coordinate's ``default_value``).  Every coordinate of the joint must be
        given (no silent defaults).
    in_degrees : bool, optional
        Are rotational coordinates in degrees?  Default: ``coords.attrs["in_degrees"]`` (what the
        storage header says) for a table or row from :func:`read_storage`, else ``False`` (radians,
        OpenSim's internal unit).  Translational and coupled coordinates are never converted.

    Returns
    -------
    numpy.ndarray
        (4, 4), or (n, 4, 4) for a DataFrame of n rows.

    Raises
    ------
    InputError
        Unknown joint, a missing or non-finite coordinate, an unsupported joint type or transform
        function (anything other than LinearFunction, Constant, MultiplierFunction), a storage
        that does not say whether its angles are in degrees.

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.opensim import read_model, joint_transform
    >>> from pfdea.paths import knee_geometry_dir
    >>> m = read_model(knee_geometry_dir() / "lenhart2015.osim")
    >>> T = joint_transform(m, "pf_r", {"pf_flex_r": 90, "pf_rot_r": 0, "pf_tilt_r": 0,
    ...                                 "pf_tx_r": 0, "pf_ty_r": 0, "pf_tz_r": 0}, in_degrees=True)
    >>> np.round(T[:3, :3] @ [1.0, 0, 0], 6).tolist()   # flexion: -1 x pf_flex_r about z
    [0.0, -1.0, 0.0]
    """
    model = read_model(model)
    if joint not in model.joints:
        raise InputError(f"{model.path}: no joint named {joint!r}")
    coords = _coords_arg(coords)
    degrees = _degrees_flag(coords, in_degrees) if coords is not None else False
    T = _joint_transform(model, model.joints[joint], coords, degrees)
    if isinstance(coords, pd.DataFrame):
        T = np.broadcast_to(T, (len(coords), 4, 4)).copy()
    return T


def _chain_to_ground(model: OsimModel, body: str) -> list:
    chain, seen = [], set()
    while body != "ground":
        joint = model.joint_of_body(body)
        if joint is None:
            raise InputError(f"{model.path}: body {body!r} is not the child of any joint")
        if body in seen:
            raise InputError(f"{model.path}: the joints form a loop at body {body!r}")
        seen.add(body)
        chain.append(joint)
        body = joint.parent_body
    return chain


def body_transform(model, to_body: str, from_body: str, coords=None, in_degrees: bool | None = None) -> np.ndarray:
    """``T_to_from`` (mm) between two bodies of the model, through the joints that link them.

    Only the joints on the path between the two bodies are evaluated, so only their coordinates are
    needed.  Arguments as :func:`joint_transform`.

    Examples
    --------
    >>> import numpy as np
    >>> from pfdea.opensim import read_model, body_transform, joint_transform
    >>> from pfdea.paths import knee_geometry_dir
    >>> m = read_model(knee_geometry_dir() / "lenhart2015.osim")
    >>> T = body_transform(m, "patella_r", "femur_distal_r")          # default pose
    >>> bool(np.allclose(T @ joint_transform(m, "pf_r"), np.eye(4)))
    True
    """
    model = read_model(model)
    for b in (to_body, from_body):
        if b != "ground" and b not in model.bodies:
            raise InputError(f"{model.path}: no body named {b!r}")
    coords = _coords_arg(coords)
    degrees = _degrees_flag(coords, in_degrees) if coords is not None else False
    up_to, up_from = _chain_to_ground(model, to_body), _chain_to_ground(model, from_body)
    # lowest common ancestor: the first body on from's chain that is also on to's chain
    bodies_to = [to_body] + [j.parent_body for j in up_to]
    bodies_from = [from_body] + [j.parent_body for j in up_from]
    lca = next(b for b in bodies_from if b in bodies_to)
    n = len(coords) if isinstance(coords, pd.DataFrame) else None

    def down(chain, bodies):
        T = np.eye(4) if n is None else np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
        for joint, child in zip(chain, bodies):
            if child == lca:
                break
            T = _joint_transform(model, joint, coords, degrees) @ T
        return T

    T_lca_from = down(up_from, bodies_from)
    T_lca_to = down(up_to, bodies_to)
    return _invert(T_lca_to) @ T_lca_from
