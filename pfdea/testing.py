"""Analytic verification cases and mesh builders shared by the tests and the benchmark.

The cases of the verification ladder's first rung (docs/architecture.md): a rigid sphere pressed
into an elastic layer, a cylinder in a groove, flat on flat, and the real Lenhart 2015 knee at a
reference pose, each as posed :class:`pfdea.contact.Cartilage` objects with their analytic answer.
The tests and ``python -m pfdea.bench`` use exactly these meshes, so the benchmark reports on what
the tests check.
"""
from __future__ import annotations

import functools

import numpy as np
import trimesh
from scipy import integrate, optimize
from scipy.spatial import Delaunay

from pfdea.contact import Cartilage, Material
from pfdea.errors import InputError

__all__ = [
    "sphere_on_layer", "sphere_reference", "cylinder_in_groove", "flat_on_flat", "lenhart_knee",
    "trimesh_depth", "hex_lattice", "hex_lattice_points", "rect_grid", "sheet", "LENHART_TOUCH_TX_MM",
]

#: Translation of the Lenhart patella along the femoral x axis (anterior) at which its articular
#: surface first touches the femoral cartilage (bisection with the ray method, 1e-6 mm).  The two
#: body frames coincide in the files, which puts the patella inside the femur.
LENHART_TOUCH_TX_MM = 53.728
#: The "native" benchmark pose pushes the patella 1 mm further posteriorly (into the trochlea).
LENHART_NATIVE_OVERLAP_MM = 1.0


# ------------------------------------------------------------------------------------------------
# meshes of the analytic cases
def hex_lattice_points(edge, half_width, angle_deg=0.0, offset=(0.0, 0.0)):
    """Points of the equilateral lattice (edge ``edge``, turned by ``angle_deg``, shifted by ``offset``)
    inside the square ``|x|, |y| <= half_width``: the vertices of :func:`hex_lattice`.

    Examples
    --------
    >>> pts = hex_lattice_points(1.0, 2.0)
    >>> bool((np.abs(pts) <= 2.0).all()), pts.shape[1]
    (True, 2)
    """
    n = int(np.ceil(1.5 * half_width / edge)) + 2
    i, j = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1), indexing="ij")
    x = (i + 0.5 * (j % 2)) * edge
    y = j * edge * np.sqrt(3.0) / 2.0
    a = np.radians(angle_deg)
    pts = np.stack([np.cos(a) * x - np.sin(a) * y, np.sin(a) * x + np.cos(a) * y], axis=-1).reshape(-1, 2)
    pts = pts + np.asarray(offset)
    return pts[(np.abs(pts) <= half_width).all(axis=1)]


def hex_lattice(edge, half_width, angle_deg=0.0, offset=(0.0, 0.0)):
    """Equilateral triangulation (edge ``edge``) of the square ``|x|, |y| <= half_width``."""
    pts = hex_lattice_points(edge, half_width, angle_deg, offset)
    tri = Delaunay(pts).simplices
    e = np.linalg.norm(pts[tri] - pts[np.roll(tri, 1, axis=1)], axis=2)
    return pts, tri[(e < 1.01 * edge).all(axis=1)]


def rect_grid(edge, x_range, y_range):
    """Right-triangle grid of the rectangle (vertices exactly on its boundary)."""
    nx = max(int(np.ceil((x_range[1] - x_range[0]) / edge)), 1)
    ny = max(int(np.ceil((y_range[1] - y_range[0]) / edge)), 1)
    x, y = np.meshgrid(np.linspace(*x_range, nx + 1), np.linspace(*y_range, ny + 1), indexing="ij")
    pts = np.stack([x.ravel(), y.ravel()], axis=1)
    idx = np.arange((nx + 1) * (ny + 1)).reshape(nx + 1, ny + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return pts, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])


def sheet(vertices, faces, normal_sign_z=None, outward_from=None):
    """Trimesh with faces wound so normals point to ``sign * z`` or away from a point/axis."""
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    mesh.remove_unreferenced_vertices()
    n = mesh.face_normals
    if normal_sign_z is not None:
        flip = n[:, 2] * normal_sign_z < 0
    else:
        flip = np.einsum("ij,ij->i", n, mesh.triangles_center - outward_from(mesh.triangles_center)) < 0
    faces = np.asarray(mesh.faces).copy()
    faces[flip] = faces[flip][:, ::-1]
    return trimesh.Trimesh(mesh.vertices, faces, process=False)


