"""Lesion-aware contact (issue 15): lesion detection on known holes, the analytic plate-with-hole
contact (springs on exposed bone), the stiff bone layer, bone on bone, and the no-lesion identity.

Reference values are integrals written out here (scipy quad), not pfdea code."""
import json
import warnings

import numpy as np
import pandas as pd
import pytest
import trimesh
from scipy import integrate
from scipy.spatial import Delaunay

from pfdea.contact import BoneLayer, Cartilage, Material, solve, stiffened_stress
from pfdea.errors import InputError
from pfdea.lesions import (
    TOTAL,
    LesionMap,
    contact_surface,
    exposed_load,
    find_lesions,
    lesion_table,
)
from pfdea.raycast import embree_available
from pfdea.testing import hex_lattice_points

K = Material().K          # cartilage aggregate modulus, E = 1, nu = 0.42
EDGE = 0.5                # element size of the acceptance cases (mm)
HOLE = 6.0                # lesion radius (mm)
R_SPHERE = 40.0
#: Both ray engines where Embree (Open3D) imports, else the exact one.
ENGINES = ["exact"] + (["embree"] if embree_available() else [])


# ------------------------------------------------------------------------------------------------
# meshes
def flat_mesh(edge, half, rings=(), angle_deg=0.0, offset=(0.0, 0.0)):
    """2-D triangulation of a square with the annuli ``rings`` = ((r_in, r_out), ...) removed; the
    circles get vertices of their own, so the holes are inscribed polygons of those circles."""
    pts = hex_lattice_points(edge, half, angle_deg, offset)
    for radius in sorted({r for ring in rings for r in ring if r > 0}):
        pts = pts[np.abs(np.hypot(*pts.T) - radius) > 0.45 * edge]
        n = int(np.ceil(2 * np.pi * radius / edge))
        ang = np.arange(n) * 2 * np.pi / n
        pts = np.vstack([pts, radius * np.c_[np.cos(ang), np.sin(ang)]])
    tri = Delaunay(pts).simplices
    rc = np.hypot(*pts[tri].mean(axis=1).T)
    keep = np.ones(len(tri), bool)
    for lo, hi in rings:
        keep &= ~((rc > lo) & (rc < hi))
    e = np.linalg.norm(pts[tri] - pts[np.roll(tri, 1, axis=1)], axis=2)
    u, w = pts[tri[:, 1]] - pts[tri[:, 0]], pts[tri[:, 2]] - pts[tri[:, 0]]
    a2 = np.abs(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0])
    keep &= (e.max(axis=1) < 1.9 * edge) & (a2 > 0.05 * edge * edge)
    return pts, tri[keep]


def oriented(vertices, faces, outward):
    """Trimesh wound so that face normals agree with ``outward(centres)``."""
    m = trimesh.Trimesh(vertices, faces, process=False)
    c = m.triangles_center
    flip = np.einsum("ij,ij->i", m.face_normals, np.broadcast_to(outward(c), c.shape)) < 0
    f = np.asarray(m.faces).copy()
    f[flip] = f[flip][:, ::-1]
    m = trimesh.Trimesh(vertices, f, process=False)
    m.remove_unreferenced_vertices()
    return m


def plate(z, sign, half, rings=(), edge=EDGE, angle_deg=0.0, offset=(0.0, 0.0)):
    pts, tri = flat_mesh(edge, half, rings, angle_deg, offset)
    return oriented(np.c_[pts, np.full(len(pts), float(z))], tri, lambda c: np.array([0.0, 0.0, sign]))


def bone_plate(z, sign, edge=EDGE):
    """The bone: a larger sheet whose lattice is turned and shifted (it does not follow the hole)."""
    return plate(z, sign, 24.0, edge=edge, angle_deg=17.0, offset=(0.31 * edge, 0.17 * edge))


def sphere_cap(R, depth, below, edge=EDGE, patch=19.0):
    """Sphere of radius R reaching ``depth`` past z = 0: from above (lowest point z = -depth,
    ``below=False``) or from below (highest point z = +depth, ``below=True``); normals outward."""
    pts = hex_lattice_points(edge, patch)
    pts = pts[(pts ** 2).sum(1) <= patch * patch]
    tri = Delaunay(pts).simplices
    e = np.linalg.norm(pts[tri] - pts[np.roll(tri, 1, axis=1)], axis=2)
    tri = tri[e.max(axis=1) < 1.5 * edge]
    cap = np.sqrt(R * R - (pts ** 2).sum(1))
    zc = -(R - depth) if below else R - depth
    z = zc + cap if below else zc - cap
    return oriented(np.c_[pts, z], tri, lambda c: c - [0.0, 0.0, zc])


