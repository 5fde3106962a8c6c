"""Cohort-scale batch runs: the Aim 3 DEA of every (subject, trial) of a cohort as Dask tasks,
written as a resumable Parquet dataset (``pfdea batch``).

What runs
---------
For every subject of a cohort folder in the data layout (``<raw>/cohort``, see
:mod:`pfdea.layout`) the per-subject steps of :mod:`pfdea.aims.gait` are reused unchanged:
:func:`~pfdea.aims.gait.load_subject` (MR model, CT bones, landmarks, DSX trials),
:func:`~pfdea.aims.gait.match_subject` (MR-to-CT shape matching, App. D),
:func:`~pfdea.aims.gait.lab_poses` (``T_lab_mr = T_lab_ct @ T_ct_mr`` at the loading-response
time points) and :func:`~pfdea.aims.gait.subject_kinematics`; the contact of each pose is
:func:`pfdea.contact.solve` with chapter 5's material, summarised per facet by
:func:`pfdea.facets.summarize`.

The task graph holds one *registration* task per subject (load + shape matching; its result is two
4x4 transforms) and one *trial* task per (subject, trial) that depends on it. A worker process keeps
the subjects it loaded in a small cache keyed by the subject folder and the SHA-256 of its files
(:func:`prepared_subject`), so the surfaces are read and prepared once per subject and worker and
are never shipped between processes; only the transforms travel.

Optionally the Appendix C kinematic Monte Carlo (:mod:`pfdea.aims.sensitivity`: DSX precision
scenarios x contact methods x positions of one specimen) runs as tasks of ``mc_chunk`` draws.

Output (``OUT``)
----------------
* ``OUT/<subject>__<trial>.parquet``: one partition per (subject, trial), one row per frame
  (:data:`FRAME_COLUMNS`); ``pandas.read_parquet(OUT)`` reads the whole frame table (files and
  folders starting with ``_`` or ``.`` are not part of the dataset).
* ``OUT/_montecarlo/<method>__<scenario>__<position>__<chunk>.parquet``: the Monte Carlo rows
  (the columns of :func:`pfdea.aims.sensitivity.kinematic_uncertainty`), read with
  ``pandas.read_parquet(OUT / "_montecarlo")``.
* ``OUT/_provenance.json``: versions, parameters, the SHA-256 of every input file, the partitions
  and their input digests, and the failures of the last run.

Every partition is written to a temporary name (``.<name>.<random>.tmp``) and renamed
(``os.replace``), so an interrupted run never leaves a half-written partition. Each partition also
carries its own provenance in the Parquet key-value metadata (``pfdea``: the SHA-256 of its input
files and of the parameters with the pfdea version); a re-run recomputes a partition only when it is
missing or either digest changed (a partition written by another pfdea version is recomputed), and
rewrites ``_provenance.json`` only when its content changed, so re-running a finished batch writes
nothing.

A run deletes only partitions it wrote itself (recognised by that ``pfdea`` metadata): those whose
subject or trial left the plan, and those whose recomputation failed; :attr:`BatchResult.removed`
lists them and ``pfdea batch`` prints each path. Any other ``*.parquet`` file in ``OUT`` (no
pfdea metadata, or unreadable) is never deleted or overwritten: it is left alone with a warning in
:attr:`BatchResult.warnings` and ``_provenance.json`` naming it (a task whose partition's place it
takes fails and says so).

A task that fails (a bad input file of one subject) is reported with its subject, trial and the
reason, the other tasks go on, and :attr:`BatchResult.ok` (the command's exit status) says whether
anything failed. A worker that dies is replaced by Dask and its tasks run again elsewhere. The
local cluster (:func:`local_cluster`) talks TLS with temporary credentials on 127.0.0.1 and serves
no HTTP page.

Examples
--------
>>> import tempfile
>>> from pfdea.synth.example import example_cohort_dir
>>> out = tempfile.mkdtemp()
>>> res = run_batch(example_cohort_dir(), out, {"percents": [50]}, ids=["s04", "s03"], workers=0,
...                 progress=False)
>>> res.ok, len(res.computed), len(read_frames(out))
(True, 6, 6)
>>> len(run_batch(example_cohort_dir(), out, {"percents": [50]}, ids=["s04", "s03"], workers=0,
...               progress=False).computed)
0
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import platform
import re
import sys
import uuid
import warnings
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from distributed.diagnostics.plugin import SchedulerPlugin, WorkerPlugin

from pfdea import __version__
from pfdea.errors import InputError, PfdeaWarning
from pfdea.provenance import file_sha256

__all__ = ["BatchWarning", "DEFAULTS", "MC_DEFAULTS", "FACETS", "FACET_METRICS", "FRAME_COLUMNS", "PROVENANCE",
           "MONTECARLO", "BatchResult", "TrialTask", "plan_trials", "prepared_subject",
           "register_subject", "trial_frames", "run_trial", "run_mc_chunk", "run_batch", "read_frames",
           "read_montecarlo", "frames_to_facets", "local_cluster"]

#: Parameters of the per-frame DEA (those of :func:`pfdea.aims.gait.analyze_cohort`).
DEFAULTS = {"icp_options": None, "method": "ray", "percents": [0, 25, 50, 75, 100], "material": None}
#: Parameters of the Appendix C Monte Carlo (``n_draws = 0``: no Monte Carlo). ``precision`` and
#: ``methods`` default to :data:`pfdea.aims.sensitivity.DSX_PRECISION` and ``MC_METHODS``.
MC_DEFAULTS = {"n_draws": 0, "seed": 0, "chunk": 25, "specimen": "specimen_1",
               "positions": ["0_neutral", "15_ir5"], "methods": None, "precision": None}
#: Facet rows of :func:`pfdea.facets.summarize`, as column prefixes of the frame table.
FACETS = ("lateral", "medial", "total")
#: Per-facet columns (``<facet>_<metric>``); ``cop_*`` is the centre of pressure (mm) in the
#: patellar facet frame (``JointModel.patella.frame``; 0 without load); ``n_beyond_search`` counts the
#: faces whose spring lies beyond the search depth (missing from area and force: anything but 0
#: means those numbers are too low, and the task's warnings say so, see :class:`BatchWarning`).
FACET_METRICS = ("area_mm2", "force_n", "mean_mpa", "peak_mpa", "n_faces", "n_over_thickness",
                 "n_beyond_search", "cop_x", "cop_y", "cop_z")
_ID_COLUMNS = ["subject_id", "group", "side", "trial", "frame", "time_pct"]
_KINEMATICS = ["flexion_deg", "tilt_deg", "spin_deg", "shift_mm"]
_REGISTRATION = ["femur_icp_mean_error_mm", "patella_icp_mean_error_mm"]
#: Columns of the frame table, in order.
FRAME_COLUMNS = (_ID_COLUMNS + [f"{f}_{m}" for f in FACETS for m in FACET_METRICS] + _KINEMATICS
                 + _REGISTRATION)
#: Provenance file name in the output folder.
PROVENANCE = "_provenance.json"
#: Monte Carlo sub-folder of the output folder.
MONTECARLO = "_montecarlo"
_META_KEY = b"pfdea"
_SAFE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_CACHE_SIZE = 4
_cache: OrderedDict[tuple, object] = OrderedDict()
_log = logging.getLogger(__name__)
#: Per-process counts of subject preparations (``loads``) and cache ``hits`` (read by the benchmark).
cache_stats = {"loads": 0, "hits": 0}


class BatchWarning(PfdeaWarning):
    """Issued on the client when computed (subject, trial) results carried warnings on the worker
    (e.g. :class:`pfdea.contact.ContactWarning`); the messages are in :attr:`BatchResult.warnings`."""


# ------------------------------------------------------------------------------------- hashing
def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def _jsonable(params: dict) -> dict:
    return json.loads(json.dumps(params, sort_keys=True, default=lambda v: np.asarray(v).tolist()))


def _resolved_parameters(params) -> dict:
    """DEFAULTS merged with ``params``, with the gait defaults filled in (what the digest sees)."""
    from pfdea.aims import gait
    from pfdea.aims.tables import merge_parameters
    from pfdea.contact import Material

    p = merge_parameters(DEFAULTS, params, "batch")
    material = dict(gait.CHAPTER5_MATERIAL if p["material"] is None else p["material"])
    Material(**material)                                          # validates E, nu, law
    percents = [float(x) for x in p["percents"]]
    gait.loading_response_frames(0, 100, percents)                # validates the percents
    if p["method"] not in ("ray", "seed"):
        raise InputError(f"batch(method): {p['method']!r} must be 'ray' or 'seed'")
    return _jsonable({"icp": {**gait.ICP_OPTIONS, **(p["icp_options"] or {})}, "material": material,
                      "method": p["method"], "time_points_pct": percents})


# ---------------------------------------------------------------------------------------- plan
@dataclass(frozen=True)
class TrialTask:
    """One (subject, trial) of the plan: what is computed and what it depends on.

    ``subject_digest`` hashes every file :func:`pfdea.aims.gait.load_subject` reads (the cache key
    of :func:`prepared_subject`); ``digest`` hashes the files this trial's numbers depend on (MR and
    CT meshes, landmarks, events, this trial's DSX file), the subject's group and side, the
    parameters, the table's columns and the pfdea version: a partition whose stored digest equals
    it is up to date.
    """

    subject_id: str
    group: str
    side: str
    trial: str
    cohort_dir: str
    subject_digest: str
    digest: str

    @property
    def name(self) -> str:
        """Partition file name."""
        return f"{self.subject_id}__{self.trial}.parquet"


def _subject_files(folder: Path) -> list[Path]:
    files = [folder / "mr" / f"{n}.stl" for n in ("femur_bone", "femur_cartilage", "patella_bone",
                                                  "patella_cartilage")]
    files += [folder / "ct" / f"{b}_bone.stl" for b in ("femur", "patella")]
    files += [folder / "landmarks_mr.json", folder / "landmarks_ct.json", folder / "dsx" / "events.json"]
    return files


def _trial_names(folder: Path) -> list[str]:
    """Trial names of a subject from events.json (the trials load_subject reads), else the CSVs."""
    from pfdea.layout import read_events, trial_number

    try:
        names = list(read_events(folder / "dsx" / "events.json"))
    except InputError:
        names = [p.stem for p in (folder / "dsx").glob("trial_*.csv")] or ["trials"]   # fails alone
    return sorted(names, key=lambda n: (trial_number(n) is None, trial_number(n) or 0, n))


def plan_trials(raw_dir, params=None, ids=None) -> tuple[list[TrialTask], dict, dict]:
    """Every (subject, trial) task of a cohort with its input digests.

    Returns
    -------
    tasks : list of TrialTask
        Subjects in subjects.csv order, trials in number order.
    inputs : dict
        Relative path (to the cohort folder) -> SHA-256 of every input file (``None`` for a missing one).
    parameters : dict
        The resolved parameters (:data:`DEFAULTS` filled in).

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> tasks, inputs, p = plan_trials(example_cohort_dir(), ids=["s04"])
    >>> [t.name for t in tasks]
    ['s04__trial_1.parquet', 's04__trial_2.parquet', 's04__trial_3.parquet']
    """
    from pfdea.layout import cohort_dir as layout_cohort_dir
    from pfdea.layout import read_subjects, select_subjects

    parameters = _resolved_parameters(params)
    cohort = layout_cohort_dir(raw_dir).resolve()
    subjects = select_subjects(read_subjects(cohort), ids, "batch")
    inputs = {"subjects.csv": file_sha256(cohort / "subjects.csv")}
    tasks = []
    # a new table layout or another pfdea version recomputes
    p_digest = _digest({"parameters": parameters, "columns": FRAME_COLUMNS, "pfdea": __version__})
    for row in subjects.itertuples(index=False):
        if not _SAFE.match(str(row.id)):
            raise InputError(f"{cohort / 'subjects.csv'}: subject id {row.id!r} cannot name a file "
                             "(use letters, digits, '_', '-', '.')")
        folder = cohort / row.id
        trials = _trial_names(folder)
        common = _subject_files(folder)
        trial_files = {t: folder / "dsx" / f"{t}.csv" for t in trials}
        sha = {}
        for f in common + list(trial_files.values()):
            rel = str(f.relative_to(cohort))
            sha[rel] = file_sha256(f) if f.is_file() else None
        inputs.update(sha)
        subject_digest = _digest({"files": sha, "group": row.group, "side": row.side})
        for t in trials:
            mine = {str(f.relative_to(cohort)): sha[str(f.relative_to(cohort))] for f in common + [trial_files[t]]}
            if not _SAFE.match(t):
                raise InputError(f"{folder / 'dsx' / 'events.json'}: trial name {t!r} cannot name a file")
            tasks.append(TrialTask(str(row.id), row.group, row.side, t, str(cohort), subject_digest,
                                   _digest({"files": mine, "group": row.group, "side": row.side,
                                            "parameters": p_digest})))
    return tasks, inputs, parameters


# ------------------------------------------------------------------------------ worker side
def prepared_subject(cohort_dir, subject_id: str, group: str, side: str, subject_digest: str):
    """:func:`pfdea.aims.gait.load_subject`, cached per process by (subject folder, digest).

    A worker keeps the last few subjects it loaded (MR model with thickness and facet labels, CT
    bones, trials), so every trial task of a subject that lands on the same process reuses the
    prepared surfaces; a changed file changes the digest and so the key.

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> a = prepared_subject(example_cohort_dir(), "s04", "control", "R", "demo")
    >>> a is prepared_subject(example_cohort_dir(), "s04", "control", "R", "demo")
    True
    """
    from pfdea.aims.gait import load_subject

    key = (str(Path(cohort_dir) / subject_id), subject_digest)
    if key in _cache:
        _cache.move_to_end(key)
        cache_stats["hits"] += 1
        return _cache[key]
    subject = load_subject(cohort_dir, subject_id, group, side)
    cache_stats["loads"] += 1
    _cache[key] = subject
    while len(_cache) > _CACHE_SIZE:
        _cache.popitem(last=False)
    return subject


def _reason(err: BaseException) -> str:
    return f"{type(err).__name__}: {err}" if not isinstance(err, InputError) else str(err)


def register_subject(task: TrialTask, parameters: dict) -> dict:
    """Worker task: load (cached) and MR-to-CT shape matching of one subject.

    Returns ``{"ok": True, "T_ct_mr": {body: (4, 4) list}, "mean_error_mm": {body: float},
    "warnings": [str]}`` or ``{"ok": False, "reason": str}`` (the reading or registration error).
    """
    from pfdea.aims.gait import match_subject

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            s = prepared_subject(task.cohort_dir, task.subject_id, task.group, task.side, task.subject_digest)
            regs = match_subject(s, **parameters["icp"])
    except Exception as err:  # noqa: BLE001 - any failure of one subject is reported, not raised
        return {"ok": False, "reason": _reason(err)}
    return {"ok": True, "T_ct_mr": {b: np.asarray(r.transform).tolist() for b, r in regs.items()},
            "mean_error_mm": {b: float(r.mean_error_mm) for b, r in regs.items()},
            "warnings": sorted({f"{w.category.__name__}: {w.message}" for w in caught})}


def trial_frames(subject, registration: dict, trial: str, parameters: dict) -> pd.DataFrame:
    """The frame table of one trial: :data:`FRAME_COLUMNS`, one row per loading-response frame.

    Parameters
    ----------
    subject : pfdea.aims.gait.CohortSubject
    registration : dict
        :func:`register_subject` output.
    trial : str
    parameters : dict
        Resolved parameters (:func:`plan_trials`).

    Examples
    --------
    >>> from pfdea.synth.example import example_cohort_dir
    >>> from pfdea.aims.gait import load_subject, read_phantom_truth
    >>> d = example_cohort_dir()
    >>> s = load_subject(d, "s04", "control", "R")
    >>> reg = {"T_ct_mr": read_phantom_truth(d)["s04"], "mean_error_mm": {"femur": 0.0, "patella": 0.0}}
    >>> t = trial_frames(s, reg, "trial_1", plan_trials(d, ids=["s04"])[2])
    >>> t.time_pct.tolist(), bool((t.total_force_n > 0).all())
    ([0.0, 25.0, 50.0, 75.0, 100.0], True)
    """
    from pfdea.aims.gait import lab_poses, pose_trajectory, subject_kinematics
    from pfdea.contact import Material

    T_ct_mr = {b: np.asarray(T, float) for b, T in registration["T_ct_mr"].items()}
    poses = [p for p in lab_poses(subject, T_ct_mr, parameters["time_points_pct"]) if p["trial"] == trial]
    if not poses:
        raise InputError(f"subject {subject.id}: no trial {trial!r} (trials: {sorted(subject.trials)})")
    facets = pose_trajectory(subject, poses, Material(**parameters["material"]), parameters["method"]).facets
    _cop_in_patellar_frame(facets, poses, subject.model.patella.frame)
    facets = facets.set_index(["frame", "facet"])
    kin = subject_kinematics(subject, poses)
    rows = []
    for i, (pose, k) in enumerate(zip(poses, kin.itertuples(index=False))):
        row = {"subject_id": subject.id, "group": subject.group, "side": subject.side, "trial": trial,
               "frame": int(pose["frame"]), "time_pct": float(pose["time_pct"])}
        for f in FACETS:
            for m in FACET_METRICS:
                row[f"{f}_{m}"] = facets.loc[(i, f), m]
        for m in _KINEMATICS:
            row[m] = float(getattr(k, m))
        for b in ("femur", "patella"):
            row[f"{b}_icp_mean_error_mm"] = float(registration["mean_error_mm"][b])
        rows.append(row)
    out = pd.DataFrame(rows, columns=FRAME_COLUMNS)
    ints = [c for c in out.columns if c.endswith(("_n_faces", "_n_over_thickness", "_n_beyond_search"))] + ["frame"]
    return out.astype({c: "int64" for c in ints})


def _cop_in_patellar_frame(facets: pd.DataFrame, poses: list[dict], patella_frame) -> None:
    """Move the centres of pressure of trajectory facet rows (femoral MR frame, frame ``k`` = ``poses[k]``)
    into the posed patellar anatomical frame, in place; unloaded rows keep (0, 0, 0)."""
    cols = ["cop_x", "cop_y", "cop_z"]
    k = facets.frame.to_numpy()
    T_femur = np.stack([p["T_lab_mr"]["femur"] for p in poses])[k]
    T_pat = np.stack([p["T_lab_mr"]["patella"] @ patella_frame for p in poses])[k]
    cop = facets[cols].to_numpy()
    lab = np.einsum("nij,nj->ni", T_femur[:, :3, :3], cop) + T_femur[:, :3, 3]
    local = np.einsum("nji,nj->ni", T_pat[:, :3, :3], lab - T_pat[:, :3, 3])
    facets[cols] = np.where((facets.force_n.to_numpy() > 0)[:, None], local, 0.0)


def _write_partition(df: pd.DataFrame, path: Path, meta: dict) -> None:
    """Write ``df`` to ``path`` atomically (:func:`pfdea.outputs.writing`: a temporary file in the same
    folder, then a rename)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pfdea.outputs import writing

    table = pa.Table.from_pandas(df, preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                           _META_KEY: json.dumps(meta, sort_keys=True).encode()})
    # ownership is the caller's: a partition is pfdea's by its own metadata (_not_ours), not by a record
    with writing(path, check_owner=False) as tmp:
        pq.write_table(table, tmp)


