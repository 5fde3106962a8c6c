"""pfdea.thickness: analytic layers, exactness against trimesh, clamping, fallbacks, real anatomy."""
import warnings

import numpy as np
import pytest
import trimesh

from pfdea import raycast
from pfdea.errors import InputError
from pfdea.mesh import load
from pfdea.paths import knee_geometry_dir
from pfdea.thickness import (
    DEFAULT_MAX_MM,
    DEFAULT_MIN_MM,
    ThicknessWarning,
    cartilage_thickness,
    closest_point_on_surface,
    first_ray_hit,
)


def grid_sheet(size=20.0, n=21, z=0.0, normal_up=True):
    """Flat square sheet in the plane z, triangulated on an n x n grid, normals +z (or -z)."""
    xs = np.linspace(-size / 2, size / 2, n)
    X, Y = np.meshgrid(xs, xs)
    v = np.c_[X.ravel(), Y.ravel(), np.full(X.size, z)]
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, 1:].ravel(), i[1:, :-1].ravel()
    f = np.r_[np.c_[a, b, c], np.c_[a, c, d]]
    if not normal_up:
        f = f[:, ::-1]
    return trimesh.Trimesh(v, f, process=False)


@pytest.fixture(scope="module")
def spheres():
    bone = trimesh.creation.icosphere(subdivisions=4, radius=20.0)
    cartilage = trimesh.creation.icosphere(subdivisions=4, radius=22.5)
    return cartilage, bone


@pytest.mark.parametrize("method", ["nearest", "ray"])
def test_concentric_spheres_are_2_5_mm_thick(spheres, method):
    cartilage, bone = spheres
    h, rep = cartilage_thickness(cartilage, bone, method=method, return_report=True)
    assert h.shape == (len(cartilage.faces),)
    # faceting error of a 5120-face icosphere is below 3 micrometres
    assert np.abs(h - 2.5).max() < 0.005
    assert rep.n_clamped_low == rep.n_clamped_high == rep.n_fallback == 0
    # rigorous bounds: a face centre at radius rho is >= rho - 20 from the faceted inner sphere
    # (which lies inside radius 20) and <= rho - r_in (r_in: its smallest plane-to-centre distance)
    rho = np.linalg.norm(cartilage.triangles_center, axis=1)
    r_in = np.abs(np.einsum("ij,ij->i", bone.face_normals, bone.triangles[:, 0])).min()
    if method == "nearest":
        assert (h >= rho - 20.0 - 1e-9).all() and (h <= rho - r_in + 1e-9).all()


def test_nearest_is_exact_against_trimesh():
    rng = np.random.default_rng(0)
    bone = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    bone.vertices *= 1.0 + 0.05 * rng.standard_normal((len(bone.vertices), 1))  # bumpy, irregular
    points = rng.uniform(-30, 30, size=(500, 3))
    ref_pt, ref_d, _ = trimesh.proximity.closest_point(bone, points)
    pt, d, tri = closest_point_on_surface(bone, points)
    np.testing.assert_allclose(d, ref_d, atol=1e-9)
    np.testing.assert_allclose(pt, ref_pt, atol=1e-7)
    # the reported triangle does hold the point
    np.testing.assert_allclose(np.einsum("ij,ij->i", bone.face_normals[tri], pt - bone.triangles[tri, 0]), 0, atol=1e-8)


def test_first_ray_hit_matches_trimesh_ray_intersector():
    rng = np.random.default_rng(1)
    target = trimesh.creation.icosphere(subdivisions=3, radius=10.0)
    origins = rng.uniform(-25, 25, size=(300, 3))
    aim = rng.uniform(-12, 12, size=(300, 3))  # most rays aimed near the ball, some from inside it
    origins[:50] = rng.uniform(-5, 5, size=(50, 3))
    directions = aim - origins
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    loc, ray_i, _ = target.ray.intersects_location(origins, directions, multiple_hits=True)
    ref = np.full(len(origins), np.inf)
    np.minimum.at(ref, ray_i, np.linalg.norm(loc - origins[ray_i], axis=1))
    ref[ref > 40.0] = np.inf
    t, tri = first_ray_hit(target, origins, directions, max_distance=40.0)
    assert np.array_equal(np.isfinite(t), np.isfinite(ref))
    assert 100 < np.isfinite(t).sum() < 300
    np.testing.assert_allclose(t[np.isfinite(t)], ref[np.isfinite(ref)], atol=1e-9)
    assert (tri[~np.isfinite(t)] == -1).all()


