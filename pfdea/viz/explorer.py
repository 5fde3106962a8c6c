"""Live what-if explorer: move the patella with sliders and watch its stress map follow (issue 25).

:func:`explorer` builds an ipywidgets app for JupyterLab on a contact model: the Lenhart 2015 knee
with OpenSim JAM's model (:class:`pfdea.jam.ContactModel`, the shipped knee by the name
``"lenhart2015"``) or a specimen's :class:`pfdea.model.JointModel` (the imported MRI knee of
:func:`pfdea.imaging.import_labels` included), given a base pose or a trajectory of them.  Its
controls:

* the **frame** of the trajectory (with a play button);
* **perturbations of the patellar pose about the base pose** (:data:`PERTURBATIONS`, degrees and mm),
  in the joint's own terms:

  - JAM's model: the patellofemoral joint's own coordinates (the joint whose child is the casting
    body, ``pf_r`` in the Lenhart model), each change added to the coordinate of the base pose:
    ``flexion_deg`` the rotation coordinate about the joint's z axis (``pf_flex_r``), ``spin_deg``
    about its x axis (``pf_rot_r``), ``tilt_deg`` about its y axis (``pf_tilt_r``), ``shift_mm`` the
    translation along z (``pf_tz_r``: to the subject's right), ``anterior_mm`` along x (``pf_tx_r``)
    and ``superior_mm`` along y (``pf_ty_r``); signs are the model's (OpenSim: x anterior, y
    superior, z to the right);
  - a JointModel: Grood & Suntay patellofemoral angles and translations of the moved patella
    relative to its base pose, with the base pose's patellar facet frame (seed App. B.1.3,
    :func:`pfdea.facets.patellar_frame`: x to the subject's right, y anterior, z superior) as the
    reference: ``T = T_base F D F^-1``, ``D = pfdea.frames.pose_from_joint_angles(delta, "PF", side)``
    (the keys and signs of :func:`pfdea.frames.joint_angles`);

* the **material** (E, nu, linear / log law) and the ray method's **hit rule**.

It shows the patellar stress map seen from behind the patella (its articular surface; lateral on
the right for a right knee, superior up) on a colour scale fixed when the app starts, so changes are
visible, the medial / lateral facet numbers (:func:`pfdea.facets.summarize`'s definitions), the
contact force (the magnitude of the force vector) and the change from the base pose (the same
frame, material and rule, no perturbation).

**Rendering, chosen by measurement** (``python -m pfdea.bench``, section ``explorer``): the map is
an ``ipywidgets.Image`` whose PNG is painted from a face-index raster.  matplotlib draws the map's
axes, labels and colour bar once, and once more each face in a colour that encodes its index; an
update then only looks up each covered pixel's face, sets its colour level, and encodes a palette
PNG (about 2 ms and 18 kB on the Lenhart knee, against about 10-20 ms for the same pixels as an RGB
PNG and 60-190 ms for a matplotlib redraw of the map; ipympl redraws with the same Agg renderer and
is not installed; plotly's ``FigureWidget`` needs ``anywidget``, which pfdea does not install, and
would send the 6,052 intensities, about 1-2 ms to serialize in the kernel, for the browser to
rebuild its WebGL mesh: in a headless Chromium with software WebGL a Mesh3d ``restyle`` took about
40 ms and was painted about 170 ms after it, while the PNG decoded in about 12 ms and was painted
on the next display frame).  The update callback (:meth:`Explorer.update`) runs
:func:`pfdea.contact.solve` itself, so its numbers are ``solve``'s for the same pose.

:func:`explorer_sweep` precomputes sweeps (JAM's passive flexion 0-90 degrees in 2-degree steps and a
tilt sweep, by default) into one self-contained plotly figure with a slider and a play button per
sweep, for the offline reports (no kernel, nothing fetched: :func:`pfdea.viz.report.export_html`
puts plotly.js inline).
"""
from __future__ import annotations

import io
import math
import warnings
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pfdea.errors import InputError

__all__ = ["Explorer", "explorer", "explorer_sweep", "PERTURBATIONS", "DEFAULT_RANGES", "LENHART", "SWEEP_LEVELS",
           "MAP_LEVELS", "show_sweep"]

#: Perturbation sliders (degrees, mm), in the order they are shown.
PERTURBATIONS = ("flexion_deg", "spin_deg", "tilt_deg", "shift_mm", "anterior_mm", "superior_mm")
#: Default slider ranges ``(low, high, step)``: perturbations about the base pose, E (MPa, a log
#: slider) and nu.  The base value (0 for a perturbation, the model's E and nu) must lie inside.
DEFAULT_RANGES = {"flexion_deg": (-10.0, 10.0, 0.1), "spin_deg": (-10.0, 10.0, 0.1),
                  "tilt_deg": (-10.0, 10.0, 0.1), "shift_mm": (-3.0, 3.0, 0.05),
                  "anterior_mm": (-2.0, 2.0, 0.05), "superior_mm": (-3.0, 3.0, 0.05),
                  "E_mpa": (0.1, 100.0, 0.01), "nu": (0.01, 0.49, 0.01)}
#: The name that loads the shipped Lenhart 2015 knee with JAM's model and its passive flexion.
LENHART = "lenhart2015"
#: OpenSim body axes of a joint's TransformAxis -> explorer perturbation (rotations, translations).
_JAM_ROTATIONS = {2: "flexion_deg", 0: "spin_deg", 1: "tilt_deg"}
_JAM_TRANSLATIONS = {2: "shift_mm", 0: "anterior_mm", 1: "superior_mm"}
_LAWS = ("linear", "log")
_CMAP = "viridis"
_NO_CONTACT_GREY = 0.82
#: Colour levels of the live map (its palette PNG holds these and 256 - MAP_LEVELS greys).
MAP_LEVELS = 192
_BASE_CACHE = 512