def _partition_meta(path: Path) -> dict | None:
    """The ``pfdea`` metadata of a partition, or None when it is missing or unreadable."""
    import pyarrow.parquet as pq

    try:
        meta = pq.read_schema(path).metadata or {}
        return json.loads(meta[_META_KEY])
    except Exception:  # noqa: BLE001 - unreadable: not up to date (and not ours, see _not_ours)
        return None


def _not_ours(path: Path, trial: bool = True) -> str | None:
    """Why ``path`` is not a partition that :func:`run_batch` wrote, or None when it is one.

    A partition of pfdea's is a regular file (not a link) whose Parquet key-value metadata holds
    the ``pfdea`` entry :func:`run_trial` / :func:`run_mc_chunk` write: a JSON object with a
    ``digest``, and for a (subject, trial) partition (``trial=True``) the ``subject_id`` and ``trial``
    that name the file. Anything else is a file of someone else's and is never deleted or overwritten.
    """
    import pyarrow.parquet as pq

    if path.is_symlink() or not path.is_file():
        return "not a regular file"
    try:
        meta = pq.read_schema(path).metadata or {}
    except Exception as err:  # noqa: BLE001 - any file pyarrow cannot read is not one of ours
        return f"unreadable as Parquet ({type(err).__name__}: {err})"
    if _META_KEY not in meta:
        return "no pfdea metadata"
    try:
        own = json.loads(meta[_META_KEY])
    except ValueError:
        own = None
    if not isinstance(own, dict) or not isinstance(own.get("digest"), str):
        return "its pfdea metadata is not that of a pfdea batch partition"
    if trial and f"{own.get('subject_id')}__{own.get('trial')}.parquet" != path.name:
        return "its pfdea metadata names another partition"
    return None