def aw_median(values, weights):
    order = np.argsort(values)
    cum = np.cumsum(weights[order])
    return values[order][np.searchsorted(cum, 0.5 * cum[-1])]


# ------------------------------------------------------------------------------------------------
# lesion detection
@pytest.fixture(scope="module")
def femur_plate():
    """Femoral cartilage plate (z = 0, normals +z, 2 mm thick) with a hole of radius HOLE; bone z = -2."""
    art = plate(0.0, +1, 20.0, rings=[(0.0, HOLE)])
    bone = bone_plate(-2.0, +1)
    return art, bone, np.full(len(art.faces), 2.0)


def test_lesion_area_of_a_circular_hole_in_a_plate(femur_plate):
    art, bone, t = femur_plate
    m = find_lesions(art, bone, t)
    assert m.n_lesions == 1 and m.n_cartilage_holes == 1
    assert m.lesion_area_mm2 == pytest.approx(np.pi * HOLE ** 2, rel=0.02)
    row = m.lesions.iloc[0]
    assert np.hypot(row.centroid_x, row.centroid_y) < 0.1 and row.centroid_z == pytest.approx(-2.0)
    assert not row.touches_bone_hole
    # every exposed face lies under the hole, every bone face well inside it is exposed
    r = np.hypot(*m.bone.triangles_center[:, :2].T)
    assert r[m.exposed].max() < HOLE + EDGE and m.exposed[r < HOLE - EDGE].all()
    total = m.facets.set_index("facet").loc[TOTAL]
    assert total.lesion_area_mm2 == pytest.approx(m.lesion_area_mm2)
    assert total.lesion_fraction == pytest.approx(m.lesion_area_mm2 / total.region_area_mm2)


def test_lesion_area_of_a_hole_in_a_curved_surface():
    """A condyle-like cylinder (bone radius 20, cartilage 22): the bone under a hole of radius a (in the
    cartilage's own unrolled coordinates) has area (20 / 22) pi a^2 (radial projection)."""
    Rb, Rc, a = 20.0, 22.0, 5.0

    def cylinder(radius, pts, tri):
        phi = pts[:, 0] / radius
        return oriented(np.c_[radius * np.sin(phi), pts[:, 1], radius * np.cos(phi)], tri,
                        lambda c: c * [1.0, 0.0, 1.0])

    art = cylinder(Rc, *flat_mesh(EDGE, 14.0, rings=[(0.0, a)]))
    bone = cylinder(Rb, *flat_mesh(EDGE, 16.0, angle_deg=11.0, offset=(0.2, 0.1)))
    m = find_lesions(art, bone, np.full(len(art.faces), Rc - Rb))
    assert m.n_lesions == 1
    assert m.lesion_area_mm2 == pytest.approx(Rb / Rc * np.pi * a * a, rel=0.02)


def test_cartilage_island_inside_a_lesion_leaves_a_ring():
    art = plate(0.0, +1, 20.0, rings=[(2.5, HOLE)])
    m = find_lesions(art, bone_plate(-2.0, +1), np.full(len(art.faces), 2.0))
    assert m.n_lesions == 1 and m.n_cartilage_holes == 1
    assert m.lesion_area_mm2 == pytest.approx(np.pi * (HOLE ** 2 - 2.5 ** 2), rel=0.02)


def test_two_lesions_are_numbered_by_area():
    pts, tri = flat_mesh(EDGE, 20.0)
    c = pts[tri].mean(axis=1)
    keep = (np.hypot(c[:, 0] + 9, c[:, 1]) > 5.0) & (np.hypot(c[:, 0] - 9, c[:, 1]) > 3.0)
    art = oriented(np.c_[pts, np.zeros(len(pts))], tri[keep], lambda c: np.array([0.0, 0.0, 1.0]))
    m = find_lesions(art, bone_plate(-2.0, +1), np.full(len(art.faces), 2.0),
                     facets=lambda mesh: np.where(mesh.triangles_center[:, 0] > 0, "lateral", "medial"))
    assert m.n_lesions == 2
    big, small = m.lesions.iloc[0], m.lesions.iloc[1]
    assert big.facet == "medial" and small.facet == "lateral" and big.area_mm2 > small.area_mm2
    table = m.facets.set_index("facet")
    assert table.loc["medial", "n_lesions"] == 1 and table.loc["lateral", "n_lesions"] == 1
    assert table.loc["lateral", "lesion_area_mm2"] == pytest.approx(small.area_mm2)
    assert small.fraction_of_facet == pytest.approx(small.area_mm2 / table.loc["lateral", "region_area_mm2"])
    # a lesion smaller than min_area_mm2 is dropped
    assert find_lesions(art, bone_plate(-2.0, +1), np.full(len(art.faces), 2.0),
                        min_area_mm2=0.5 * (big.area_mm2 + small.area_mm2)).n_lesions == 1


