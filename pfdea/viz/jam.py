"""Figures of notebook 06: the Lenhart 2015 knee, pfdea against OpenSim JAM, and walking.

Every function returns a matplotlib Figure; the data come from :mod:`pfdea.jam` (tables of
:func:`~pfdea.jam.compare_with_jam`, :func:`~pfdea.jam.compare_hit_rules`,
:meth:`~pfdea.jam.ContactModel.run`).  Patellar maps are drawn in the patella's OpenSim body
frame projected on its frontal plane (Z, Y): lateral (+Z, right knee) to the right, superior up,
i.e. the articular surface seen from behind the patella.
"""
from __future__ import annotations

import numpy as np
import pandas as pd
import trimesh

from pfdea.errors import InputError
from pfdea.viz.plots import face_map

__all__ = [
    "comparison_figure",
    "frontal_axes",
    "hit_rules_figure",
    "laws_figure",
    "nearest_frames",
    "stress_maps_figure",
    "thickness_figure",
    "thickness_rules_figure",
    "walking_figure",
    "walking_jam_figure",
]

#: Plot axes (x, y) of a body-frame map: OpenSim Z (to the subject's right) and Y (superior).
frontal_axes = (2, 1)
_QUANTITIES = (("area_mm2", "contact area (mm$^2$)"), ("force_n", "contact force (N)"),
               ("mean_mpa", "mean pressure (MPa)"), ("max_mpa", "max pressure (MPa)"))


def nearest_frames(values, targets, tol: float = 1e-3) -> list[int]:
    """Row position of the value nearest each target; ties (within ``tol``) go to the last such row.

    The last of tied rows is the settled one when a value is held (JAM's passive flexion holds the
    knee at 0 degrees, to within 1e-7 degrees, for its first 0.5 s).

    Examples
    --------
    >>> nearest_frames([0, 0, 0, 29.0, 31.5], [0, 30])
    [2, 3]
    """
    v = np.asarray(values, dtype=float)
    if v.ndim != 1 or len(v) == 0 or not np.isfinite(v).all():
        raise InputError("nearest_frames: values must be a non-empty 1-D array of finite numbers")
    out = []
    for target in np.atleast_1d(np.asarray(targets, dtype=float)):
        d = np.abs(v - target)
        out.append(int(np.flatnonzero(d <= d.min() + tol)[-1]))
    return out


def _subset(mesh: trimesh.Trimesh, keep) -> trimesh.Trimesh:
    keep = np.asarray(keep, bool)
    return trimesh.Trimesh(mesh.vertices, mesh.faces[keep], process=False)


def _frontal_labels(ax, title):
    ax.set_xlabel("medial  <-  z (mm)  ->  lateral")
    ax.set_ylabel("y, superior (mm)")
    ax.set_title(title, fontsize=10)


def thickness_figure(patella, h_patella, femur, h_femur, labels, vmax=None, femur_unmeasured=None):
    """Patellar and femoral cartilage thickness maps and the patellar facets (3 panels).

    Parameters
    ----------
    patella, femur : trimesh.Trimesh
        Articular surfaces in their body frames (mm).
    h_patella, h_femur : (n,) arrays
        Per-face thickness (mm).
    labels : (n_patella,) array of "medial"/"lateral"
    vmax : float, optional
        Upper end of the colour scale (mm).
    femur_unmeasured : (n_femur,) bool array or array of face indices, optional
        Femoral faces without bone behind them (e.g. ``ThicknessReport.ray_fallback``), drawn grey.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import trimesh
    >>> m = trimesh.creation.icosphere(subdivisions=1)
    >>> fig = thickness_figure(m, np.ones(len(m.faces)), m, np.ones(len(m.faces)),
    ...                        np.where(m.triangles_center[:, 2] > 0, "lateral", "medial"))
    >>> len(fig.axes) >= 3
    True
    """
    import matplotlib.pyplot as plt

    vmax = float(max(np.percentile(h_patella, 99), np.percentile(h_femur, 99))) if vmax is None else vmax
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8), gridspec_kw={"width_ratios": [1, 1.5, 1]}, layout="constrained")
    face_map(axes[0], patella, h_patella, axes=frontal_axes, vmin=0, vmax=vmax, label="thickness (mm)")
    _frontal_labels(axes[0], "A) patellar cartilage thickness\n(ray to the patella bone)")
    front = np.asarray(femur.face_normals)[:, 0] > 0          # faces seen from the front (+x anterior)
    unmeasured = np.zeros(len(femur.faces), bool) if femur_unmeasured is None else np.asarray(femur_unmeasured)
    if unmeasured.dtype != bool:
        mask = np.zeros(len(femur.faces), bool)
        mask[unmeasured.astype(int)] = True
        unmeasured = mask
    face_map(axes[1], _subset(femur, front), np.asarray(h_femur)[front], axes=frontal_axes, vmin=0, vmax=vmax,
             label="thickness (mm)", mask=~unmeasured[front])
    _frontal_labels(axes[1], "B) femoral cartilage thickness, anterior-facing faces\n"
                             "(ray to the subchondral patch; grey: no patch behind)")
    code = (np.asarray(labels) == "lateral").astype(float)
    face_map(axes[2], patella, code, axes=frontal_axes, cmap="coolwarm", vmin=-0.5, vmax=1.5, colorbar=False)
    _frontal_labels(axes[2], "C) patellar facets: lateral (red), medial (blue)")
    return fig