def run_trial(task: TrialTask, registration: dict, parameters: dict, out_dir: str) -> dict:
    """Worker task: the frame table of one (subject, trial), written as its partition.

    Returns ``{"ok": True, "name", "rows", "warnings"}`` (the distinct warning messages the
    computation issued, e.g. contact springs beyond the search depth) or ``{"ok": False,
    "reason"}``; never raises for a bad input, so that one subject's failure reaches the client as
    a report.
    """
    if not registration.get("ok"):
        return {"ok": False, "reason": registration.get("reason", "registration failed")}
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            s = prepared_subject(task.cohort_dir, task.subject_id, task.group, task.side, task.subject_digest)
            df = trial_frames(s, registration, task.trial, parameters)
        _write_partition(df, Path(out_dir) / task.name,
                         {"subject_id": task.subject_id, "trial": task.trial, "digest": task.digest})
    except Exception as err:  # noqa: BLE001 - reported per task by the client
        return {"ok": False, "reason": _reason(err)}
    messages = sorted(set(registration.get("warnings", []))
                      | {f"{w.category.__name__}: {w.message}" for w in caught})
    return {"ok": True, "name": task.name, "rows": len(df), "warnings": messages}


# ---------------------------------------------------------------------------- Monte Carlo
@dataclass(frozen=True)
class _McTask:
    raw_dir: str
    specimen: str
    specimen_digest: str
    method: str
    scenario: str
    sd_mm: float
    sd_deg: float
    position: str
    chunk: int
    draws: tuple          # ((draw, dx, dy, dz, rx, ry, rz), ...)
    digest: str

    @property
    def name(self) -> str:
        return f"{self.method}__{self.scenario}__{self.position}__{self.chunk:04d}.parquet"