def test_intact_cartilage_has_no_lesion(femur_plate):
    _, bone, _ = femur_plate
    art = plate(0.0, +1, 20.0)
    m = find_lesions(art, bone, np.full(len(art.faces), 2.0))
    assert m.n_lesions == 0 and m.n_cartilage_holes == 0 and m.lesion_area_mm2 == 0.0
    assert m.covered.sum() > 0.9 * len(art.faces)


def test_segmentation_style_meshes_give_the_same_lesion(femur_plate):
    art, bone, t = femur_plate
    ref = find_lesions(art, bone, t).lesion_area_mm2
    # bone inside out, with every face on its own vertices (an unmerged STL)
    soup = trimesh.Trimesh(bone.triangles[:, ::-1].reshape(-1, 3), np.arange(3 * len(bone.faces)).reshape(-1, 3),
                           process=False)
    m = find_lesions(art, soup, t)
    assert m.lesion_area_mm2 == pytest.approx(ref, rel=1e-12)
    assert any("flipped" in n for n in m.notes)
    # the same for the cartilage
    art_soup = trimesh.Trimesh(art.triangles.reshape(-1, 3), np.arange(3 * len(art.faces)).reshape(-1, 3),
                               process=False)
    assert find_lesions(art_soup, bone, t).lesion_area_mm2 == pytest.approx(ref, rel=1e-12)


def test_hole_in_the_bone_under_a_lesion_is_flagged(femur_plate):
    art, bone, t = femur_plate
    c = bone.triangles_center
    gap = np.hypot(c[:, 0] - 1.0, c[:, 1]) < 1.5
    holed_bone = trimesh.Trimesh(bone.vertices, bone.faces[~gap], process=False)
    with pytest.warns(UserWarning, match="bone mesh has a hole"):
        m = find_lesions(art, holed_bone, t)
    assert m.n_lesions == 1 and bool(m.lesions.touches_bone_hole.iloc[0])
    missing = bone.area_faces[gap].sum()
    assert m.lesion_area_mm2 == pytest.approx(np.pi * HOLE ** 2 - missing, rel=0.02)
    # a hole in the bone away from the cartilage changes nothing
    far = np.abs(c[:, 0]) > 22.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m2 = find_lesions(art, trimesh.Trimesh(bone.vertices, bone.faces[~far], process=False), t)
    assert m2.lesion_area_mm2 == pytest.approx(find_lesions(art, bone, t).lesion_area_mm2, rel=1e-12)


def test_thinning_per_facet():
    art = plate(0.0, +1, 20.0)
    c = art.triangles_center
    lateral = c[:, 0] > 0
    t = np.where(lateral, 3.0, 2.0)
    spot = np.hypot(c[:, 0] - 10.0, c[:, 1]) < 4.0          # thin spot on the lateral facet
    t[spot] = 1.2
    t[np.hypot(c[:, 0] + 10.0, c[:, 1]) < 3.0] = 1.2       # medial: 1.2 > 0.5 * 2.0, not thin
    m = find_lesions(art, bone_plate(-3.0, +1), t,
                     facets=np.where(lateral, "lateral", "medial"), thin_fraction=0.5)
    table = m.facets.set_index("facet")
    assert table.loc["lateral", "median_thickness_mm"] == aw_median(t[lateral], art.area_faces[lateral])
    assert table.loc["lateral", "thin_threshold_mm"] == pytest.approx(1.5)
    np.testing.assert_array_equal(m.thin, spot)
    assert table.loc["lateral", "thin_area_mm2"] == pytest.approx(art.area_faces[spot].sum())
    assert table.loc["medial", "thin_area_mm2"] == 0.0
    assert table.loc[TOTAL, "thin_fraction"] == pytest.approx(art.area_faces[spot].sum() / art.area_faces.sum())


