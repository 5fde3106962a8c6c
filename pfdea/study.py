"""The whole study, end to end: what ``pfdea run`` executes and the notebooks show step by step.

Each aim lives in its own module, which exposes ``run(raw_dir, out_dir) -> dict[str, DataFrame]``
and saves its tables (with provenance) to ``out_dir``:

======================  ==================================================  ========
module                  reproduces                                          notebook
======================  ==================================================  ========
:mod:`pfdea.datasets`   the dissertation's published statistics (tables)    00
:mod:`pfdea.repeatability`  Aim 1: rig repeatability (Tables 3.1-3.3)       01
:mod:`pfdea.validation` Aim 2: model building and film validation (ch. 4)   02, 03
:mod:`pfdea.gait`       Aim 3: the gait cohort (ch. 5, App. D)              04
:mod:`pfdea.sensitivity`  Appendix C and kinematic uncertainty              05
======================  ==================================================  ========
"""
from __future__ import annotations

import importlib
import time
from pathlib import Path

from .errors import InputError
from .paths import PROCESSED, RAW

#: (module, what it needs under raw_dir) in the order the study runs.
STEPS = (
    ("repeatability", "specimens"),
    ("validation", "specimens"),
    ("gait", "cohort"),
    ("sensitivity", "specimens"),
)


def published_numbers(out_dir: str | Path = PROCESSED, n_draws: int = 200, seed: int = 0):
    """Recompute the dissertation's published statistics from its tables and save the comparison.

    Examples
    --------
    >>> import tempfile
    >>> tables = published_numbers(tempfile.mkdtemp(), n_draws=10)
    >>> sorted(tables)
    ['00_published_numbers']
    """
    from .datasets import DISSERTATION_DIR, published_comparison
    from .provenance import save_table

    comparison = published_comparison(n_draws=n_draws, seed=seed)
    save_table(comparison.round(6), "00_published_numbers", {"n_draws": n_draws, "seed": seed},
               [DISSERTATION_DIR], out_dir=out_dir)
    return {"00_published_numbers": comparison}


def run_all(raw: str | Path = RAW, out_dir: str | Path = PROCESSED, log=print) -> dict:
    """Run every step of the study on the raw data folder; returns all tables by name.

    Raises :class:`~pfdea.errors.InputError` naming the missing folder when the inputs of a step
    are absent (generate the synthetic ones with ``pfdea phantom`` and ``pfdea phantom --cohort``).
    """
    raw, out_dir = Path(raw), Path(out_dir)
    for _, needs in STEPS:
        if not (raw / needs).is_dir():
            raise InputError(f"{raw / needs}: folder not found; write the synthetic inputs with "
                             f"`pfdea phantom --out {raw}` and `pfdea phantom --cohort --out {raw}`")
    tables = {}
    start = time.perf_counter()
    log("published numbers (dissertation tables) ...")
    tables.update(published_numbers(out_dir))
    for name, _ in STEPS:
        t0 = time.perf_counter()
        log(f"{name} ...")
        module = importlib.import_module(f".{name}", __package__)
        tables.update(module.run(raw_dir=raw, out_dir=out_dir))
        log(f"  {name} done in {time.perf_counter() - t0:.0f} s")
    log(f"study done in {time.perf_counter() - start:.0f} s: {len(tables)} tables in {out_dir}")
    return tables
