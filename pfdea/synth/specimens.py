"""Phantom in-vitro specimens: synthetic, anatomically shaped knees and their simulated experiments.

No MR, film or digitiser data of the dissertation is public, so this module makes stand-ins that
exercise every step of the real pipeline (seed chapters 3-4) and writes them in exactly the data
layout of users' own specimens (docs/architecture.md "Data layout")::

    <out>/specimens/<id>/specimen.json, *_bone.stl, *_cartilage.stl, landmarks.json, blocks_mr.csv,
    <out>/specimens/<id>/positions/<flexion>_<alignment>/trial_<k>/digitizer.csv, pressure.csv

Everything is **synthetic** and labelled so (``"synthetic": true`` in ``specimen.json``).

Geometry (MR frame = femoral anatomical frame at the scan, mm): x toward the subject's right
(lateral for a right knee), y anterior, z superior, origin on the femoral flexion axis between the
condyles. The femur is a closed surface built from sagittal sections around the flexion axis (the
x axis): a trochlear groove whose lateral facet is higher and wider, condyles distally and a shaft
proximally. Cartilage sheets are closed plates over a parametric domain: bone side on the bone
surface, articular side offset by a thickness field that tapers at the rim and is thicker medially.
The patella is an ovoid plate (about 45 mm wide) with a median ridge and a larger lateral facet.
Every surface is a stack of closed loops resampled to the requested edge length and stitched
together, so each mesh is watertight by construction and its triangle edge is about ``edge_mm``.

Kinematics: the patella flexes about the femoral flexion axis (0.7 x knee flexion), femoral
rotation and varus/valgus move it across the groove, and its depth into the groove is solved so
that the contact force of the validated model (linear law, E = 1 MPa, v = 0.42) matches a
quadriceps-like target that grows with flexion. The "film truth" is a different model: the exact
parametric surfaces, a finer mesh, the log law, a material offset, then the film's own defects.
"""
from __future__ import annotations

import dataclasses
import functools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import trimesh

from pfdea.errors import InputError
from pfdea.layout import ALIGNMENTS, position_name

__all__ = ["KneeShape", "knee_surfaces", "pf_pose", "validation_positions", "repeat_positions",
           "all_positions", "position_name", "block_points", "specimen", "write_specimens",
           "FilmModel", "film_frame", "K_MODULUS"]

SENSOR_ROWS = SENSOR_COLS = 44
SENSOR_PITCH_MM = 1.27
BLOCK_SIZE_MM = 20.0


def K_MODULUS(E=1.0, nu=0.42):
    """Aggregate-like spring constant ``K = (1-v)E/((1+v)(1-2v))`` of the seed's Eq. 4.10 (MPa).

    Examples
    --------
    >>> round(K_MODULUS(1.0, 0.42), 4)
    2.5528
    """
    return (1.0 - nu) * E / ((1.0 + nu) * (1.0 - 2.0 * nu))


# ------------------------------------------------------------------------------------ positions
def validation_positions() -> list[tuple[int, str]]:
    """The ten validation positions of seed Tables 4.1/4.2 (0 and 15 deg x ER5, neutral, IR5,
    valgus5, varus5), in the tables' row order.

    Examples
    --------
    >>> len(validation_positions()), validation_positions()[0]
    (10, (0, 'er5'))
    """
    return [(f, a) for f in (0, 15) for a in ("er5", "neutral", "ir5", "valgus5", "varus5")]


def repeat_positions() -> list[tuple[int, str]]:
    """The four Aim 1 repeatability positions with three remounted trials (seed 3.1.2.3).

    Examples
    --------
    >>> repeat_positions()
    [(15, 'neutral'), (15, 'ir5'), (45, 'neutral'), (75, 'neutral')]
    """
    return [(15, "neutral"), (15, "ir5"), (45, "neutral"), (75, "neutral")]


def all_positions() -> list[tuple[int, str]]:
    """Every tested position: flexion 0-75 by 15 at neutral, plus IR5/ER5/varus5/valgus5 at 0 and 15.

    Examples
    --------
    >>> len(all_positions())
    14
    """
    out = [(f, "neutral") for f in range(0, 90, 15)]
    out += [(f, a) for f in (0, 15) for a in ("ir5", "er5", "varus5", "valgus5")]
    return out


# ------------------------------------------------------------------------------------- shape
@dataclass(frozen=True)
class KneeShape:
    """Parameters of a parametric knee (mm, degrees). Frozen, hence hashable and cacheable.

    The defaults describe an average right knee; :meth:`specimen` gives the two in-vitro presets.
    The cohort reuses this with per-subject variations (``dataclasses.replace``).

    Examples
    --------
    >>> s = KneeShape.specimen(2)
    >>> s.patella_thickness_mm < KneeShape.specimen(1).patella_thickness_mm
    True
    """
    side: str = "R"
    # femur: sagittal sections around the flexion axis (x)
    femur_radius_mm: float = 22.0          # bone radius of the groove floor / condyles
    femur_half_width_mm: float = 40.0      # medial-lateral half width of the distal femur
    shaft_half_width_mm: float = 16.0
    shaft_top_mm: float = 110.0            # proximal end of the femoral shaft above the axis
    groove_x_mm: float = 2.0               # groove floor, + lateral
    lateral_facet_height_mm: float = 6.5   # lateral trochlear facet peak above the groove floor
    lateral_facet_width_mm: float = 20.0
    medial_facet_height_mm: float = 4.0
    medial_facet_width_mm: float = 17.0
    groove_depth_proximal: float = 0.6     # groove depth factor at the proximal trochlea (1 distally)
    # femoral cartilage: thickness field on a rounded domain (x, theta)
    femur_thickness_mm: float = 4.36       # thickness scale (mean comes out about 0.73 of it)
    femur_thickness_medial_gain: float = 0.25
    # patella (local u: + subject's right, v: superior, w: anterior)
    patella_half_width_mm: float = 22.5    # bone
    patella_half_height_mm: float = 19.0
    patella_ridge_u_mm: float = -2.0       # median ridge, negative = medial of the centre (R knee)
    patella_lateral_slope: float = 0.36
    patella_medial_slope: float = 0.34
    patella_sagittal_radius_mm: float = 55.0
    patella_thickness_mm: float = 6.22     # thickness scale (mean comes out about 0.76 of it)
    patella_thickness_medial_gain: float = 0.25
    superolateral_thinning: float = 0.0    # fraction of thinning of the superior-lateral patella
    patella_seat_theta_deg: float = -24.0  # sagittal angle of the patella at the scan (extension)
    # kinematics
    patellar_flexion_ratio: float = 0.7
    force_at_0_n: float = 150.0            # target PF force of the validated model (linear, E=1)
    force_per_deg_n: float = 1.6
    # tibia
    tibia_plateau_z_mm: float = -31.0

    def __post_init__(self):
        if self.side not in ("R", "L"):
            raise InputError(f"KneeShape.side must be 'R' or 'L', got {self.side!r}")
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not np.isfinite(v):
                raise InputError(f"KneeShape.{f.name} must be finite, got {v!r}")

    @classmethod
    def specimen(cls, number: int) -> "KneeShape":
        """Preset of in-vitro specimen 1 or 2 (right knees; seed 4.1.2.1-4.1.2.2 thickness means:
        patella 3.6 / 2.8 mm, femur 2.6 / 2.3 mm; specimen 2 with superior-lateral thinning).

        Examples
        --------
        >>> KneeShape.specimen(1).side
        'R'
        """
        if number == 1:
            return cls()
        if number == 2:
            return cls(femur_radius_mm=21.0, femur_half_width_mm=38.5, lateral_facet_height_mm=6.0,
                       medial_facet_height_mm=3.6, femur_thickness_mm=3.86,
                       patella_half_width_mm=21.8, patella_half_height_mm=18.3,
                       patella_ridge_u_mm=-2.6, patella_thickness_mm=4.99,
                       superolateral_thinning=0.45, force_at_0_n=130.0)
        raise InputError(f"specimen number must be 1 or 2, got {number!r}")