def comparison_figure(comparison: pd.DataFrame, flexion_deg, hold_s: float | None = None,
                      tolerance: float = 0.005):
    """pfdea against JAM over a simulation: the four quantities and their relative error per frame.

    Parameters
    ----------
    comparison : pandas.DataFrame
        From :func:`pfdea.jam.compare_with_jam`.
    flexion_deg : (n_frames,) array
        Knee flexion of each frame (x axis).
    hold_s : float, optional
        Frames with ``time <= hold_s`` are drawn hollow (e.g. JAM's initial hold at 0 degrees).
    tolerance : float
        The agreement criterion (fraction), stated in the error panels' titles.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> c = pd.DataFrame({"frame": [0, 1], "time": [0.0, 0.1], "area_mm2": [1.0, 2.0], "jam_area_mm2": [1.0, 2.0],
    ...                   "force_n": [1.0, 2.0], "jam_force_n": [1.0, 2.0], "mean_mpa": [1.0, 2.0],
    ...                   "jam_mean_mpa": [1.0, 2.0], "max_mpa": [1.0, 2.0], "jam_max_mpa": [1.0, 2.0]})
    >>> len(comparison_figure(c, [0.0, 10.0]).axes)
    8
    """
    import matplotlib.pyplot as plt

    from pfdea.jam import JAM_QUANTITIES, relative_errors

    flex = np.asarray(flexion_deg, dtype=float)
    if flex.shape != (len(comparison),):
        raise InputError(f"flexion_deg: shape {flex.shape}, expected ({len(comparison)},)")
    err = relative_errors(comparison)
    on = comparison["jam_area_mm2"].to_numpy() > 0
    held = (comparison["time"].to_numpy() <= hold_s) if hold_s is not None else np.zeros(len(flex), bool)
    fig, axes = plt.subplots(2, 4, figsize=(16, 6.5), sharex=True, gridspec_kw={"height_ratios": [1.4, 1]}, layout="constrained")
    for k, (col, title) in enumerate(_QUANTITIES):
        ax = axes[0, k]
        order = np.argsort(flex, kind="stable")
        ax.plot(flex[order], comparison[JAM_QUANTITIES[col]].to_numpy()[order], "-", color="0.75", lw=5,
                label="OpenSim JAM (its output file)", zorder=1)
        ax.scatter(flex[~held], comparison[col].to_numpy()[~held], s=2, color="C1", label="pfdea", zorder=2)
        if held.any():
            ax.scatter(flex[held], comparison[col].to_numpy()[held], s=16, facecolors="none", edgecolors="C0",
                       lw=0.6, label=f"pfdea, hold at 0 deg (t <= {hold_s:g} s)", zorder=2)
        ax.set_title(title, fontsize=10)
        if k == 0:
            ax.legend(fontsize=8)
        ax2 = axes[1, k]
        ax2.plot(flex[on], 100 * err[col].to_numpy(), ".", ms=3, color="C0")
        ax2.axhline(0, color="0.5", lw=0.8)
        worst = float(np.abs(err[col]).max()) if len(err) else 0.0
        lim = max(1.25 * 100 * worst, 1e-4)
        ax2.set_ylim(-lim, lim)
        ax2.set_xlabel("knee flexion (deg)")
        ax2.set_ylabel("pfdea / JAM - 1 (%)" if k == 0 else "")
        ax2.set_title(f"relative error per frame: worst {100 * worst:.4f} %\n(criterion +/- {100 * tolerance:g} %)",
                      fontsize=9)
    return fig