def test_phantom_patella_and_femur_lesions(phantom_raw_2mm):
    """Segmentation-style phantom meshes (2 mm): a cylinder drilled through the articular surface is
    one lesion on the right facet, about the drilled area; the intact cartilage has none."""
    from pfdea import facets as pf
    from pfdea import mesh as pm
    from pfdea import thickness as pt

    folder = phantom_raw_2mm / "specimens" / "specimen_1"
    meshes = {k: pm.load(folder / f"{k}.stl") for k in ("patella_bone", "patella_cartilage", "femur_bone",
                                                          "femur_cartilage")}
    lm = json.loads((folder / "landmarks.json").read_text())["patella"]
    frame = pf.patellar_frame(lm["superior"], lm["inferior"], lm["medial"], lm["lateral"], side="R")
    posterior = meshes["patella_cartilage"].center_mass - meshes["patella_bone"].center_mass
    p_art, _ = pm.split_patellar_cartilage(meshes["patella_cartilage"], posterior / np.linalg.norm(posterior))
    f_art, _ = pm.split_femoral_cartilage(meshes["femur_cartilage"])

    def drill(art, bone, pick, radius, facets):
        t = pt.cartilage_thickness(art, bone)
        assert find_lesions(art, bone, t, facets=facets).n_lesions == 0
        c, n = art.triangles_center, art.face_normals
        i = pick(c)
        v = c - c[i]
        hole = np.linalg.norm(v - np.outer(v @ n[i], n[i]), axis=1) < radius
        holed = trimesh.Trimesh(art.vertices, art.faces[~hole], process=False)
        m = find_lesions(holed, bone, t[~hole], facets=facets)
        assert m.n_lesions == 1
        assert m.lesion_area_mm2 == pytest.approx(art.area_faces[hole].sum(), rel=0.15)
        return m

    x_of = lambda c: (c - frame[:3, 3]) @ frame[:3, 0]
    m = drill(p_art, meshes["patella_bone"],
              lambda c: np.argmin(np.abs(x_of(c) - 10.0) + np.abs((c - frame[:3, 3]) @ frame[:3, 2])), 5.0,
              lambda mesh: pf.label_facets(mesh, frame, side="R"))
    assert m.lesions.facet.iloc[0] == "lateral"
    m = drill(f_art, meshes["femur_bone"], lambda c: np.argmax(c[:, 1] - 0.3 * np.abs(c[:, 0])), 6.0, None)
    assert m.lesions.facet.iloc[0] == TOTAL


def test_bad_inputs():
    art = plate(0.0, +1, 6.0, rings=[(0.0, 2.0)], edge=1.0)
    bone = plate(-2.0, +1, 8.0, edge=1.0)
    t = np.full(len(art.faces), 2.0)
    with pytest.raises(InputError, match="thickness"):
        find_lesions(art, bone, t[:-1])
    with pytest.raises(InputError, match="thickness"):
        find_lesions(art, bone, np.where(np.arange(len(t)) == 0, 0.0, t))
    with pytest.raises(InputError, match="thin_fraction"):
        find_lesions(art, bone, t, thin_fraction=1.5)
    with pytest.raises(InputError, match="facets"):
        find_lesions(art, bone, t, facets=["medial"] * 3)
    with pytest.raises(InputError, match="reserved"):
        find_lesions(art, bone, t, facets=[TOTAL] * len(t))
    with pytest.raises(InputError, match="point into the cartilage"):
        find_lesions(trimesh.Trimesh(art.vertices, art.faces[:, ::-1], process=False), bone, t)
    with pytest.raises(InputError, match="reach"):
        find_lesions(art, bone.copy().apply_translation([0, 0, -50.0]), t)
    with pytest.raises(InputError, match="articular"):
        find_lesions("art.stl", bone, t)
    ball = trimesh.creation.icosphere(subdivisions=2, radius=10.0)
    with pytest.raises(InputError, match="closed surface"):
        find_lesions(ball, trimesh.creation.icosphere(radius=8.0), np.full(len(ball.faces), 2.0))


# ------------------------------------------------------------------------------------------------
# the stiffening law and exposed faces in Cartilage
@pytest.mark.parametrize("law", ["linear", "log"])
def test_stiffening_law_is_continuous_increasing_and_finite(law):
    bone = BoneLayer(E=1150.0, nu=0.3, thickness_mm=1.0)
    mat = Material(law=law, bone=bone)
    Kb = (1 - 0.3) * 1150.0 / (1.3 * 0.4)
    for h in (0.5, 2.0, 4.0, 8.0):
        eps = np.array([1e-3, 1e-5, 1e-7]) * h
        below, above = mat.stress(h - eps, np.full(3, h)), mat.stress(h + eps, np.full(3, h))
        jump = np.abs(above - below)
        assert (np.diff(jump) < 0).all() and jump[-1] < 1e-3, jump      # -> 0 with eps
        d = np.linspace(0.0, 3 * h, 3001)
        p = mat.stress(d, np.full_like(d, h))
        assert np.isfinite(p).all() and (np.diff(p) >= 0).all()
        # beyond full compression: cartilage value at d = h plus the two bone layers in series
        p_h = Material(law=law).stress([h], [h])[0]
        np.testing.assert_allclose(mat.stress([1.5 * h], [h]), p_h + Kb * 0.5 * h / 2.0, rtol=1e-12)
        # at or below h: the cartilage law, bit for bit
        np.testing.assert_array_equal(mat.stress(d[d <= h], np.full((d <= h).sum(), h)),
                                      Material(law=law).stress(d[d <= h], np.full((d <= h).sum(), h)))
    # bone on bone (h = 0): only the bone layers; finite for any depth
    np.testing.assert_allclose(mat.stress([0.0, 0.1, 1e3], [0.0, 0.0, 0.0]), [0.0, Kb * 0.05, Kb * 500.0],
                               rtol=1e-12)
    np.testing.assert_array_equal(stiffened_stress([0.3], [0.0], Material(law=law), bone), mat.stress([0.3], [0.0]))