# ------------------------------------------------------------------------- loop-stack builder
def _stitch(ia, ta, ib, tb):
    """Triangles between two closed loops (vertex ids ia, ib; loop parameters ta, tb in [0, 1))."""
    if len(ia) == 1:
        j = np.arange(len(ib))
        return np.c_[np.full(len(ib), ia[0]), ib[(j + 1) % len(ib)], ib[j]]
    if len(ib) == 1:
        i = np.arange(len(ia))
        return np.c_[ia[i], ia[(i + 1) % len(ia)], np.full(len(ia), ib[0])]
    # rotate loop b so that its first vertex is the one nearest (cyclically) to ta[0]
    shift = int(np.argmin(np.abs(((tb - ta[0]) + 0.5) % 1.0 - 0.5)))
    ib, tb = np.roll(ib, -shift), np.roll(tb, -shift)
    tb = ta[0] + (tb - ta[0]) % 1.0
    tb[0] = ta[0]
    ka = np.r_[ta[1:], ta[0] + 1.0]                      # key of advancing a from i to i+1
    kb = np.r_[tb[1:], tb[0] + 1.0]
    keys = np.r_[ka, kb]
    is_a = np.r_[np.ones(len(ka), bool), np.zeros(len(kb), bool)]
    order = np.argsort(keys, kind="stable")
    is_a = is_a[order]
    i = np.cumsum(is_a) - is_a                           # a-advances before this event
    j = np.cumsum(~is_a) - (~is_a)
    na, nb = len(ia), len(ib)
    tri_a = np.c_[ia[i % na], ia[(i + 1) % na], ib[j % nb]]
    tri_b = np.c_[ia[i % na], ib[(j + 1) % nb], ib[j % nb]]
    return np.where(is_a[:, None], tri_a, tri_b)


def _loop_stack(point_fn, stack, edge_mm, dense=None):
    """Closed surface from loops: ``point_fn(a, t) -> (..., 3)`` for stack coordinate ``a`` and loop
    parameter ``t`` in [0, 1); ``stack`` lists the a values, ``None``-free; loops whose dense length
    is ~0 become single pole vertices. Each loop is resampled uniformly in arclength to ~edge_mm."""
    stack = np.asarray(stack, float)
    m = dense or 2048
    t_dense = np.arange(m) / m
    pts = point_fn(stack[:, None], t_dense[None, :])                # (L, m, 3)
    seg = np.linalg.norm(np.roll(pts, -1, axis=1) - pts, axis=2)    # (L, m)
    lengths = seg.sum(axis=1)
    # the loop parameters of every loop first, then one call of point_fn for all of them
    params, mean_pole = [], {}
    for k in range(len(stack)):
        n = int(np.ceil(lengths[k] / edge_mm))
        if lengths[k] < 1e-6 * max(lengths.max(), 1.0) or n < 3:
            params.append(np.array([0.0]))
            if lengths[k] >= 1e-6 * max(lengths.max(), 1.0):
                mean_pole[k] = pts[k].mean(axis=0, keepdims=True)
        else:
            n = max(n, 6)
            cum = np.r_[0.0, np.cumsum(seg[k])]
            s = np.arange(n) / n * lengths[k]
            params.append(np.interp(s, cum, np.r_[t_dense, 1.0]))
    sizes = np.array([len(t) for t in params])
    flat = point_fn(np.repeat(stack, sizes)[None], np.concatenate(params)[None])[0]
    bounds = np.r_[0, np.cumsum(sizes)]
    verts = [mean_pole.get(k, flat[bounds[k]:bounds[k + 1]]) for k in range(len(stack))]
    ids = [np.arange(bounds[k], bounds[k + 1]) for k in range(len(stack))]
    faces = np.vstack([_stitch(ids[k], params[k], ids[k + 1], params[k + 1]) for k in range(len(stack) - 1)])
    mesh = trimesh.Trimesh(np.vstack(verts), faces, process=False)
    if mesh.volume < 0:
        mesh.invert()
    mesh.metadata["loop_of_vertex"] = np.concatenate([np.full(len(i), k) for k, i in enumerate(ids)])
    return mesh


def _ncount(length_mm, edge_mm, spacing=0.87):
    return max(2, int(np.ceil(length_mm / (spacing * edge_mm))))


# ------------------------------------------------------------------------------------ femur
def _direction(theta):
    """Sagittal unit vector (y, z) at angle theta (rad): 0 anterior, pi/2 distal, pi posterior."""
    return np.cos(theta), -np.sin(theta)


def _smoothstep(x, lo, hi):
    s = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return s * s * (3 - 2 * s)


def _groove_profile(shape: KneeShape, X, theta):
    """Height (mm) of the femoral bone surface above the groove floor radius, trochlea to condyles."""
    th = np.degrees(theta)
    d = X - shape.groove_x_mm
    sl = np.clip(d / shape.lateral_facet_width_mm, 0, None)
    sm = np.clip(-d / shape.medial_facet_width_mm, 0, None)

    def rise(s):
        return np.where(s <= 1, np.sin(0.5 * np.pi * np.minimum(s, 1)) ** 2, 1 - 0.55 * (s - 1) ** 2)

    trochlea = np.where(d >= 0, shape.lateral_facet_height_mm * rise(sl), shape.medial_facet_height_mm * rise(sm))
    depth = shape.groove_depth_proximal + (1 - shape.groove_depth_proximal) * _smoothstep(th, -50, 40)
    trochlea = trochlea * depth
    bump = 4.5 * np.exp(-((np.abs(X) - 20.0) / 11.0) ** 2)
    notch = -7.0 * np.exp(-(X / 6.5) ** 2) * _smoothstep(th, 95, 130)
    condyles = bump + notch
    beta = _smoothstep(th, 70, 130)
    return (1 - beta) * trochlea + beta * condyles


def _femur_section(shape: KneeShape, X, theta):
    """(radius, half-width weight) of the femoral bone section at lateral coordinate X, angle theta."""
    th = np.degrees(theta)
    R = shape.femur_radius_mm
    post = _smoothstep(th, 190, 290)  # posterior-superior: the metaphysis narrows into the shaft
    r_dist = (R + _groove_profile(shape, X, theta)) * (1 - 0.45 * post)
    dy, dz = _direction(theta)
    big = 1e6
    with np.errstate(divide="ignore", invalid="ignore"):
        sides = [np.where(dy > 1e-9, 12.0 / dy, big), np.where(dy < -1e-9, -14.0 / dy, big),
                 np.where(dz > 1e-9, shape.shaft_top_mm / dz, big), np.where(dz < -1e-9, 8.0 / -dz, big)]
    r_rect = np.sum([s ** -10.0 for s in sides], axis=0) ** (-1 / 10.0)
    q = 10.0
    a, b = r_dist ** q, r_rect ** q
    r = (a + b) ** (1 / q)
    return r, a / (a + b)


def _femur_halfwidth(shape, theta):
    _, wdist = _femur_section(shape, 0.0 * theta, theta)
    return shape.shaft_half_width_mm + (shape.femur_half_width_mm - shape.shaft_half_width_mm) * wdist


def femur_bone_radius(shape: KneeShape, X, theta):
    """Radius (mm) of the femoral bone surface from the flexion axis at (X, theta); see
    :func:`knee_surfaces`. theta in radians (0 anterior, pi/2 distal). Includes the side roll-off.

    Examples
    --------
    >>> r = femur_bone_radius(KneeShape(), 2.0, 0.0)   # groove floor, anterior
    >>> bool(20 < r < 23)
    True
    """
    r, _ = _femur_section(shape, X, theta)
    s = np.abs(X) / _femur_halfwidth(shape, theta)
    roll = 7.0 * np.clip((s - 0.72) / 0.28, 0, None) ** 2
    return r - roll