def test_plane_layer_and_tilted_bone_separate_the_methods():
    cartilage = grid_sheet(size=10.0, n=11, z=3.0)  # normals +z, away from the bone below
    flat_bone = grid_sheet(size=40.0, n=5, z=0.0)
    for method in ("nearest", "ray"):
        np.testing.assert_allclose(cartilage_thickness(cartilage, flat_bone, method=method), 3.0, atol=1e-12)
    # bone tilted by 30 degrees about x through the origin: the ray (vertical) distance is the
    # perpendicular (nearest) distance divided by cos(30)
    tilt = trimesh.transformations.rotation_matrix(np.radians(30.0), [1, 0, 0])
    bone = grid_sheet(size=60.0, n=7, z=0.0).apply_transform(tilt)
    c = cartilage.triangles_center
    z_plane = np.tan(np.radians(30.0)) * c[:, 1]  # the tilted plane below each centre
    ray = cartilage_thickness(cartilage, bone, method="ray", min_mm=0.0)
    near = cartilage_thickness(cartilage, bone, method="nearest", min_mm=0.0)
    np.testing.assert_allclose(ray, c[:, 2] - z_plane, atol=1e-9)
    np.testing.assert_allclose(near, (c[:, 2] - z_plane) * np.cos(np.radians(30.0)), atol=1e-9)


def test_clamping_is_reported():
    bone = grid_sheet(size=40.0, n=5, z=0.0)
    thin = grid_sheet(size=10.0, n=6, z=0.2)
    thick = grid_sheet(size=10.0, n=6, z=15.0)
    # every face clamped is implausible for cartilage on its bone: warned, and kept in the report
    with pytest.warns(ThicknessWarning, match=r"100% of the faces \(50 of 50\) clamp at min_mm=0.5 mm"):
        h, rep = cartilage_thickness(thin, bone, method="ray", return_report=True)
    assert (h == DEFAULT_MIN_MM).all() and rep.n_clamped_low == len(thin.faces) and rep.n_clamped_high == 0
    np.testing.assert_allclose(rep.raw_mm, 0.2, atol=1e-12)
    assert len(rep.warnings) == 1 and rep.summary()["warnings"] == list(rep.warnings)
    with pytest.warns(ThicknessWarning, match=r"100% of the faces \(50 of 50\) clamp at max_mm=10 mm"):
        h, rep = cartilage_thickness(thick, bone, method="nearest", return_report=True)
    assert (h == DEFAULT_MAX_MM).all() and rep.n_clamped_high == len(thick.faces)
    assert np.array_equal(rep.clamped_high, np.arange(len(thick.faces)))
    with pytest.warns(ThicknessWarning, match="median thickness before clamping is 15.0 mm"):
        h = cartilage_thickness(thick, bone, min_mm=1.0, max_mm=20.0)
    np.testing.assert_allclose(h, 15.0, atol=1e-12)
    # the judgement never changes the numbers, and can be switched off for layers that are not cartilage
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet, rep = cartilage_thickness(thick, bone, min_mm=1.0, max_mm=20.0, check_plausible=False,
                                         return_report=True)
    np.testing.assert_array_equal(quiet, h)
    assert rep.warnings == ()