def stress_maps_figure(contact, results, titles, vmax=None):
    """Patellar contact-pressure maps of several poses, one colour scale.

    Parameters
    ----------
    contact : pfdea.jam.ContactModel
    results : list of pfdea.contact.ContactResult
    titles : list of str
    vmax : float, optional
        Top of the colour scale (MPa); default the largest pressure shown.
    """
    import matplotlib.pyplot as plt

    if len(results) != len(titles) or not results:
        raise InputError("stress_maps_figure: give one title per result (and at least one result)")
    vmax = max(float(r.stress.max(initial=0.0)) for r in results) if vmax is None else vmax
    surface = contact.casting.surface
    fig, axes = plt.subplots(1, len(results), figsize=(3.6 * len(results) + 1, 4.2), layout="constrained")
    axes = np.atleast_1d(axes)
    for k, (ax, r, title) in enumerate(zip(axes, results, titles)):
        face_map(ax, surface, r.stress, axes=frontal_axes, vmin=0, vmax=vmax, mask=r.stress > 0,
                 label="pressure (MPa)", colorbar=k == len(results) - 1)
        _frontal_labels(ax, title)
        if k:
            ax.set_ylabel("")
    return fig


def hit_rules_figure(per_frame: pd.DataFrame, per_face: pd.DataFrame, flexion_deg, contact, patch=None,
                     patch_row: int | None = None):
    """JAM's hit rule ("first") and pfdea's default ("facing") side by side.

    Panels: contact area and force of both rules against knee flexion, their relative differences,
    and the patellar faces whose spring differs on some frame (dots, coloured by on how many frames),
    over ``patch``: a per-face pressure (grey), e.g. ``contact.solve(states.iloc[i]).stress`` of the
    row ``patch_row`` of ``per_frame`` where the rules differ most.

    Parameters
    ----------
    per_frame, per_face : pandas.DataFrame
        From :func:`pfdea.jam.compare_hit_rules`.
    flexion_deg : (n_frames,) array
    contact : pfdea.jam.ContactModel
    patch : (n_casting_faces,) array, optional
    patch_row : int, optional
        Row of ``per_frame`` that ``patch`` shows (for the title).
    """
    import matplotlib.pyplot as plt

    flex = np.asarray(flexion_deg, dtype=float)
    if flex.shape != (len(per_frame),):
        raise InputError(f"flexion_deg: shape {flex.shape}, expected ({len(per_frame)},)")
    fig, axes = plt.subplots(1, 4, figsize=(17, 4.2), gridspec_kw={"width_ratios": [1, 1, 1, 0.9]}, layout="constrained")
    for ax, col, title in ((axes[0], "area_mm2", "contact area (mm$^2$)"), (axes[1], "force_n", "contact force (N)")):
        ax.plot(flex, per_frame[f"{col}_first"], "-", color="C1", lw=2.5, label='"first" (JAM)')
        ax.plot(flex, per_frame[f"{col}_facing"], "--", color="C0", lw=1.2, label='"facing" (pfdea default)')
        ax.set_xlabel("knee flexion (deg)")
        ax.set_title(title, fontsize=10)
        ax.legend(fontsize=8)
    ax = axes[2]
    ax.plot(flex, 100 * per_frame["d_area_mm2"] / per_frame["area_mm2_first"].where(per_frame["area_mm2_first"] > 0),
            ".", ms=4, label="area")
    ax.plot(flex, 100 * per_frame["d_force_n"] / per_frame["force_n_first"].where(per_frame["force_n_first"] > 0),
            ".", ms=4, label="force")
    ax.axhline(0, color="0.5", lw=0.8)
    ax.set_xlabel("knee flexion (deg)")
    ax.set_ylabel('("first" - "facing") / "first" (%)')
    ax.set_title("difference per frame", fontsize=10)
    ax.legend(fontsize=8)
    surface = contact.casting.surface
    patch = np.zeros(contact.casting.n_faces) if patch is None else np.asarray(patch, dtype=float)
    top = max(float(patch.max()), 1e-9)
    face_map(axes[3], surface, patch, axes=frontal_axes, cmap="Greys", vmin=-0.6 * top, vmax=1.2 * top,
             mask=patch > 0, colorbar=False)
    if len(per_face):
        faces, n_frames = np.unique(per_face["face"].to_numpy(dtype=int), return_counts=True)
        c = contact.casting.centers[faces]
        sc = axes[3].scatter(c[:, frontal_axes[0]], c[:, frontal_axes[1]], c=n_frames, cmap="autumn_r", s=40,
                             edgecolors="k", linewidths=0.5, zorder=3)
        fig.colorbar(sc, ax=axes[3], label="frames on which it differs", shrink=0.8)
    shown = "" if patch_row is None else (f"\ngrey: contact at frame {int(per_frame['frame'].iloc[patch_row])} "
                                          f"({flex[patch_row]:.0f} deg)")
    _frontal_labels(axes[3], "faces whose spring differs (dots)" + shown)
    return fig


