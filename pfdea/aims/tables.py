"""The one contract of every aim: ``build(raw_dir, params) -> StudyTables``.

A :class:`StudyTables` holds the tables an aim computed, the parameters that produced them and the
input files they were computed from. Provenance is written from this object only
(:meth:`StudyTables.save`), so that ``pfdea run``, the batch runner and the notebooks record the same
parameters for the same tables.

Examples
--------
>>> import tempfile, pandas as pd
>>> st = StudyTables("demo", {"00_demo": pd.DataFrame({"a": [1.23456789]})}, {"n": 1}, [])
>>> sorted(st), [p.name for p in st.save(tempfile.mkdtemp()).values()]
(['00_demo'], ['00_demo.csv'])
"""
from __future__ import annotations

import contextlib
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from pfdea.errors import InputError

__all__ = ["StudyTables", "merge_parameters", "collect_warnings"]


@dataclass
class StudyTables(Mapping):
    """Tables of one aim with their parameters and inputs; reads like a dict of DataFrames.

    Attributes
    ----------
    name : str
        The aim, e.g. ``"01_repeatability"``.
    tables : dict of str -> DataFrame
        Table name (the CSV stem, e.g. ``"01_table_3_1"``) -> table.
    parameters : dict
        Everything that produced the tables (JSON-serialisable); written to each table's provenance.
    inputs : list of Path
        Files and folders the tables were computed from; hashed into the provenance.
    decimals : int, optional
        Round numeric columns to this many decimals when saving (None: as computed).
    notes : list of str
        Warnings raised while the tables were computed (:func:`collect_warnings`); written to every
        table's provenance.
    """

    name: str
    tables: dict
    parameters: dict
    inputs: list
    decimals: int | None = None
    notes: list = field(default_factory=list)

    def __getitem__(self, key):
        return self.tables[key]

    def __iter__(self):
        return iter(self.tables)

    def __len__(self):
        return len(self.tables)

    def save(self, out_dir=None) -> dict[str, Path]:
        """Write every table to ``<out_dir>/<table>.csv`` with its provenance JSON
        (:func:`pfdea.provenance.save_table`); returns table name -> CSV path."""
        from pfdea.provenance import save_table

        out = {}
        for table, df in self.tables.items():
            frame = df.round(self.decimals) if self.decimals is not None else df
            out[table] = save_table(frame, table, {"study": self.name, **self.parameters}, self.inputs, out_dir,
                                    warnings=self.notes)
        return out


def merge_parameters(defaults: Mapping, params: Mapping | None, where: str) -> dict:
    """``defaults`` updated by ``params``; an unknown key is an error naming the valid ones.

    Examples
    --------
    >>> merge_parameters({"a": 1, "b": 2}, {"b": 3}, "demo")
    {'a': 1, 'b': 3}
    """
    out = dict(defaults)
    unknown = sorted(set(params or {}) - set(defaults))
    if unknown:
        raise InputError(f"{where}: unknown parameters {unknown}; valid are {sorted(defaults)}")
    out.update(params or {})
    return out


def as_dataframes(tables: Mapping) -> dict[str, pd.DataFrame]:
    """Check that every table is a DataFrame (a None or a dict is a bug in the aim)."""
    bad = [k for k, v in tables.items() if not isinstance(v, pd.DataFrame)]
    if bad:
        raise InputError(f"StudyTables: {bad} are not DataFrames")
    return dict(tables)


@contextlib.contextmanager
def collect_warnings():
    """Record the warnings raised inside the block (and show them as usual); yields the list of
    their texts, de-duplicated in order, for :attr:`StudyTables.notes`.

    Examples
    --------
    >>> import warnings
    >>> with collect_warnings() as notes:
    ...     warnings.warn("film has blank sensels", UserWarning)
    >>> notes
    ['UserWarning: film has blank sensels']
    """
    notes: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        yield notes
    for w in caught:
        text = f"{w.category.__name__}: {w.message}"
        if text not in notes:
            notes.append(text)
        warnings.showwarning(w.message, w.category, w.filename, w.lineno)
