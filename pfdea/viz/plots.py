"""Figures shared by the notebooks: face-value maps, film maps, Bland-Altman, interactive 3-D meshes.

All functions draw on a given matplotlib ``Axes`` (or return a plotly figure) and return it, so
notebooks stay thin and every figure of the same kind looks the same. Their look (resolution,
layout, colour-scale caps, units, orientation words) comes from :mod:`pfdea.viz.style`.
"""
from __future__ import annotations

import numpy as np

from pfdea.errors import InputError
from pfdea.viz import style


__all__ = ["project", "face_map", "sensor_map", "bland_altman_plot", "mesh3d_figure", "show_interactive"]


def _face_values(mesh, values, name="values"):
    values = np.asarray(values, dtype=float)
    if values.shape != (len(mesh.faces),):
        raise InputError(f"{name}: expected one value per face ({len(mesh.faces)}), got shape {values.shape}")
    return values


def project(points, T_frame_world=None):
    """Points expressed in a frame (``T_frame_world @ p``); identity when no frame is given.

    Examples
    --------
    >>> project(np.array([[1.0, 2.0, 3.0]])).tolist()
    [[1.0, 2.0, 3.0]]
    """
    points = np.asarray(points, dtype=float)
    if T_frame_world is None:
        return points
    T = np.asarray(T_frame_world, dtype=float)
    return points @ T[:3, :3].T + T[:3, 3]


def face_map(ax, mesh, values, T_frame_world=None, axes=(0, 2), cmap="viridis", vmin=None, vmax=None,
             label="", mask=None, colorbar=True, scale=None, unit="mm"):
    """Draw per-face values of a surface seen along one axis of a frame (a flat "map").

    Parameters
    ----------
    ax : matplotlib Axes
    mesh : trimesh.Trimesh
    values : (n_faces,) array
    T_frame_world : 4x4, optional
        Frame to view the surface in (e.g. the inverse of the patellar frame); identity if omitted.
    axes : (int, int)
        Which frame coordinates go to the plot's x and y (default x = medial-lateral, y = superior).
    mask : (n_faces,) bool, optional
        Faces to draw (others are drawn light grey), e.g. ``result.in_contact``.
    scale : pfdea.viz.style.ColorScale, optional
        Colour limits shared with other panels (overrides ``vmin``/``vmax``); the colour bar then
        states its cap (``label`` is "quantity (unit)").
    unit : str
        Unit of the frame coordinates, written on both axes (default mm).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt, trimesh
    >>> m = trimesh.creation.box()
    >>> ax = face_map(plt.subplots()[1], m, np.arange(len(m.faces)), axes=(0, 1))
    >>> ax.get_xlabel(), ax.get_ylabel()
    ('x (mm)', 'y (mm)')
    """
    from matplotlib.collections import PolyCollection

    values = _face_values(mesh, values)
    verts = project(mesh.vertices, T_frame_world)
    tri = verts[mesh.faces][:, :, list(axes)]
    shown = np.ones(len(values), bool) if mask is None else np.asarray(mask, bool)
    if (~shown).any():
        ax.add_collection(PolyCollection(tri[~shown], facecolors="0.88", edgecolors="none"))
    # edges drawn in each face's own colour: no hairline seams between antialiased faces
    coll = PolyCollection(tri[shown], array=values[shown], cmap=cmap, edgecolors="face", linewidths=0.3)
    if scale is not None:
        vmin, vmax = scale.vmin, scale.vmax
    if vmin is not None or vmax is not None:
        coll.set_clim(vmin, vmax)
    ax.add_collection(coll)
    ax.set_xlim(tri[..., 0].min(), tri[..., 0].max())
    ax.set_ylim(tri[..., 1].min(), tri[..., 1].max())
    ax.set_aspect("equal")
    names = "xyz"
    ax.set_xlabel(f"{names[axes[0]]} ({unit})")
    ax.set_ylabel(f"{names[axes[1]]} ({unit})")
    if colorbar:
        if scale is not None:
            quantity, _, u = label.partition(" (")
            style.colorbar(ax.figure, coll, ax, scale, quantity or "value", u.rstrip(")"))
        else:
            ax.figure.colorbar(coll, ax=ax, label=label, shrink=0.8)
    return ax


