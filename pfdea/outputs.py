"""How pfdea writes files: atomically, and never over a file it did not write.

One writer (:func:`write_atomic`, :func:`replace_together`) and one ownership test (:func:`is_ours`)
for every output of pfdea (tables and their provenance, the phantom, reports), so that

* a reader sees a file's old content or its new content, never a half-written one: the bytes go
  to a temporary name in the same folder, are flushed to disk, and are renamed over the target;
* a user's own file is never replaced: before a write, the target, if it exists, must be one that
  pfdea wrote, as its ownership record says (:func:`is_ours`).  Otherwise the write is refused
  with the path (:class:`~pfdea.errors.InputError`) and nothing is changed.

A file is pfdea's when

1. a written-files record (``.pfdea-written.json``, :func:`record_written`) in its folder or one
   above it lists it with its current SHA-256 (pfdea wrote it and nobody changed it since), or
2. it is a table with its provenance JSON beside it (``name.csv`` + ``name.json`` whose
   ``"table"`` names the CSV and whose ``"table_sha256"``, when recorded, is the CSV's, or the
   ``"previous_table_sha256"`` of the table it replaced: a run killed between the two renames), or that
   provenance JSON itself, or a batch's ``_provenance.json`` (docs/architecture.md, "Outputs").
   (A batch's Parquet partitions are recognised by their own metadata, in :mod:`pfdea.batch`.)

Examples
--------
>>> import tempfile, pathlib
>>> from pfdea.outputs import write_atomic, is_ours, record_written
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> _ = write_atomic(d / "a.txt", "pfdea wrote this\\n")
>>> is_ours(d / "a.txt")                 # no record says so yet
False
>>> record_written(d, [d / "a.txt"]); is_ours(d / "a.txt")
True
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Iterable

from .errors import InputError

__all__ = ["RECORD_NAME", "write_atomic", "replace_together", "writing", "temporary_beside", "record_written",
           "is_ours", "refuse_foreign", "sha256_bytes", "file_sha256", "write_folder"]

#: File name of the written-files record (a JSON map of relative path -> SHA-256).
RECORD_NAME = ".pfdea-written.json"


def sha256_bytes(data: bytes) -> str:
    """SHA-256 hex digest of ``data``."""
    return hashlib.sha256(data).hexdigest()


def file_sha256(path) -> str:
    """SHA-256 hex digest of a file's bytes (the one file hash of pfdea: ownership records, provenance).

    Raises
    ------
    InputError
        ``path`` is not a file.

    Examples
    --------
    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "x.txt")
    >>> _ = open(p, "w").write("abc")
    >>> file_sha256(p)[:12]
    'ba7816bf8f01'
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file (cannot hash it for provenance)")
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def temporary_beside(path, keep_suffix: bool = False) -> Path:
    """A new, empty, hidden temporary file in ``path``'s folder (same file system: renames are atomic).

    Its name ends in ``.tmp`` (so that no glob of the target's kind, e.g. ``*.parquet``, sees it),
    or, with ``keep_suffix``, in the target's own suffixes (``x.nii.gz`` ->
    ``.x.<random>.tmp.nii.gz``), for a writer that picks its format by the suffix (SimpleITK).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    suffixes = "".join(path.suffixes) if keep_suffix else ""
    stem = path.name[: len(path.name) - len(suffixes)]
    fd, name = tempfile.mkstemp(prefix=f".{stem}.", suffix=f".tmp{suffixes}", dir=path.parent)
    os.close(fd)
    return Path(name)


@contextlib.contextmanager
def writing(path, check_owner: bool = True, keep_suffix: bool = False):
    """Yield a temporary path beside ``path`` for a writer that needs a file name (SimpleITK,
    pyarrow); when the block ends without an error the file is flushed to disk and renamed over
    ``path``, otherwise it is removed and ``path`` is left as it was.

    Parameters
    ----------
    path : path-like
    check_owner : bool
        As in :func:`write_atomic` (refused before anything is written).
    keep_suffix : bool
        The temporary name ends with the target's suffixes (:func:`temporary_beside`).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "t.bin"
    >>> with writing(target) as tmp:
    ...     _ = tmp.write_bytes(b"123")
    >>> target.read_bytes(), sorted(p.name for p in target.parent.iterdir())
    (b'123', ['t.bin'])
    """
    path = Path(path)
    if check_owner:
        refuse_foreign([path])
    tmp = temporary_beside(path, keep_suffix)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def _fill(tmp: Path, data) -> None:
    with open(tmp, "wb") as fh:
        fh.write(data.encode("utf-8") if isinstance(data, str) else bytes(data))
        fh.flush()
        os.fsync(fh.fileno())


def write_atomic(path, data, check_owner: bool = True) -> Path:
    """Write ``data`` (str as UTF-8, or bytes) to ``path`` atomically (temporary name, then rename).

    Parameters
    ----------
    path : path-like
    data : str or bytes
    check_owner : bool
        Refuse (:class:`~pfdea.errors.InputError`) when ``path`` exists and is not pfdea's
        (:func:`is_ours`).  Off only for files whose ownership the caller has established itself.

    Returns
    -------
    Path
    """
    return replace_together({path: data}, check_owner=check_owner)[0]


def replace_together(contents: dict, check_owner: bool = True) -> list[Path]:
    """Write several files so that they change together: every one is written to a temporary name
    first, then they are renamed into place one after another (in the given order).

    The renames follow each other within microseconds; a process killed between two of them leaves
    a mixed pair, which :func:`pfdea.provenance.read_table` detects (a table's provenance records
    the table's SHA-256).  If any target is not pfdea's, nothing is written.

    Parameters
    ----------
    contents : dict
        ``{path: str or bytes}``.
    check_owner : bool
        See :func:`write_atomic`.

    Returns
    -------
    list of Path
        The targets.
    """
    targets = [Path(p) for p in contents]
    if check_owner:
        refuse_foreign(targets)
    temps = []
    try:
        for target, data in zip(targets, contents.values()):
            tmp = temporary_beside(target)
            temps.append(tmp)
            _fill(tmp, data)
        for tmp, target in zip(temps, targets):
            os.replace(tmp, target)
    finally:
        for tmp in temps:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
    return targets


def refuse_foreign(paths: Iterable) -> None:
    """Raise :class:`~pfdea.errors.InputError` naming every existing path that is not pfdea's."""
    foreign = [Path(p) for p in paths if Path(p).exists() and not is_ours(p)]
    if foreign:
        shown = ", ".join(str(p) for p in foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
        raise InputError(f"{shown}: exists and was not written by pfdea (or was changed since); pfdea never "
                         f"overwrites a file it did not write. Move it away or choose another output folder")


@contextlib.contextmanager
def _locked(record: Path):
    """An exclusive lock on ``record`` (several processes may write one folder)."""
    import fcntl

    record.parent.mkdir(parents=True, exist_ok=True)
    with open(record.with_name(record.name + ".lock"), "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _read_record(record: Path) -> dict:
    try:
        data = json.loads(record.read_text())
    except (OSError, ValueError):
        return {}
    return data.get("files", {}) if isinstance(data, dict) else {}


def record_written(root, paths: Iterable) -> None:
    """Add ``paths`` (files under ``root``, with their current SHA-256) to ``root``'s written-files record."""
    root = Path(root)
    record = root / RECORD_NAME
    with _locked(record):
        files = _read_record(record)
        for p in paths:
            p = Path(p)
            files[p.resolve().relative_to(root.resolve()).as_posix()] = file_sha256(p)
        text = json.dumps({"what": "files written by pfdea (relative path: SHA-256)", "files": files},
                          indent=0, sort_keys=True) + "\n"
        replace_together({record: text}, check_owner=False)


def _listed(path: Path) -> bool:
    resolved = path.resolve()
    for folder in list(resolved.parents)[:6]:
        record = folder / RECORD_NAME
        if record.is_file():
            sha = _read_record(record).get(resolved.relative_to(folder).as_posix())
            if sha is not None:
                return sha == file_sha256(resolved)
    return False


def _provenance_pair(path: Path) -> bool:
    try:
        if path.suffix == ".csv":
            record = json.loads(path.with_suffix(".json").read_text())
            if not (isinstance(record, dict) and record.get("table") == path.name and "pfdea_version" in record):
                return False
            sha = record.get("table_sha256")
            if sha is None:                      # written by a pfdea that did not record it
                return True
            return file_sha256(path) in (sha, record.get("previous_table_sha256"))
        if path.suffix == ".json":
            record = json.loads(path.read_text())
            return isinstance(record, dict) and (("pfdea_version" in record and "table" in record)
                                                 or record.get("pfdea") == "batch")
    except (OSError, ValueError):
        return False
    return False


def is_ours(path) -> bool:
    """Whether ``path`` is a file pfdea wrote (see the module docstring); ``False`` for a missing file.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from pfdea.outputs import is_ours
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "mine.csv"
    >>> _ = p.write_text("a\\n1\\n")
    >>> is_ours(p)
    False
    """
    path = Path(path)
    if path.name == RECORD_NAME:
        return True
    if not path.is_file():
        return False
    return _listed(path) or _provenance_pair(path)


def write_folder(out, part: str, write, who: str = "pfdea") -> Path:
    """``out/<part>``, written by ``write(parent)`` (which writes ``parent/<part>``), safely.

    Everything is written into the hidden sibling ``out/.<part>.partial-<pid>`` first, so an
    interrupted run leaves nothing that ``--skip-existing`` would take for data (an error or Ctrl-C
    removes the partial folder; a killed process leaves it hidden, and the next run says so).  A new
    folder is then renamed into place.  Into an existing folder each file is moved over its old
    version only if pfdea wrote that version (:func:`pfdea.outputs.is_ours`: listed with its
    SHA-256 in the folder's written-files record); if any is a user's own file (or was edited), the
    run is refused with the paths and nothing is changed.  Other files in the folder are left alone.
    Every file written is added to the folder's written-files record (:func:`record_written`).

    Raises
    ------
    InputError
        A file to be replaced is not pfdea's.
    """
    import shutil
    import sys

    out = Path(out)
    target = out / part
    out.mkdir(parents=True, exist_ok=True)
    for leftover in sorted(out.glob(f".{part}.partial-*")):
        print(f"{who}: {leftover} is left from an interrupted run (safe to delete)", file=sys.stderr)
    staging = out / f".{part}.partial-{os.getpid()}"
    shutil.rmtree(staging, ignore_errors=True)
    try:
        write(staging)
        fresh = staging / part
        files = sorted(p for p in fresh.rglob("*") if p.is_file())
        if not target.exists():
            record_written(fresh, files)
            os.rename(fresh, target)
        else:
            destinations = [target / p.relative_to(fresh) for p in files]
            refuse_foreign(destinations)
            for source, destination in zip(files, destinations):
                destination.parent.mkdir(parents=True, exist_ok=True)
                os.replace(source, destination)
            record_written(target, destinations)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return target