def _specimen(raw_dir, specimen, digest):
    from pfdea.aims.sensitivity import load_specimen

    key = ("specimen", str(Path(raw_dir) / "specimens" / specimen), digest)
    if key not in _cache:
        _cache[key] = load_specimen(raw_dir, specimen)
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return _cache[key]


def _plan_mc(raw_dir, mc: dict) -> tuple[list[_McTask], dict, dict]:
    from pfdea.aims import sensitivity as sens
    from pfdea.aims.tables import merge_parameters

    p = merge_parameters(MC_DEFAULTS, mc, "batch(mc)")
    n = p["n_draws"]
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise InputError(f"batch(mc n_draws): {n!r} must be a non-negative integer")
    if isinstance(p["chunk"], bool) or not isinstance(p["chunk"], (int, np.integer)) or p["chunk"] < 1:
        raise InputError(f"batch(mc chunk): {p['chunk']!r} must be a positive integer")
    p["methods"] = list(sens.MC_METHODS if p["methods"] is None else p["methods"])
    p["precision"] = dict(sens.DSX_PRECISION if p["precision"] is None else p["precision"])
    p["positions"] = list(p["positions"])
    p = _jsonable(p)
    if n == 0:
        return [], {}, p
    folder = Path(raw_dir) / "specimens" / p["specimen"]
    if not folder.is_dir():
        raise InputError(f"{folder}: specimen folder not found (needed by the Monte Carlo; write it with "
                         "`pfdea phantom`)")
    files = sorted(f for f in folder.rglob("*") if f.is_file())
    inputs = {str(f.relative_to(Path(raw_dir))): file_sha256(f) for f in files}
    spec_digest = _digest(inputs)
    tasks = []
    for method in p["methods"]:
        for scenario, prec in p["precision"].items():
            draws = sens.draw_perturbations(int(n), prec["sd_mm"], prec["sd_deg"], int(p["seed"]))
            rows = [(-1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)] + [tuple([int(r[0])] + [float(x) for x in r[1:]])
                                                             for r in draws.itertuples(index=False)]
            for position in p["positions"]:
                for c, start in enumerate(range(0, len(rows), int(p["chunk"]))):
                    chunk = tuple(rows[start:start + int(p["chunk"])])
                    tasks.append(_McTask(str(raw_dir), p["specimen"], spec_digest, method, scenario,
                                         float(prec["sd_mm"]), float(prec["sd_deg"]), position, c, chunk,
                                         _digest({"specimen": spec_digest, "method": method, "pfdea": __version__,
                                                  "scenario": scenario, "precision": prec,
                                                  "position": position, "draws": chunk})))
    return tasks, inputs, p