def walking_figure(run: pd.DataFrame, knee_flexion_deg=None):
    """Contact over the recorded walking frames: area, force, facet mean / peak pressure, centre of pressure.

    Parameters
    ----------
    run : pandas.DataFrame
        From :meth:`pfdea.jam.ContactModel.run` with ``facets=`` (per-facet columns).
    knee_flexion_deg : (n,) array, optional
        Drawn on a second axis of the first panel.
    """
    import matplotlib.pyplot as plt

    need = ["time", "area_mm2", "force_n", "lateral_mean_mpa", "medial_mean_mpa", "lateral_peak_mpa",
            "medial_peak_mpa", "lateral_area_mm2", "medial_area_mm2", "cop_y_mm", "cop_z_mm"]
    missing = [c for c in need if c not in run.columns]
    if missing:
        raise InputError(f"walking_figure: run lacks columns {missing} (run ContactModel.run with facets=)")
    t = run["time"].to_numpy()
    fig, axes = plt.subplots(2, 3, figsize=(16, 7.5), sharex=True, layout="constrained")
    ax = axes[0, 0]
    ax.plot(t, run["area_mm2"], color="C0")
    ax.set_title("contact area (mm$^2$)", fontsize=10)
    if knee_flexion_deg is not None:
        twin = ax.twinx()
        twin.plot(t, knee_flexion_deg, color="0.6", lw=1, ls=":")
        twin.set_ylabel("knee flexion (deg, dotted)", color="0.4")
    axes[0, 1].plot(t, run["force_n"], color="C0")
    axes[0, 1].set_title("contact force (N)", fontsize=10)
    for ax, kind in ((axes[1, 0], "mean"), (axes[1, 1], "peak")):
        for facet, color in (("lateral", "C3"), ("medial", "C0")):
            # no line where the facet has no contact (its mean / peak do not exist there)
            values = run[f"{facet}_{kind}_mpa"].where(run[f"{facet}_area_mm2"] > 0)
            ax.plot(t, values, color=color, label=f"{facet} facet")
        ax.set_title(f"facet {kind} pressure (MPa; gaps: facet not in contact)", fontsize=10)
        ax.legend(fontsize=8)
        ax.set_xlabel("time (s)")
    axes[0, 2].plot(t, run["cop_z_mm"], color="C2")
    axes[0, 2].set_title("centre of pressure, medial-lateral z (mm, patella frame)", fontsize=10)
    axes[1, 2].plot(t, run["cop_y_mm"], color="C2")
    axes[1, 2].set_title("centre of pressure, superior y (mm, patella frame)", fontsize=10)
    axes[1, 2].set_xlabel("time (s)")
    fig.suptitle("Walking (COMAK-predicted kinematics: model predictions, not measurements)", fontsize=11)
    return fig