# ------------------------------------------------------------------------------------------------
# the two kinds of knee
class _JamKnee:
    """JAM's contact model: casting on target with the model's settings; poses from coordinates."""

    kind = "jam"

    def __init__(self, contact, trajectory, facets):
        from pfdea import opensim

        self.contact = contact
        self.layered = not _is_material(contact.material)
        self.patella, self.femur = contact.casting, contact.target
        self.material = contact.material
        self.max_depth_mm = float(contact.settings.max_proximity_mm)
        self.max_normal_dot = None
        self.hit_rule = "first"
        self.name = f"{Path(str(contact.model.path)).stem} {contact.settings.name}"
        model = contact.model
        body = contact.settings.casting.body
        joint = model.joint_of_body(body)
        if joint is None:
            raise InputError(f"model: the casting body {body!r} is not the child of a joint")
        self.coordinate_of = {}
        for axis in joint.axes:
            if len(axis.coordinates) != 1:
                continue
            name = axis.coordinates[0]
            coordinate = model.coordinates.get(name)
            if coordinate is None or coordinate.motion_type not in ("rotational", "translational"):
                continue
            direction = np.abs(np.asarray(axis.axis, dtype=float))
            k = int(np.argmax(direction))
            if direction[k] < 0.999 * np.linalg.norm(direction):
                continue
            key = (_JAM_ROTATIONS if axis.is_rotation else _JAM_TRANSLATIONS)[k]
            self.coordinate_of.setdefault(key, name)
        self.perturbations = tuple(k for k in PERTURBATIONS if k in self.coordinate_of)
        self.joint = joint.name
        # base coordinates per frame: rotations in radians, translations in metres (OpenSim's units)
        if trajectory is None:
            rows = [dict(model.default_coordinates())]
            self.frame_values, self.frame_label = None, ""
        else:
            table = opensim.read_storage(trajectory) if isinstance(trajectory, (str, Path)) else trajectory
            import pandas as pd

            if not isinstance(table, pd.DataFrame):
                raise InputError(f"trajectory: expected a states table (pfdea.opensim.read_storage) or its path, "
                                 f"got {type(table).__name__}")
            values = opensim.coordinate_values(table, model, angles="rad")
            names = [c for c in values.columns if c != "time"]
            if not len(values):
                raise InputError("trajectory: the states table has no rows")
            defaults = dict(model.default_coordinates())
            rows = [{**defaults, **dict(zip(names, map(float, row)))} for row in values[names].to_numpy()]
            knee = [c for c in names if c.startswith("knee_flex")]
            if knee:
                self.frame_values = np.degrees(values[knee[0]].to_numpy(dtype=float))
                self.frame_label = "knee flexion (deg)"
            else:
                self.frame_values, self.frame_label = None, ""
        self.base_coordinates = rows
        self.n_frames = len(rows)
        self.labels = _jam_api().facet_labels(contact) if facets is None else facets
        self.side = "L" if body.lower().endswith("_l") else "R"
        # the map: the casting body frame, OpenSim Z (right) across, Y (superior) up: seen from behind
        self.view_vertices = np.asarray(self.patella.surface.vertices, dtype=float)[:, [2, 1]]
        self.view_T = np.eye(4)
        self.view_up = np.array([0.0, 1.0, 0.0])
        self.map_xlabel = "z, to the right (mm)"
        self.map_ylabel = "y, superior (mm)"

    def coordinates(self, frame, delta):
        coords = dict(self.base_coordinates[frame])
        for key, value in delta.items():
            if value:
                name = self.coordinate_of[key]
                coords[name] = coords[name] + (math.radians(value) if key.endswith("_deg") else value / 1000.0)
        return coords

    def pose(self, frame, delta) -> np.ndarray:
        return self.contact.pose(self.coordinates(frame, delta), in_degrees=False)


class _SpecimenKnee:
    """A JointModel: patellar cartilage posed on the femoral cartilage by ``T_femur_patella``."""

    kind = "specimen"

    def __init__(self, model, trajectory, facets):
        from pfdea import _checks

        patella = model.patella
        if patella is None or patella.cartilage is None or model.femur is None or model.femur.cartilage is None:
            raise InputError("model: the JointModel has no patellar or femoral articular cartilage")
        if patella.frame is None:
            raise InputError("model: the JointModel's patella has no facet frame (patella.frame is None); "
                             "build it with JointModel.from_meshes / from_directory, which compute the "
                             "patellar frame from the landmarks (pfdea.facets.patellar_frame)")
        if facets is None and patella.facet_labels is None:
            raise InputError("model: the JointModel's patella has no medial/lateral facet labels "
                             "(patella.facet_labels is None); label them with pfdea.facets.label_facets or "
                             "pass facets=")
        self.patella, self.femur = patella.cartilage, model.femur.cartilage
        self.labels = patella.facet_labels if facets is None else facets
        from pfdea.contact import Material

        self.material = Material()
        self.layered = False
        self.max_depth_mm = 10.0
        self.max_normal_dot = None
        self.hit_rule = "facing"
        self.name = model.name or "JointModel"
        self.side = model.side
        self.F = _checks.rigid(patella.frame, "model.patella.frame")
        self.F_inv = np.linalg.inv(self.F)
        if trajectory is None:
            poses = np.eye(4)[None]
        else:
            poses = np.asarray(trajectory, dtype=float)
            if poses.shape == (4, 4):
                poses = poses[None]
            if poses.ndim != 3 or poses.shape[1:] != (4, 4) or not len(poses):
                raise InputError(f"trajectory: expected T_femur_patella as (4, 4) or (n, 4, 4), got shape "
                                 f"{np.shape(trajectory)}")
            poses = np.stack([_checks.rigid(T, f"trajectory[{i}]") for i, T in enumerate(poses)])
        self.poses = poses
        self.n_frames = len(poses)
        self.frame_values, self.frame_label = None, ""
        self.perturbations = PERTURBATIONS
        self.coordinate_of = {}
        self.joint = "PF (Grood & Suntay, patellar facet frame)"
        v = np.asarray(self.patella.surface.vertices, dtype=float) @ self.F_inv[:3, :3].T + self.F_inv[:3, 3]
        self.view_vertices = v[:, [0, 2]]
        self.view_T = self.F_inv
        self.view_up = np.array([0.0, 0.0, 1.0])
        self.map_xlabel = "x, to the right (mm)"
        self.map_ylabel = "z, superior (mm)"

    def pose(self, frame, delta) -> np.ndarray:
        from pfdea.frames import pose_from_joint_angles

        D = pose_from_joint_angles({k: float(v) for k, v in delta.items() if v}, "PF", self.side)
        return self.poses[frame] @ self.F @ D @ self.F_inv


def _jam_api():
    """:mod:`pfdea.jam`, JAM's ContactModel and facet labels (imported when a JAM model is explored)."""
    from pfdea import jam

    return jam


def _is_material(material) -> bool:
    from pfdea.contact import Material

    return isinstance(material, Material)


def _modulus(material) -> float:
    """K of a Material; for another law, its stress at a quarter of a 1 mm + 1 mm thickness, times 4."""
    K = getattr(material, "K", None)
    if K is not None:
        return float(K)
    _, p = material.spring_stress(np.array([0.5]), np.array([1.0]), np.array([1.0]))
    return 4.0 * float(np.asarray(p)[0])


def _knee(model, trajectory, facets):
    """The adapter of ``model`` (a ContactModel, a JointModel or the name :data:`LENHART`)."""
    from pfdea.model import JointModel

    ContactModel = _jam_api().ContactModel

    if isinstance(model, str):
        if model != LENHART:
            raise InputError(f"model: {model!r} is not a known knee; pass a pfdea.jam.ContactModel, a "
                             f"pfdea.model.JointModel or {LENHART!r}")
        from pfdea import opensim, paths

        folder = paths.knee_geometry_dir()
        model = ContactModel(opensim.read_model(folder / "lenhart2015.osim"), folder)
        if trajectory is None:
            trajectory = folder / "passive_flexion_states.sto"
    if isinstance(model, ContactModel):
        knee = _JamKnee(model, trajectory, None)
    elif isinstance(model, JointModel):
        knee = _SpecimenKnee(model, trajectory, facets)
    else:
        raise InputError(f"model: expected a pfdea.jam.ContactModel, a pfdea.model.JointModel or {LENHART!r}, "
                         f"got {type(model).__name__}")
    if facets is not None and knee.kind == "jam":
        knee.labels = facets
    labels = np.asarray(knee.labels)
    if labels.shape != (knee.patella.n_faces,):
        raise InputError(f"facets: shape {labels.shape}, expected ({knee.patella.n_faces},) (one label per "
                         f"patellar face)")
    unknown = sorted(set(np.unique(labels).tolist()) - {"medial", "lateral"})
    if unknown:
        raise InputError(f"facets: unknown labels {unknown}; use 'medial' / 'lateral'")
    knee.labels = labels
    return knee


