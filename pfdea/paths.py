"""Where pfdea's files live: the project's data folders and the shared real knee geometry.

All paths are derived from the installed package location (pfdea is installed editable from its
repository), so notebooks, the command line and tests never need absolute paths.
"""
from __future__ import annotations

import os
from pathlib import Path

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


def knee_geometry_dir() -> Path | None:
    """Folder of the real Lenhart 2015 knee surfaces, or ``None`` when it is not present.

    Looks at ``$PFDEA_KNEE_GEOMETRY`` first, then ``../shared/data/knee-geometry/lenhart2015``
    beside the repository. The files are read in place, never copied into the project.

    Examples
    --------
    >>> d = knee_geometry_dir()
    >>> d is None or (d / "lenhart2015-R-patella-bone.stl").exists()
    True
    """
    env = os.environ.get("PFDEA_KNEE_GEOMETRY")
    candidates = [Path(env)] if env else []
    candidates.append(ROOT.parent / "shared" / "data" / "knee-geometry" / "lenhart2015")
    for c in candidates:
        if (c / "lenhart2015-R-patella-bone.stl").exists():
            return c
    return None