def sphere_reference(radius_mm, depth_mm, K, h):
    """Exact peak, force and area of a rigid sphere pressed ``depth_mm`` into a flat layer.

    Depth is measured as :func:`pfdea.contact.solve` (``method="ray"``) defines it: along the
    sphere's normal, ``t(theta) = R - (R - d) / cos(theta)``; the linear law is integrated over
    the sphere's surface: ``F = 2 pi R^2 K / h (d + (R - d) ln((R - d) / R))`` (about
    ``pi K R d^2 / h`` for small d), area ``2 pi R d`` (the spherical cap), peak ``K d / h``.

    Examples
    --------
    >>> from pfdea.testing import sphere_reference
    >>> ref = sphere_reference(40.0, 0.01, K=1.0, h=1.0)
    >>> round(float(ref["force_n"] / (3.141592653589793 * 40 * 0.01 ** 2)), 3)
    1.0
    """
    R, d = float(radius_mm), float(depth_mm)
    if not 0 < d < R:
        raise InputError(f"depth_mm={depth_mm!r}: must be in (0, radius_mm)")
    force = 2.0 * np.pi * R * R * K / h * (d + (R - d) * np.log((R - d) / R))
    return {"peak_mpa": K * d / h, "force_n": float(force), "area_mm2": 2.0 * np.pi * R * d}


def sphere_on_layer(edge_mm, radius_mm=40.0, depth_mm=1.0, patch_radius_mm=None, layer_half_width_mm=None,
                    h_patella=2.0, h_femur=2.0):
    """A rigid sphere (the patellar layer) pressed ``depth_mm`` into a flat layer (the femur).

    Both surfaces are near-equilateral triangulations of edge ``edge_mm`` (the femoral lattice
    turned 17 degrees and shifted, so that no face pairs line up); the sphere's bottom is at
    ``z = -depth_mm``, the layer is ``z = 0``.

    Returns
    -------
    patella, femur : pfdea.contact.Cartilage
    reference : dict
        :func:`sphere_reference` for the default :class:`~pfdea.contact.Material`.

    Examples
    --------
    >>> from pfdea.testing import sphere_on_layer
    >>> from pfdea.contact import solve, Material
    >>> patella, femur, ref = sphere_on_layer(1.0)
    >>> res = solve(patella, femur, Material())
    >>> bool(abs(res.force_n / ref["force_n"] - 1) < 0.02)
    True
    """
    R, d, e = float(radius_mm), float(depth_mm), float(edge_mm)
    contact_radius = np.sqrt(2 * R * d - d * d)
    patch = patch_radius_mm if patch_radius_mm is not None else 1.2 * contact_radius + 2 * e
    layer = layer_half_width_mm if layer_half_width_mm is not None else patch + 2 * e
    if patch >= R:
        raise InputError(f"patch_radius_mm={patch!r}: must be smaller than radius_mm={R!r}")
    pts, tri = hex_lattice(e, patch)
    r2 = (pts ** 2).sum(axis=1)
    inside = r2 <= patch * patch
    tri = tri[inside[tri].all(axis=1)]
    zc = R - d
    sphere_v = np.column_stack([pts, zc - np.sqrt(R * R - r2)])
    centre = np.array([0.0, 0.0, zc])
    sphere = sheet(sphere_v, tri, outward_from=lambda c: centre)
    fpts, ftri = hex_lattice(e, layer, angle_deg=17.0, offset=(0.31 * e, 0.17 * e))
    plane = sheet(np.column_stack([fpts, np.zeros(len(fpts))]), ftri, normal_sign_z=+1)
    patella = Cartilage(sphere, np.full(len(sphere.faces), h_patella), name="sphere")
    femur = Cartilage(plane, np.full(len(plane.faces), h_femur), name="layer")
    return patella, femur, sphere_reference(R, d, Material().K, h_patella + h_femur)