# ------------------------------------------------------------------------------------------------
# checks
def _number(value, name, where=None):
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not math.isfinite(float(value)):
        raise InputError(f"{where or f'ranges[{name!r}]'}: {value!r} is not a finite number")
    return float(value)


def _check_ranges(ranges, available, material) -> dict:
    """Slider ranges: defaults updated by ``ranges``, each checked (InputError naming the slider)."""
    out = {k: DEFAULT_RANGES[k] for k in (*available, *(("E_mpa", "nu") if material is not None else ()))}
    if ranges is None:
        ranges = {}
    if not isinstance(ranges, dict):
        raise InputError(f"ranges: expected a dict slider -> (low, high[, step]), got {type(ranges).__name__}")
    for key, spec in ranges.items():
        if key not in DEFAULT_RANGES:
            raise InputError(f"ranges: unknown slider {key!r}; the sliders are {list(DEFAULT_RANGES)}")
        if key not in out:
            raise InputError(f"ranges[{key!r}]: this model has no such slider (its joint moves {list(available)}; "
                             f"a model with JAM's layered law has no E / nu sliders)")
        if not isinstance(spec, (tuple, list)) or len(spec) not in (2, 3):
            raise InputError(f"ranges[{key!r}]: expected (low, high) or (low, high, step), got {spec!r}")
        lo, hi = _number(spec[0], key), _number(spec[1], key)
        step = _number(spec[2], key) if len(spec) == 3 else DEFAULT_RANGES[key][2]
        out[key] = (lo, hi, step)
    for key, (lo, hi, step) in out.items():
        if not lo < hi:
            raise InputError(f"ranges[{key!r}]: low {lo:g} must be below high {hi:g}")
        if not 0 < step <= hi - lo:
            raise InputError(f"ranges[{key!r}]: step {step:g} must be > 0 and at most high - low ({hi - lo:g})")
        if key == "E_mpa":
            if lo <= 0:
                raise InputError(f"ranges['E_mpa']: low {lo:g} MPa must be > 0 (a log slider)")
            base = material.E
        elif key == "nu":
            if not (0 < lo and hi < 0.5):
                raise InputError(f"ranges['nu']: ({lo:g}, {hi:g}) must lie inside (0, 0.5)")
            base = material.nu
        else:
            base = 0.0
        if not lo <= base <= hi:
            raise InputError(f"ranges[{key!r}]: ({lo:g}, {hi:g}) does not hold the base value {base:g}")
    return out


# ------------------------------------------------------------------------------------------------
# the map: a face-index raster painted per update
class _Raster:
    """The stress map as a palette raster: background (axes, colour bar) drawn once, faces painted per update.

    The palette holds :data:`MAP_LEVELS` colours of the colour map (the map's only colours, and the
    colour bar's) and 256 - MAP_LEVELS greys (the background, text and grey surface, quantized to
    them once): a palette PNG encodes about ten times faster than an RGB one of the same pixels.
    """

    def __init__(self, xy, faces, vmax, xlabel, ylabel, words, width_px=560, dpi=100):
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.cm import ScalarMappable
        from matplotlib.collections import PolyCollection
        from matplotlib.colors import ListedColormap, Normalize
        from matplotlib.figure import Figure
        from PIL import Image

        self.vmax = float(vmax)
        self.levels = MAP_LEVELS
        self.lut = (np.asarray(matplotlib.colormaps[_CMAP](np.linspace(0.0, 1.0, MAP_LEVELS)))[:, :3] * 255
                    ).round().astype(np.uint8)
        greys = np.repeat(np.linspace(0, 255, 256 - MAP_LEVELS).round().astype(np.uint8)[:, None], 3, axis=1)
        self.palette = np.concatenate([self.lut, greys])
        grey = greys[int(round(_NO_CONTACT_GREY * (len(greys) - 1)))][0] / 255.0
        polys = xy[faces]
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        pad = 0.04 * float((hi - lo).max())
        # the figure's height makes the axes box hold the map at equal scales (no empty band)
        span = (hi - lo) + 2 * pad
        w = int(width_px)
        ax_h = 0.64 * w * span[1] / span[0]
        h = int(np.clip(round(ax_h + 75), 200, 900))
        rect = [0.11, 50 / h, 0.64, min(ax_h / h, 1 - 60 / h)]

        def canvas(face_colour, background):
            fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi, facecolor=background, layout="none")
            FigureCanvasAgg(fig)
            ax = fig.add_axes(rect)
            ax.set_facecolor(background)
            ax.add_collection(PolyCollection(polys, facecolors=face_colour, edgecolors="none", antialiased=False))
            ax.set_xlim(lo[0] - pad, hi[0] + pad)
            ax.set_ylim(lo[1] - pad, hi[1] + pad)
            ax.set_aspect("equal", adjustable="box")
            return fig, ax

        # 1. what stays: the grey surface, axes, labels and the colour bar (drawn with the map's levels)
        fig, ax = canvas((grey,) * 3, "white")
        ax.set_xlabel(f"{words[0]}  <-  {xlabel}  ->  {words[1]}", fontsize=8)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.tick_params(labelsize=7)
        cax = fig.add_axes([0.80, rect[1], 0.03, rect[3]])
        mappable = ScalarMappable(Normalize(0.0, self.vmax), ListedColormap(self.lut / 255.0))
        bar = fig.colorbar(mappable, cax=cax, extend="max")
        bar.set_label(f"contact stress (MPa)\nscale fixed at {self.vmax:.3g}; grey: no contact", fontsize=7)
        bar.ax.tick_params(labelsize=7)
        fig.canvas.draw()
        rgb = np.asarray(fig.canvas.buffer_rgba())[:, :, :3]
        colours, inverse = np.unique(rgb.reshape(-1, 3), axis=0, return_inverse=True)
        distance = ((colours[:, None, :].astype(np.int64) - self.palette[None].astype(np.int64)) ** 2).sum(axis=2)
        self.background_index = np.argmin(distance, axis=1).astype(np.uint8)[inverse.ravel()].reshape(rgb.shape[:2])
        self.shape = self.background_index.shape + (3,)
        # 2. which face covers each pixel: face k drawn in the colour k + 1 (24 bits), on black
        codes = np.arange(1, len(faces) + 1)
        colours = np.stack([(codes >> 16) & 255, (codes >> 8) & 255, codes & 255], axis=1) / 255.0
        fig2, _ = canvas(colours, "black")
        fig2.canvas.draw()
        rgb2 = np.asarray(fig2.canvas.buffer_rgba())[:, :, :3].astype(np.int64)
        code = (rgb2[:, :, 0] << 16) | (rgb2[:, :, 1] << 8) | rgb2[:, :, 2]
        self.pixels = np.flatnonzero(code.ravel() > 0)
        self.pixel_face = code.ravel()[self.pixels] - 1
        if self.pixel_face.max(initial=-1) >= len(faces):
            raise InputError("explorer: the face-index raster decoded an unknown face (colour management?)")
        self._palette_bytes = self.palette.ravel().tolist()

    @property
    def background(self) -> np.ndarray:
        """The static picture (no contact anywhere) as an (h, w, 3) uint8 image."""
        return self.palette[self.background_index]

    def index(self, stress) -> np.ndarray:
        """The map of per-face ``stress`` (MPa) as palette indices (h, w): level ``floor(p / vmax * MAP_LEVELS)``,
        capped at the top level, where ``p > 0``; the background elsewhere."""
        img = self.background_index.copy()
        s = stress[self.pixel_face]
        on = s > 0
        level = np.minimum(s[on] * (self.levels / self.vmax), self.levels - 1).astype(np.uint8)
        img.reshape(-1)[self.pixels[on]] = level
        return img

    def rgb(self, stress) -> np.ndarray:
        """The map of per-face ``stress`` (MPa) as an (h, w, 3) uint8 image."""
        return self.palette[self.index(stress)]

    def png(self, stress) -> bytes:
        """The map as a palette PNG."""
        from PIL import Image

        idx = self.index(stress)
        image = Image.frombytes("P", (idx.shape[1], idx.shape[0]), idx.tobytes())
        image.putpalette(self._palette_bytes)
        buffer = io.BytesIO()
        image.save(buffer, format="png", compress_level=1)
        return buffer.getvalue()


# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _State:
    frame: int
    perturbation: tuple        # ((key, value), ...) of the non-zero perturbations
    E: float
    nu: float
    law: str
    hit_rule: str


class Explorer:
    """The live what-if app on one knee (see the module docstring); build it with :func:`explorer`.

    Parameters
    ----------
    model : pfdea.jam.ContactModel, pfdea.model.JointModel or "lenhart2015"
        The knee.  ``"lenhart2015"`` loads the shipped Lenhart 2015 knee with JAM's model, and JAM's
        passive flexion as the trajectory.  A JointModel needs its patellar facet frame and labels.
    trajectory : optional
        Base poses: for a ContactModel a states table (:func:`pfdea.opensim.read_storage`) or its
        path (default: the model's default coordinates, one frame); for a JointModel
        ``T_femur_patella`` as (4, 4) or (n, 4, 4) (default: the identity, the model's own pose).
    frame : int
        Frame shown first.
    frame_value : float, optional
        Show first the frame nearest this frame value instead (JAM's trajectory: knee flexion, degrees;
        :meth:`frame_at`).
    material : pfdea.contact.Material, optional
        Base material (default: JAM's lumped material, or the seed's E = 1 MPa, nu = 0.42, linear).
    hit_rule : {"facing", "first"}, optional
        Base hit rule (default: ``"first"``, JAM's rule, for JAM's model; ``"facing"`` otherwise).
    facets : (n_patellar_faces,) array of "medial" / "lateral", optional
        Facet labels (default: :func:`pfdea.jam.facet_labels`, or ``model.patella.facet_labels``).
    ranges : dict, optional
        Slider ranges ``{name: (low, high[, step])}`` over :data:`DEFAULT_RANGES`; each must hold its
        base value.
    vmax : float, optional
        Top of the fixed colour scale (MPa).  Default: the 99th percentile of the loaded springs'
        stress over up to 46 frames of the base trajectory (:func:`pfdea.viz.style.color_scale`), or
        ``K / 4`` (the linear stress at a quarter of the thickness) when they carry none.
    engine : {"embree", "exact"}, optional
        Ray engine of :func:`pfdea.contact.solve`.

    Attributes
    ----------
    result : pfdea.contact.ContactResult
        The result shown (of the last :meth:`update`).
    numbers, base_numbers : dict
        Its facet numbers (:meth:`numbers_of`) and the base pose's.
    timing : dict
        Seconds of the last update spent in the solve (``solve_s``, base pose included when it was
        not cached), the figure (``figure_s``: raster, PNG, image widget) and the numbers
        (``numbers_s``).
    material_sliders : bool
        False for a model with JAM's non-lumped (layered) law: it is kept, with no E / nu / law sliders.

    Notes
    -----
    The widgets (:attr:`widget`, :attr:`controls`, :attr:`image`) are built on first use; displaying
    the Explorer in a notebook displays :attr:`widget`.

    Raises
    ------
    InputError
        An unknown model, a JointModel without facet frame or labels, facet labels of the wrong shape,
        a bad slider range (low >= high, a step <= 0, a range that does not hold the base value, E <= 0,
        nu outside (0, 0.5), a perturbation the model's joint lacks), a frame outside the trajectory.

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.contact import Cartilage
    >>> from pfdea.model import Body, JointModel
    >>> square = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    >>> fem = trimesh.Trimesh(10 * square, [[0, 1, 2], [0, 2, 3]])               # z = 0, normal +z
    >>> pat = trimesh.Trimesh(5 * square - [0, 0, 0.5], [[0, 2, 1], [0, 3, 2]])  # 0.5 mm below, normal -z
    >>> c = lambda m, n: Cartilage(m, [2.0, 2.0], name=n, min_area_mm2=0, min_faces=0)
    >>> knee = JointModel(femur=Body("femur", fem, cartilage=c(fem, "femur")),
    ...                   patella=Body("patella", pat, cartilage=c(pat, "patella"),
    ...                                facet_labels=np.array(["medial", "lateral"]), frame=np.eye(4)))
    >>> app = Explorer(knee, vmax=1.0)
    >>> round(app.result.force_n, 2), app.numbers["lateral_area_mm2"]
    (31.91, 50.0)
    >>> round(app.solve(superior_mm=-0.25).force_n, 2)       # 0.25 mm further in: d = 0.75 mm
    47.87
    """

    def __init__(self, model, trajectory=None, *, frame: int = 0, frame_value: float | None = None, material=None,
                 hit_rule: str | None = None, facets=None, ranges=None, vmax: float | None = None,
                 engine: str | None = None):
        from pfdea.contact import HIT_RULES, Material
        from pfdea.raycast import check_engine

        knee = _knee(model, trajectory, facets)
        self.knee = knee
        self.material = knee.material if material is None else material
        self.material_sliders = isinstance(self.material, Material)
        if not self.material_sliders and (material is not None or not knee.layered):
            raise InputError(f"material: expected a pfdea.contact.Material, got {type(self.material).__name__}")
        if self.material_sliders and self.material.bone is not None:
            raise InputError("material: the explorer's sliders set E, nu and the law of the cartilage only; "
                             "a Material with a bone layer is not supported")
        self.hit_rule = knee.hit_rule if hit_rule is None else hit_rule
        if self.hit_rule not in HIT_RULES:
            raise InputError(f"hit_rule={self.hit_rule!r}: use one of {HIT_RULES}")
        self.engine = check_engine(engine)
        self.ranges = _check_ranges(ranges, knee.perturbations, self.material if self.material_sliders else None)
        self.frame = self._check_frame(frame)
        if frame_value is not None:
            self.frame = self.frame_at(frame_value)
        self.perturbation = {k: 0.0 for k in knee.perturbations}
        self._lateral = knee.labels == "lateral"
        self._medial = ~self._lateral
        self._base_cache = OrderedDict()
        self.vmax = self._default_vmax() if vmax is None else _number(vmax, "vmax", "vmax")
        if not self.vmax > 0:
            raise InputError(f"vmax={vmax!r}: must be > 0 MPa")
        self._raster = None
        self._widget = None
        self._holding = False
        self.timing = {}
        self.update()

    # ------------------------------------------------------------------ state and solving
    def _check_frame(self, frame) -> int:
        if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)):
            raise InputError(f"frame={frame!r}: must be an integer")
        if not 0 <= frame < self.knee.n_frames:
            raise InputError(f"frame={frame}: the trajectory has frames 0..{self.knee.n_frames - 1}")
        return int(frame)

    def frame_at(self, value: float) -> int:
        """The frame whose frame value (JAM's trajectory: knee flexion, degrees) is nearest ``value``
        (the last of tied frames, e.g. the settled end of JAM's hold at 0 degrees)."""
        from pfdea.viz.jam import nearest_frames

        if self.knee.frame_values is None:
            raise InputError("frame_value: this trajectory has no frame values (JAM's states with a knee "
                             "flexion coordinate have); give frame= instead")
        return nearest_frames(self.knee.frame_values, [_number(value, "frame_value", "frame_value")])[0]

    def _delta(self, perturbation) -> dict:
        unknown = sorted(set(perturbation) - set(self.knee.perturbations))
        if unknown:
            raise InputError(f"perturbation: unknown {unknown}; this model moves {list(self.knee.perturbations)}")
        out = {}
        for k, v in perturbation.items():
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not math.isfinite(v):
                raise InputError(f"perturbation {k}={v!r}: must be a finite number")
            out[k] = float(v)
        return out

    def pose(self, frame: int | None = None, **perturbation) -> np.ndarray:
        """``T_femur_patella`` (mm; JAM: ``T_target_casting``) of ``frame`` moved by ``perturbation``
        (keys of :data:`PERTURBATIONS`, degrees and mm; see the module docstring for the axes)."""
        frame = self.frame if frame is None else self._check_frame(frame)
        return self.knee.pose(frame, self._delta(perturbation))

    def solve(self, frame: int | None = None, material=None, hit_rule: str | None = None, **perturbation):
        """:func:`pfdea.contact.solve` at :meth:`pose` with the model's settings (what an update computes).

        ``material`` and ``hit_rule`` default to the app's base ones.  Warnings of the solve are kept
        in the result (``ContactResult.warnings``), not printed.
        """
        from pfdea.contact import solve

        T = self.pose(frame, **perturbation)
        kw = {} if self.knee.max_normal_dot is None else {"max_normal_dot": self.knee.max_normal_dot}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return solve(self.knee.patella.transformed(T), self.knee.femur,
                         self.material if material is None else material, method="ray",
                         max_depth_mm=self.knee.max_depth_mm, hit_rule=self.hit_rule if hit_rule is None else hit_rule,
                         engine=self.engine, **kw)

    def numbers_of(self, result) -> dict:
        """Facet numbers of a result: ``{facet}_area_mm2``, ``_mean_mpa``, ``_peak_mpa``, ``_force_n``
        for ``lateral``, ``medial`` and ``total`` (:func:`pfdea.facets.summarize`'s definitions: mean
        over the contacting faces, force = sum of p A), ``force_n`` (the magnitude of the force
        vector on the patella), ``status`` and ``n_warnings``."""
        out = {}
        on = result.in_contact
        for facet, mask in (("lateral", self._lateral), ("medial", self._medial), ("total", None)):
            sel = on if mask is None else on & mask
            p = result.stress[sel]
            a = result.areas[sel]
            out[f"{facet}_area_mm2"] = float(a.sum())
            out[f"{facet}_mean_mpa"] = float(p.mean()) if len(p) else 0.0
            out[f"{facet}_peak_mpa"] = float(p.max()) if len(p) else 0.0
            out[f"{facet}_force_n"] = float((p * a).sum())
        out["force_n"] = float(np.linalg.norm(result.force_vector))
        out["status"] = result.status
        out["n_warnings"] = len(result.warnings)
        return out

    def _state(self) -> _State:
        m = self.material
        E, nu, law = (float(m.E), float(m.nu), m.law) if self.material_sliders else (float("nan"), float("nan"), "model")
        return _State(self.frame, tuple((k, v) for k, v in self.perturbation.items() if v), E, nu, law, self.hit_rule)

    def _base(self, state, result_if_base=None) -> dict:
        key = (state.frame, state.E, state.nu, state.law, state.hit_rule)
        if key in self._base_cache:
            self._base_cache.move_to_end(key)
            return self._base_cache[key]
        numbers = self.numbers_of(result_if_base if result_if_base is not None else self.solve(state.frame))
        self._base_cache[key] = numbers
        if len(self._base_cache) > _BASE_CACHE:
            self._base_cache.popitem(last=False)
        return numbers

    def _default_vmax(self) -> float:
        from pfdea.viz.style import color_scale

        frames = np.unique(np.linspace(0, self.knee.n_frames - 1, min(self.knee.n_frames, 46)).round().astype(int))
        stresses = [self.solve(int(i)).stress for i in frames]
        scale = color_scale(stresses)
        return float(scale.vmax) if scale.peak > 0 else 0.25 * _modulus(self.material)

    # ------------------------------------------------------------------ the callback
    def update(self, change=None) -> dict:
        """The update callback: read the controls (when built), solve, repaint the map and the numbers.

        Returns the numbers shown (:attr:`numbers`).  Bound to every control's ``value``.
        """
        import time

        if self._holding:
            return self.numbers
        if self._widget is not None:
            self._read_controls()
        t0 = time.perf_counter()
        state = self._state()
        result = self.solve(**dict(state.perturbation))
        self.result = result
        self.numbers = self.numbers_of(result)
        self.base_numbers = self._base(state, result if not state.perturbation else None)
        t1 = time.perf_counter()
        if self._widget is not None:
            self._image.value = self._png_now()
        t2 = time.perf_counter()
        if self._widget is not None:
            self._table.value = self._html()
        t3 = time.perf_counter()
        self.timing = {"solve_s": t1 - t0, "figure_s": t2 - t1, "numbers_s": t3 - t2}
        return self.numbers

    @property
    def raster(self) -> _Raster:
        """The face-index raster of the map (built on first use)."""
        if self._raster is None:
            from pfdea.viz.style import side_words

            self._raster = _Raster(self.knee.view_vertices, np.asarray(self.knee.patella.surface.faces),
                                   self.vmax, self.knee.map_xlabel, self.knee.map_ylabel, side_words(self.knee.side))
        return self._raster

    def _png_now(self) -> bytes:
        return self.raster.png(self.result.stress)

    @property
    def png(self) -> bytes:
        """The map of the current result as PNG bytes (what the image widget shows)."""
        return self._png_now()

    # ------------------------------------------------------------------ widgets
    @property
    def widget(self):
        """The ipywidgets app (built on first access)."""
        if self._widget is None:
            self._build()
        return self._widget

    @property
    def image(self):
        """The map's ``ipywidgets.Image`` (its ``value``: the PNG shown)."""
        self.widget
        return self._image

    @property
    def controls(self) -> dict:
        """The control widgets by name: ``frame``, the perturbations, ``E_mpa``, ``nu``, ``law``, ``hit_rule``."""
        self.widget
        return dict(self._controls)

    def _build(self):
        import ipywidgets as w

        c = OrderedDict()
        style = {"description_width": "110px"}
        layout = w.Layout(width="340px")
        c["frame"] = w.IntSlider(value=self.frame, min=0, max=max(self.knee.n_frames - 1, 0), step=1,
                                 description="frame", style=style, layout=layout,
                                 disabled=self.knee.n_frames == 1)
        words = {"flexion_deg": "flexion (deg)", "spin_deg": "spin (deg)", "tilt_deg": "tilt (deg)",
                 "shift_mm": "shift (mm)", "anterior_mm": "anterior (mm)", "superior_mm": "superior (mm)"}
        for key in self.knee.perturbations:
            lo, hi, step = self.ranges[key]
            c[key] = w.FloatSlider(value=0.0, min=lo, max=hi, step=step, description=words[key], style=style,
                                   layout=layout, readout_format=".2f")
        if self.material_sliders:
            lo, hi, step = self.ranges["E_mpa"]
            c["E_mpa"] = w.FloatLogSlider(value=self.material.E, base=10, min=math.log10(lo), max=math.log10(hi),
                                          step=step, description="E (MPa)", style=style, layout=layout,
                                          readout_format=".3g")
            lo, hi, step = self.ranges["nu"]
            c["nu"] = w.FloatSlider(value=self.material.nu, min=lo, max=hi, step=step, description="nu",
                                    style=style, layout=layout, readout_format=".2f")
            c["law"] = w.ToggleButtons(options=list(_LAWS), value=self.material.law, description="law", style=style)
        c["hit_rule"] = w.ToggleButtons(options=["facing", "first"], value=self.hit_rule, description="hit rule",
                                        style=style)
        self._controls = c
        reset = w.Button(description="back to the base pose", layout=w.Layout(width="200px"))
        reset.on_click(lambda _: self.reset())
        rows = list(c.values())
        if self.knee.n_frames > 1:
            play = w.Play(value=self.frame, min=0, max=self.knee.n_frames - 1, step=1, interval=100,
                          description="play")
            w.jslink((play, "value"), (c["frame"], "value"))
            rows = [w.HBox([play]), *rows]
        self._image = w.Image(format="png", layout=w.Layout(width=f"{self.raster.shape[1]}px"))
        self._table = w.HTML()
        self._widget = w.HBox([w.VBox([*rows, reset]), self._image, self._table])
        for control in c.values():
            control.observe(self.update, names="value")
        self.update()

    def _read_controls(self):
        from pfdea.contact import Material

        c = self._controls
        self.frame = int(c["frame"].value)
        for key in self.knee.perturbations:
            self.perturbation[key] = float(c[key].value)
        if self.material_sliders:
            E, nu, law = float(c["E_mpa"].value), float(c["nu"].value), c["law"].value
            if (E, nu, law) != (self.material.E, self.material.nu, self.material.law):
                self.material = Material(E=E, nu=nu, law=law)
        self.hit_rule = c["hit_rule"].value

    def reset(self):
        """Set every perturbation back to 0 (one update)."""
        self._holding = True
        try:
            for key in self.knee.perturbations:
                if self._widget is not None:
                    self._controls[key].value = 0.0
                self.perturbation[key] = 0.0
        finally:
            self._holding = False
        self.update()

    def _frame_words(self) -> str:
        k = self.knee
        if k.frame_values is not None:
            return f"frame {self.frame} of {k.n_frames}, {k.frame_label} {k.frame_values[self.frame]:.1f}"
        return f"frame {self.frame} of {k.n_frames}"

    def _html(self) -> str:
        n, b = self.numbers, self.base_numbers
        rows = "".join(
            f"<tr><td>{facet}</td><td>{n[f'{facet}_area_mm2']:.1f}</td><td>{n[f'{facet}_mean_mpa']:.3f}</td>"
            f"<td>{n[f'{facet}_peak_mpa']:.3f}</td><td>{n[f'{facet}_force_n']:.1f}</td></tr>"
            for facet in ("lateral", "medial", "total"))

        def change(key, fmt):
            d = n[key] - b[key]
            pct = f" ({100 * d / b[key]:+.0f} %)" if b[key] else ""
            return f"{d:+{fmt}}{pct}"

        moved = ", ".join(f"{k} {v:+g}" for k, v in self.perturbation.items() if v) or "none"
        note = "" if not self.result.warnings else \
            f"<p style='color:#a33'>{len(self.result.warnings)} warning(s): {self.result.warnings[0][:160]}</p>"
        return (f"<div style='font-size:12px'><b>{self.knee.name}</b><br>{self._frame_words()}<br>"
                f"moved: {moved}<br>{self._material_words()}, hit rule {self.hit_rule}<br>status: {n['status']}"
                f"<table><tr><th>facet</th><th>area mm²</th><th>mean MPa</th><th>peak MPa</th><th>Σ pA N</th></tr>"
                f"{rows}</table>contact force |F| = {n['force_n']:.1f} N<br><b>change from the base pose</b>: "
                f"|F| {change('force_n', '.1f')} N, area {change('total_area_mm2', '.1f')} mm², "
                f"peak {change('total_peak_mpa', '.3f')} MPa, lateral mean {change('lateral_mean_mpa', '.3f')} MPa, "
                f"medial mean {change('medial_mean_mpa', '.3f')} MPa{note}</div>")

    def _material_words(self) -> str:
        m = self.material
        if not self.material_sliders:
            return f"the model's own law ({type(m).__name__})"
        return f"E {m.E:.3g} MPa, nu {m.nu:.2f}, {m.law} law"

    def summary(self) -> str:
        """One stable line saying what the app shows (its ``text/plain`` representation)."""
        k = self.knee
        moves = ", ".join(k.perturbations)
        material = "E, nu, law, " if self.material_sliders else ""
        return (f"pfdea explorer: {k.name}, {k.n_frames} frame(s), {self._frame_words()}; sliders: frame, {moves}, "
                f"{material}hit rule; colour scale 0-{self.vmax:.3g} MPa; total force {self.numbers['force_n']:.1f} N "
                f"(live: needs a running kernel)")

    def __repr__(self) -> str:
        return f"<{self.summary()}>"

    def _repr_mimebundle_(self, include=None, exclude=None, **kwargs):
        bundle = self.widget._repr_mimebundle_(include=include, exclude=exclude, **kwargs)
        bundle = dict(bundle) if bundle else {}
        bundle["text/plain"] = self.summary()
        return bundle

    # ------------------------------------------------------------------ a static picture
    def snapshot(self, path=None):
        """A static matplotlib picture of the app's view: the map (the same pixels as the image widget),
        the controls' values and the numbers.  Written to ``path`` (PNG, through :mod:`pfdea.outputs`)
        when given (an existing file there is replaced).  Returns the matplotlib Figure."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        img = self.raster.rgb(self.result.stress)
        h, w = img.shape[:2]
        fig = Figure(figsize=(3.6 + w / 100 + 3.9, max(h / 100, 4.6)), dpi=100, layout="none")
        FigureCanvasAgg(fig)
        total = fig.get_figwidth()
        left = fig.add_axes([0.0, 0.0, 3.6 / total, 1.0])
        left.set_axis_off()
        lines = [f"{self._frame_words()}"]
        for key in self.knee.perturbations:
            lo, hi, _ = self.ranges[key]
            lines.append(f"{key:<12} {self.perturbation[key]:+6.2f}   [{lo:g}, {hi:g}]")
        if self.material_sliders:
            lines += [f"{'E_mpa':<12} {self.material.E:6.3g}", f"{'nu':<12} {self.material.nu:6.2f}",
                      f"{'law':<12} {self.material.law}"]
        lines += [f"{'hit_rule':<12} {self.hit_rule}"]
        left.text(0.04, 0.97, "controls (slider values)", fontsize=9, weight="bold", va="top")
        left.text(0.04, 0.91, "\n".join(lines), fontsize=8, family="monospace", va="top")
        H = fig.get_figheight()
        mid = fig.add_axes([3.6 / total, 0.5 * (1 - h / 100 / H), (w / 100) / total, h / 100 / H])
        mid.imshow(img, interpolation="nearest")
        mid.set_axis_off()
        right = fig.add_axes([(3.6 + w / 100) / total, 0.0, 3.9 / total, 1.0])
        right.set_axis_off()
        n, b = self.numbers, self.base_numbers
        table = [f"{'facet':<8}{'area':>7}{'mean':>7}{'peak':>7}{'ΣpA':>7}", f"{'':<8}{'mm²':>7}{'MPa':>7}{'MPa':>7}{'N':>7}"]
        for facet in ("lateral", "medial", "total"):
            table.append(f"{facet:<8}{n[f'{facet}_area_mm2']:7.1f}{n[f'{facet}_mean_mpa']:7.3f}"
                         f"{n[f'{facet}_peak_mpa']:7.3f}{n[f'{facet}_force_n']:7.1f}")
        table += ["", f"contact force |F| {n['force_n']:.1f} N",
                  f"change from the base pose: |F| {n['force_n'] - b['force_n']:+.1f} N",
                  f"  area {n['total_area_mm2'] - b['total_area_mm2']:+.1f} mm²,"
                  f" peak {n['total_peak_mpa'] - b['total_peak_mpa']:+.3f} MPa"]
        right.text(0.02, 0.97, self.knee.name, fontsize=9, weight="bold", va="top")
        right.text(0.02, 0.91, "\n".join(table), fontsize=8, family="monospace", va="top")
        if path is not None:
            from pfdea.outputs import write_atomic

            write_atomic(Path(path), _png_of(fig))
        return fig

    def snapshot_png(self) -> bytes:
        """:meth:`snapshot` as PNG bytes (``IPython.display.Image(app.snapshot_png())``)."""
        return _png_of(self.snapshot())


def _png_of(fig) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    return buffer.getvalue()


def explorer(model=LENHART, trajectory=None, **kwargs) -> Explorer:
    """Start the live what-if explorer (an :class:`Explorer`; display it in a notebook).

    ``pfdea.viz.explorer("lenhart2015")`` (the default) opens the Lenhart 2015 knee with JAM's
    model in JAM's passive flexion; arguments as :class:`Explorer`.

    Examples
    --------
    >>> from pfdea.viz import explorer
    >>> explorer(model="no such knee")
    Traceback (most recent call last):
    ...
    pfdea.errors.InputError: model: 'no such knee' is not a known knee; pass a pfdea.jam.ContactModel, a pfdea.model.JointModel or 'lenhart2015'
    """
    return Explorer(model, trajectory, **kwargs)


# ------------------------------------------------------------------------------------------------
# the offline sweep
def _default_sweeps(app: Explorer) -> dict:
    knee = app.knee
    if knee.kind != "jam" or knee.frame_values is None or "tilt_deg" not in knee.perturbations:
        raise InputError("sweeps: give the sweeps (the default, passive flexion 0-90 deg and a tilt sweep, needs "
                         "JAM's model with a trajectory that has a knee flexion coordinate)")
    from pfdea.viz.jam import nearest_frames

    angles = np.arange(0, 91, 2)
    flexion = [{"frame": f, "label": f"{a:g}°"} for a, f in zip(angles, nearest_frames(knee.frame_values, angles))]
    at = nearest_frames(knee.frame_values, [60])[0]
    tilt = [{"frame": at, "tilt_deg": float(t), "label": f"{t:+g}°"} for t in np.arange(-5, 5.01, 0.5)]
    return {"passive flexion (knee flexion)": flexion,
            f"tilt at {knee.frame_values[at]:.0f}° knee flexion ({knee.coordinate_of['tilt_deg']})": tilt}


#: The offline sweep stores stress as integer thousandths of the colour scale's top (uint16: compact
#: typed arrays in the page, exact to vmax / 1000; values above vmax are kept up to 65x vmax).
SWEEP_LEVELS = 1000


def _levels(stress, vmax) -> np.ndarray:
    """Per-face stress (MPa) as uint16 thousandths of ``vmax`` (see :data:`SWEEP_LEVELS`)."""
    return np.minimum(np.round(np.asarray(stress, dtype=float) * (SWEEP_LEVELS / vmax)), 65535).astype(np.uint16)


def explorer_sweep(model=LENHART, trajectory=None, sweeps=None, *, material=None, hit_rule=None, facets=None,
                   vmax=None, title: str = "", return_table: bool = False, engine=None):
    """Precomputed sweeps as one self-contained plotly figure: a slider and a play button per sweep.

    The patellar articular surface (3-D, rotatable, seen from behind the patella at first) coloured by
    the contact stress of each step on one fixed colour scale; each step's title gives its facet
    numbers.  Nothing needs a kernel: put it in a notebook with :func:`pfdea.viz.plots.show_interactive`
    and :func:`pfdea.viz.report.export_html` carries it, plotly.js inline, into the report.

    Parameters
    ----------
    model, trajectory, material, hit_rule, facets, vmax, engine
        As :class:`Explorer` (``vmax``: default the 99th percentile of all steps' loaded stress).
    sweeps : dict, optional
        ``{name: [step, ...]}``, each step a dict with an optional ``frame`` (default: frame 0), any
        perturbations of :data:`PERTURBATIONS` and an optional ``label`` for the slider.  Default
        (JAM's model with a trajectory having a knee flexion coordinate, e.g. ``"lenhart2015"``):
        the passive flexion at knee flexion 0-90 degrees in 2-degree steps (nearest frames), and
        ``tilt_deg`` -5 to +5 degrees in 0.5-degree steps at the frame nearest 60 degrees.
    title : str, optional
        The figure's title (default: the knee's name).
    return_table : bool
        Also return a table of every step (sweep, step, label, frame, perturbations, facet numbers).

    Notes
    -----
    The figure's intensities are the stress in thousandths of ``vmax`` (:data:`SWEEP_LEVELS`, as
    uint16: 12 kB a step on the Lenhart knee's 6,052 faces); the colour bar is labelled in MPa.

    Returns
    -------
    plotly.graph_objects.Figure, or (Figure, pandas.DataFrame)

    Examples
    --------
    >>> import numpy as np, trimesh
    >>> from pfdea.contact import Cartilage
    >>> from pfdea.model import Body, JointModel
    >>> square = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    >>> fem = trimesh.Trimesh(10 * square, [[0, 1, 2], [0, 2, 3]])
    >>> pat = trimesh.Trimesh(5 * square - [0, 0, 0.5], [[0, 2, 1], [0, 3, 2]])
    >>> c = lambda m, n: Cartilage(m, [2.0, 2.0], name=n, min_area_mm2=0, min_faces=0)
    >>> knee = JointModel(femur=Body("femur", fem, cartilage=c(fem, "femur")),
    ...                   patella=Body("patella", pat, cartilage=c(pat, "patella"),
    ...                                facet_labels=np.array(["medial", "lateral"]), frame=np.eye(4)))
    >>> fig, table = explorer_sweep(knee, sweeps={"press": [{"superior_mm": -d} for d in (0.0, 0.25)]},
    ...                             return_table=True)
    >>> len(fig.frames), len(fig.layout.sliders), table["force_n"].round(2).tolist()
    (2, 1, [31.91, 47.87])
    """
    import pandas as pd
    import plotly.graph_objects as go

    from pfdea.viz.style import color_scale

    app = Explorer(model, trajectory, material=material, hit_rule=hit_rule, facets=facets, vmax=1.0, engine=engine)
    sweeps = _default_sweeps(app) if sweeps is None else sweeps
    if not isinstance(sweeps, dict) or not sweeps:
        raise InputError("sweeps: expected a non-empty dict name -> list of steps")
    steps, rows = [], []
    for s, (name, entries) in enumerate(sweeps.items()):
        if not isinstance(entries, (list, tuple)) or not entries:
            raise InputError(f"sweeps[{name!r}]: expected a non-empty list of steps (dicts)")
        for k, entry in enumerate(entries):
            if not isinstance(entry, dict):
                raise InputError(f"sweeps[{name!r}][{k}]: expected a dict, got {type(entry).__name__}")
            entry = dict(entry)
            frame = app._check_frame(entry.pop("frame", 0))
            label = str(entry.pop("label", k))
            result = app.solve(frame, **entry)
            numbers = app.numbers_of(result)
            steps.append((s, name, k, label, result.stress))
            rows.append({"sweep": name, "step": k, "label": label, "frame": frame,
                         **{p: float(entry.get(p, 0.0)) for p in app.knee.perturbations}, **numbers})
    table = pd.DataFrame(rows)
    if vmax is None:
        scale = color_scale([st[-1] for st in steps])
        vmax = float(scale.vmax) if scale.peak > 0 else 0.25 * _modulus(app.material)
    vmax = _number(vmax, "vmax", "vmax")
    surface = app.knee.patella.surface
    T = app.knee.view_T
    v = np.asarray(surface.vertices, dtype=float) @ T[:3, :3].T + T[:3, 3]
    f = np.asarray(surface.faces)
    normals = app.knee.patella.normals @ T[:3, :3].T
    out = (normals * app.knee.patella.areas[:, None]).sum(axis=0)
    out /= np.linalg.norm(out)

    def words(row):
        return (f"{row['sweep']}, {row['label']}: area {row['total_area_mm2']:.0f} mm², |F| {row['force_n']:.0f} N, "
                f"mean lateral {row['lateral_mean_mpa']:.2f} / medial {row['medial_mean_mpa']:.2f} MPa, "
                f"peak {row['total_peak_mpa']:.2f} MPa")

    head = title or f"{app.knee.name}: contact stress, precomputed (drag a slider or press play)"
    trace = go.Mesh3d(x=v[:, 0].round(3), y=v[:, 1].round(3), z=v[:, 2].round(3), i=f[:, 0], j=f[:, 1], k=f[:, 2],
                      intensity=_levels(steps[0][-1], vmax), intensitymode="cell", colorscale="Viridis",
                      cmin=0, cmax=SWEEP_LEVELS, flatshading=True, hoverinfo="skip",
                      colorbar=dict(title=dict(text=f"MPa<br><sub>fixed 0-{vmax:.3g}</sub>"),
                                    tickvals=[SWEEP_LEVELS * q for q in (0, 0.25, 0.5, 0.75, 1.0)],
                                    ticktext=[f"{vmax * q:.3g}" for q in (0, 0.25, 0.5, 0.75, 1.0)]))
    frames, sliders, buttons = [], [], []
    names_of = {}
    for (s, name, k, label, stress), (_, row) in zip(steps, table.iterrows()):
        fname = f"{s}:{k}"
        names_of.setdefault(s, []).append((fname, label))
        frames.append(go.Frame(name=fname, data=[dict(type="mesh3d", intensity=_levels(stress, vmax))],
                               traces=[0], layout=dict(title=dict(text=f"{head}<br><sub>{words(row)}</sub>"))))
    sweep_names = list(sweeps)
    still = {"mode": "immediate", "frame": {"duration": 0, "redraw": True}, "transition": {"duration": 0}}
    for s, name in enumerate(sweep_names):
        sliders.append(dict(active=0, x=0.08, len=0.9, y=-0.02 - 0.16 * s, yanchor="top", pad=dict(t=30),
                            currentvalue=dict(prefix=f"{name}: ", font=dict(size=12)),
                            steps=[dict(method="animate", label=lab, args=[[fn], still]) for fn, lab in names_of[s]]))
        buttons.append(dict(label=f"▶ {name}", method="animate",
                            args=[[fn for fn, _ in names_of[s]],
                                  {"frame": {"duration": 200, "redraw": True}, "transition": {"duration": 0},
                                   "fromcurrent": False, "mode": "immediate"}]))
    buttons.append(dict(label="❚❚ pause", method="animate", args=[[None], {"mode": "immediate",
                                                                         "frame": {"duration": 0, "redraw": False}}]))
    up = app.knee.view_up
    fig = go.Figure(data=[trace], frames=frames)
    first = table.iloc[0]
    fig.update_layout(
        title=dict(text=f"{head}<br><sub>{words(first)}</sub>"), height=560 + 70 * len(sweep_names),
        margin=dict(l=0, r=0, t=70, b=40 + 70 * len(sweep_names)),
        scene=dict(aspectmode="data", camera=dict(eye=dict(x=1.8 * out[0], y=1.8 * out[1], z=1.8 * out[2]),
                                                   up=dict(x=up[0], y=up[1], z=up[2]))),
        updatemenus=[dict(type="buttons", direction="left", x=0.0, y=1.0, xanchor="left", yanchor="bottom",
                          pad=dict(t=0, b=4), showactive=False, buttons=buttons)],
        sliders=sliders)
    from pfdea.viz.style import scene_axes

    fig = scene_axes(fig, unit="mm", frame="patella frame")
    return (fig, table) if return_table else fig


def show_sweep(fig):
    """Display a sweep figure in the notebook, standing at its first step (no autoplay on opening).

    As :func:`pfdea.viz.plots.show_interactive` (plotly.js linked in the stored notebook, inline in
    the reports: :func:`pfdea.viz.report.export_html`), but plotly's ``auto_play`` is off: a figure
    with frames would otherwise play them all as soon as the page opens.  The output carries random
    element ids: mark the cell ``# NBVAL_IGNORE_OUTPUT``.
    """
    from IPython.display import HTML, display

    display(HTML(fig.to_html(include_plotlyjs="cdn", full_html=False, auto_play=False)))