def test_bone_layer_and_stiffened_stress_reject_bad_input():
    with pytest.raises(InputError, match="thickness_mm"):
        BoneLayer(thickness_mm=0.0)
    with pytest.raises(InputError, match="nu"):
        BoneLayer(nu=0.5)
    with pytest.raises(InputError, match="bone"):
        Material(bone="stiff")
    with pytest.raises(InputError, match="no bone layer"):
        stiffened_stress([1.0], [1.0], Material())
    with pytest.raises(InputError, match="h must be"):
        stiffened_stress([1.0], [-1.0], Material(bone=BoneLayer()))


def test_cartilage_exposed_faces():
    sheet = plate(0.0, +1, 3.0, edge=1.0)
    n = len(sheet.faces)
    exposed = np.arange(n) < 5
    with pytest.raises(InputError, match="thickness must be > 0"):
        Cartilage(sheet, np.where(exposed, 0.0, 2.0))
    with pytest.raises(InputError, match="exposed"):
        Cartilage(sheet, np.full(n, 2.0), exposed=exposed)
    with pytest.raises(InputError, match="exposed"):
        Cartilage(sheet, np.where(exposed, 0.0, 2.0), exposed=exposed.astype(int))
    c = Cartilage(sheet, np.where(exposed, 0.0, 2.0), exposed=exposed, min_area_mm2=0, min_faces=0)
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 3.0]
    np.testing.assert_array_equal(c.transformed(T).exposed, exposed)
    assert not Cartilage(sheet, np.full(n, 2.0), min_area_mm2=0, min_faces=0).exposed.any()


# ------------------------------------------------------------------------------------------------
# contact on exposed bone: the plate with a hole under a sphere (analytic)
def integral(f, a, b, points=None):
    return integrate.quad(f, a, b, points=points, epsabs=1e-10, epsrel=1e-12, limit=200)[0]


@pytest.mark.parametrize("engine", ENGINES)
def test_sphere_into_femoral_lesion_matches_analytic(femur_plate, engine):
    """Sphere (patella, 2 mm cartilage) 3 mm into the holed femoral plate (2 mm), so it reaches the bone
    in the hole.  Springs lie along the sphere's normal: from the point at polar angle th, the ray
    meets the plane z = -c at distance R - (R - d + c) / cos(th), radius (R - d + c) tan(th).  In the
    hole (bone, c = 2, radius < a): p = K t / h_p; outside (cartilage, c = 0, radius > a):
    p = K t / (h_p + h_f); force = integral of p over the sphere, 2 pi R^2 sin(th) dth."""
    art, bone, t = femur_plate
    R, d, hp, hf = R_SPHERE, 3.0, 2.0, 2.0
    surf = contact_surface(art, bone, t)
    assert surf.cartilage.n_faces == len(art.faces) + surf.n_exposed
    np.testing.assert_array_equal(surf.cartilage.thickness[surf.exposed], 0.0)
    assert surf.lesion_area_mm2 == pytest.approx(np.pi * HOLE ** 2, rel=0.02)
    cap = sphere_cap(R, d, below=False)
    patella = Cartilage(cap, np.full(len(cap.faces), hp))
    res = solve(patella, surf.cartilage, Material(), engine=engine)
    load = exposed_load(res, patella, surf).set_index("facet").loc[TOTAL]

    def force(c, h, lo, hi):
        return integral(lambda th: K * (R - (R - d + c) / np.cos(th)) / h * 2 * np.pi * R * R * np.sin(th), lo, hi)

    f_hole = force(hf, hp, 0.0, min(np.arctan(HOLE / (R - d + hf)), np.arccos((R - d + hf) / R)))
    f_out = force(0.0, hp + hf, np.arctan(HOLE / (R - d)), np.arccos((R - d) / R))
    assert load.femur_bone_force_n == pytest.approx(f_hole, rel=0.02)
    assert res.force_n == pytest.approx(f_hole + f_out, rel=0.02)
    assert load.patella_bone_force_n == 0.0 and load.bone_on_bone_force_n == 0.0
    assert load.exposed_fraction == pytest.approx(load.femur_bone_force_n / res.force_n)
    # the same springs without the lesion surface: the hole carries nothing (the seed's limitation)
    res0 = solve(patella, Cartilage(art, t), Material(), engine=engine)
    assert res0.force_n == pytest.approx(f_out, rel=0.02)