def cylinder_in_groove(edge_mm, cylinder_radius_mm=15.0, groove_radius_mm=16.0, depth_mm=0.5, length_mm=10.0,
                       h_patella=2.0, h_femur=2.0):
    """A rigid cylinder (patella) pressed ``depth_mm`` into a conforming cylindrical groove (femur).

    Axes along y; the groove (radius Rg, axis ``x = z = 0``, lower half, normals toward its axis)
    holds the cylinder (radius Rc, axis at ``z = -(Rg - Rc + d)``, normals outward).  Along the
    cylinder's normal at angle phi the depth is ``t = Rc - s`` with
    ``s = -c cos(phi) + sqrt(Rg^2 - c^2 sin(phi)^2)``, ``c = Rg - Rc + d``; the reference force is
    ``L * integral K t / h Rc dphi`` over ``t > 0`` (scipy quad).

    Returns
    -------
    patella, femur : pfdea.contact.Cartilage
    reference : dict
        ``force_n``, ``peak_mpa`` (``K d / h``) and ``area_mm2`` for the default material.

    Examples
    --------
    >>> from pfdea.testing import cylinder_in_groove
    >>> p, f, ref = cylinder_in_groove(1.0)
    >>> round(ref["peak_mpa"], 4)
    0.3191
    """
    Rc, Rg, d, e, L = map(float, (cylinder_radius_mm, groove_radius_mm, depth_mm, edge_mm, length_mm))
    if not Rc < Rg:
        raise InputError("cylinder_radius_mm must be smaller than groove_radius_mm")
    c = Rg - Rc + d
    K, h = Material().K, h_patella + h_femur

    def t_of(phi):
        return Rc - (-c * np.cos(phi) + np.sqrt(Rg * Rg - (c * np.sin(phi)) ** 2))

    phi0 = optimize.brentq(t_of, 0.0, np.pi / 2 - 1e-9)
    force = L * 2.0 * integrate.quad(lambda p: K * t_of(p) / h * Rc, 0.0, phi0, epsabs=1e-12)[0]
    phi_max = min(1.3 * phi0 + 2 * e / Rc, np.pi / 2)
    pts, tri = rect_grid(e, (-phi_max * Rc, phi_max * Rc), (-L / 2, L / 2))
    phi = pts[:, 0] / Rc
    cyl_v = np.column_stack([Rc * np.sin(phi), pts[:, 1], -c - Rc * np.cos(phi)])
    cylinder = sheet(cyl_v, tri, outward_from=lambda x: x * [0.0, 1.0, 0.0] - [0.0, 0.0, c])
    psi_max = min(1.2 * phi_max * Rc / Rg + 2 * e / Rg, np.pi / 2)
    gpts, gtri = hex_lattice(e, max(psi_max * Rg, L / 2 + 2 * e), angle_deg=11.0, offset=(0.23 * e, 0.41 * e))
    keep = (np.abs(gpts[:, 0]) <= psi_max * Rg) & (np.abs(gpts[:, 1]) <= L / 2 + 2 * e)
    gtri = gtri[keep[gtri].all(axis=1)]
    psi = gpts[:, 0] / Rg
    groove_v = np.column_stack([Rg * np.sin(psi), gpts[:, 1], -Rg * np.cos(psi)])
    # normals toward the groove axis, i.e. away from the mirror image of the axis through the surface
    groove = sheet(groove_v, gtri, outward_from=lambda x: 2.0 * x - x * [0.0, 1.0, 0.0])
    patella = Cartilage(cylinder, np.full(len(cylinder.faces), h_patella), name="cylinder")
    femur = Cartilage(groove, np.full(len(groove.faces), h_femur), name="groove")
    return patella, femur, {"force_n": force, "peak_mpa": K * d / h, "area_mm2": 2 * phi0 * Rc * L}