def test_ray_miss_falls_back_and_is_reported():
    bone = grid_sheet(size=10.0, n=11, z=0.0)  # a bone patch smaller than the cartilage
    cartilage = grid_sheet(size=20.0, n=21, z=2.0)
    with pytest.warns(ThicknessWarning, match=r"75% of the rays \(600 of 800\) miss the bone"):
        h, rep = cartilage_thickness(cartilage, bone, method="ray", return_report=True)
    c = cartilage.triangles_center
    outside = (np.abs(c[:, 0]) > 5.0) | (np.abs(c[:, 1]) > 5.0)
    assert np.array_equal(np.sort(rep.ray_fallback), np.flatnonzero(outside))
    _, d_near, _ = closest_point_on_surface(bone, c[outside])
    np.testing.assert_allclose(h[outside], np.clip(d_near, DEFAULT_MIN_MM, DEFAULT_MAX_MM))
    np.testing.assert_allclose(h[~outside], 2.0, atol=1e-12)
    with pytest.warns(ThicknessWarning, match="miss the bone"):
        h_min = cartilage_thickness(cartilage, bone, method="ray", ray_miss="min")
    np.testing.assert_allclose(h_min[outside], DEFAULT_MIN_MM)


def test_inside_out_articular_surface_is_refused(spheres):
    cartilage, bone = spheres
    inside_out = trimesh.Trimesh(cartilage.vertices, cartilage.faces[:, ::-1], process=False)
    with pytest.raises(InputError, match="point toward the bone"):
        cartilage_thickness(inside_out, bone, method="ray")
    # the check can be switched off (nearest distance does not depend on the normals)
    h = cartilage_thickness(inside_out, bone, method="nearest", check_normals=False)
    assert abs(h.mean() - 2.5) < 0.005


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"method": "closest"}, "method="),
        ({"min_mm": 5.0, "max_mm": 2.0}, "greater than min_mm"),
        ({"min_mm": -1.0}, "min_mm="),
        ({"max_mm": float("nan")}, "max_mm="),
        ({"ray_miss": "zero"}, "ray_miss="),
        ({"ray_max_mm": -3.0}, "ray_max_mm="),
    ],
)
def test_bad_parameters(spheres, kwargs, message):
    cartilage, bone = spheres
    with pytest.raises(InputError, match=message):
        cartilage_thickness(cartilage, bone, **kwargs)


def test_bad_meshes(spheres):
    cartilage, bone = spheres
    with pytest.raises(InputError, match="articular: expected a trimesh"):
        cartilage_thickness(cartilage.vertices, bone)
    broken = bone.copy()
    broken.vertices[0] = np.nan
    with pytest.raises(InputError, match="bone: mesh has NaN"):
        cartilage_thickness(cartilage, broken)
    with pytest.raises(InputError, match="bone: mesh has no faces"):
        cartilage_thickness(cartilage, trimesh.Trimesh())
    with pytest.raises(InputError, match="zero-length"):
        first_ray_hit(bone, [[0, 0, 30.0]], [[0, 0, 0.0]], 10.0)


LENHART = knee_geometry_dir()


def test_lenhart_knee_thickness_matches_its_source_notes():
    """SOURCE.md: ray from each articular face centre along the inward normal, clamped to 1-10 mm,
    gives a mean of about 2.1 mm (patella) and 2.0 mm (femur)."""
    def part(name):
        return load(LENHART / f"lenhart2015-R-{name}.stl", units="m")

    pat_h, pat = cartilage_thickness(part("patella-cartilage"), part("patella-bone"), method="ray",
                                     min_mm=1.0, max_mm=10.0, return_report=True)
    assert 2.0 < pat_h.mean() < 2.25  # measured 2.146
    assert pat.n_fallback < 0.02 * len(pat_h) and pat.fraction_normals_toward_bone < 0.05
    fem_cart, fem_bone = part("femur-cartilage"), part("femur-subchondral-bone")
    fem_h, fem = cartilage_thickness(fem_cart, fem_bone, method="ray", min_mm=1.0, max_mm=10.0,
                                     ray_miss="min", return_report=True)
    assert 1.9 < fem_h.mean() < 2.1  # measured 1.963: the notes' "about 2.0" counts misses as thin
    # 4,500 femoral faces (15 %) lie beyond the subchondral patch: their rays leave through its edge
    assert 0.10 < fem.n_fallback / len(fem_h) < 0.20
    hits = np.setdiff1d(np.arange(len(fem_h)), fem.ray_fallback)
    assert 2.0 < fem_h[hits].mean() < 2.25  # measured 2.134
    # the seed's nearest-neighbour thickness agrees with the ray where both see the bone squarely
    near = cartilage_thickness(fem_cart, fem_bone, method="nearest", min_mm=1.0, max_mm=10.0)
    assert np.median(np.abs(near[hits] - fem_h[hits])) < 0.1
    assert (near[hits] <= fem_h[hits] + 1e-9).all()  # a ray is never shorter than the nearest distance


