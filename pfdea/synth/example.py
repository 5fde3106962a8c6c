"""A small example specimen and cohort for docstrings, tests and first steps, made once per process.

The files are the documented data layout (:mod:`pfdea.layout`), written by the phantom generator
into a temporary folder on first use and reused afterwards, so that examples cost one generation
per run instead of one per example. Everything here is SYNTHETIC.

Examples
--------
>>> from pfdea.synth.example import example_specimen_dir
>>> (example_specimen_dir() / "specimen.json").is_file()
True
"""
from __future__ import annotations

import atexit
import functools
import shutil
import tempfile
from pathlib import Path

__all__ = ["EXAMPLE_EDGE_MM", "EXAMPLE_COHORT_IDS", "example_specimen_dir", "example_raw_dir", "example_cohort_dir",
           "example_model"]

#: Cartilage edge length (mm) of the example specimen: coarse, so that it is quick to make and solve.
EXAMPLE_EDGE_MM = 3.0
#: Subjects of the example cohort (two controls, two OA).
EXAMPLE_COHORT_IDS = ("s04", "s07", "s03", "s06")


@functools.lru_cache(maxsize=1)
def _root() -> Path:
    root = Path(tempfile.mkdtemp(prefix="pfdea-example-"))
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    return root


@functools.lru_cache(maxsize=1)
def example_specimen_dir() -> Path:
    """Folder of synthetic specimen 1 (cartilage at :data:`EXAMPLE_EDGE_MM`; specimen 2 is written beside
    it, for the two-specimen statistics of Aim 2), written once per process.

    Do not modify the files: every later caller in the process reads the same folder.
    """
    from pfdea.synth.specimens import write_specimens

    return write_specimens(_root(), numbers=(1, 2), edge_mm=EXAMPLE_EDGE_MM, convergence_edges=(4.0, 3.0))[0]


def example_raw_dir() -> Path:
    """The raw-data folder holding :func:`example_specimen_dir` under ``specimens/`` (and, once
    :func:`example_cohort_dir` was called, the example cohort under ``cohort/``)."""
    return example_specimen_dir().parent.parent


@functools.lru_cache(maxsize=1)
def example_cohort_dir() -> Path:
    """The ``cohort`` folder of a four-subject synthetic cohort (:data:`EXAMPLE_COHORT_IDS`), written once."""
    from pfdea.synth.cohort import write_cohort

    return write_cohort(_root(), ids=list(EXAMPLE_COHORT_IDS))


@functools.lru_cache(maxsize=1)
def example_model():
    """:class:`pfdea.model.JointModel` of :func:`example_specimen_dir` (cached; treat as read-only)."""
    from pfdea.model import JointModel

    return JointModel.from_directory(example_specimen_dir())