def walking_jam_figure(comparison: pd.DataFrame, consistent, cycle_pct=None, tolerance: float = 0.005):
    """pfdea against JAM's own outputs over a walking run, frame by frame (6 panels).

    Area, force, mean and max pressure and the medial-lateral centre of pressure: pfdea as lines,
    JAM as dots; frames where JAM's output is not consistent (``consistent`` False, e.g.
    :meth:`pfdea.jam.JamResults.consistency`) as red crosses at the top of the panel with JAM's value
    written beside them (off the scale), never dropped.  The last panel: ``|pfdea / JAM - 1|`` of the
    four quantities on the consistent frames against ``tolerance``.

    Parameters
    ----------
    comparison : pandas.DataFrame
        From :func:`pfdea.jam.compare_with_jam`.
    consistent : (n,) bool array
    cycle_pct : (n,) array, optional
        x axis (e.g. % of the gait cycle); default the time.
    tolerance : float

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> c = pd.DataFrame({"time": [0.0, 1.0, 2.0], "area_mm2": [1.0, 2, 3], "jam_area_mm2": [1.0, 9, 3],
    ...                   "force_n": [1.0, 2, 3], "jam_force_n": [1.0, 9, 3], "mean_mpa": [1.0, 1, 1],
    ...                   "jam_mean_mpa": [1.0, 5, 1], "max_mpa": [1.0, 2, 2], "jam_max_mpa": [1.0, 9, 2],
    ...                   "cop_z_mm": [0.0, 1, 2], "jam_cop_z_mm": [0.0, 5, 2]})
    >>> len(walking_jam_figure(c, [True, False, True]).axes)
    6
    """
    import matplotlib.pyplot as plt

    need = [c for q, _ in _QUANTITIES for c in (q, f"jam_{q}")] + ["time", "cop_z_mm", "jam_cop_z_mm"]
    missing = [c for c in need if c not in comparison.columns]
    if missing:
        raise InputError(f"walking_jam_figure: comparison lacks columns {missing} (use pfdea.jam.compare_with_jam)")
    ok = np.asarray(consistent, bool)
    if ok.shape != (len(comparison),):
        raise InputError(f"walking_jam_figure: consistent has shape {ok.shape}, expected ({len(comparison)},)")
    x = comparison["time"].to_numpy() if cycle_pct is None else np.asarray(cycle_pct, dtype=float)
    fig, axes = plt.subplots(2, 3, figsize=(16, 7.5), sharex=True, layout="constrained")
    panels = list(_QUANTITIES) + [("cop_z_mm", "centre of pressure, medial-lateral z (mm)")]
    for ax, (col, title) in zip(axes.flat, panels):
        ours, theirs = comparison[col].to_numpy(dtype=float), comparison[f"jam_{col}"].to_numpy(dtype=float)
        ax.plot(x, ours, color="C0", lw=1.5, label="pfdea")
        ax.plot(x[ok], theirs[ok], "o", color="k", ms=2.5, label="JAM")
        shown = np.concatenate([ours[np.isfinite(ours)], theirs[ok & np.isfinite(theirs)]])
        lo, hi = (float(shown.min()), float(shown.max())) if len(shown) else (0.0, 1.0)
        pad = 0.08 * (hi - lo or 1.0)
        ax.set_ylim(lo - pad, hi + 3 * pad)
        for i in np.flatnonzero(~ok):
            ax.plot(x[i], hi + 2 * pad, "x", color="C3", ms=8, mew=2)
            ax.annotate(f"JAM {theirs[i]:.4g}", (x[i], hi + 2 * pad), xytext=(6, -3), textcoords="offset points",
                        color="C3", fontsize=8)
        ax.set_title(title, fontsize=10)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    ax = axes[1, 2]
    ax.cla()
    for col, title in _QUANTITIES:
        jam_v = comparison[f"jam_{col}"].to_numpy(dtype=float)
        err = np.abs(np.divide(comparison[col].to_numpy(dtype=float), jam_v, out=np.full(len(jam_v), np.nan),
                               where=jam_v > 0) - 1)
        ax.semilogy(x[ok], np.maximum(err[ok], 1e-12), ".", ms=4, label=title.split(" (")[0])
    ax.axhline(tolerance, color="C3", ls="--", lw=1)
    ax.set_title(f"|pfdea / JAM - 1| on consistent frames (dashed: {tolerance:g})", fontsize=10)
    ax.legend(fontsize=7, ncol=2)
    for a in axes[1]:
        a.set_xlabel("time (s)" if cycle_pct is None else "gait cycle (%)")
    n_bad = int((~ok).sum())
    fig.suptitle(f"COMAK walking run: pfdea (lines) against JAM's own outputs (dots); "
                 f"{n_bad} frame(s) where JAM's output is not consistent (red crosses)", fontsize=11)
    return fig