def flat_on_flat(edge_mm, depth_mm=0.5, half_width_mm=5.0, h_patella=2.0, femur_thickness=None):
    """A flat patellar square ``depth_mm`` below a larger flat femoral layer (``z = 0``).

    ``femur_thickness`` may be a function of the femoral face centres (n, 3) -> (n,) thickness.

    Returns
    -------
    patella, femur : pfdea.contact.Cartilage

    Examples
    --------
    >>> from pfdea.testing import flat_on_flat
    >>> p, f = flat_on_flat(1.0)
    >>> float(p.areas.sum())
    100.0
    """
    e, d, w = float(edge_mm), float(depth_mm), float(half_width_mm)
    pts, tri = rect_grid(e, (-w, w), (-w, w))
    pat = sheet(np.column_stack([pts, np.full(len(pts), -d)]), tri, normal_sign_z=-1)
    fpts, ftri = hex_lattice(0.83 * e, w + 2 * e, angle_deg=23.0, offset=(0.1 * e, 0.2 * e))
    fem = sheet(np.column_stack([fpts, np.zeros(len(fpts))]), ftri, normal_sign_z=+1)
    hf = np.full(len(fem.faces), 2.0) if femur_thickness is None else femur_thickness(fem.triangles_center)
    return Cartilage(pat, np.full(len(pat.faces), h_patella), name="flat patella"), Cartilage(fem, hf, name="flat femur")


# ------------------------------------------------------------------------------------------------
# the real knee
@functools.lru_cache(maxsize=1)
def lenhart_knee():
    """The Lenhart 2015 knee (shipped with pfdea) as (patella, femur, T_femur_patella_native).

    Cached: later calls return the same (read-only) objects.

    Loaded in metres (``pfdea.mesh.load(units="m")``); thickness by ray from each articular face to
    its bone (``pfdea.thickness.cartilage_thickness(method="ray")``, clamped to 1-10 mm).  Both
    surfaces stay in their body frames; the native pose translates the patella
    ``LENHART_TOUCH_TX_MM - LENHART_NATIVE_OVERLAP_MM`` along the femoral x (anterior) axis.

    Examples
    --------
    >>> from pfdea.testing import lenhart_knee
    >>> knee = lenhart_knee()
    >>> knee[0].n_faces, knee[1].n_faces
    (6052, 29782)
    """
    from pfdea import mesh, paths, thickness

    folder = paths.knee_geometry_dir()

    def load(name):
        return mesh.load(folder / f"lenhart2015-R-{name}.stl", units="m")

    pc, fc = load("patella-cartilage"), load("femur-cartilage")
    hp = thickness.cartilage_thickness(pc, load("patella-bone"), method="ray", min_mm=1.0, max_mm=10.0)
    hf = thickness.cartilage_thickness(fc, load("femur-subchondral-bone"), method="ray", min_mm=1.0, max_mm=10.0)
    T = np.eye(4)
    T[0, 3] = LENHART_TOUCH_TX_MM - LENHART_NATIVE_OVERLAP_MM
    return Cartilage(pc, hp, name="Lenhart patella"), Cartilage(fc, hf, name="Lenhart femur"), T


# ------------------------------------------------------------------------------------------------
# timing
def trimesh_depth(intersector, patella: Cartilage, femur_normals, max_depth_mm=10.0):
    """The ray method's depth query answered by trimesh's ray intersector (for comparison).

    All hits of the rays from the patellar centres along ``-normal``, kept when facing
    (``n_p . n_f < 0``) and ``0 < t <= max_depth_mm``; the nearest wins.

    Examples
    --------
    >>> from trimesh.ray.ray_triangle import RayMeshIntersector
    >>> from pfdea.testing import flat_on_flat, trimesh_depth
    >>> p, f = flat_on_flat(2.0)
    >>> d = trimesh_depth(RayMeshIntersector(f.surface), p, f.normals)
    >>> round(float(d.min()), 6), round(float(d.max()), 6)
    (0.5, 0.5)
    """
    origins, dirs = patella.centers, -patella.normals
    loc, ray, tri = intersector.intersects_location(origins, dirs, multiple_hits=True)
    t = np.einsum("ij,ij->i", loc - origins[ray], dirs[ray])
    ok = (t > 0) & (t <= max_depth_mm) & (np.einsum("ij,ij->i", patella.normals[ray], femur_normals[tri]) < 0)
    best = np.full(len(origins), np.inf)
    np.minimum.at(best, ray[ok], t[ok])
    return np.where(np.isfinite(best), best, 0.0)