@pytest.fixture(scope="module")
def patella_plate():
    """Patellar cartilage plate (z = 0, normals -z, 2 mm) with a hole of radius HOLE; bone z = +2."""
    art = plate(0.0, -1, 20.0, rings=[(0.0, HOLE)])
    bone = bone_plate(2.0, -1)
    return contact_surface(art, bone, np.full(len(art.faces), 2.0))


def plate_reference(d, law, tp=2.0, hf=2.0, R=R_SPHERE):
    """A sphere (femur, cartilage hf) rising d above z = 0 into the holed patellar plate: vertical
    springs of depth z_s(r) - c, z_s = -(R - d) + sqrt(R^2 - r^2); c = tp and h = hf on the bone in the
    hole (r < a), c = 0 and h = tp + hf on the cartilage outside; force = integral of law 2 pi r dr."""
    zs = lambda r: -(R - d) + np.sqrt(R * R - r * r)
    r_bone = np.sqrt(R * R - (R - d + tp) ** 2)
    r_out = np.sqrt(R * R - (R - d) ** 2)
    kinks_hole = [r for r in [np.sqrt(max(R * R - (R - d + tp + hf) ** 2, 0.0))] if 0 < r < min(HOLE, r_bone)]
    kinks_out = [r for r in [np.sqrt(max(R * R - (R - d + tp + hf) ** 2, 0.0))] if HOLE < r < r_out]
    f_hole = integral(lambda r: law(zs(r) - tp, hf) * 2 * np.pi * r, 0.0, min(HOLE, r_bone), kinks_hole or None)
    f_out = integral(lambda r: law(zs(r), tp + hf) * 2 * np.pi * r, HOLE, r_out, kinks_out or None)
    return f_hole, f_out


@pytest.mark.parametrize("engine", ENGINES)
def test_sphere_into_patellar_lesion_matches_analytic(patella_plate, engine):
    surf = patella_plate
    cap = sphere_cap(R_SPHERE, 3.0, below=True)
    femur = Cartilage(cap, np.full(len(cap.faces), 2.0))
    res = solve(surf.cartilage, femur, Material(), engine=engine)
    load = exposed_load(res, surf, femur).set_index("facet").loc[TOTAL]
    f_hole, f_out = plate_reference(3.0, lambda t, h: K * t / h)
    assert load.patella_bone_force_n == pytest.approx(f_hole, rel=0.02)
    assert res.force_n == pytest.approx(f_hole + f_out, rel=0.02)
    assert res.n_over_thickness == 0


def test_bone_layer_beyond_full_compression_matches_analytic(patella_plate):
    """5 mm deep: the bone in the hole is 3 mm into a 2 mm femoral layer, the cartilage around it
    up to 5 mm into 4 mm; the stiff layer (two 1 mm layers of 1150 MPa, nu 0.3) carries the excess."""
    surf = patella_plate
    bone = BoneLayer(E=1150.0, nu=0.3, thickness_mm=1.0)
    Kb = (1 - 0.3) * 1150.0 / (1.3 * 0.4)
    cap = sphere_cap(R_SPHERE, 5.0, below=True)
    femur = Cartilage(cap, np.full(len(cap.faces), 2.0))
    res = solve(surf.cartilage, femur, Material(bone=bone))
    load = exposed_load(res, surf, femur).set_index("facet").loc[TOTAL]
    f_hole, f_out = plate_reference(5.0, lambda t, h: K * min(t, h) / h + Kb * max(t - h, 0.0) / 2.0)
    assert res.n_over_thickness > 0 and np.isfinite(res.stress).all()
    assert load.patella_bone_force_n == pytest.approx(f_hole, rel=0.02)
    assert res.force_n == pytest.approx(f_hole + f_out, rel=0.02)


