"""The data layout: the one module that knows where every input file of a study lives.

Every reader of a specimen, position, trial or cohort folder is here, so that the aims, the batch
runner and users' own scripts read ``data/raw`` the same way, and the phantom generator
(:mod:`pfdea.synth`) writes exactly what is read here (docs/architecture.md, "Data layout")::

    specimens/<id>/specimen.json              side, age, medial facet width fraction, notes, [film]
    specimens/<id>/{femur,patella}_{bone,cartilage}.{stl,ply,obj}   [tibia_bone]
    specimens/<id>/landmarks.json  blocks_mr.csv
    specimens/<id>/positions/<flexion>_<alignment>/trial_<k>/{digitizer.csv, pressure.csv}
    cohort/subjects.csv   cohort/<id>/{mr,ct}/*.stl   cohort/<id>/landmarks_{mr,ct}.json
    cohort/<id>/dsx/trial_<k>.csv   cohort/<id>/dsx/events.json

Readers never substitute one file for another: a missing file is an
:class:`~pfdea.errors.InputError` that names it.

Examples
--------
>>> from pfdea.layout import parse_position, position_name
>>> parse_position("15_ir5"), position_name(0, "neutral")
((15, 'ir5'), '0_neutral')
"""
from __future__ import annotations

import json
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from pfdea import _checks
from pfdea.errors import InputError, PfdeaWarning

__all__ = [
    "MESH_SUFFIXES", "ALIGNMENTS", "GROUPS", "BODIES", "FilmPlacement", "Specimen",
    "read_json", "read_severity", "read_symptom_rule", "find_mesh", "read_points", "specimen_dir", "read_specimen", "position_name", "parse_position",
    "position_sort_key", "positions", "trial_folders", "trial_folder", "trial_number", "read_trial_inputs",
    "cohort_dir", "read_subjects", "select_subjects", "read_dsx_trial", "read_events", "read_landmarks", "read_truth",
    "LayoutWarning",
]

#: Mesh file suffixes accepted wherever the layout names a mesh, in the order they are looked for.
MESH_SUFFIXES = (".stl", ".ply", ".obj")
#: Alignment part of a position folder name ``<flexion>_<alignment>``.
ALIGNMENTS = ("neutral", "ir5", "er5", "varus5", "valgus5")
#: Cohort groups (``subjects.csv`` ``group``, case-insensitive on reading).
GROUPS = ("control", "oa")
#: Bodies tracked by the biplane X-ray (DSX) trials.
BODIES = ("femur", "patella")
_MATRIX_COLUMNS = [f"t{i}{j}" for i in range(4) for j in range(4)]
_POSITION = re.compile(r"(-?\d+)_([a-z0-9]+)")
_TRIAL = re.compile(r"trial_(\d+)")