# femoral cartilage domain: superellipse in (X, theta)
_FC_X0, _FC_AX, _FC_TH0, _FC_ATH, _FC_N = 1.0, 34.0, np.radians(25.0), np.radians(72.0), 4.0


def _superellipse(rho, psi, n=_FC_N):
    c, s = np.cos(psi), np.sin(psi)
    return rho * np.sign(c) * np.abs(c) ** (2 / n), rho * np.sign(s) * np.abs(s) ** (2 / n)


def _fc_rho(X, theta):
    return ((np.abs(X - _FC_X0) / _FC_AX) ** _FC_N + (np.abs(theta - _FC_TH0) / _FC_ATH) ** _FC_N) ** (1 / _FC_N)


def _taper(rho, rim, power):
    return rim + (1 - rim) * np.clip(1 - np.clip(rho, 0, 1) ** power, 0, 1)


def femur_cartilage_thickness(shape: KneeShape, X, theta):
    """Radial femoral cartilage thickness (mm) of the parametric field; 0 outside the domain.

    Examples
    --------
    >>> t_med, t_lat = femur_cartilage_thickness(KneeShape(), np.array([-15.0, 15.0]), 0.4)
    >>> bool(t_med > t_lat > 0)
    True
    """
    rho = _fc_rho(X, theta)
    med = 1 + shape.femur_thickness_medial_gain * np.clip(-(X - shape.groove_x_mm) / 25.0, -1, 1)
    t = shape.femur_thickness_mm * med * _taper(rho, 0.15, 3.0)
    return np.where(rho <= 1.0, t, 0.0)


def femur_articular_radius(shape: KneeShape, X, theta):
    """Radius of the femoral articular (cartilage) surface; the bone where there is no cartilage."""
    return femur_bone_radius(shape, X, theta) + femur_cartilage_thickness(shape, X, theta)


def _femur_point(shape, X, theta, radius):
    dy, dz = _direction(theta)
    return np.stack(np.broadcast_arrays(X, radius * dy, radius * dz), axis=-1)


def _femur_bone_mesh(shape, edge):
    w_max = shape.femur_half_width_mm
    r_max = shape.shaft_top_mm
    n_cap = _ncount(r_max * 0.5, edge)      # cap rings (radial parameter)
    n_s = _ncount(2 * w_max, edge)

    def point_fn(a, t):
        theta = -0.5 * np.pi + 2 * np.pi * t
        a = np.broadcast_to(a, np.broadcast(a, t).shape)
        w = _femur_halfwidth(shape, theta)
        wmin = shape.shaft_half_width_mm
        # a in [0, 1]: cap (-), [1, 2]: sections s = -1..1, [2, 3]: cap (+)
        s = np.clip(a - 1.0, 0, 1) * 2 - 1
        side = np.where(a < 1.5, -1.0, 1.0)
        rho = np.where(a < 1, a, np.where(a > 2, 3 - a, 1.0))
        X_main = s * w
        X_cap = side * ((1 - rho) * wmin * 0.9 + rho * w)
        X = np.where((a < 1) | (a > 2), X_cap, X_main)
        r_edge = femur_bone_radius(shape, side * w, theta)
        r = np.where((a < 1) | (a > 2), rho * r_edge, femur_bone_radius(shape, X, theta))
        return _femur_point(shape, X, theta, r)

    stack = np.r_[np.linspace(0, 1, n_cap + 1), np.linspace(1, 2, n_s + 1)[1:], np.linspace(2, 3, n_cap + 1)[1:]]
    return _loop_stack(point_fn, stack, edge, dense=4096)


def _plate_mesh(domain_fn, bottom_fn, top_fn, extent_mm, edge, rim_rings=1, return_top=False, chamfer_mm=0.0):
    """Closed plate over a star-shaped parametric domain: ``domain_fn(rho, psi) -> params``,
    ``bottom_fn(params)``/``top_fn(params) -> (..., 3)``. Loops: top rings rho 0->1, rim, bottom
    rings rho 1->0. ``return_top`` also returns the boolean mask of the top-sheet faces."""
    n_r = _ncount(extent_mm, edge)

    def point_fn(a, t):
        psi = 2 * np.pi * t
        a = np.broadcast_to(a, np.broadcast(a, t).shape)
        rho = np.where(a <= 1, a, np.where(a >= 2, 3 - a, 1.0))
        top = top_fn(domain_fn(rho, psi))
        # the bone side extends chamfer_mm beyond the articular rim: a tapered, sloping edge
        bot = bottom_fn(domain_fn(rho * (1 + chamfer_mm / extent_mm), psi))
        f = np.clip(a - 1, 0, 1)[..., None]
        mid = (1 - f) * top + f * bot
        return np.where((a <= 1)[..., None], top, np.where((a >= 2)[..., None], bot, mid))

    rim = np.linspace(1, 2, rim_rings + 2)[1:-1]
    stack = np.r_[np.linspace(0, 1, n_r + 1), rim, np.linspace(2, 3, n_r + 1)]
    mesh = _loop_stack(point_fn, stack, edge)
    if not return_top:
        return mesh
    top_mask = (mesh.metadata["loop_of_vertex"][mesh.faces] <= n_r).all(axis=1)
    return mesh, top_mask


def _femur_cartilage_mesh(shape, edge, return_top=False):
    def domain(rho, psi):
        u, v = _superellipse(rho, psi)
        return _FC_X0 + _FC_AX * u, _FC_TH0 + _FC_ATH * v

    def bottom(p):
        X, th = p
        return _femur_point(shape, X, th, femur_bone_radius(shape, X, th))

    def top(p):
        X, th = p
        t = np.maximum(femur_cartilage_thickness(shape, X, th), 0.15 * shape.femur_thickness_mm * 0.99)
        return _femur_point(shape, X, th, femur_bone_radius(shape, X, th) + t)

    extent = max(_FC_AX, _FC_ATH * shape.femur_radius_mm * 1.15)
    return _plate_mesh(domain, bottom, top, extent, edge, return_top=return_top, chamfer_mm=1.5)


# ------------------------------------------------------------------------------------ patella
_PC_SCALE = (0.91, 0.80)    # cartilage domain semi-axes as fractions of the bone's
_PC_V0 = 2.0               # cartilage domain centre (superior shift of the inferior apex)


def _patella_outline(shape, rho, psi, scale=(1.0, 1.0), v0=0.0):
    """Ovoid outline: wider superiorly (the base) than inferiorly (the apex)."""
    a = shape.patella_half_width_mm * scale[0]
    b = shape.patella_half_height_mm * scale[1]
    s = np.sin(psi)
    u = rho * a * np.cos(psi) * (1 + 0.08 * s)
    v = v0 + rho * b * s
    return u, v


def patella_articular_w(shape: KneeShape, u, v):
    """Anterior coordinate w (mm) of the patellar articular surface in the patella's local frame
    (u toward the subject's right, v superior); a median ridge at ``patella_ridge_u_mm``.

    Examples
    --------
    >>> s = KneeShape()
    >>> bool(patella_articular_w(s, s.patella_ridge_u_mm, 0.0) < patella_articular_w(s, 15.0, 0.0))
    True
    """
    sgn = 1.0 if shape.side == "R" else -1.0
    d = sgn * u - shape.patella_ridge_u_mm          # + lateral
    slope = np.where(d >= 0, shape.patella_lateral_slope, shape.patella_medial_slope)
    c = 2.5
    return slope * (np.sqrt(d * d + c * c) - c) + v * v / (2 * shape.patella_sagittal_radius_mm)