def test_bone_on_bone_gives_finite_stress(patella_plate):
    """Two holed plates face to face, 4.2 mm of cartilage overlap (> 2 + 2 mm): in the holes bone
    meets bone 0.2 mm deep.  Cartilage-only: no stress there, a warning, flagged; bone layer:
    p = K_b 0.2 / (2 t_b); around the holes p = K + K_b 0.2 / (2 t_b)."""
    surf = patella_plate
    art = plate(4.2, +1, 20.0, rings=[(0.0, HOLE)], angle_deg=7.0, offset=(0.1, 0.05))
    femur = contact_surface(art, bone_plate(2.2, +1), np.full(len(art.faces), 2.0))
    with pytest.warns(UserWarning, match="bone on bone"):
        res0 = solve(surf.cartilage, femur.cartilage, Material())
    both = res0.in_contact & surf.exposed & np.where(res0.partner >= 0, femur.exposed[np.maximum(res0.partner, 0)],
                                                        False)
    assert both.sum() > 0.8 * surf.exposed.sum()
    assert (res0.stress[both] == 0).all() and res0.over_thickness[both].all() and (res0.h[both] == 0).all()
    bone = BoneLayer()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = solve(surf.cartilage, femur.cartilage, Material(bone=bone))
    Kb = (1 - 0.3) * 1150.0 / (1.3 * 0.4)
    np.testing.assert_allclose(res.depth[both], 0.2, atol=1e-9)
    np.testing.assert_allclose(res.stress[both], Kb * 0.2 / 2.0, rtol=1e-9)
    cart = res.in_contact & ~surf.exposed & np.where(res.partner >= 0, ~femur.exposed[np.maximum(res.partner, 0)],
                                                     False)
    np.testing.assert_allclose(res.stress[cart], K + Kb * 0.2 / 2.0, rtol=1e-9)
    assert np.isfinite(res.stress).all()
    load = exposed_load(res, surf, femur).set_index("facet").loc[TOTAL]
    assert load.bone_on_bone_force_n == pytest.approx((res.stress * res.areas)[both].sum())


def test_no_lesion_gives_the_cartilage_only_results(femur_plate):
    """An intact plate: contact_surface is the articular surface itself, and solve's results are
    identical (bit for bit) to the plain cartilage; a bone layer changes nothing while d <= h."""
    _, bone, _ = femur_plate
    art = plate(0.0, +1, 20.0)
    t = np.full(len(art.faces), 2.0)
    surf = contact_surface(art, bone, t)
    assert surf.n_exposed == 0 and surf.lesion_area_mm2 == 0.0 and surf.cartilage.n_faces == len(art.faces)
    cap = sphere_cap(R_SPHERE, 1.0, below=False)
    patella = Cartilage(cap, np.full(len(cap.faces), 2.0))
    for method in ("ray", "seed"):
        ref = solve(patella, Cartilage(art, t), Material(), method=method)
        for material in (Material(), Material(bone=BoneLayer())):
            res = solve(patella, surf.cartilage, material, method=method)
            for key in ("depth", "stress", "in_contact", "partner", "h", "over_thickness", "force_vector"):
                np.testing.assert_array_equal(getattr(res, key), getattr(ref, key), err_msg=key)
            assert res.force_n == ref.force_n and res.area_mm2 == ref.area_mm2
    load = exposed_load(ref, patella, surf).iloc[0]
    assert load.exposed_force_n == 0.0 and load.force_n == ref.force_n


def test_exposed_load_of_a_trajectory_frame_equals_the_single_solve(femur_plate):
    from pfdea.contact import solve_trajectory

    art, bone, t = femur_plate
    surf = contact_surface(art, bone, t)
    cap = sphere_cap(R_SPHERE, 3.0, below=False)
    patella = Cartilage(cap, np.full(len(cap.faces), 2.0))
    T = np.tile(np.eye(4), (3, 1, 1))
    T[:, 2, 3] = [2.0, 0.0, -0.5]                                   # apart, 3 and 3.5 mm deep
    traj = solve_trajectory(patella, surf.cartilage, Material(), T, per_face=True)
    for k in range(3):
        want = exposed_load(solve(patella.transformed(T[k]), surf.cartilage, Material()), patella, surf)
        got = exposed_load(traj, patella, surf, frame=k)
        pd.testing.assert_frame_equal(got, want, rtol=1e-12, atol=1e-12)
    assert got.femur_bone_force_n.iloc[0] > 0
    with pytest.raises(InputError, match="needs the frame"):
        exposed_load(traj, patella, surf)
    with pytest.raises(InputError, match="only for a Trajectory"):
        exposed_load(solve(patella, surf.cartilage, Material()), patella, surf, frame=0)
    with pytest.raises(InputError, match="per_face=True"):
        exposed_load(solve_trajectory(patella, surf.cartilage, Material(), T), patella, surf, frame=0)