def thickness_rules_figure(patella, h_patella_jam, h_patella_own, femur, h_femur_jam, h_femur_own,
                           vmax: float | None = None, own_label: str = "pfdea"):
    """JAM's thickness rule and its difference from pfdea's, on both surfaces (4 panels).

    For each surface: the map by JAM's rule, then JAM minus pfdea (mm, blue: JAM thinner; pfdea's map is
    the first minus the second).  Femoral maps show the anterior-facing faces (OpenSim +x), patellar
    maps the articular surface seen from behind.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> import trimesh
    >>> m = trimesh.creation.icosphere(subdivisions=1)
    >>> one = np.ones(len(m.faces))
    >>> len(thickness_rules_figure(m, one, one, m, one, 2 * one).axes) >= 4
    True
    """
    import matplotlib.pyplot as plt

    hs = [np.asarray(h, dtype=float) for h in (h_patella_jam, h_patella_own, h_femur_jam, h_femur_own)]
    vmax = float(max(np.percentile(h, 99) for h in hs)) if vmax is None else vmax
    fig, axes = plt.subplots(1, 4, figsize=(19, 4.6), gridspec_kw={"width_ratios": [1, 1, 1.4, 1.4]},
                             layout="constrained")
    front = np.asarray(femur.face_normals)[:, 0] > 0
    rows = ((patella, None, hs[0], hs[1], "patella"), (_subset(femur, front), front, hs[2], hs[3], "femur (anterior)"))
    for k, (mesh, keep, jam_h, own_h, name) in enumerate(rows):
        if keep is not None:
            jam_h, own_h = jam_h[keep], own_h[keep]
        d = jam_h - own_h
        lim = float(max(np.percentile(np.abs(d), 99), 1e-3))
        face_map(axes[2 * k], mesh, jam_h, axes=frontal_axes, vmin=0, vmax=vmax, label="thickness (mm)")
        _frontal_labels(axes[2 * k], f"{name}: JAM's rule (mean {jam_h.mean():.2f} mm)")
        face_map(axes[2 * k + 1], mesh, d, axes=frontal_axes, cmap="coolwarm", vmin=-lim, vmax=lim,
                 label=f"JAM - {own_label} (mm)")
        _frontal_labels(axes[2 * k + 1], f"{name}: JAM - {own_label}\n(mean {d.mean():+.2f} mm; "
                                         f"{own_label} mean {own_h.mean():.2f} mm)")
    return fig


def laws_figure(runs: dict, x=None, xlabel: str = "time (s)"):
    """The same poses under several contact laws: force, max pressure and area per frame (3 panels).

    Parameters
    ----------
    runs : dict
        label -> table of :meth:`pfdea.jam.ContactModel.run` (same frames).
    x : (n,) array, optional
        Default the first table's ``time``.

    Examples
    --------
    >>> import matplotlib; matplotlib.use("Agg")
    >>> r = pd.DataFrame({"time": [0.0, 1.0], "force_n": [1.0, 2.0], "max_mpa": [1.0, 1.5], "area_mm2": [5.0, 6.0]})
    >>> len(laws_figure({"a": r, "b": r}).axes)
    3
    """
    import matplotlib.pyplot as plt

    if not runs:
        raise InputError("laws_figure: no runs given")
    first = next(iter(runs.values()))
    x = first["time"].to_numpy() if x is None else np.asarray(x, dtype=float)
    fig, axes = plt.subplots(1, 3, figsize=(16, 4.2), sharex=True, layout="constrained")
    styles = ["-", "--", ":", "-."]
    for k, (label, run) in enumerate(runs.items()):
        for ax, col in zip(axes, ("force_n", "max_mpa", "area_mm2")):
            ax.plot(x, run[col], ls=styles[k % len(styles)], lw=1.6, label=label)
    for ax, title in zip(axes, ("contact force (N)", "max pressure (MPa)", "contact area (mm$^2$)")):
        ax.set_title(title, fontsize=10)
        ax.set_xlabel(xlabel)
    axes[0].legend(fontsize=8)
    return fig