# ------------------------------------------------------------------------------------- files
def read_json(path) -> dict:
    """A JSON file as a dict; a missing or malformed file is an error naming it.

    Examples
    --------
    >>> read_json("/nonexistent.json")   # doctest: +IGNORE_EXCEPTION_DETAIL
    Traceback (most recent call last):
    pfdea.errors.InputError: /nonexistent.json: required file is missing
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: required file is missing")
    try:
        out = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(out, dict):
        raise InputError(f"{path}: expected a JSON object, got {type(out).__name__}")
    return out


def _read_csv(path: Path, missing: str | None = "required file is missing", **kwargs) -> pd.DataFrame:
    """``pandas.read_csv(path, **kwargs)``; a missing file (message ``missing``; ``None``: left to the
    reader) or one pandas cannot parse is an :class:`~pfdea.errors.InputError` naming the file."""
    if missing is not None and not path.is_file():
        raise InputError(f"{path}: {missing}")
    try:
        return pd.read_csv(path, **kwargs)
    except Exception as err:
        raise InputError(f"{path}: cannot read CSV ({err})") from err


def find_mesh(folder, name: str, required: bool = True) -> Path | None:
    """The mesh file ``<folder>/<name>`` with one of :data:`MESH_SUFFIXES` (STL, PLY or OBJ).

    Raises when none exists (and ``required``) or when two formats of the same mesh exist.

    Examples
    --------
    >>> find_mesh("/nonexistent", "femur_bone", required=False) is None
    True
    """
    folder = Path(folder)
    found = [folder / f"{name}{s}" for s in MESH_SUFFIXES if (folder / f"{name}{s}").is_file()]
    if len(found) > 1:
        raise InputError(f"{folder}: {name} exists in several formats ({[p.name for p in found]}); keep one")
    if not found:
        if required:
            raise InputError(f"{folder / name}.stl: required mesh file is missing (STL, PLY or OBJ)")
        return None
    return found[0]


def read_points(path) -> pd.DataFrame:
    """Read a ``body,face,x,y,z`` point file (``blocks_mr.csv`` or ``digitizer.csv``).

    Examples
    --------
    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "d.csv")
    >>> _ = open(p, "w").write("body,face,x,y,z\\nfemur,x,0,1,2\\n")
    >>> read_points(p).shape
    (1, 5)
    """
    path = Path(path)
    df = _read_csv(path)
    need = ["body", "face", "x", "y", "z"]
    if list(df.columns[:5]) != need and not set(need) <= set(df.columns):
        raise InputError(f"{path}: columns must be {need}, got {list(df.columns)}")
    xyz = df[["x", "y", "z"]].apply(pd.to_numeric, errors="coerce")
    if xyz.isna().any().any():
        raise InputError(f"{path}: x, y, z must all be numbers ({int(xyz.isna().any(axis=1).sum())} bad rows)")
    df = df[need].copy()
    df[["x", "y", "z"]] = xyz.astype(float)
    df["body"] = df["body"].astype(str)
    df["face"] = df["face"].astype(str)
    bad = sorted(set(df["face"]) - {"x", "y", "z"})
    if bad:
        raise InputError(f"{path}: face labels must be x, y or z, got {bad}")
    return df


def _landmarks(raw: dict, where, bodies=None) -> dict:
    out = {}
    for body in (bodies or raw):
        if body not in raw or not isinstance(raw[body], dict):
            raise InputError(f"{where}: missing the {body} landmarks")
        out[body] = {}
        for name, value in raw[body].items():
            p = np.asarray(value, dtype=float)
            if p.shape != (3,) or not np.isfinite(p).all():
                raise InputError(f"{where}: landmark {body}.{name} must be three finite numbers")
            out[body][name] = p
    return out


# --------------------------------------------------------------------------------- specimens
@dataclass
class FilmPlacement:
    """Where a pressure film lay on the patella (``specimen.json`` ``film``).

    Attributes
    ----------
    T_film_patella : (4, 4) ndarray
        MR patella (mm) -> film plane (mm): film x along the columns, film y along the rows,
        z out of the film.
    rows, cols : int
    spacing_mm : (float, float)
        Row and column pitch.
    orientation : str
        How rows and columns run on the knee, e.g. ``"row 0 superior, columns toward the subject's right"``.
    """

    T_film_patella: np.ndarray
    rows: int
    cols: int
    spacing_mm: tuple
    orientation: str = "row 0 superior, columns toward the subject's right"

    @classmethod
    def from_dict(cls, raw: dict, where) -> "FilmPlacement":
        try:
            T = np.asarray(raw["T_film_patella"], dtype=float).reshape(4, 4)
            rows, cols = int(raw["rows"]), int(raw["cols"])
            spacing = tuple(float(s) for s in raw["spacing_mm"])
        except (KeyError, TypeError, ValueError) as err:
            raise InputError(f"{where}: 'film' needs T_film_patella (4x4), rows, cols and spacing_mm "
                             f"({err})") from None
        _checks.rigid(T, f"{where}: film T_film_patella")
        if rows < 1 or cols < 1 or len(spacing) != 2 or min(spacing) <= 0:
            raise InputError(f"{where}: film rows/cols must be >= 1 and spacing_mm two positive numbers")
        return cls(T, rows, cols, spacing, str(raw.get("orientation", cls.orientation)))

    def to_dict(self) -> dict:
        return {"T_film_patella": np.asarray(self.T_film_patella, float).tolist(), "rows": int(self.rows),
                "cols": int(self.cols), "spacing_mm": [float(s) for s in self.spacing_mm],
                "orientation": self.orientation}


@dataclass
class Specimen:
    """The small inputs of one specimen folder (everything but the meshes' contents).

    Attributes
    ----------
    path : Path
    info : dict
        ``specimen.json`` as written.
    side : {"R", "L"}
    landmarks : dict
        ``{body: {name: (3,) array}}`` in the MR frame.
    meshes : dict
        Mesh name (``femur_bone`` ...) -> file path; ``tibia_bone`` only when present.
    blocks_mr : DataFrame or None
        The registration cubes segmented in MR (``blocks_mr.csv``).
    film : FilmPlacement or None
        The film placement, when ``specimen.json`` states it.
    """

    path: Path
    info: dict
    side: str
    landmarks: dict
    meshes: dict
    blocks_mr: pd.DataFrame | None = None
    film: FilmPlacement | None = None
    name: str = field(default="")


#: Mesh names of a specimen folder (``tibia_bone`` is optional).
SPECIMEN_MESHES = ("femur_bone", "femur_cartilage", "patella_bone", "patella_cartilage")


def specimen_dir(raw_dir, specimen) -> Path:
    """``<raw_dir>/specimens/<specimen>`` (an int ``n`` means ``specimen_<n>``), which must exist.

    Examples
    --------
    >>> from pfdea.synth.example import example_raw_dir
    >>> specimen_dir(example_raw_dir(), 1).name
    'specimen_1'
    """
    name = f"specimen_{specimen}" if isinstance(specimen, (int, np.integer)) else str(specimen)
    folder = Path(raw_dir) / "specimens" / name
    if not folder.is_dir():
        raise InputError(f"{folder}: specimen folder not found (write the synthetic inputs with "
                         f"`pfdea phantom --out {raw_dir}`)")
    return folder


def read_specimen(folder, require_meshes: bool = True) -> Specimen:
    """Read a specimen folder's small inputs and locate its meshes.

    ``require_meshes=False`` reads a specimen without its surfaces (Aim 1 needs only the cubes,
    landmarks and film); ``meshes`` then holds the ones present.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir
    >>> s = read_specimen(example_specimen_dir())
    >>> s.side, sorted(s.meshes)[:2], s.film is not None
    ('R', ['femur_bone', 'femur_cartilage'], True)
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: specimen folder not found")
    info_path = folder / "specimen.json"
    if not info_path.is_file():
        raise InputError(f"{folder}: not a specimen folder (no specimen.json); write the synthetic "
                         "one with `pfdea phantom`")
    info = read_json(info_path)
    side = info.get("side")
    if side not in ("R", "L"):
        raise InputError(f"{info_path}: 'side' must be 'R' or 'L', got {side!r}")
    lm_path = folder / "landmarks.json"
    landmarks = _landmarks(read_json(lm_path), lm_path)
    meshes = {name: find_mesh(folder, name, required=require_meshes) for name in SPECIMEN_MESHES}
    meshes["tibia_bone"] = find_mesh(folder, "tibia_bone", required=False)
    meshes = {k: v for k, v in meshes.items() if v is not None}
    blocks = folder / "blocks_mr.csv"
    film = FilmPlacement.from_dict(info["film"], info_path) if isinstance(info.get("film"), dict) else None
    return Specimen(path=folder, info=info, side=side, landmarks=landmarks, meshes=meshes,
                    blocks_mr=read_points(blocks) if blocks.is_file() else None, film=film,
                    name=str(info.get("id", folder.name)))


# --------------------------------------------------------------------------------- positions
def position_name(flexion_deg, alignment: str) -> str:
    """Folder name of a test position, e.g. ``15_ir5``.

    Examples
    --------
    >>> position_name(15, "ir5")
    '15_ir5'
    """
    if alignment not in ALIGNMENTS:
        raise InputError(f"alignment must be one of {ALIGNMENTS}, got {alignment!r}")
    return f"{int(round(flexion_deg))}_{alignment}"


def parse_position(name: str, where=None) -> tuple[int, str]:
    """``(flexion_deg, alignment)`` of a position folder name ``<flexion>_<alignment>``.

    Examples
    --------
    >>> parse_position("0_er5")
    (0, 'er5')
    >>> parse_position("fifteen")   # doctest: +IGNORE_EXCEPTION_DETAIL
    Traceback (most recent call last):
    pfdea.errors.InputError: position folder 'fifteen': ...
    """
    m = _POSITION.fullmatch(str(name))
    if not m or m.group(2) not in ALIGNMENTS:
        place = f" in {where}" if where else ""
        raise InputError(f"position folder {str(name)!r}{place}: names must be <flexion>_<alignment> "
                         f"with an integer flexion in degrees and alignment one of {list(ALIGNMENTS)} "
                         f"(e.g. 15_ir5)")
    return int(m.group(1)), m.group(2)


def position_sort_key(name: str):
    """Sort key of position names: flexion, then er5, neutral, ir5, valgus5, varus5."""
    flexion, alignment = parse_position(name)
    order = ["er5", "neutral", "ir5", "valgus5", "varus5"]
    return flexion, order.index(alignment)


def positions(specimen_dir) -> list[str]:
    """Position folder names of a specimen, sorted (:func:`position_sort_key`); every name checked.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir
    >>> positions(example_specimen_dir())[:2]
    ['0_er5', '0_neutral']
    """
    root = Path(specimen_dir) / "positions"
    if not root.is_dir():
        raise InputError(f"{root}: folder not found")
    names = [p.name for p in root.iterdir() if p.is_dir()]
    for n in names:
        parse_position(n, root)
    return sorted(names, key=position_sort_key)


def trial_number(name: str) -> int | None:
    """``k`` of a folder or file stem ``trial_<k>``, else None.

    Examples
    --------
    >>> trial_number("trial_2"), trial_number("Trial2")
    (2, None)
    """
    m = _TRIAL.fullmatch(str(name))
    return int(m.group(1)) if m else None


def _trials_in(position_dir: Path) -> list[tuple[int, Path]]:
    if not position_dir.is_dir():
        raise InputError(f"{position_dir}: position folder not found")
    found, odd = [], []
    for p in position_dir.iterdir():
        if not p.is_dir():
            continue
        k = trial_number(p.name)
        (found.append((k, p)) if k is not None else odd.append(p.name))
    if odd:
        raise InputError(f"{position_dir}: folder(s) {sorted(odd)} do not follow the trial_<k> naming "
                         f"(e.g. trial_1); rename them")
    if not found:
        raise InputError(f"{position_dir}: no trial_<k> folders")
    return sorted(found)


def trial_folders(specimen_dir, positions_=None) -> list[tuple[str, int, Path]]:
    """``(position, trial, folder)`` of every trial of the given positions (all when None).

    Examples
    --------
    >>> trial_folders("/nonexistent")   # doctest: +IGNORE_EXCEPTION_DETAIL
    Traceback (most recent call last):
    pfdea.errors.InputError: /nonexistent/positions: folder not found
    """
    root = Path(specimen_dir) / "positions"
    names = positions(specimen_dir) if positions_ is None else list(positions_)
    return [(pos, k, t) for pos in names for k, t in _trials_in(root / pos)]


def trial_folder(position_dir, trial: int | None = None) -> Path:
    """The folder of one trial of a position: ``trial_<trial>``, or the lowest-numbered trial when
    ``trial`` is None. Its ``digitizer.csv`` must exist: nothing is substituted.

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir
    >>> trial_folder(example_specimen_dir() / "positions" / "15_neutral").name
    'trial_1'
    """
    position_dir = Path(position_dir)
    if (position_dir / "digitizer.csv").is_file() and trial_number(position_dir.name) is not None:
        return position_dir        # already a trial folder
    trials = dict(_trials_in(position_dir))
    k = min(trials) if trial is None else int(trial)
    if k not in trials:
        raise InputError(f"{position_dir / f'trial_{k}'}: trial folder not found (have "
                         f"{[f'trial_{i}' for i in sorted(trials)]})")
    folder = trials[k]
    if not (folder / "digitizer.csv").is_file():
        raise InputError(f"{folder / 'digitizer.csv'}: required file is missing")
    return folder


def read_trial_inputs(trial_dir) -> dict:
    """One trial folder: ``position``, ``trial``, ``digitizer`` (DataFrame) and ``pressure``
    (:class:`pfdea.sensor.SensorFrames`, or None when the trial has no film file).

    Examples
    --------
    >>> from pfdea.synth.example import example_specimen_dir
    >>> t = read_trial_inputs(example_specimen_dir() / "positions" / "15_neutral" / "trial_1")
    >>> t["position"], t["trial"], t["pressure"].pressure.shape
    ('15_neutral', 1, (1, 44, 44))
    """
    from pfdea.sensor import read_iscan

    folder = Path(trial_dir)
    if not folder.is_dir():
        raise InputError(f"{folder}: trial folder does not exist")
    k = trial_number(folder.name)
    if k is None:
        raise InputError(f"{folder}: trial folder names must be trial_<k> (e.g. trial_1)")
    parse_position(folder.parent.name, folder.parent.parent)
    film = folder / "pressure.csv"
    return {"position": folder.parent.name, "trial": k, "digitizer": read_points(folder / "digitizer.csv"),
            "pressure": read_iscan(film) if film.exists() else None}


# ------------------------------------------------------------------------------------- cohort
def cohort_dir(raw_dir) -> Path:
    """The cohort folder: ``<raw_dir>/cohort`` or ``raw_dir`` itself, whichever holds subjects.csv."""
    raw_dir = Path(raw_dir)
    folder = raw_dir / "cohort" if (raw_dir / "cohort" / "subjects.csv").exists() else raw_dir
    if not (folder / "subjects.csv").exists():
        raise InputError(f"{raw_dir}: no cohort/subjects.csv (nor subjects.csv) here; write the "
                         f"synthetic cohort with `pfdea phantom --cohort --out {raw_dir}`")
    return folder


def read_subjects(cohort) -> pd.DataFrame:
    """The cohort's ``subjects.csv`` (id, group, side, demographics, clinical scores), checked.

    Groups are read case-insensitively (``OA`` = ``oa``); every other column must be numeric.

    Raises
    ------
    InputError
        Missing file or columns, duplicate ids, a group other than control/OA, a side other than
        R/L, a non-numeric cell (column and row named), or a group with fewer than 2 subjects.

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> read_subjects(example_cohort_dir())[["id", "group"]].values.tolist()
    [['s04', 'control'], ['s07', 'control'], ['s03', 'oa'], ['s06', 'oa']]
    """
    path = cohort_dir(cohort) / "subjects.csv"
    table = _read_csv(path, missing=None, dtype={"id": str})
    missing = [c for c in ("id", "group", "side") if c not in table.columns]
    if missing:
        raise InputError(f"{path}: missing columns {missing}")
    if table.id.duplicated().any():
        raise InputError(f"{path}: duplicate subject ids {sorted(table.id[table.id.duplicated()])}")
    table["group"] = table.group.astype(str).str.strip().str.lower()
    bad = sorted(set(table.group) - set(GROUPS))
    if bad:
        raise InputError(f"{path}: unknown groups {bad}; use 'control' or 'OA'")
    table["side"] = table.side.astype(str).str.strip().str.upper()
    bad = sorted(set(table.side) - {"R", "L"})
    if bad:
        raise InputError(f"{path}: unknown sides {bad}; use 'R' or 'L'")
    for col in table.columns.difference(["id", "group", "side"], sort=False):
        if table[col].dtype == object or pd.api.types.is_string_dtype(table[col]):
            values = pd.to_numeric(table[col], errors="coerce")
            bad_rows = table.index[values.isna() & table[col].notna()]
            if len(bad_rows):
                r = bad_rows[0]
                raise InputError(f"{path}: column {col!r} row {r + 2} (subject {table.id[r]}): "
                                 f"{table[col][r]!r} is not a number")
            table[col] = values
    sizes = table.group.value_counts()
    if any(sizes.get(g, 0) < 2 for g in GROUPS):
        raise InputError(f"{path}: each group needs at least 2 subjects, got {sizes.to_dict()}")
    return table


def select_subjects(subjects: pd.DataFrame, ids, where: str) -> pd.DataFrame:
    """The rows of ``subjects`` (:func:`read_subjects`) whose ``id`` is in ``ids``, in the table's
    order; all of them when ``ids`` is None. An id not in the table is an error naming ``where``.

    Examples
    --------
    >>> t = pd.DataFrame({"id": ["s04", "s03"], "group": ["control", "oa"]})
    >>> select_subjects(t, ["s03"], "demo").id.tolist()
    ['s03']
    """
    if ids is None:
        return subjects
    unknown = sorted(set(ids) - set(subjects.id))
    if unknown:
        raise InputError(f"{where}(ids): unknown subjects {unknown}")
    return subjects[subjects.id.isin(list(ids))].reset_index(drop=True)


def read_dsx_trial(path, max_translation_mm: float = 2000.0) -> dict:
    """One DSX trial file (``frame,time_s,body,t00..t33``; ``T_lab_ct`` per body and frame, mm).

    Translations beyond ``max_translation_mm`` from the lab origin (2 m: a motion-capture volume)
    are refused as a likely unit mix-up; a file whose translations all lie within 2 mm while the
    bones move (metres written where millimetres belong) is refused too.

    Returns
    -------
    dict
        ``frame`` (n,) int, ``time_s`` (n,) or None, ``T_lab_ct`` {body: (n, 4, 4)}, ``warnings``
        (tuple of str: frames whose pose jumps far from its neighbours, also issued as
        :class:`LayoutWarning` so that the study's provenance records them).

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> trial = read_dsx_trial(example_cohort_dir() / "s04" / "dsx" / "trial_1.csv")
    >>> trial["T_lab_ct"]["patella"].shape == (len(trial["frame"]), 4, 4)
    True
    """
    path = Path(path)
    df = _read_csv(path, missing="trial file not found")
    missing = [c for c in ["frame", "body"] + _MATRIX_COLUMNS if c not in df.columns]
    if missing:
        raise InputError(f"{path}: missing columns {missing}")
    bad = sorted(set(df.body) - set(BODIES))
    if bad:
        raise InputError(f"{path}: unknown bodies {bad}; expected {list(BODIES)}")
    numeric = df[_MATRIX_COLUMNS].apply(pd.to_numeric, errors="coerce")
    if numeric.isna().any().any():
        r = int(np.flatnonzero(numeric.isna().any(axis=1).to_numpy())[0])
        raise InputError(f"{path}: row {r + 2} has a missing or non-numeric matrix entry")
    df = df.sort_values(["body", "frame"], kind="stable")
    frames_by_body = {b: df.loc[df.body == b, "frame"].to_numpy() for b in BODIES}
    if not np.array_equal(frames_by_body["femur"], frames_by_body["patella"]) or len(frames_by_body["femur"]) == 0:
        raise InputError(f"{path}: every frame needs one femur and one patella row")
    if len(np.unique(frames_by_body["femur"])) != len(frames_by_body["femur"]):
        raise InputError(f"{path}: duplicate frames")
    out = {"frame": frames_by_body["femur"].astype(int), "T_lab_ct": {}}
    out["time_s"] = df.loc[df.body == "femur", "time_s"].to_numpy(float) if "time_s" in df else None
    for body in BODIES:
        T = df.loc[df.body == body, _MATRIX_COLUMNS].to_numpy(float).reshape(-1, 4, 4)
        bad = [i for i in range(len(T)) if not _checks.is_rigid(T[i], tol=1e-5)]
        if bad:
            raise InputError(f"{path}: {body} transform of frame {out['frame'][bad[0]]} is not rigid "
                             f"({len(bad)} frames)")
        out["T_lab_ct"][body] = T
    t = np.concatenate([out["T_lab_ct"][b][:, :3, 3] for b in BODIES])
    if np.abs(t).max() > max_translation_mm:
        raise InputError(f"{path}: translations reach {np.abs(t).max():.0f} mm from the lab origin "
                         f"(limit {max_translation_mm:g} mm); are they in micrometres or another unit? "
                         f"DSX transforms must be in millimetres")
    femur_patella = np.linalg.norm(out["T_lab_ct"]["femur"][:, :3, 3] - out["T_lab_ct"]["patella"][:, :3, 3],
                                   axis=1)
    if len(t) and np.abs(t).max() < 2.0 and femur_patella.max() < 2.0:
        raise InputError(f"{path}: every translation is below 2 mm (largest {np.abs(t).max():.4f}); the "
                         f"transforms look like metres - DSX transforms must be in millimetres (x 1000)")
    out["warnings"] = tuple(_pose_jumps(path, out))
    for message in out["warnings"]:
        warnings.warn(message, LayoutWarning, stacklevel=2)
    return out


class LayoutWarning(PfdeaWarning):
    """An input file of the data layout reads, but something in it is implausible."""


#: A frame is a jump when a bone lies farther from the midpoint of its two neighbours than this
#: many times the trial's median such distance (and at least :data:`JUMP_MIN_MM`), or turns into
#: and out of it by more than this many times the median frame-to-frame rotation (and at least
#: :data:`JUMP_MIN_DEG`): walking is smooth at the DSX's frame rate, a tracking error is not.
JUMP_FACTOR = 8.0
JUMP_MIN_MM = 5.0
JUMP_MIN_DEG = 5.0


def _pose_jumps(path: Path, trial: dict) -> list[str]:
    """Messages for frames whose pose jumps far from their neighbours (each body of a DSX trial)."""
    notes = []
    for body, T in trial["T_lab_ct"].items():
        if len(T) < 3:
            continue
        p = T[:, :3, 3]
        off_mm = np.linalg.norm(p[1:-1] - 0.5 * (p[:-2] + p[2:]), axis=1)        # frames 1 .. n-2
        R_step = np.einsum("nji,njk->nik", T[:-1, :3, :3], T[1:, :3, :3])
        step_deg = np.degrees(np.arccos(np.clip((np.trace(R_step, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)))
        turn_deg = np.minimum(step_deg[:-1], step_deg[1:])                     # into and out of frames 1 .. n-2
        # a frame off by x puts its neighbours x/2 from theirs: report the frame, not its neighbours
        padded = np.r_[0.0, off_mm, 0.0]
        peak = (off_mm >= padded[:-2]) & (off_mm >= padded[2:])
        jump = ((peak & (off_mm > max(JUMP_MIN_MM, JUMP_FACTOR * np.median(off_mm))))
                | (turn_deg > max(JUMP_MIN_DEG, JUMP_FACTOR * np.median(step_deg))))
        if jump.any():
            i = np.flatnonzero(jump)
            frames = trial["frame"][i + 1].tolist()
            notes.append(f"{path}: the {body} pose jumps at {len(i)} frame(s) {frames[:5]} ({off_mm[i].max():.1f} mm "
                         f"from its neighbours' midpoint, {turn_deg[i].max():.1f} deg turns; medians "
                         f"{np.median(off_mm):.2f} mm, {np.median(step_deg):.2f} deg a frame): a tracking or export "
                         f"error, not motion; results at those frames are implausible")
    return notes


def read_events(path) -> dict:
    """``dsx/events.json``: trial name -> (heel contact frame, end of loading response frame).

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> sorted(read_events(example_cohort_dir() / "s04" / "dsx" / "events.json"))
    ['trial_1', 'trial_2', 'trial_3']
    """
    path = Path(path)
    raw = read_json(path)
    trials = raw.get("trials")
    if not isinstance(trials, dict) or not trials:
        raise InputError(f"{path}: expected a 'trials' mapping of trial name -> events")
    out = {}
    for name, ev in trials.items():
        if trial_number(name) is None:
            raise InputError(f"{path}: trial name {name!r} must be trial_<k> (the file dsx/trial_<k>.csv)")
        try:
            hc, end = int(ev["heel_contact"]), int(ev["end_loading_response"])
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{path}: trial {name!r} needs integer 'heel_contact' and "
                             "'end_loading_response' frames") from None
        if end <= hc:
            raise InputError(f"{path}: trial {name!r} ends its loading response (frame {end}) "
                             f"before or at heel contact (frame {hc})")
        out[name] = (hc, end)
    return out


def read_landmarks(path, bodies=BODIES) -> dict:
    """``landmarks_mr.json`` / ``landmarks_ct.json``: {body: {name: (3,) array}}, checked."""
    return _landmarks(read_json(path), Path(path), bodies)


def read_truth(cohort) -> dict | None:
    """The true ``T_ct_mr`` per subject and bone that a synthetic cohort's ``phantom.json`` states,
    or None for a cohort without one (real data).

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> read_truth(example_cohort_dir())["s04"]["patella"].shape
    (4, 4)
    """
    doc = _phantom_record(cohort)
    if doc is None:
        return None
    truth = doc.get("truth", {})
    return {sid: {b: np.asarray(v["T_ct_mr"][b], float).reshape(4, 4) for b in BODIES}
            for sid, v in truth.items() if "T_ct_mr" in v}


def _phantom_record(cohort) -> dict | None:
    """A synthetic cohort's ``phantom.json`` (what the generator states), or None (real data)."""
    path = Path(cohort) / "phantom.json"
    return read_json(path) if path.exists() else None


def read_severity(cohort) -> pd.Series | None:
    """The latent severity per subject that a phantom cohort's ``phantom.json`` states
    (``truth[<id>].severity``, the symptom rule's driver), or None for a cohort without it (real
    data, older phantoms). ``cohort`` is the cohort folder or the raw folder holding ``cohort/``.

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> s = read_severity(example_cohort_dir())
    >>> s.index.tolist(), bool((s >= 0).all())
    (['s04', 's07', 's03', 's06'], True)
    """
    truth = (_phantom_record(cohort_dir(cohort)) or {}).get("truth", {})
    values = {sid: v["severity"] for sid, v in truth.items() if "severity" in v}
    return pd.Series(values, name="severity", dtype=float) if values else None


def read_symptom_rule(cohort) -> dict | None:
    """The symptom rule a phantom cohort states (``phantom.json`` ``parameters.symptom_rule``), or None."""
    return ((_phantom_record(cohort_dir(cohort)) or {}).get("parameters") or {}).get("symptom_rule")