def run_mc_chunk(task: _McTask, out_dir: str) -> dict:
    """Worker task: Appendix C Monte Carlo draws of one chunk, solved as one trajectory by
    ``pfdea.aims.sensitivity.perturbed_summaries``, written as one partition of
    ``OUT/_montecarlo``; the rows equal those of
    :func:`~pfdea.aims.sensitivity.kinematic_uncertainty` for the same draws."""
    from pfdea.aims import sensitivity as sens

    try:
        model = _specimen(task.raw_dir, task.specimen, task.specimen_digest)
        T = sens.position_pose(model, task.position)
        draws = np.array([d[0] for d in task.draws], dtype=np.int64)
        comps = np.array([d[1:] for d in task.draws], dtype=float)
        s = sens.perturbed_summaries(model, T, comps, sens.BASE_MATERIAL, task.method)
        k = s.frame.to_numpy()
        head = pd.DataFrame({"scenario": task.scenario, "method": task.method, "position": task.position,
                             "draw": draws[k], **{name: comps[k, j] for j, name in enumerate(sens.PERTURBATION_AXES)}})
        df = pd.concat([head, s.drop(columns="frame").reset_index(drop=True)], axis=1)
        _write_partition(df, Path(out_dir) / MONTECARLO / task.name, {"digest": task.digest})
    except Exception as err:  # noqa: BLE001 - reported per task by the client
        return {"ok": False, "reason": _reason(err)}
    return {"ok": True, "name": f"{MONTECARLO}/{task.name}", "rows": len(df)}


# ------------------------------------------------------------------------------------ client
@dataclass
class BatchResult:
    """What :func:`run_batch` did.

    Attributes
    ----------
    out_dir : Path
    computed : list of str
        Partitions written by this run.
    skipped : list of str
        Partitions already up to date.
    failed : list of dict
        ``subject_id``, ``trial`` (or the Monte Carlo chunk) and ``reason`` of each failed task.
    removed : list of str
        Partitions deleted because their subject or trial left the cohort, or their recomputation
        failed. Only partitions pfdea wrote are ever deleted (recognised by their ``pfdea`` Parquet
        metadata); each deletion is also logged (logger ``pfdea.batch``, level INFO).
    warnings : list of dict
        ``subject_id``, ``trial``, ``partition`` and ``warnings`` (messages) of each computed task
        whose computation warned (its rows are written; the ``*_n_beyond_search`` columns flag
        the affected frames); and, with ``subject_id`` and ``trial`` None, one entry per
        ``*.parquet`` file in the output folder that pfdea did not write (no pfdea metadata, or
        unreadable): it is left alone, and ``partition`` is its path relative to the output folder.
    wall_s : float
    """

    out_dir: Path
    computed: list = field(default_factory=list)
    skipped: list = field(default_factory=list)
    failed: list = field(default_factory=list)
    removed: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        """True when no task failed."""
        return not self.failed


