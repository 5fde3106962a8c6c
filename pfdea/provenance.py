"""Provenance of pipeline outputs: every table written to data/processed gets a JSON beside it.

The JSON names the pfdea version, the parameters, and the SHA-256 of each input file, so a
collaborator can tell exactly what produced a number.
"""
from __future__ import annotations

import datetime
import json
import platform
from pathlib import Path
from typing import Iterable, Mapping

import pandas as pd

from . import __version__
from .errors import InputError
from .outputs import file_sha256, replace_together, sha256_bytes
from .paths import PROCESSED, ROOT


__all__ = ["save_table", "read_table"]


def _relative(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def save_table(
    df: pd.DataFrame,
    name: str,
    parameters: Mapping | None = None,
    inputs: Iterable[str | Path] = (),
    out_dir: str | Path | None = None,
    warnings: Iterable[str] = (),
) -> Path:
    """Write ``df`` to ``<out_dir>/<name>.csv`` and its provenance to ``<name>.json``.

    Parameters
    ----------
    df : DataFrame
        The table (tidy rows).
    name : str
        File stem, e.g. ``"03_validation_facets"``.
    parameters : mapping, optional
        Parameters that produced the table (JSON-serialisable).
    inputs : iterable of paths
        Input files; each is hashed. Folders are hashed file by file.
    out_dir : path, optional
        Defaults to ``data/processed``.
    warnings : iterable of str
        Warnings raised while the table was computed (a result that may be wrong); recorded under
        ``"warnings"``.

    Returns
    -------
    Path of the CSV file.

    Examples
    --------
    >>> import tempfile, pandas as pd
    >>> out = save_table(pd.DataFrame({"a": [1]}), "demo", {"E": 1.0}, out_dir=tempfile.mkdtemp())
    >>> out.name
    'demo.csv'
    """
    out_dir = Path(out_dir) if out_dir is not None else PROCESSED
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / f"{name}.csv"
    table = df.to_csv(index=False, float_format="%.6g", lineterminator="\n").encode("utf-8")
    hashed = {}
    for item in inputs:
        item = Path(item)
        files = sorted(p for p in item.rglob("*") if p.is_file()) if item.is_dir() else [item]
        for f in files:
            hashed[_relative(f)] = file_sha256(f)
    record = {
        "table": csv_path.name,
        "table_sha256": sha256_bytes(table),
        "pfdea_version": __version__,
        "python": platform.python_version(),
        "parameters": dict(parameters or {}),
        "inputs_sha256": hashed,
        "created_utc": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "warnings": [str(w) for w in warnings],
        "rows": int(len(df)),
        "columns": [str(c) for c in df.columns],
    }
    if csv_path.is_file():
        # a run killed between the two renames below leaves this JSON beside the old table: naming the
        # old table's digest keeps that table pfdea's (pfdea.outputs.is_ours), while read_table refuses the pair
        record["previous_table_sha256"] = file_sha256(csv_path)
    # the pair is written together (temporary names, then renames, provenance first); neither replaces a
    # file pfdea did not write
    replace_together({out_dir / f"{name}.json": json.dumps(record, indent=2, sort_keys=True, default=str) + "\n",
                      csv_path: table})
    return csv_path


def read_table(csv_path: str | Path) -> pd.DataFrame:
    """Read a table written by :func:`save_table`, checking it against its provenance.

    Raises
    ------
    InputError
        The CSV or its provenance JSON is missing or unreadable, or the CSV is not the table the
        JSON describes (its SHA-256 differs: the pair comes from two different runs, e.g. a run
        killed while saving, or the CSV was edited by hand).

    Examples
    --------
    >>> import tempfile, pandas as pd
    >>> out = save_table(pd.DataFrame({"a": [1.5]}), "demo", out_dir=tempfile.mkdtemp())
    >>> read_table(out).a.tolist()
    [1.5]
    """
    csv_path = Path(csv_path)
    meta_path = csv_path.with_suffix(".json")
    try:
        record = json.loads(meta_path.read_text())
    except FileNotFoundError:
        raise InputError(f"{meta_path}: missing; the table {csv_path.name} has no provenance") from None
    except ValueError as err:
        raise InputError(f"{meta_path}: not valid JSON ({err})") from None
    if not csv_path.is_file():
        raise InputError(f"{csv_path}: missing (its provenance {meta_path.name} is there)")
    sha = record.get("table_sha256")
    if sha is not None and sha != file_sha256(csv_path):
        raise InputError(f"{csv_path}: does not match its provenance {meta_path.name} (SHA-256 differs): the "
                         f"table and its provenance come from different runs (a run killed while saving?) or "
                         f"the table was edited; rerun the notebook or `pfdea run`")
    return pd.read_csv(csv_path)