def patella_cartilage_thickness(shape: KneeShape, u, v, rho=None):
    """Patellar cartilage thickness (mm) at local (u, v): tapers at the rim, thicker medially,
    optional superior-lateral thinning.

    Examples
    --------
    >>> s = KneeShape()
    >>> bool(patella_cartilage_thickness(s, -8.0, 0.0) > patella_cartilage_thickness(s, 8.0, 0.0))
    True
    """
    sgn = 1.0 if shape.side == "R" else -1.0
    lat = sgn * u
    if rho is None:
        rho = _patella_rho(shape, u, v)
    med = 1 + shape.patella_thickness_medial_gain * np.clip(-(lat - shape.patella_ridge_u_mm) / 18.0, -1, 1)
    a, b = shape.patella_half_width_mm, shape.patella_half_height_mm
    thin = 1 - shape.superolateral_thinning * np.exp(-(((lat - 0.5 * a) / (0.3 * a)) ** 2 + ((v - 0.45 * b) / (0.35 * b)) ** 2))
    return shape.patella_thickness_mm * med * thin * _taper(rho, 0.2, 4.0)


def _patella_rho(shape, u, v):
    """Approximate normalised radius of (u, v) in the cartilage domain (1 on its rim)."""
    a = shape.patella_half_width_mm * _PC_SCALE[0]
    b = shape.patella_half_height_mm * _PC_SCALE[1]
    vv = (v - _PC_V0) / b
    uu = u / (a * (1 + 0.08 * np.clip(vv, -1, 1)))
    return np.sqrt(uu * uu + vv * vv)


@functools.lru_cache(maxsize=8)
def _patella_seat(shape: KneeShape):
    """Radial offset (mm) of the patellar frame origin that leaves 0.5 mm clearance at the scan."""
    u, v = _patella_outline(shape, *np.meshgrid(np.linspace(0, 1, 25), np.linspace(0, 2 * np.pi, 73)),
                            scale=_PC_SCALE, v0=_PC_V0)
    w = patella_articular_w(shape, u, v)
    lo, hi = 10.0, 60.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        p = _patella_to_femur(shape, u, v, w, mid)
        gap = _femur_signed_gap(shape, p)
        if gap.min() < 0.5:
            lo = mid
        else:
            hi = mid
    return hi


def _patella_to_femur(shape, u, v, w, seat):
    """Local patella coordinates -> femoral MR frame at the scan pose (before any mirroring)."""
    th = np.radians(shape.patella_seat_theta_deg)
    dy, dz = _direction(th)
    ey, ez = np.sin(th), np.cos(th)          # superior tangent of the groove at th
    x0 = shape.groove_x_mm - shape.patella_ridge_u_mm
    r = seat + w
    return np.stack(np.broadcast_arrays(u + x0, r * dy + v * ey, r * dz + v * ez), axis=-1)


def _femur_signed_gap(shape, p):
    """Radial gap (mm) of femoral-frame points above the femoral articular surface (< 0 inside)."""
    X, y, z = p[..., 0], p[..., 1], p[..., 2]
    rho = np.hypot(y, z)
    theta = np.arctan2(-z, y)
    return rho - femur_articular_radius(shape, X, theta)


def _patella_meshes(shape, edge, return_top=False):
    seat = _patella_seat(shape)

    def cart_domain(rho, psi):
        u, v = _patella_outline(shape, rho, psi, scale=_PC_SCALE, v0=_PC_V0)
        return u, v, rho

    def cart_top(p):      # articular side (posterior): local w = articular
        u, v, rho = p
        return _patella_to_femur(shape, u, v, patella_articular_w(shape, u, v), seat)

    def cart_bottom(p):   # bone side
        u, v, rho = p
        t = patella_cartilage_thickness(shape, u, v, rho)
        return _patella_to_femur(shape, u, v, patella_articular_w(shape, u, v) + t, seat)

    cart = _plate_mesh(cart_domain, cart_bottom, cart_top, shape.patella_half_width_mm, edge,
                       return_top=return_top, chamfer_mm=1.5)

    def bone_domain(rho, psi):
        u, v = _patella_outline(shape, rho, psi)
        return u, v, rho

    w_top0 = 14.0

    def bone_post(p):
        u, v, rho = p
        rc = _patella_rho(shape, u, v)
        t = patella_cartilage_thickness(shape, u, v, rc)
        return _patella_to_femur(shape, u, v, patella_articular_w(shape, u, v) + t, seat)

    def bone_ant(p):
        u, v, rho = p
        dome = 9.0 * np.sqrt(np.clip(1 - rho ** 2, 0, 1)) + 1.5 * (1 - rho)
        return _patella_to_femur(shape, u, v, w_top0 + dome, seat)

    bone = _plate_mesh(bone_domain, bone_post, bone_ant, shape.patella_half_width_mm, max(edge, 0.5))
    return bone, cart


# ------------------------------------------------------------------------------------- tibia
def _tibia_mesh(shape, edge):
    z_top = shape.tibia_plateau_z_mm
    length = 110.0
    n_cap = _ncount(38.0, edge)
    n_z = _ncount(length, edge)

    def section(zeta):   # zeta 0 at the plateau, 1 at the distal cut
        f = _smoothstep(zeta, 0.0, 0.4)
        return 38.0 - 22.0 * f, 25.0 - 10.0 * f, -3.0 + 2.0 * f

    def point_fn(a, t):
        psi = 2 * np.pi * t
        a = np.broadcast_to(a, np.broadcast(a, t).shape)
        zeta = np.clip(a - 1, 0, 1)
        rho = np.where(a < 1, a, np.where(a > 2, 3 - a, 1.0))
        zeta = np.where(a < 1, 0.0, np.where(a > 2, 1.0, zeta))
        ax, by, y0 = section(zeta)
        x = rho * ax * np.cos(psi)
        y = y0 + rho * by * np.sin(psi)
        dish = 1.5 * np.exp(-((np.abs(x) - 19) / 9) ** 2 - ((y - y0) / 12) ** 2) * (a < 1)
        z = np.where(a < 1, z_top - dish, z_top - zeta * length)
        return np.stack(np.broadcast_arrays(x, y, z), axis=-1)

    stack = np.r_[np.linspace(0, 1, n_cap + 1), np.linspace(1, 2, n_z + 1)[1:], np.linspace(2, 3, n_cap + 1)[1:]]
    mesh = _loop_stack(point_fn, stack, edge)
    return mesh


# ------------------------------------------------------------------------------ all surfaces
_MIRROR = np.diag([-1.0, 1.0, 1.0, 1.0])


def _mirror_mesh(mesh):
    m = mesh.copy()
    m.vertices = m.vertices * np.array([-1.0, 1.0, 1.0])
    m.invert()
    return m


def knee_surfaces(shape: KneeShape, edge_mm: float = 1.0, bone_edge_mm: float | None = None) -> dict:
    """Closed, watertight MR-frame surfaces (mm) of a parametric knee.

    Parameters
    ----------
    shape : KneeShape
        Shape parameters (``KneeShape.specimen(1)`` etc.).
    edge_mm : float
        Target triangle edge of the cartilage surfaces, 0.25 to 4.0 mm.
    bone_edge_mm : float, optional
        Edge of the bone surfaces; default ``max(edge_mm, 0.5)`` (bones only carry thickness and
        landmarks, so finer bones only cost time).

    Returns
    -------
    dict of str -> trimesh.Trimesh
        ``femur_bone, femur_cartilage, patella_bone, patella_cartilage, tibia_bone``. A left knee
        (``shape.side == "L"``) is the mirror image (x -> -x) of the right one.

    Examples
    --------
    >>> s = knee_surfaces(KneeShape.specimen(1), edge_mm=3.0)
    >>> sorted(s), all(m.is_watertight for m in s.values())
    (['femur_bone', 'femur_cartilage', 'patella_bone', 'patella_cartilage', 'tibia_bone'], True)
    """
    if not isinstance(shape, KneeShape):
        raise InputError(f"knee_surfaces: shape must be a KneeShape, got {type(shape).__name__}")
    if not (np.isfinite(edge_mm) and 0.2 <= edge_mm <= 5.0):
        raise InputError(f"knee_surfaces: edge_mm must lie in [0.2, 5] mm, got {edge_mm!r}")
    bone_edge = max(edge_mm, 0.5) if bone_edge_mm is None else float(bone_edge_mm)
    right = dataclasses.replace(shape, side="R")
    pbone, pcart = _patella_meshes(right, edge_mm)
    out = {"femur_bone": _femur_bone_mesh(right, bone_edge),
           "femur_cartilage": _femur_cartilage_mesh(right, edge_mm),
           "patella_bone": _patella_meshes(right, bone_edge)[0] if bone_edge != edge_mm else pbone,
           "patella_cartilage": pcart,
           "tibia_bone": _tibia_mesh(right, bone_edge)}
    if shape.side == "L":
        out = {k: _mirror_mesh(m) for k, m in out.items()}
    return out