def _versions() -> dict:
    import importlib.metadata as md

    out = {"pfdea": __version__, "python": platform.python_version()}
    for name in ("numpy", "pandas", "scipy", "trimesh", "pyarrow", "dask", "distributed"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = None
    return out


def _stop_http(server) -> None:
    """Stop the HTTP server that Dask starts on every scheduler and worker even without a dashboard
    (its ``/health``, ``/metrics``, ``/info``, ``/json``, ``/proxy`` pages)."""
    server.http_server.stop()
    server.services.pop("dashboard", None)            # so that no HTTP port is advertised either


class _NoHttpScheduler(SchedulerPlugin):
    """Scheduler plugin of :func:`local_cluster`: :func:`_stop_http` when the scheduler starts."""

    name = "pfdea-no-http"

    async def start(self, scheduler) -> None:
        _stop_http(scheduler)


class _NoHttpWorker(WorkerPlugin):
    """Worker plugin of :func:`local_cluster`: :func:`_stop_http` when a worker (or its replacement)
    starts."""

    name = "pfdea-no-http"

    def setup(self, worker) -> None:
        _stop_http(worker)


def _security():
    """Dask's temporary TLS credentials (a self-signed key and certificate, in memory)."""
    from distributed.security import Security

    try:
        return Security.temporary()
    except ImportError as err:
        raise ImportError("pfdea batch: the local Dask cluster is secured with TLS, which needs the "
                          "'cryptography' package (pip install cryptography); or run with --workers 0 "
                          "or --scheduler ADDRESS") from err


def local_cluster(workers: int | None = None, **kwargs):
    """A ``distributed.LocalCluster`` of worker *processes* (one thread each) listening on
    127.0.0.1 only, secured with TLS, serving no HTTP page. ``workers`` defaults to the number of
    cores; ``kwargs`` go to ``LocalCluster`` and override these choices.

    Every connection (client, scheduler, nannies, workers) is ``tls://`` with mutual
    authentication by Dask's temporary credentials (``distributed.security.Security.temporary()``,
    created per cluster and kept in memory): another local user cannot connect and run code in the
    workers. The cluster's ``security`` is that object; ``distributed.Client(cluster)`` uses it.
    There is no dashboard, and the HTTP servers Dask starts on the scheduler and on every worker
    anyway (health, metrics and info pages) are stopped; pass ``dashboard_address`` (scheduler) or
    ``worker_dashboard_address`` to have them.

    Its scheduler does not steal work. The trial tasks of a subject follow that subject's
    registration onto the worker that loaded it (:func:`prepared_subject`); Dask cannot see that
    cache, so stealing a trial task (a few ms) to an idle worker costs that worker a subject load
    (about 1.5 s). Measured on the 11-subject phantom cohort with 2 workers: 12-13 loads and
    12-13 s with stealing, 11 loads and 11.5 s without. On a cluster of your own, set
    ``distributed.scheduler.work-stealing: false`` in the scheduler's configuration for the same.

    Examples
    --------
    >>> cluster = local_cluster(1)
    >>> cluster.scheduler_address.startswith("tls://127.0.0.1:"), cluster.dashboard_link
    (True, '')
    >>> cluster.close()
    """
    import dask
    from distributed import LocalCluster

    n = (os.cpu_count() or 1) if workers is None else int(workers)
    if n < 1:
        raise InputError(f"workers: {workers!r} must be at least 1 (0 runs without Dask)")
    options = {"n_workers": n, "threads_per_worker": 1, "processes": True, "host": "127.0.0.1",
               "protocol": "tls://", "dashboard_address": None, "silence_logs": 40}
    options.update(kwargs)
    if options.get("security") is None:
        options["security"] = _security()
    if options["dashboard_address"] is None:
        scheduler = dict(options.get("scheduler_kwargs") or {})
        scheduler["plugins"] = [*scheduler.get("plugins", ()), _NoHttpScheduler()]
        options["scheduler_kwargs"] = scheduler
    if options.get("worker_dashboard_address") is None:
        options["plugins"] = (*options.get("plugins", ()), _NoHttpWorker())
    with dask.config.set({"distributed.scheduler.work-stealing": False}):     # read when the scheduler starts
        return LocalCluster(**options)


def _write_if_changed(path: Path, text: str) -> bool:
    if path.exists() and path.read_text(encoding="utf-8") == text:
        return False
    from pfdea.outputs import write_atomic

    write_atomic(path, text)         # refuses a file of that name that pfdea did not write
    return True


def run_batch(raw_dir, out_dir, params=None, *, workers: int | None = None, scheduler: str | None = None,
              client=None, ids=None, mc=None, force: bool = False, progress: bool | None = None) -> BatchResult:
    """The Aim 3 DEA of every (subject, trial) of a cohort (and the Appendix C Monte Carlo) into a
    resumable Parquet dataset.

    Parameters
    ----------
    raw_dir : path
        Folder holding ``cohort/`` (or the cohort folder itself); ``specimens/`` for the Monte Carlo.
    out_dir : path
        Output folder (created). See the module docstring for its content.
    params : dict, optional
        Keys of :data:`DEFAULTS`: ``icp_options``, ``method``, ``percents``, ``material``.
    workers : int, optional
        Worker processes of a local Dask cluster (default: the number of cores); ``0`` runs every
        task in this process without Dask.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``) to use instead of a local cluster
        (its security is Dask's configuration, as the user set it). Its workers must see ``raw_dir``
        and ``out_dir`` at the same paths (a shared file system).
    client : distributed.Client, optional
        An existing client to use (overrides ``workers`` and ``scheduler``).
    ids : sequence of str, optional
        Only these subjects.
    mc : dict, optional
        Keys of :data:`MC_DEFAULTS`; ``{"n_draws": N}`` adds the Appendix C Monte Carlo.
    force : bool
        Recompute every partition.
    progress : bool or None
        Progress bar on the client (``None``: only on a terminal).

    Returns
    -------
    BatchResult
    """
    import time

    start = time.perf_counter()
    out = Path(out_dir).resolve()
    tasks, inputs, parameters = plan_trials(raw_dir, params, ids)
    mc_tasks, mc_inputs, mc_parameters = _plan_mc(Path(raw_dir).resolve(), dict(mc or {}))
    out.mkdir(parents=True, exist_ok=True)
    result = BatchResult(out_dir=out)

    # decide what is up to date from the partitions' own provenance; a file of someone else's in a
    # partition's place is never overwritten (the task fails and says so)
    todo, mc_todo = [], []
    for t in tasks + mc_tasks:
        trial = isinstance(t, TrialTask)
        label = _label(t)
        path = out / label["partition"]
        reason = _not_ours(path, trial) if path.exists() or path.is_symlink() else None
        if reason is not None:
            result.failed.append({**label, "reason": f"{path}: not written by pfdea batch ({reason}), so not "
                                  "overwritten; move it out of the output folder and run again"})
        elif not force and (_partition_meta(path) or {}).get("digest") == t.digest:
            result.skipped.append(label["partition"])
        else:
            (todo if trial else mc_todo).append(t)
    # partitions no longer in the plan (with ``ids``: only those of these subjects); pfdea's only
    wanted, mc_wanted = {t.name for t in tasks}, {t.name for t in mc_tasks}
    stale = [(p, True) for p in sorted(out.glob("*.parquet")) if p.name not in wanted]
    if mc_tasks:
        stale += [(p, False) for p in sorted((out / MONTECARLO).glob("*.parquet")) if p.name not in mc_wanted]
    for p, trial in stale:
        reason = _not_ours(p, trial)
        if reason is not None:
            result.warnings.append(_left_alone(out, p, reason))
        elif not trial or ids is None or (_partition_meta(p) or {}).get("subject_id") in set(ids):
            _remove(out, p, "no longer in the plan", result)

    reports = []          # (label dict, output dict)
    if todo or mc_todo:
        if workers == 0 and client is None and scheduler is None:
            reports = _run_serial(todo, mc_todo, parameters, str(out), progress)
        else:
            reports = _run_dask(todo, mc_todo, parameters, str(out), workers, scheduler, client, progress)
    for label, r in reports:
        if r.get("ok"):
            result.computed.append(r["name"])
            if r.get("warnings"):
                result.warnings.append({**label, "warnings": r["warnings"]})
        else:
            result.failed.append({**label, "reason": r.get("reason", "unknown error")})
            path = out / label["partition"]
            if path.exists() or path.is_symlink():      # an outdated partition must not stay in the table
                reason = _not_ours(path, not label["partition"].startswith(f"{MONTECARLO}/"))
                if reason is None:
                    _remove(out, path, "its recomputation failed", result)
                else:
                    result.warnings.append(_left_alone(out, path, reason))
    result.failed.sort(key=lambda f: f["partition"])
    result.warnings.sort(key=lambda f: f["partition"])
    result.computed.sort()
    warned = [w for w in result.warnings if w["subject_id"] is not None]
    if warned:
        warnings.warn(f"pfdea batch: {len(warned)} computed (subject, trial) results carry warnings "
                      f"(first: {warned[0]['subject_id']}, {warned[0]['trial']}: "
                      f"{warned[0]['warnings'][0]}); see BatchResult.warnings and the "
                      "*_n_beyond_search / *_n_over_thickness columns", BatchWarning, stacklevel=2)
    kept = {w["partition"]: w["warnings"][0] for w in result.warnings if w["subject_id"] is None}
    if kept:
        warnings.warn(f"pfdea batch: {len(kept)} *.parquet files in {out} were not written by pfdea batch and are "
                      f"left alone (first: {next(iter(kept.values()))}); see BatchResult.warnings",
                      BatchWarning, stacklevel=2)

    partitions = {}
    for t in tasks:
        if (out / t.name).exists() and not any(f["partition"] == t.name for f in result.failed):
            partitions[t.name] = {"subject_id": t.subject_id, "trial": t.trial, "digest": t.digest}
    record = {"pfdea": "batch", "versions": _versions(), "parameters": parameters,
              "cohort": tasks[0].cohort_dir if tasks else None, "inputs_sha256": inputs,
              "subjects": list(dict.fromkeys(t.subject_id for t in tasks)),
              "partitions": partitions, "failures": result.failed}
    if kept:
        record["not_pfdea_files"] = kept
    if mc_tasks:
        record["montecarlo"] = {"parameters": mc_parameters, "inputs_sha256": mc_inputs,
                                "partitions": {t.name: t.digest for t in mc_tasks}}
    _write_if_changed(out / PROVENANCE, json.dumps(record, indent=2, sort_keys=True, default=str) + "\n")
    result.wall_s = time.perf_counter() - start
    return result


def _remove(out: Path, path: Path, why: str, result: BatchResult) -> None:
    """Delete a partition pfdea wrote (checked by the caller with :func:`_not_ours`), list it in
    ``result.removed`` and log it."""
    rel = path.relative_to(out).as_posix()
    path.unlink()
    result.removed.append(rel)
    _log.info("pfdea batch: removed %s (%s)", path, why)


def _left_alone(out: Path, path: Path, reason: str) -> dict:
    """The :attr:`BatchResult.warnings` entry of a file in the output folder that pfdea did not write."""
    return {"subject_id": None, "trial": None, "partition": path.relative_to(out).as_posix(),
            "warnings": [f"{path}: not written by pfdea batch ({reason}), so left alone; pandas.read_parquet "
                         f"of {path.parent} reads it with the partitions: move it elsewhere"]}


def _label(t) -> dict:
    if isinstance(t, TrialTask):
        return {"subject_id": t.subject_id, "trial": t.trial, "partition": t.name}
    return {"subject_id": f"montecarlo:{t.specimen}", "trial": f"{t.method}/{t.scenario}/{t.position}/"
            f"chunk {t.chunk}", "partition": f"{MONTECARLO}/{t.name}"}


def _bar(total, progress):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc="pfdea batch", unit="task",
                disable=(not progress) if progress is not None else None)