# ------------------------------------------------------------------------------------------------
# the two ray engines (pfdea.raycast)
ENGINES = [e for e in raycast.ENGINES if e == "exact" or raycast.embree_available()]


@pytest.mark.parametrize("engine", ENGINES)
def test_first_ray_hit_engines_match_trimesh(engine):
    rng = np.random.default_rng(7)
    target = trimesh.creation.icosphere(subdivisions=3, radius=10.0)
    target.apply_transform(trimesh.transformations.rotation_matrix(0.4, [1, 2, 0], point=[5, 0, 0]))
    origins = rng.uniform(-25, 25, size=(400, 3))
    directions = rng.uniform(-12, 12, size=(400, 3)) - origins
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    loc, ray_i, _ = target.ray.intersects_location(origins, directions, multiple_hits=True)
    ref = np.full(len(origins), np.inf)
    np.minimum.at(ref, ray_i, np.linalg.norm(loc - origins[ray_i], axis=1))
    ref[ref > 30.0] = np.inf
    t, _ = first_ray_hit(target, origins, directions, max_distance=30.0, engine=engine)
    assert np.array_equal(np.isfinite(t), np.isfinite(ref)) and np.isfinite(t).sum() > 100
    np.testing.assert_allclose(t[np.isfinite(t)], ref[np.isfinite(ref)], atol=1e-9)


@pytest.mark.skipif("embree" not in ENGINES, reason="open3d RaycastingScene not importable")
def test_ray_index_is_rebuilt_when_the_mesh_changes():
    sheet = grid_sheet(size=10.0, n=6, z=0.0)
    up = [[0.0, 0.0, 3.0]], [[0.0, 0.0, -1.0]]
    assert first_ray_hit(sheet, *up, max_distance=10.0, engine="embree")[0][0] == pytest.approx(3.0)
    sheet.vertices[:, 2] += 1.0                       # the cached scene must not answer any more
    assert first_ray_hit(sheet, *up, max_distance=10.0, engine="embree")[0][0] == pytest.approx(2.0)
    assert first_ray_hit(sheet, *up, max_distance=10.0, engine="exact")[0][0] == pytest.approx(2.0)


@pytest.mark.skipif("embree" not in ENGINES, reason="open3d RaycastingScene not importable")
def test_thickness_by_ray_engines_agree(spheres):
    cartilage, bone = spheres
    a, ra = cartilage_thickness(cartilage, bone, method="ray", engine="exact", return_report=True)
    b, rb = cartilage_thickness(cartilage, bone, method="ray", engine="embree", return_report=True)
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(ra.ray_fallback, rb.ray_fallback)
    with pytest.raises(InputError, match="engine="):
        cartilage_thickness(cartilage, bone, method="ray", engine="cuda")


@pytest.mark.skipif("embree" not in ENGINES, reason="open3d RaycastingScene not importable")
def test_lenhart_thickness_by_ray_engines_agree():
    fem_cart = load(LENHART / "lenhart2015-R-femur-cartilage.stl", units="m")
    fem_bone = load(LENHART / "lenhart2015-R-femur-subchondral-bone.stl", units="m")
    kw = {"method": "ray", "min_mm": 1.0, "max_mm": 10.0, "return_report": True}
    a, ra = cartilage_thickness(fem_cart, fem_bone, engine="exact", **kw)
    b, rb = cartilage_thickness(fem_cart, fem_bone, engine="embree", **kw)
    close = np.abs(a - b) <= 1e-4
    assert close.mean() >= 0.999, np.abs(a - b).max()
    assert len(np.setxor1d(ra.ray_fallback, rb.ray_fallback)) <= 0.001 * len(a)