# --------------------------------------------------------------------------------- kinematics
def _rot(axis, deg):
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    i = "xyz".index(axis)
    R = np.eye(4)
    j, k = (i + 1) % 3, (i + 2) % 3
    R[j, j], R[j, k], R[k, j], R[k, k] = c, -s, s, c
    return R


def _trans(v):
    T = np.eye(4)
    T[:3, 3] = v
    return T


@functools.lru_cache(maxsize=8)
def patella_samples(shape: KneeShape, edge: float = 1.0):
    """Articular face centres, normals, areas and thickness (right-knee frame) for pose solving."""
    _, (pcart, mask) = _patella_meshes(shape, edge, return_top=True)
    art = pcart.submesh([np.flatnonzero(mask)], append=True)
    local = femur_to_patella_local(shape, art.triangles_center)
    t = patella_cartilage_thickness(shape, local[:, 0], local[:, 1])
    return art.triangles_center.copy(), art.face_normals.copy(), art.area_faces.copy(), t, art


def femur_to_patella_local(shape, p):
    """Inverse of :func:`_patella_to_femur` (u, v, w) for scan-pose points."""
    seat = _patella_seat(shape)
    th = np.radians(shape.patella_seat_theta_deg)
    dy, dz = _direction(th)
    ey, ez = np.sin(th), np.cos(th)
    x0 = shape.groove_x_mm - shape.patella_ridge_u_mm
    u = p[:, 0] - x0
    r = p[:, 1] * dy + p[:, 2] * dz
    v = p[:, 1] * ey + p[:, 2] * ez
    return np.c_[u, v, r - seat]


def analytic_contact(shape: KneeShape, T_femur_patella, centers, normals, areas, t_patella,
                     E=1.0, nu=0.42, law="linear"):
    """Contact of patellar faces against the *exact* parametric femoral cartilage (right-knee
    frame): depth along each face normal by bisection, Eq. 4.10 linear or log law.

    Returns (depth, stress, force_n). This is the phantom's own, independent contact model.

    Examples
    --------
    >>> s = KneeShape()
    >>> c, n, a, t, _ = patella_samples(s)
    >>> d, p, F = analytic_contact(s, np.eye(4), c, n, a, t)
    >>> float(F)   # scan pose: 0.5 mm clearance, no contact
    0.0
    """
    R, tr = T_femur_patella[:3, :3], T_femur_patella[:3, 3]
    c = centers @ R.T + tr
    n = normals @ R.T
    inside = _femur_signed_gap(shape, c) < 0
    depth = np.zeros(len(c))
    if inside.any():
        ci, ni = c[inside], n[inside]
        # fixed-point (Newton-like) iteration on gap(c - s n) = 0 with the radial derivative;
        # the groove's slopes make it a contraction, 7 steps reach ~1e-5 mm
        s = np.zeros(len(ci))
        for _ in range(7):
            q = ci - s[:, None] * ni
            g = _femur_signed_gap(shape, q)
            er = q[:, 1:] / np.linalg.norm(q[:, 1:], axis=1, keepdims=True)
            slope = np.maximum(-np.einsum("ij,ij->i", ni[:, 1:], er), 0.2)
            s = np.clip(s - g / slope, 0.0, 12.0)
        depth[inside] = s
    hit = c - depth[:, None] * n
    theta = np.arctan2(-hit[:, 2], hit[:, 1])
    h = t_patella + np.maximum(femur_cartilage_thickness(shape, hit[:, 0], theta), 0.3)
    K = K_MODULUS(E, nu)
    ratio = np.clip(depth / h, 0, 0.95)
    stress = K * ratio if law == "linear" else -K * np.log1p(-ratio)
    return depth, stress, float(np.sum(stress * areas))


def _alignment_patella(alignment, extra=(0.0, 0.0)):
    """Femoral-frame motion of the patella for a femoral rotation / varus-valgus alignment."""
    rot, vv = extra
    if alignment == "ir5":
        rot += 5.0
    elif alignment == "er5":
        rot -= 5.0
    elif alignment == "valgus5":
        vv += 5.0
    elif alignment == "varus5":
        vv -= 5.0
    # femoral internal rotation swings the patella laterally (+x) across the groove; valgus shifts
    # it laterally a little and spins it
    return _rot("z", -rot) @ _trans([0.2 * vv, 0, 0]) @ _rot("y", -0.4 * vv)


def _tibia_pose(flexion, alignment, extra=(0.0, 0.0)):
    rot, vv = extra
    rot += {"ir5": 5.0, "er5": -5.0}.get(alignment, 0.0)
    vv += {"valgus5": 5.0, "varus5": -5.0}.get(alignment, 0.0)
    # femoral internal rotation = tibial external rotation relative to the femur (right knee: -z)
    return _rot("x", -flexion) @ _rot("z", -rot) @ _rot("y", -vv)


def target_force(shape: KneeShape, flexion_deg) -> float:
    """Target patellofemoral force (N) of the validated model at a knee flexion.

    Examples
    --------
    >>> target_force(KneeShape(), 0)
    150.0
    """
    return float(shape.force_at_0_n + shape.force_per_deg_n * flexion_deg)