def _run_serial(todo, mc_todo, parameters, out, progress):
    reports = []
    regs = {}
    with _bar(len(todo) + len(mc_todo), progress) as bar:
        for t in todo:
            if t.subject_id not in regs:
                regs[t.subject_id] = register_subject(t, parameters)
            reports.append((_label(t), run_trial(t, regs[t.subject_id], parameters, out)))
            bar.update()
        for t in mc_todo:
            reports.append((_label(t), run_mc_chunk(t, out)))
            bar.update()
    return reports


def _run_dask(todo, mc_todo, parameters, out, workers, scheduler, client, progress):
    from distributed import Client, as_completed

    cluster = own_client = None
    if client is None:
        if scheduler is not None:
            own_client = client = Client(scheduler)
        else:
            cluster = local_cluster(workers)
            own_client = client = Client(cluster, security=cluster.security)
    try:
        futures, labels, regs = [], {}, {}
        for t in todo:
            if t.subject_id not in regs:
                regs[t.subject_id] = client.submit(register_subject, t, parameters, pure=False,
                                                   key=f"register-{t.subject_id}-{uuid.uuid4().hex[:8]}")
            f = client.submit(run_trial, t, regs[t.subject_id], parameters, out, pure=False,
                              key=f"trial-{t.subject_id}-{t.trial}-{uuid.uuid4().hex[:8]}")
            futures.append(f)
            labels[f.key] = _label(t)
        for t in mc_todo:
            f = client.submit(run_mc_chunk, t, out, pure=False, key=f"mc-{t.name}-{uuid.uuid4().hex[:8]}")
            futures.append(f)
            labels[f.key] = _label(t)
        reports = []
        with _bar(len(futures), progress) as bar:
            for f in as_completed(futures):
                if f.status == "finished":
                    r = f.result()
                else:                                   # e.g. KilledWorker after repeated deaths
                    exc = f.exception()
                    r = {"ok": False, "reason": f"{type(exc).__name__}: {exc}"}
                reports.append((labels[f.key], r))
                bar.update()
        return reports
    finally:
        if own_client is not None:
            own_client.close()
        if cluster is not None:
            cluster.close()


