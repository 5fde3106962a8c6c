"""Figures and HTML reports: :mod:`pfdea.viz.plots` (maps, Bland-Altman, 3-D meshes),
:mod:`pfdea.viz.report` (notebooks -> self-contained HTML), :mod:`pfdea.viz.explorer` (the live
what-if app, ``pfdea.viz.explorer(model)``, and its offline sweep, ``pfdea.viz.explorer_sweep``)."""
# `pfdea.viz.explorer` names the function (the module stays importable as
# `from pfdea.viz.explorer import Explorer`, and is sys.modules["pfdea.viz.explorer"]).
from pfdea.viz.explorer import explorer, explorer_sweep

__all__ = ["explorer", "explorer_sweep"]