def pf_pose(shape: KneeShape, flexion_deg: float, alignment: str = "neutral", *, perturb=None) -> dict:
    """True relative poses of a position: ``T_femur_patella`` and ``T_femur_tibia`` (4x4, mapping the
    MR-frame patella / tibia mesh to the femoral MR frame at that position; identity = the scan).

    The patella flexes about the femoral flexion axis by ``patellar_flexion_ratio x flexion``,
    alignment moves it across the groove, and its depth along its own posterior direction is
    solved so that the validated model (linear law, E = 1 MPa, v = 0.42) carries
    ``target_force``.

    Parameters
    ----------
    shape : KneeShape
    flexion_deg : float
        Knee (tibiofemoral) flexion, degrees.
    alignment : {"neutral", "ir5", "er5", "varus5", "valgus5"}
    perturb : dict, optional
        Remount perturbation (keys ``flexion``, ``rotation``, ``varus`` in degrees, ``patella_t``
        (3,) mm in (lateral, superior, -), ``patella_r`` (3,) degrees, ``tibia_t`` (3,) mm).

    Returns
    -------
    dict with ``T_femur_patella``, ``T_femur_tibia`` (4x4), ``depth_mm`` (press), ``force_n``.

    Examples
    --------
    >>> pose = pf_pose(KneeShape(), 30, "neutral")
    >>> round(pose["force_n"]) == round(target_force(KneeShape(), 30))
    True
    """
    if alignment not in ALIGNMENTS:
        raise InputError(f"pf_pose: alignment must be one of {ALIGNMENTS}, got {alignment!r}")
    if not np.isfinite(flexion_deg) or not -10 <= flexion_deg <= 120:
        raise InputError(f"pf_pose: flexion_deg must be within [-10, 120], got {flexion_deg!r}")
    right = dataclasses.replace(shape, side="R")
    p = perturb or {}
    flex = flexion_deg + p.get("flexion", 0.0)
    extra = (p.get("rotation", 0.0), p.get("varus", 0.0))
    phi = right.patellar_flexion_ratio * flex
    th0 = np.radians(right.patella_seat_theta_deg)
    d0 = np.array([0.0, *_direction(th0)])
    e_sup = np.array([0.0, np.sin(th0), np.cos(th0)])
    pt = np.asarray(p.get("patella_t", (0, 0, 0)), float)
    pr = np.asarray(p.get("patella_r", (0, 0, 0)), float)
    center = _patella_to_femur(right, 0.0, 0.0, 0.0, _patella_seat(right))
    local = (_trans(center) @ _rot("x", pr[0]) @ _rot("y", pr[1]) @ _rot("z", pr[2]) @ _trans(-center)
             @ _trans(pt[0] * np.array([1.0, 0, 0]) + pt[1] * e_sup))
    base = _alignment_patella(alignment, extra) @ _rot("x", -phi)
    c, n, a, t, _ = patella_samples(right, 1.5)
    target = target_force(right, flex)

    def pose(delta):
        return base @ _trans(-delta * d0) @ local

    lo, hi = -1.0, 7.0
    for _ in range(20):
        mid = 0.5 * (lo + hi)
        F = analytic_contact(right, pose(mid), c, n, a, t)[2]
        lo, hi = (mid, hi) if F < target else (lo, mid)
    delta = 0.5 * (lo + hi)
    T_fp = pose(delta)
    T_ft = _tibia_pose(flex, alignment, extra) @ _trans(p.get("tibia_t", (0, 0, 0)))
    F = analytic_contact(right, T_fp, c, n, a, t)[2]
    if shape.side == "L":
        T_fp, T_ft = _MIRROR @ T_fp @ _MIRROR, _MIRROR @ T_ft @ _MIRROR
    return {"T_femur_patella": T_fp, "T_femur_tibia": T_ft, "depth_mm": float(delta), "force_n": F}


# ---------------------------------------------------------------------------- landmarks, blocks
def landmarks(shape: KneeShape) -> dict:
    """MR-frame anatomical landmarks (mm) with the keys :mod:`pfdea.frames` expects.

    Examples
    --------
    >>> sorted(landmarks(KneeShape())["patella"])
    ['inferior', 'lateral', 'medial', 'superior']
    """
    right = dataclasses.replace(shape, side="R")
    W = right.femur_half_width_mm
    zt = right.tibia_plateau_z_mm
    seat = _patella_seat(right)
    a = right.patella_half_width_mm * _PC_SCALE[0]
    b = right.patella_half_height_mm * _PC_SCALE[1]

    u_r = right.patella_ridge_u_mm

    def pat(u, v):
        return _patella_to_femur(right, u, v, patella_articular_w(right, u, v), seat)

    out = {
        "femur": {"medial_epicondyle": [-W + 1.0, 0.0, 2.0], "lateral_epicondyle": [W - 2.0, 0.0, 4.0],
                  "shaft_proximal": [0.0, -1.0, 100.0], "shaft_distal": [0.0, -1.0, 20.0]},
        "tibia": {"medial_condyle": [-36.0, -2.0, zt - 6.0], "lateral_condyle": [36.0, -2.0, zt - 6.0],
                  "shaft_proximal": [0.0, -2.0, zt - 20.0], "shaft_distal": [0.0, -1.0, zt - 100.0]},
        "patella": {"superior": pat(u_r, _PC_V0 + b * 0.97), "inferior": pat(u_r, _PC_V0 - b * 0.97),
                    "medial": pat(-a * 0.97, _PC_V0), "lateral": pat(a * 0.97, _PC_V0)},
    }
    out = {body: {k: np.asarray(v, float) for k, v in d.items()} for body, d in out.items()}
    if shape.side == "L":
        out = {body: {k: v * np.array([-1, 1, 1.0]) for k, v in d.items()} for body, d in out.items()}
        # mirrored medial/lateral keys keep their anatomical meaning (medial is still medial)
    return out


def _block_poses(shape: KneeShape) -> dict:
    """T_mr_block (4x4) of the three registration cubes; the cube is [0, a]^3 in block coordinates."""
    right = dataclasses.replace(shape, side="R")
    W = right.femur_half_width_mm
    a = BLOCK_SIZE_MM
    seat = _patella_seat(right)
    pc = _patella_to_femur(right, 0.0, 2.0, 14.0 + 9.0 + 10.5, seat)   # on the anterior patella
    th = np.radians(right.patella_seat_theta_deg)
    half = np.array([a, a, a]) / 2
    poses = {
        "femur": _trans([-W - 0.5 * a - 1.0, -2.0, 22.0]) @ _rot("z", 20) @ _rot("x", 10) @ _trans(-half),
        "patella": _trans(pc) @ _rot("x", -np.degrees(th) + 12) @ _rot("z", 8) @ _trans(-half),
        "tibia": _trans([-38.0 - 0.5 * a - 1.0, 2.0, right.tibia_plateau_z_mm - 22.0]) @ _rot("z", -15)
        @ _rot("y", 8) @ _trans(-half),
    }
    if shape.side == "L":
        # mirror the position, keep a proper rotation: mirror, then flip the block's own x axis
        poses = {k: _MIRROR @ T @ np.diag([-1.0, 1, 1, 1]) @ _trans([-a, 0, 0]) for k, T in poses.items()}
    return poses