# ------------------------------------------------------------------------------------ readers
def _trial_sort(df: pd.DataFrame, subjects=()) -> pd.DataFrame:
    from pfdea.layout import trial_number

    rank = {sid: i for i, sid in enumerate(subjects)}
    others = sorted(set(df.subject_id) - set(rank))
    rank.update({sid: len(subjects) + i for i, sid in enumerate(others)})
    key = df.trial.map(lambda n: trial_number(n) or 0)
    return (df.assign(_s=df.subject_id.map(rank), _t=key).sort_values(["_s", "_t", "frame"], kind="stable")
            .drop(columns=["_s", "_t"]).reset_index(drop=True))


def read_frames(out_dir) -> pd.DataFrame:
    """The frame table of a batch output folder, sorted by subject (in subjects.csv order, as the
    provenance records it), trial number and frame: the row order of
    :func:`pfdea.aims.gait.analyze_cohort`.

    Examples
    --------
    >>> read_frames("/nonexistent")
    Traceback (most recent call last):
    ...
    pfdea.errors.InputError: /nonexistent: no batch output (no *.parquet partitions); run `pfdea batch --out /nonexistent`
    """
    out = Path(out_dir)
    if not out.is_dir() or not any(out.glob("*.parquet")):
        raise InputError(f"{out}: no batch output (no *.parquet partitions); run `pfdea batch --out {out}`")
    df = pd.read_parquet(out)
    try:
        subjects = json.loads((out / PROVENANCE).read_text(encoding="utf-8")).get("subjects", [])
    except (OSError, ValueError):
        subjects = []
    return _trial_sort(df, subjects)[list(FRAME_COLUMNS)]


def read_montecarlo(out_dir) -> pd.DataFrame:
    """The Monte Carlo rows of a batch output folder (``OUT/_montecarlo``), sorted like
    :func:`pfdea.aims.sensitivity.kinematic_uncertainty` output (method, scenario, position, draw)."""
    folder = Path(out_dir) / MONTECARLO
    if not folder.is_dir() or not any(folder.glob("*.parquet")):
        raise InputError(f"{folder}: no Monte Carlo output; run `pfdea batch --mc-draws N --out {out_dir}`")
    df = pd.read_parquet(folder)
    facet = df.facet.map({f: i for i, f in enumerate(FACETS)})
    return (df.assign(_f=facet).sort_values(["method", "scenario", "position", "draw", "_f"], kind="stable")
            .drop(columns="_f").reset_index(drop=True))


def frames_to_facets(frames: pd.DataFrame) -> pd.DataFrame:
    """The frame table in the long layout of :func:`pfdea.aims.gait.subject_contact` (one row per
    subject, trial, time point and facet), for :func:`pfdea.aims.gait.average_trials` and the
    notebook 04 tables. Whole-number time points come back as integers (as gait writes them).

    Examples
    --------
    >>> import pandas as pd
    >>> row = {c: 0 for c in FRAME_COLUMNS}
    >>> row.update(subject_id="a", group="oa", side="R", trial="trial_1", lateral_mean_mpa=2.0)
    >>> frames_to_facets(pd.DataFrame([row])).facet.tolist()
    ['lateral', 'medial', 'total']
    """
    missing = [c for c in FRAME_COLUMNS if c not in frames.columns]
    if missing:
        raise InputError(f"frames_to_facets: columns {missing} missing (use read_frames)")
    parts = []
    keys = ["subject_id", "group", "side", "trial", "time_pct", "frame"]
    metrics = ["area_mm2", "mean_mpa", "peak_mpa", "force_n", "n_faces", "n_over_thickness", "n_beyond_search"]
    for k, f in enumerate(FACETS):
        p = frames[keys].copy()
        p["facet"] = f
        for m in metrics:
            p[m] = frames[f"{f}_{m}"].to_numpy()
        p["_order"] = np.arange(len(frames)) * len(FACETS) + k
        parts.append(p)
    out = pd.concat(parts).sort_values("_order").drop(columns="_order").reset_index(drop=True)
    t = out.time_pct.to_numpy(float)
    if len(t) and np.array_equal(t, np.round(t)):       # whole percents as integers, as gait writes them
        out["time_pct"] = t.astype("int64")
    return out


def report_failures(result: BatchResult, stream=None) -> None:
    """Print one line per removed partition (its path), per warning (of a task: subject, trial,
    message; of a file left alone: its path) and per failed task (subject, trial, reason) to
    ``stream`` (stderr)."""
    stream = sys.stderr if stream is None else stream
    for name in result.removed:
        print(f"pfdea batch: removed {Path(result.out_dir) / name}", file=stream)
    for w in result.warnings:
        for message in w["warnings"]:
            where = f"subject {w['subject_id']}, {w['trial']}" if w["subject_id"] is not None else w["partition"]
            print(f"pfdea batch: WARNING {where}: {message}", file=stream)
    for f in result.failed:
        print(f"pfdea batch: FAILED subject {f['subject_id']}, {f['trial']}: {f['reason']}", file=stream)
