"""pfdea: kinematically-driven discrete element analysis (DEA) of the patellofemoral joint.

Submodules are imported on first use, so ``import pfdea`` is quick and ``pfdea.contact.solve``
works without importing each module by hand::

    import pfdea
    mesh = pfdea.mesh.load("patella_cartilage.stl")
"""
from __future__ import annotations

import importlib

__version__ = "0.1.0"

_SUBMODULES = (
    # the toolkit (flat)
    "arithmetic", "contact", "datasets", "errors", "facets", "frames", "layout", "mesh", "model", "paths", "provenance",
    "outputs", "raycast", "registration", "sensor", "stats", "testing", "thickness", "opensim", "jam",
    "equilibrium", "lesions", "imaging",
    # families: the study, the synthetic data, figures and reports, benchmarks; the command line
    "aims", "synth", "viz", "bench", "cli",
)

__all__ = ["__version__", *_SUBMODULES]


def __getattr__(name):
    if name in _SUBMODULES:
        module = importlib.import_module(f".{name}", __name__)
        globals()[name] = module
        return module
    raise AttributeError(f"module 'pfdea' has no attribute {name!r}")