def block_points(T_world_block, n_per_face, rng, noise_mm, spacing_mm=None, inset_mm=1.5) -> pd.DataFrame:
    """Points on the three labelled faces (x, y, z: the faces at block x = 0, y = 0, z = 0 that
    meet at the corner) of a registration cube, in the frame of ``T_world_block``.

    ``spacing_mm`` gives a regular grid (a segmentation); otherwise ``n_per_face`` random points
    (a hand-held digitiser). Gaussian noise of ``noise_mm`` on every coordinate.

    Examples
    --------
    >>> df = block_points(np.eye(4), 30, np.random.default_rng(0), 0.0)
    >>> df.groupby("face").size().tolist(), float(df[df.face == "x"].x.abs().max())
    ([30, 30, 30], 0.0)
    """
    a = BLOCK_SIZE_MM
    rows = []
    for i, face in enumerate("xyz"):
        if spacing_mm:
            g = np.arange(inset_mm, a - inset_mm + 1e-9, spacing_mm)
            s, t = [q.ravel() for q in np.meshgrid(g, g)]
        else:
            s, t = rng.uniform(inset_mm, a - inset_mm, (2, n_per_face))
        pts = np.zeros((len(s), 3))
        pts[:, (i + 1) % 3], pts[:, (i + 2) % 3] = s, t
        pts = pts @ T_world_block[:3, :3].T + T_world_block[:3, 3]
        pts = pts + rng.normal(0, noise_mm, pts.shape)
        rows.append(pd.DataFrame({"face": face, "x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2]}))
    return pd.concat(rows, ignore_index=True)


# ------------------------------------------------------------------------------------- film
@dataclass(frozen=True)
class FilmModel:
    """How the phantom's pressure film differs from the validated model (stated in specimen.json).

    Examples
    --------
    >>> FilmModel().law
    'log'
    """
    law: str = "log"
    E_mpa: float = 0.7              # material offset: the "true" cartilage modulus
    nu: float = 0.42
    mesh_edge_mm: float = 0.5       # finer patellar mesh, exact parametric femur
    blur_sensels: float = 1.0       # Gaussian sigma of the film's spatial blur
    gain: float = 0.92              # calibration gain error (reported = gain x true)
    noise_mpa: float = 0.01         # Gaussian noise per sensel
    threshold_mpa: float = 0.03     # noise threshold: sensels below are written as 0
    saturation_mpa: float = 1.6     # calibrated saturation (8-bit raw 255)
    levels: int = 255

    def as_dict(self):
        return dataclasses.asdict(self)


def film_frame(shape: KneeShape, T_femur_patella, film: FilmModel, rng) -> np.ndarray:
    """One 44 x 44 Tekscan 5051 frame (MPa) of a pose: contact of the fine patellar mesh against
    the exact parametric femur, resampled on the film fixed to the patella (film plane = the
    patella's frontal plane, centred on the cartilage), then blur, gain, noise, threshold,
    saturation and 8-bit quantisation. Row 0 superior, columns toward the subject's right.

    Examples
    --------
    >>> s = KneeShape()
    >>> f = film_frame(s, pf_pose(s, 15)["T_femur_patella"], FilmModel(), np.random.default_rng(0))
    >>> f.shape, bool(f.max() > 0.2)
    ((44, 44), True)
    """
    from scipy.ndimage import gaussian_filter

    right = dataclasses.replace(shape, side="R")
    T = T_femur_patella if shape.side == "R" else _MIRROR @ T_femur_patella @ _MIRROR
    c, n, a, t, _ = patella_samples(right, film.mesh_edge_mm)
    _, stress, _ = analytic_contact(right, T, c, n, a, t, E=film.E_mpa, nu=film.nu, law=film.law)
    local = femur_to_patella_local(right, c)
    pitch = SENSOR_PITCH_MM
    col = np.floor((local[:, 0] + SENSOR_COLS * pitch / 2) / pitch).astype(int)
    row = np.floor((SENSOR_ROWS * pitch / 2 - (local[:, 1] - _PC_V0)) / pitch).astype(int)
    ok = (col >= 0) & (col < SENSOR_COLS) & (row >= 0) & (row < SENSOR_ROWS)
    # projected face areas onto the film plane (normal = the patella's w axis)
    th = np.radians(right.patella_seat_theta_deg)
    w_axis = np.array([0.0, *_direction(th)])
    proj = a * np.abs(n @ w_axis)
    force = np.zeros((SENSOR_ROWS, SENSOR_COLS))
    np.add.at(force, (row[ok], col[ok]), stress[ok] * proj[ok])
    p = force / (pitch * pitch)
    p = gaussian_filter(p, film.blur_sensels, mode="constant")
    p = film.gain * p + rng.normal(0.0, film.noise_mpa, p.shape)
    p = np.clip(p, 0.0, film.saturation_mpa)
    step = film.saturation_mpa / film.levels
    p = np.round(p / step) * step
    p[p < film.threshold_mpa] = 0.0
    if shape.side == "L":
        p = p[:, ::-1].copy()
    return p


def film_placement(shape: KneeShape, rows: int = SENSOR_ROWS, cols: int = SENSOR_COLS,
                   spacing_mm=(SENSOR_PITCH_MM, SENSOR_PITCH_MM)) -> dict:
    """Where :func:`film_frame` puts the film, as written to ``specimen.json`` ``film``
    (:class:`pfdea.layout.FilmPlacement`): ``T_film_patella`` maps the MR patella (mm) to the film
    plane (x along the columns, y along the rows from row 0, mm), with the sensel grid.

    Examples
    --------
    >>> f = film_placement(KneeShape())
    >>> f["rows"], f["cols"], np.asarray(f["T_film_patella"]).shape
    (44, 44, (4, 4))
    """
    right = dataclasses.replace(shape, side="R")
    th = np.radians(right.patella_seat_theta_deg)
    w_dir = np.array([0.0, np.cos(th), -np.sin(th)])        # patella local w (anterior)
    e_sup = np.array([0.0, np.sin(th), np.cos(th)])         # patella local v (superior)
    x0 = right.groove_x_mm - right.patella_ridge_u_mm
    spacing = tuple(float(s) for s in spacing_mm)
    height, width = rows * spacing[0], cols * spacing[1]
    T = np.eye(4)
    T[:3, :3] = np.vstack([[1.0, 0.0, 0.0], -e_sup, w_dir])
    # film x = u + W/2 (u = x - x0; a left knee is the mirror image with columns flipped: x + x0)
    T[:3, 3] = [width / 2 - (x0 if shape.side == "R" else -x0), height / 2 + _PC_V0, -_patella_seat(right)]
    return {"T_film_patella": T.tolist(), "rows": int(rows), "cols": int(cols), "spacing_mm": list(spacing),
            "orientation": "row 0 superior, columns toward the subject's right"}


def medial_fraction(shape: KneeShape) -> float:
    """Medial facet width / patellar cartilage width along the widest ML line (caliper, 3.1.2.4).

    Examples
    --------
    >>> bool(0.35 < medial_fraction(KneeShape()) < 0.5)
    True
    """
    u, v = _patella_outline(shape, 1.0, np.linspace(0, 2 * np.pi, 3601), scale=_PC_SCALE, v0=_PC_V0)
    width = 2 * u.max()
    u_lo = -u.max()
    return float((shape.patella_ridge_u_mm - u_lo) / width)


# ---------------------------------------------------------------------------- experiments
SPECIMEN_INFO = {1: {"id": "specimen_1", "age": 52, "side": "R"},
                 2: {"id": "specimen_2", "age": 46, "side": "R"}}


def _remount(rng) -> dict:
    """Random remount perturbation sized like seed Tables 3.1-3.2."""
    return {"flexion": float(rng.normal(0, 1.4)), "rotation": float(rng.normal(0, 0.5)),
            "varus": float(rng.normal(0, 0.35)),
            "patella_t": rng.normal(0, [0.3, 0.6, 0.0]).tolist(),
            "patella_r": rng.normal(0, [0.3, 0.35, 0.4]).tolist(),
            "tibia_t": rng.normal(0, [0.5, 0.4, 0.15]).tolist()}


@functools.lru_cache(maxsize=4)
def simulate_experiments(shape: KneeShape, film: FilmModel, seed: int, number: int) -> dict:
    """Per position and trial: true poses, lab-frame digitiser points, film frame (cached: the
    result is shared, do not modify it)."""
    blocks = _block_poses(shape)
    out = {}
    repeats = set(repeat_positions())
    for pi, (flex, align) in enumerate(all_positions()):
        name = position_name(flex, align)
        n_trials = 3 if (flex, align) in repeats else 1
        trials = {}
        for k in range(1, n_trials + 1):
            rng = np.random.default_rng([seed, number, pi, k])
            perturb = _remount(rng) if n_trials > 1 else None
            pose = pf_pose(shape, flex, align, perturb=perturb)
            # the femur is clamped in the rig; remounting moves it a little in the lab
            T_lab_femur = (_trans([310.0, -120.0, 450.0]) @ _rot("z", 35.0) @ _rot("x", 90.0)
                           @ _trans(rng.normal(0, 2.0, 3)) @ _rot("z", float(rng.normal(0, 1.0))))
            T_lab = {"femur": T_lab_femur, "patella": T_lab_femur @ pose["T_femur_patella"],
                     "tibia": T_lab_femur @ pose["T_femur_tibia"]}
            dig = []
            for body in ("femur", "patella", "tibia"):
                n_pts = int(rng.integers(25, 51))
                df = block_points(T_lab[body] @ blocks[body], n_pts, rng, noise_mm=0.05)
                df.insert(0, "body", body)
                dig.append(df)
            trials[k] = {"pose": pose, "perturb": perturb, "T_lab_femur": T_lab_femur,
                         "digitizer": pd.concat(dig, ignore_index=True),
                         "pressure": film_frame(shape, pose["T_femur_patella"], film, rng)}
        out[name] = trials
    return out


def _specimen_json(number, shape, film, experiments) -> dict:
    info = SPECIMEN_INFO[number]
    truth = {}
    for name, trials in experiments.items():
        for k, tr in trials.items():
            truth[f"{name}/trial_{k}"] = {
                "T_femur_patella": np.round(tr["pose"]["T_femur_patella"], 10).ravel().tolist(),
                "T_femur_tibia": np.round(tr["pose"]["T_femur_tibia"], 10).ravel().tolist(),
                "target_force_n": round(tr["pose"]["force_n"], 3)}
    return {
        "id": info["id"], "side": shape.side, "age": info["age"], "synthetic": True,
        "medial_facet_width_fraction": round(medial_fraction(shape), 4),
        "notes": ("SYNTHETIC phantom specimen generated by pfdea.synth.specimens (no real data). Shapes, "
                  "kinematics, digitiser points and pressure film are simulated."),
        "units": {"length": "mm", "pressure": "MPa"},
        "mr_frame": "x toward the subject's right, y anterior, z superior; origin on the femoral flexion axis",
        "registration_block_mm": BLOCK_SIZE_MM,
        "film": film_placement(shape),
        "shape": dataclasses.asdict(shape),
        "film_model": {**film.as_dict(),
                       "description": "pressure.csv made from a different model than the validated one: exact "
                                      "parametric femur, patellar mesh of mesh_edge_mm, the log spring law "
                                      "with modulus E_mpa (material offset vs E = 1 MPa), Gaussian blur of "
                                      "blur_sensels, calibration gain, Gaussian noise, clipping at "
                                      "saturation_mpa with 8-bit quantisation, and zeroing below threshold_mpa"},
        "digitizer_noise_mm": 0.05, "mr_block_noise_mm": 0.15,
        "poses_convention": "T_femur_<body> maps the MR-frame mesh of <body> into the femoral MR frame",
        "true_poses": truth,
    }


@functools.lru_cache(maxsize=8)
def specimen(number: int, edge_mm: float = 1.0, seed: int = 0, film: FilmModel | None = None):
    """An in-vitro phantom specimen as a :class:`pfdea.model.JointModel` with its experiment inputs.

    Parameters
    ----------
    number : {1, 2}
    edge_mm : float
        Cartilage triangle edge (0.25 to 4 mm).
    seed : int
        Randomness of digitiser points, remounts and film noise; same seed, same output.
    film : FilmModel, optional

    Returns
    -------
    JointModel
        With ``meshes`` (the five surfaces), ``info`` (the specimen.json dict), ``blocks_mr``
        (DataFrame), ``experiments`` (position -> trial -> dict of pose, digitizer, pressure).
        Cached (the last 8 argument sets): treat the returned model as read-only.

    Examples
    --------
    >>> m = specimen(1, edge_mm=2.0)
    >>> m.side, len(m.experiments["15_neutral"])
    ('R', 3)
    """
    from pfdea.model import JointModel

    if number not in SPECIMEN_INFO:
        raise InputError(f"specimen: number must be 1 or 2, got {number!r}")
    shape = KneeShape.specimen(number)
    film = film or (FilmModel() if number == 1 else FilmModel(E_mpa=0.9, gain=0.95))
    meshes = knee_surfaces(shape, edge_mm, bone_edge_mm=max(edge_mm, 1.5))
    experiments = simulate_experiments(shape, film, seed, number)
    info = _specimen_json(number, shape, film, experiments)
    rng = np.random.default_rng([seed, number, 999])
    blocks = []
    for body, T in _block_poses(shape).items():
        df = block_points(T, 0, rng, noise_mm=0.15, spacing_mm=1.0)
        df.insert(0, "body", body)
        blocks.append(df)
    lm = landmarks(shape)
    model = JointModel.from_meshes(meshes, lm, side=shape.side, name=info["id"], info=info)
    model.blocks_mr = pd.concat(blocks, ignore_index=True)
    model.experiments = experiments
    model.shape = shape
    return model


def _write_points(path, df):
    df = df.copy()
    for c in ("x", "y", "z"):
        df[c] = df[c].map(lambda v: f"{v:.4f}")
    df.to_csv(path, index=False, lineterminator="\n")


def _write_ply_float64(path, mesh) -> None:
    """Binary little-endian PLY with double-precision vertices (trimesh writes float32), so the
    convergence surfaces read back exactly as generated."""
    v = np.ascontiguousarray(mesh.vertices, dtype="<f8")
    f = np.ascontiguousarray(mesh.faces, dtype="<i4")
    header = ("ply\nformat binary_little_endian 1.0\ncomment pfdea synthetic phantom (SYNTHETIC)\n"
              f"element vertex {len(v)}\nproperty double x\nproperty double y\nproperty double z\n"
              f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n").encode("ascii")
    rows = np.empty(len(f), dtype=[("n", "u1"), ("idx", "<i4", (3,))])
    rows["n"], rows["idx"] = 3, f
    Path(path).write_bytes(header + v.tobytes() + rows.tobytes())


#: Edge lengths (mm) of the mesh-convergence surfaces each specimen is written with (seed Figure 4.3).
CONVERGENCE_EDGES_MM = (4.0, 2.0, 1.0, 0.5, 0.25)


def write_specimens(out_dir, seed: int = 0, numbers=(1, 2), edge_mm: float = 1.0,
                    convergence_edges=CONVERGENCE_EDGES_MM) -> list[Path]:
    """Write phantom specimens to ``out_dir/specimens/<id>/`` in the data layout (:mod:`pfdea.layout`).

    Deterministic: the same seed gives byte-identical files (binary STL, fixed CSV/JSON formats).
    Besides the meshes at ``edge_mm``, the same surfaces are written at each of
    ``convergence_edges`` under ``convergence/edge_<e>mm/`` as binary PLY with float64 vertices
    (the mesh-convergence inputs, as a segmentation remeshed at several sizes would be).

    Returns
    -------
    list of Path
        The specimen folders.

    Examples
    --------
    >>> import tempfile
    >>> d = write_specimens(tempfile.mkdtemp(), numbers=(2,), edge_mm=2.0, convergence_edges=(4.0,))[0]
    >>> sorted(p.name for p in d.glob("*.stl"))[:2]
    ['femur_bone.stl', 'femur_cartilage.stl']
    >>> sorted(p.name for p in (d / "convergence" / "edge_4mm").iterdir())[:2]
    ['femur_bone.ply', 'femur_cartilage.ply']
    """
    from pfdea.sensor import write_iscan

    out = []
    for number in numbers:
        model = specimen(number, edge_mm=edge_mm, seed=seed)
        folder = Path(out_dir) / "specimens" / model.info["id"]
        folder.mkdir(parents=True, exist_ok=True)
        for name, mesh in model.meshes.items():
            (folder / f"{name}.stl").write_bytes(trimesh.exchange.stl.export_stl(mesh))
        lm = {body: {k: [round(float(x), 4) for x in v] for k, v in d.items()} for body, d in model.landmarks.items()}
        (folder / "landmarks.json").write_text(json.dumps(lm, indent=1, sort_keys=True) + "\n")
        (folder / "specimen.json").write_text(json.dumps(model.info, indent=1, sort_keys=True) + "\n")
        _write_points(folder / "blocks_mr.csv", model.blocks_mr)
        for edge in convergence_edges:
            d = folder / "convergence" / f"edge_{float(edge):g}mm"
            d.mkdir(parents=True, exist_ok=True)
            for name, mesh in knee_surfaces(model.shape, float(edge), bone_edge_mm=max(float(edge), 1.5)).items():
                _write_ply_float64(d / f"{name}.ply", mesh)
        for pos, trials in model.experiments.items():
            for k, tr in trials.items():
                d = folder / "positions" / pos / f"trial_{k}"
                d.mkdir(parents=True, exist_ok=True)
                _write_points(d / "digitizer.csv", tr["digitizer"])
                write_iscan(d / "pressure.csv", tr["pressure"], saturation_mpa=model.info["film_model"]["saturation_mpa"],
                            header={"SENSOR_TYPE": "5051", "SYNTHETIC": "true", "POSITION": pos, "TRIAL": k})
        out.append(folder)
    return out
