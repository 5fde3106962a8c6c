"""One look for every pfdea figure: resolution, layout, colour scales, units and map orientation.

Call :func:`use` once in a notebook (after ``%matplotlib inline``, if present) and draw with the
helpers below, so that every figure of the study follows the same rules:

* constrained layout (no overlapping labels) and at least 120 dpi on screen and on disk;
* colour scales chosen per figure from the data (:func:`color_scale`): shared by the panels of one
  comparison, capped at a high percentile of the loaded values, the cap written on the colour bar;
* a unit on every axis, 3-D (plotly) scenes included (:func:`scene_axes`);
* the same medial / lateral orientation words on every map (:func:`orient`), superior up.

Examples
--------
>>> import numpy as np
>>> scale = color_scale([np.array([0.0, 0.2, 0.4, 0.8]), np.array([0.1, 0.3])], percentile=100)
>>> scale.vmin, scale.vmax, scale.capped
(0.0, 0.8, False)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pfdea.errors import InputError

__all__ = ["DPI", "CAP_PERCENTILE", "RC", "use", "ColorScale", "color_scale", "colorbar", "orient",
           "side_words", "scene_axes", "MAP_NOTE"]

#: Screen and file resolution of every figure (dots per inch).
DPI = 120
#: Default cap of a colour scale: this percentile of the loaded (> floor) values of a comparison.
CAP_PERCENTILE = 99.0
#: How every map is oriented (for captions; :func:`orient` writes medial / lateral on the map).
MAP_NOTE = "superior up"

#: The matplotlib settings :func:`use` applies.
RC = {
    "figure.dpi": DPI,
    "savefig.dpi": DPI,
    "figure.constrained_layout.use": True,
    "figure.facecolor": "white",
    "savefig.facecolor": "white",
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "image.cmap": "viridis",
    "axes.grid": False,
}


def use() -> dict:
    """Apply pfdea's figure style to matplotlib (constrained layout, :data:`DPI` dpi, font sizes).

    Returns the settings applied. Idempotent; safe to call in every notebook's first code cell.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> _ = use()
    >>> plt.rcParams["figure.dpi"] >= 120 and plt.rcParams["figure.constrained_layout.use"]
    True
    """
    import matplotlib.pyplot as plt

    plt.rcParams.update(RC)
    return dict(RC)


@dataclass(frozen=True)
class ColorScale:
    """Limits of one colour scale and how they were chosen.

    Attributes
    ----------
    vmin, vmax : float
        The limits to draw with.
    peak : float
        Largest value of the data the scale was chosen for.
    percentile : float or None
        Percentile of the loaded values ``vmax`` was set to (None: set by hand).
    capped : bool
        True when some values lie above ``vmax`` (drawn in the top colour; the colour bar gets an arrow).
    """

    vmin: float
    vmax: float
    peak: float
    percentile: float | None
    capped: bool

    def note(self, unit: str = "") -> str:
        """Words for the colour bar: where the scale stops and why.

        Examples
        --------
        >>> ColorScale(0.0, 0.75, 0.81, 99.0, True).note("MPa")
        'cap: 99th percentile, 0.75 MPa (peak 0.81)'
        """
        u = f" {unit}" if unit else ""
        if self.peak <= self.vmin:
            return f"no value above {self.vmin:.3g}{u}"
        if self.percentile is None:
            return f"scale set to {self.vmax:.3g}{u} (peak {self.peak:.3g})"
        if not self.capped:
            return f"scale to the peak, {self.vmax:.3g}{u}"
        pct = f"{self.percentile:g}"
        suffix = "th" if not pct.endswith(("1", "2", "3")) or pct.endswith(("11", "12", "13")) else \
            {"1": "st", "2": "nd", "3": "rd"}[pct[-1]]
        return f"cap: {pct}{suffix} percentile, {self.vmax:.3g}{u} (peak {self.peak:.3g})"

    def label(self, quantity: str, unit: str) -> str:
        """Colour-bar label: quantity, unit and :meth:`note` on a second line.

        Examples
        --------
        >>> ColorScale(0.0, 2.0, 2.0, 99.0, False).label("contact stress", "MPa")
        'contact stress (MPa)\\nscale to the peak, 2 MPa'
        """
        return f"{quantity} ({unit})\n{self.note(unit)}"


def color_scale(arrays, percentile: float = CAP_PERCENTILE, floor: float = 0.0, vmax: float | None = None,
                vmin: float | None = None) -> ColorScale:
    """One colour scale for all panels of a comparison, from their data.

    Parameters
    ----------
    arrays : array or sequence of arrays
        Every value the panels will show (e.g. the film map and the model maps of one comparison).
        NaN are ignored.
    percentile : float
        ``vmax`` is this percentile of the values above ``floor`` (the loaded part of a pressure map;
        the many unloaded zeros would otherwise pull the percentile down); 100 = the peak.
    floor : float
        Lower limit of the scale (default 0) unless ``vmin`` is given.
    vmax, vmin : float, optional
        Fixed limits (then ``percentile`` is not used for that end).

    Returns
    -------
    ColorScale

    Examples
    --------
    >>> import numpy as np
    >>> s = color_scale(np.r_[np.zeros(50), np.linspace(0.01, 1.0, 100)], percentile=90)
    >>> round(s.vmax, 3), s.capped, s.peak
    (0.901, True, 1.0)
    """
    if not 0 < percentile <= 100:
        raise InputError(f"percentile: {percentile!r} must be in (0, 100]")
    if isinstance(arrays, np.ndarray) or np.isscalar(arrays):
        arrays = [arrays]
    values = np.concatenate([np.ravel(np.asarray(a, dtype=float)) for a in arrays]) if len(arrays) else np.array([])
    values = values[np.isfinite(values)]
    if values.size == 0:
        raise InputError("color_scale: no finite values to choose a colour scale from")
    peak = float(values.max())
    lo = float(floor if vmin is None else vmin)
    if vmax is not None:
        hi, pct = float(vmax), None
    else:
        loaded = values[values > lo]
        hi = float(np.percentile(loaded, percentile)) if loaded.size else lo + 1.0
        pct = float(percentile)
    if not hi > lo:
        hi = lo + max(abs(lo), 1.0) * 1e-6 if peak <= lo else peak
    return ColorScale(vmin=lo, vmax=hi, peak=peak, percentile=pct, capped=bool(peak > hi * (1 + 1e-12)))


def colorbar(fig, mappable, ax, scale: ColorScale, quantity: str, unit: str, **kw):
    """Add a colour bar stating quantity, unit and the scale's cap (arrow at the top when capped).

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt, numpy as np
    >>> fig, ax = plt.subplots()
    >>> s = color_scale(np.arange(10.0)); im = ax.imshow(np.arange(10.0).reshape(2, 5), vmin=s.vmin, vmax=s.vmax)
    >>> colorbar(fig, im, ax, s, "stress", "MPa").ax.get_ylabel().startswith("stress (MPa)")
    True
    """
    kw.setdefault("shrink", 0.95)
    kw.setdefault("extend", "max" if scale.capped else "neither")
    cb = fig.colorbar(mappable, ax=ax, **kw)
    cb.set_label(scale.label(quantity, unit), fontsize=8)
    return cb


def side_words(side: str = "R", increasing: str = "right") -> tuple[str, str]:
    """(left, right) anatomical words of a map's horizontal axis.

    ``side`` is the knee (``"R"``/``"L"``); ``increasing`` is where the plot's x grows toward in the
    subject (``"right"``: toward the subject's right, as film columns; ``"lateral"``: toward lateral,
    as maps mirrored so that lateral is always on the right).

    Examples
    --------
    >>> side_words("R"), side_words("L"), side_words("L", "lateral")
    (('medial', 'lateral'), ('lateral', 'medial'), ('medial', 'lateral'))
    """
    side = str(side).upper()[:1]
    if side not in ("R", "L"):
        raise InputError(f"side: {side!r} must be 'R' or 'L'")
    if increasing == "lateral":
        return "medial", "lateral"
    if increasing != "right":
        raise InputError(f"increasing: {increasing!r} must be 'right' or 'lateral'")
    return ("medial", "lateral") if side == "R" else ("lateral", "medial")


def orient(ax, left: str = "medial", right: str = "lateral", fontsize: float = 7):
    """Write a map's orientation the same way on every map: ``← medial`` in the top-left corner and
    ``lateral →`` in the top-right corner of the axes (or the words given; see :func:`side_words`).
    Every map of pfdea is drawn with superior up.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import matplotlib.pyplot as plt
    >>> ax = orient(plt.subplots()[1])
    >>> sorted(t.get_text() for t in ax.texts)
    ['lateral →', '← medial']
    """
    kw = dict(transform=ax.transAxes, fontsize=fontsize, color="0.2", va="top", zorder=5,
              bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.75))
    ax.text(0.015, 0.985, f"← {left}", ha="left", **kw)
    ax.text(0.985, 0.985, f"{right} →", ha="right", **kw)
    return ax


def scene_axes(fig, unit: str = "mm", names=("x", "y", "z"), frame: str = ""):
    """Give every 3-D (plotly) axis a title with its unit, e.g. ``x (mm, femur frame)``.

    Examples
    --------
    >>> import plotly.graph_objects as go
    >>> fig = scene_axes(go.Figure(go.Scatter3d(x=[0], y=[0], z=[0])), frame="patella frame")
    >>> fig.layout.scene.xaxis.title.text
    'x (mm, patella frame)'
    """
    where = f", {frame}" if frame else ""
    titles = {f"{a}axis": dict(title=dict(text=f"{n} ({unit}{where})")) for a, n in zip("xyz", names)}
    fig.update_layout(scene=titles)
    return fig
