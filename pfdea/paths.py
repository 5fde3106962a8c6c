"""Where pfdea's files live: the repository's data folders and the shipped real knee (package data).

All paths are derived from the installed package location (pfdea is installed editable from its
repository), so notebooks, the command line and tests never need absolute paths.
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["ROOT", "RAW", "PROCESSED", "REPORTS", "NOTEBOOKS", "knee_geometry_dir"]


#: Repository root (the folder holding ``pfdea/``, ``data/``, ``notebooks/``).
ROOT = Path(__file__).resolve().parent.parent
#: Raw inputs: dissertation tables, phantom specimens and cohort. Read-only to the pipeline.
RAW = ROOT / "data" / "raw"
#: Outputs of the pipeline (CSV/JSON with provenance). Never hand-edited.
PROCESSED = ROOT / "data" / "processed"
#: HTML exports of the notebooks.
REPORTS = ROOT / "reports"
#: Ordered notebooks, one per aim.
NOTEBOOKS = ROOT / "notebooks"


def knee_geometry_dir() -> Path:
    """Folder of the real Lenhart 2015 knee shipped with pfdea (surfaces and OpenSim JAM files).

    The knee is package data, ``pfdea/data/lenhart2015`` (found with
    :func:`pfdea.datasets.data_path`; ``data/raw/real/lenhart2015`` in the repository links there):
    the four surfaces (binary STL, metres, body frames of ``lenhart2015.osim``), the model and the
    JAM simulation files, with ``SOURCE.md`` and the licence. ``$PFDEA_KNEE_GEOMETRY``, when set,
    names another folder laid out the same way, which is used instead.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    InputError
        ``$PFDEA_KNEE_GEOMETRY`` is set but holds no ``lenhart2015-R-patella-bone.stl``, or the
        shipped copy is missing from this installation.

    Examples
    --------
    >>> d = knee_geometry_dir()
    >>> (d / "lenhart2015-R-patella-bone.stl").exists(), (d / "lenhart2015.osim").exists()
    (True, True)
    """
    from pfdea.datasets import data_path
    from pfdea.errors import InputError

    env = os.environ.get("PFDEA_KNEE_GEOMETRY")
    if env:
        folder = Path(env)
        if not (folder / "lenhart2015-R-patella-bone.stl").exists():
            raise InputError(f"$PFDEA_KNEE_GEOMETRY={env!r}: no lenhart2015-R-patella-bone.stl in that folder; "
                             f"unset the variable to use the knee shipped with pfdea")
        return folder
    return data_path("lenhart2015")
