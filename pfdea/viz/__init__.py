"""Figures and HTML reports: :mod:`pfdea.viz.plots` (maps, Bland-Altman, 3-D meshes),
:mod:`pfdea.viz.report` (notebooks -> self-contained HTML)."""
