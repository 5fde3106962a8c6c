"""Benchmarks (``python -m pfdea.bench``): speed and accuracy figures, printed, never asserted.

Sections, run in one process so that ratios compare like with like:

* :mod:`pfdea.bench.contact`: time per pose of each contact method against trimesh's intersector,
  and the analytic error table;
* :mod:`pfdea.bench.kinematics`: cube-frame pose recovery and MR-to-CT ICP accuracy;
* :mod:`pfdea.bench.explorer`: the live explorer's updates per second on the Lenhart knee;
* further sections (:mod:`pfdea.bench.engines`, :mod:`pfdea.bench.seating`, ...) when present.
"""
from __future__ import annotations

import importlib
import importlib.util

#: Section modules in the order they print; each has ``main()`` or ``run()``.
SECTIONS = ("contact", "engines", "kinematics", "seating", "batch", "imaging", "explorer")


def main() -> None:
    """Run every benchmark section that exists and print its tables."""
    for name in SECTIONS:
        if importlib.util.find_spec(f"pfdea.bench.{name}") is None:
            continue
        module = importlib.import_module(f"pfdea.bench.{name}")
        print(f"== pfdea.bench.{name}")
        (getattr(module, "main", None) or module.run)()
        print()
