"""The whole study, end to end: what ``pfdea run`` executes and the notebooks show step by step.

Each aim lives in its own module, which exposes ``build(raw_dir, params) -> StudyTables``
(:mod:`pfdea.aims.tables`); its tables are saved, with provenance, by ``StudyTables.save``:

===============================  ==================================================  ========
module                           reproduces                                          notebook
===============================  ==================================================  ========
:mod:`pfdea.datasets`            the dissertation's published statistics (tables)    00
:mod:`pfdea.aims.repeatability`  Aim 1: rig repeatability (Tables 3.1-3.3)           01
:mod:`pfdea.aims.validation`     Aim 2: model building and film validation (ch. 4)   02, 03
:mod:`pfdea.aims.gait`           Aim 3: the gait cohort (ch. 5, App. D)              04
:mod:`pfdea.aims.sensitivity`    Appendix C and kinematic uncertainty                05
:mod:`pfdea.aims.symptoms`       Aim 3's open questions: stress vs symptoms, power   09
===============================  ==================================================  ========
"""
from __future__ import annotations

import importlib
import time
from pathlib import Path

from pfdea.aims.tables import collect_warnings
from pfdea.errors import InputError
from pfdea.paths import PROCESSED, RAW

#: (module, what it needs under raw_dir) in the order the study runs.
STEPS = (
    ("repeatability", "specimens"),
    ("validation", "specimens"),
    ("gait", "cohort"),
    ("sensitivity", "specimens"),
    ("seating", "specimens"),
    ("lesions", "cohort"),
    ("symptoms", "cohort"),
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
    from pfdea.aims.tables import StudyTables
    from pfdea.datasets import DISSERTATION_DIR, published_comparison

    comparison = published_comparison(n_draws=n_draws, seed=seed)
    StudyTables("00_published_numbers", {"00_published_numbers": comparison}, {"n_draws": n_draws, "seed": seed},
                [DISSERTATION_DIR], decimals=6).save(out_dir)
    return {"00_published_numbers": comparison}


def run_all(raw: str | Path = RAW, out_dir: str | Path = PROCESSED, log=print) -> dict:
    """Run every step of the study whose inputs exist under ``raw``; returns all tables by name.

    Each aim is ``build(raw, None) -> StudyTables`` followed by :meth:`StudyTables.save`. An aim whose
    input folder (``specimens/`` or ``cohort/``) is absent is skipped with a line saying so; when none
    can run, :class:`~pfdea.errors.InputError` names what is missing (generate the synthetic inputs
    with ``pfdea phantom`` and ``pfdea phantom --cohort``).
    """
    raw, out_dir = Path(raw), Path(out_dir)
    if not raw.is_dir():
        raise InputError(f"{raw}: raw data folder not found")
    runnable = [(name, needs) for name, needs in STEPS if (raw / needs).is_dir()]
    if not runnable:
        raise InputError(f"{raw}: neither specimens/ nor cohort/ is here; write the synthetic inputs with "
                         f"`pfdea phantom --out {raw}` and `pfdea phantom --cohort --out {raw}`")
    tables = {}
    start = time.perf_counter()
    log("published numbers (dissertation tables) ...")
    tables.update(published_numbers(out_dir))
    for name, needs in STEPS:
        if (name, needs) not in runnable:
            log(f"{name}: skipped ({raw / needs} not found)")
            continue
        t0 = time.perf_counter()
        log(f"{name} ...")
        module = importlib.import_module(f"pfdea.aims.{name}")
        with collect_warnings() as notes:
            result = module.build(raw, None)
        result.notes.extend(n for n in notes if n not in result.notes)
        result.save(out_dir)
        tables.update(result.tables)
        log(f"  {name} done in {time.perf_counter() - t0:.0f} s")
    log(f"study done in {time.perf_counter() - start:.0f} s: {len(tables)} tables in {out_dir}")
    return tables
