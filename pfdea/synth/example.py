"""A small example specimen and cohort for docstrings, tests and first steps, made once.

The files are the documented data layout (:mod:`pfdea.layout`), written by the phantom generator
on first use and reused afterwards, so that examples cost one generation instead of one per
example. Everything here is SYNTHETIC.

By default each process writes its own copy into a temporary folder, removed when it exits. When
``$PFDEA_EXAMPLE_CACHE`` names a folder, processes share it instead: the first one to need a
part writes it (under a file lock, with a completion marker, so that a killed writer leaves
nothing that is read as complete) and the others read it. The test suite sets it to a fresh folder
for each run, so that the tests, the doctests and their worker processes share one generation.

Examples
--------
>>> from pfdea.synth.example import example_specimen_dir
>>> (example_specimen_dir() / "specimen.json").is_file()
True
"""
from __future__ import annotations

import atexit
import functools
import os
import shutil
import tempfile
from pathlib import Path

try:
    import fcntl
except ImportError:                             # no POSIX file locks (Windows): one copy per process
    fcntl = None

__all__ = ["EXAMPLE_EDGE_MM", "EXAMPLE_COHORT_IDS", "SHARED_CACHE_VARIABLE", "example_specimen_dir",
           "example_raw_dir", "example_cohort_dir", "example_model", "phantom_raw_dir"]

#: Cartilage edge length (mm) of the example specimen: coarse, so that it is quick to make and solve.
EXAMPLE_EDGE_MM = 3.0
#: Convergence meshes (mm) written beside the example specimens (a two-size convergence study).
EXAMPLE_CONVERGENCE_EDGES_MM = (4.0, 3.0)
#: Subjects of the example cohort (two controls, two OA).
EXAMPLE_COHORT_IDS = ("s04", "s07", "s03", "s06")
#: Environment variable naming a folder that processes share for the example files.
SHARED_CACHE_VARIABLE = "PFDEA_EXAMPLE_CACHE"


@functools.lru_cache(maxsize=1)
def _process_root() -> Path:
    root = Path(tempfile.mkdtemp(prefix="pfdea-example-"))
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    return root


def _cache_root() -> Path:
    """The shared folder named by ``$PFDEA_EXAMPLE_CACHE``, else this process's temporary folder
    (always the latter without POSIX file locks)."""
    shared = os.environ.get(SHARED_CACHE_VARIABLE)
    return Path(shared) if shared and fcntl is not None else _process_root()


def _written_once(root: Path, part: str, write) -> Path:
    """``root/<part>``, written by ``write(root)`` unless a completed copy is there already."""
    root.mkdir(parents=True, exist_ok=True)
    complete = root / f".{part}.complete"
    with open(root / f".{part}.lock", "w") as lock:
        if fcntl is not None:
            fcntl.flock(lock, fcntl.LOCK_EX)    # released when the file closes
        if not complete.is_file():
            shutil.rmtree(root / part, ignore_errors=True)      # what a killed writer may have left
            write(root)
            complete.write_text("")
    return root / part


@functools.lru_cache(maxsize=None)
def phantom_raw_dir(edge_mm: float = EXAMPLE_EDGE_MM, numbers: tuple = (1, 2),
                    convergence_edges: tuple = EXAMPLE_CONVERGENCE_EDGES_MM) -> Path:
    """A raw-data folder holding phantom specimens ``numbers`` (default seed) at ``edge_mm`` under
    ``specimens/``, written once (see the module notes on ``$PFDEA_EXAMPLE_CACHE``).

    Do not modify the files: every later caller reads the same folder.

    Examples
    --------
    >>> from pfdea.synth.example import phantom_raw_dir
    >>> sorted(p.name for p in (phantom_raw_dir() / "specimens").iterdir())
    ['specimen_1', 'specimen_2']
    """
    from pfdea.synth.specimens import write_specimens

    numbers, convergence_edges = tuple(int(n) for n in numbers), tuple(float(e) for e in convergence_edges)
    name = (f"phantom-edge{float(edge_mm):g}-n{'_'.join(map(str, numbers))}"
            f"-conv{'_'.join(f'{e:g}' for e in convergence_edges) or 'none'}")
    return _written_once(_cache_root() / name, "specimens", lambda root: write_specimens(
        root, numbers=numbers, edge_mm=float(edge_mm), convergence_edges=convergence_edges)).parent


def example_specimen_dir() -> Path:
    """Folder of synthetic specimen 1 (cartilage at :data:`EXAMPLE_EDGE_MM`; specimen 2 is written beside
    it, for the two-specimen statistics of Aim 2), written once.

    Do not modify the files: every later caller reads the same folder.
    """
    return phantom_raw_dir() / "specimens" / "specimen_1"


def example_raw_dir() -> Path:
    """The raw-data folder holding :func:`example_specimen_dir` under ``specimens/`` (and, once
    :func:`example_cohort_dir` was called, the example cohort under ``cohort/``)."""
    return phantom_raw_dir()


@functools.lru_cache(maxsize=1)
def example_cohort_dir() -> Path:
    """The ``cohort`` folder of a four-subject synthetic cohort (:data:`EXAMPLE_COHORT_IDS`), written once."""
    from pfdea.synth.cohort import write_cohort

    return _written_once(example_raw_dir(), "cohort", lambda root: write_cohort(root, ids=list(EXAMPLE_COHORT_IDS)))


@functools.lru_cache(maxsize=1)
def example_model():
    """:class:`pfdea.model.JointModel` of :func:`example_specimen_dir` (cached; treat as read-only)."""
    from pfdea.model import JointModel

    return JointModel.from_directory(example_specimen_dir())