def test_seed_method_runs_on_exposed_bone(femur_plate):
    art, bone, t = femur_plate
    surf = contact_surface(art, bone, t)
    cap = sphere_cap(R_SPHERE, 3.0, below=False)
    patella = Cartilage(cap, np.full(len(cap.faces), 2.0))
    ray = exposed_load(solve(patella, surf.cartilage, Material()), patella, surf).iloc[0]
    seed = exposed_load(solve(patella, surf.cartilage, Material(), method="seed"), patella, surf).iloc[0]
    assert seed.femur_bone_force_n == pytest.approx(ray.femur_bone_force_n, rel=0.1)
    assert seed.force_n == pytest.approx(ray.force_n, rel=0.1)


# ------------------------------------------------------------------------------------------------
# tables
def test_tables_and_bad_arguments(femur_plate, patella_plate):
    art, bone, t = femur_plate
    m = find_lesions(art, bone, t)
    tab = lesion_table({("s01", "femur"): m, ("s02", "femur"): m}, key=("subject", "body"))
    assert tab[["subject", "body"]].values.tolist() == [["s01", "femur"], ["s02", "femur"]]
    assert (tab.lesion_area_mm2 == m.lesion_area_mm2).all()
    les = lesion_table({"s01": m}, which="lesions")
    assert les.subject.tolist() == ["s01"] and les.area_mm2.iloc[0] == m.lesion_area_mm2
    assert m.summary(subject="s01").columns[0] == "subject"
    with pytest.raises(InputError, match="subchondral"):
        find_lesions(art, bone, t, subchondral="not a mesh")
    # a deep surface the bone rays only enter changes nothing
    deep = trimesh.Trimesh(bone.vertices + [0.0, 0.0, 0.01], np.asarray(bone.faces)[:, ::-1], process=False)
    again = find_lesions(art, bone, t, subchondral=deep)
    np.testing.assert_array_equal(again.lesion, m.lesion)
    np.testing.assert_array_equal(again.covering_face, m.covering_face)
    # turned into the cartilage it would cover all the bone and hide the lesion: refused
    inside_out = trimesh.Trimesh(deep.vertices, np.asarray(deep.faces)[:, ::-1], process=False)
    with pytest.raises(InputError, match="subchondral: its face normals point into the cartilage"):
        find_lesions(art, bone, t, subchondral=inside_out)
    with pytest.raises(InputError, match="which"):
        lesion_table({"s01": m}, which="rows")
    with pytest.raises(InputError, match="LesionMap"):
        lesion_table({"s01": 3})
    with pytest.raises(InputError, match="other meshes"):
        contact_surface(plate(0.0, +1, 10.0), bone, np.full(len(plate(0.0, +1, 10.0).faces), 2.0), lesions=m)
    cap = sphere_cap(R_SPHERE, 1.0, below=True)
    femur = Cartilage(cap, np.full(len(cap.faces), 2.0))
    res = solve(patella_plate.cartilage, femur, Material())
    with pytest.raises(InputError, match="faces"):
        exposed_load(res, femur, femur)
    with pytest.raises(InputError, match="labels"):
        exposed_load(res, patella_plate, femur, labels=["medial"])
    assert isinstance(m, LesionMap)


def test_trajectory_on_lesion_surfaces_matches_solve(patella_plate):
    """solve_trajectory (the study's path) gives the per-frame forces of solve, bone layer included,
    and reports bone-on-bone springs of the cartilage-only law."""
    from pfdea.contact import solve_trajectory

    surf = patella_plate
    art = plate(0.0, +1, 20.0, rings=[(0.0, HOLE)], angle_deg=7.0, offset=(0.1, 0.05))
    femur = contact_surface(art, bone_plate(-2.0, +1), np.full(len(art.faces), 2.0)).cartilage
    T = np.tile(np.eye(4), (3, 1, 1))
    T[:, 2, 3] = [-1.0, -3.0, -4.3]      # cartilage 1 and 3 mm deep (h = 4); then bone on bone, 0.3 mm
    for material in (Material(), Material(bone=BoneLayer())):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            traj = solve_trajectory(surf.cartilage, femur, material, T)
            ref = [solve(surf.cartilage.transformed(Ti), femur, material).force_n for Ti in T]
        np.testing.assert_allclose(traj.frames.force_n, ref, rtol=1e-12)
    assert traj.frames.force_n.iloc[2] > 10 * traj.frames.force_n.iloc[1]      # the stiff layer
    with pytest.warns(UserWarning, match="bone on bone"):
        solve_trajectory(surf.cartilage, femur, Material(), T)