def sensor_map(ax, pressure, spacing_mm=(1.27, 1.27), vmin=0.0, vmax=None, cmap="viridis", label="MPa",
               colorbar=True, scale=None):
    """Draw one pressure-film frame (rows x cols, MPa) with millimetre axes (row 0 at the top).

    ``scale`` (a :class:`pfdea.viz.style.ColorScale`) sets shared colour limits and makes the colour
    bar state the cap; sensels at or below zero are left blank.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> ax = sensor_map(plt.subplots()[1], np.eye(4))
    """
    pressure = np.asarray(pressure, dtype=float)
    if pressure.ndim != 2:
        raise InputError(f"pressure: expected a 2-D frame, got shape {pressure.shape}")
    rows, cols = pressure.shape
    extent = (0, cols * spacing_mm[1], rows * spacing_mm[0], 0)
    shown = np.ma.masked_less_equal(pressure, 0.0)
    if scale is not None:
        vmin, vmax = scale.vmin, scale.vmax
    im = ax.imshow(shown, extent=extent, vmin=vmin, vmax=vmax, cmap=cmap, interpolation="nearest")
    ax.set_xlabel("film column (mm)")
    ax.set_ylabel("film row (mm)")
    if colorbar:
        if scale is not None:
            style.colorbar(ax.figure, im, ax, scale, "pressure", label)
        else:
            ax.figure.colorbar(im, ax=ax, label=label, shrink=0.8)
    return ax


def bland_altman_plot(ax, model, reference, ba=None, label=None, unit="ratio, no unit", **scatter_kw):
    """Bland-Altman plot: difference (model - reference) against the mean, with bias and 95 % limits.

    ``ba`` is a :class:`pfdea.stats.BlandAltman`; computed with :func:`pfdea.stats.bland_altman` if omitted.
    ``unit`` is written on both axes (default: the dimensionless lateral / medial ratios the study
    compares; pass e.g. ``"MPa"`` for stresses).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> ax = bland_altman_plot(plt.subplots()[1], [1.0, 2.0, 3.1, 4.2], [1.1, 1.9, 3.0, 4.0])
    """
    from pfdea import stats

    model = np.asarray(model, dtype=float)
    reference = np.asarray(reference, dtype=float)
    ba = ba if ba is not None else stats.bland_altman(model, reference)
    ax.scatter((model + reference) / 2, model - reference, label=label, **scatter_kw)
    for y, linestyle in ((ba.bias, "-"), (ba.lower, "--"), (ba.upper, "--")):
        ax.axhline(y, color="0.3", linestyle=linestyle, linewidth=1)
    ax.set_xlabel(f"mean of model and reference ({unit})")
    ax.set_ylabel(f"model - reference ({unit})")
    return ax


def mesh3d_figure(mesh, values, title="", colorbar_title="", cmap="Viridis", cmin=None, cmax=None,
                  unit="mm", frame="", percentile=style.CAP_PERCENTILE):
    """Interactive plotly ``Mesh3d`` of a surface coloured by per-face values (rotate it in the browser).

    The axes are titled with their unit (``unit``, and ``frame`` when given, e.g. "MR frame"); when
    ``cmax`` is not given the colour scale stops at the ``percentile`` of the values above ``cmin``
    (:func:`pfdea.viz.style.color_scale`), and the colour-bar title says so.

    Examples
    --------
    >>> import trimesh
    >>> m = trimesh.creation.icosphere(subdivisions=1)
    >>> fig = mesh3d_figure(m, np.zeros(len(m.faces)), colorbar_title="MPa")
    >>> fig.data[0].type, fig.layout.scene.zaxis.title.text
    ('mesh3d', 'z (mm)')
    """
    import plotly.graph_objects as go

    values = _face_values(mesh, values)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    lo = float(np.nanmin(values)) if cmin is None else float(cmin)
    scale = style.color_scale(values, percentile=percentile, floor=lo, vmax=cmax)
    note = scale.note(colorbar_title if len(colorbar_title) <= 4 else "")
    trace = go.Mesh3d(x=v[:, 0], y=v[:, 1], z=v[:, 2], i=f[:, 0], j=f[:, 1], k=f[:, 2],
                      intensity=values, intensitymode="cell", colorscale=cmap, cmin=scale.vmin, cmax=scale.vmax,
                      colorbar=dict(title=dict(text=f"{colorbar_title}<br><sub>{note}</sub>" if colorbar_title
                                               else f"<sub>{note}</sub>")), flatshading=True)
    fig = go.Figure(trace)
    fig.update_layout(title=title, scene=dict(aspectmode="data"), margin=dict(l=0, r=0, t=40, b=0),
                      height=450)
    return style.scene_axes(fig, unit=unit, frame=frame)


def show_interactive(fig):
    """Display a plotly figure in the notebook as HTML (rotate it with the mouse).

    The stored notebooks link plotly.js instead of carrying it (they stay small);
    :func:`pfdea.viz.report.export_html` puts the library inline into the HTML reports, so those work
    offline. The output is volatile (random element ids): notebooks mark such cells
    ``# NBVAL_IGNORE_OUTPUT``.
    """
    from IPython.display import HTML, display

    display(HTML(fig.to_html(include_plotlyjs="cdn", full_html=False)))
