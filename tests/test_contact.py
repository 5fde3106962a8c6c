"""Contact solve: analytic verification (sphere on layer, cylinder in groove, flat on flat), an
independent ray tracer (trimesh), the stress laws, the real Lenhart knee and bad inputs."""
import numpy as np
import pytest
import trimesh
from trimesh.ray.ray_triangle import RayMeshIntersector

from pfdea import bench
from pfdea.contact import LOG_LAW_LIMIT, Cartilage, Material, solve
from pfdea.errors import InputError

K = Material().K  # (1 - 0.42) / (1.42 * 0.16) = 2.5528...


def rel_errors(method, edge, case):
    patella, femur, ref = case(edge)
    res = solve(patella, femur, Material(), method=method)
    return {k: abs(getattr(res, k) / ref[k] - 1.0) for k in ("peak_mpa", "force_n", "area_mm2")}


@pytest.fixture(scope="module")
def sphere_errors():
    return {(m, e): rel_errors(m, e, bench.sphere_on_layer) for m in ("ray", "seed") for e in (1.0, 0.5)}


def test_material_constant_matches_hand_value():
    # independent arithmetic of K = (1 - nu) E / ((1 + nu)(1 - 2 nu)) for E = 1, nu = 0.42 and 0.45
    assert Material().K == pytest.approx(0.58 / (1.42 * 0.16), rel=1e-14)
    assert Material(E=4.0, nu=0.45).K == pytest.approx(4 * 0.55 / (1.45 * 0.1), rel=1e-14)


def test_sphere_reference_small_depth_limit():
    ref = bench.sphere_reference(40.0, 1e-3, K=1.0, h=1.0)
    assert ref["force_n"] == pytest.approx(np.pi * 40.0 * 1e-6, rel=1e-4)
    assert ref["area_mm2"] == pytest.approx(2 * np.pi * 40.0 * 1e-3)


def test_sphere_on_layer_ray_within_one_percent_at_half_mm(sphere_errors):
    err = sphere_errors[("ray", 0.5)]
    assert err["peak_mpa"] < 0.01 and err["force_n"] < 0.01 and err["area_mm2"] < 0.01, err


@pytest.mark.parametrize("method", ["ray", "seed"])
def test_sphere_on_layer_errors_fall_with_refinement(sphere_errors, method):
    coarse, fine = sphere_errors[(method, 1.0)], sphere_errors[(method, 0.5)]
    for key in ("force_n", "area_mm2"):
        assert fine[key] < coarse[key], (key, coarse, fine)
    assert fine["peak_mpa"] < 0.01


def test_sphere_on_layer_seed_method_is_close(sphere_errors):
    err = sphere_errors[("seed", 0.5)]
    assert err["force_n"] < 0.05 and err["peak_mpa"] < 0.01 and err["area_mm2"] < 0.15, err


@pytest.mark.parametrize("method, tol", [("ray", 0.01), ("seed", 0.05)])
def test_cylinder_in_groove(method, tol):
    coarse = rel_errors(method, 1.0, bench.cylinder_in_groove)
    fine = rel_errors(method, 0.5, bench.cylinder_in_groove)
    assert fine["force_n"] < tol and fine["peak_mpa"] < tol, fine
    assert fine["force_n"] < coarse["force_n"]


@pytest.mark.parametrize("method", ["ray", "seed"])
def test_flat_on_flat_is_uniform(method):
    patella, femur = bench.flat_on_flat(1.0, depth_mm=0.5)
    res = solve(patella, femur, Material(), method=method)
    assert res.in_contact.all()
    np.testing.assert_allclose(res.depth, 0.5, rtol=1e-9)
    np.testing.assert_allclose(res.stress, K * 0.5 / 4.0, rtol=1e-9)
    assert res.area_mm2 == pytest.approx(100.0)
    assert res.force_n == pytest.approx(K * 0.5 / 4.0 * 100.0)
    np.testing.assert_allclose(res.force_vector, [0.0, 0.0, res.force_n], atol=1e-9)  # pushed away from the femur: +z


def test_thickness_is_taken_at_the_partner_face():
    # femoral thickness varies with x: h = 2 + (1 + x/10) at the face each patellar ray hits
    patella, femur = bench.flat_on_flat(1.0, femur_thickness=lambda c: 1.0 + c[:, 0] / 10.0 + 0.6)
    res = solve(patella, femur, Material())
    hit_x = femur.centers[res.partner, 0]
    np.testing.assert_allclose(res.h, 2.0 + femur.thickness[res.partner])
    # the partner contains the ray's foot: its centre is within one femoral edge of the patellar centre
    assert np.abs(hit_x - patella.centers[:, 0]).max() < 0.83
    np.testing.assert_allclose(res.stress, K * 0.5 / res.h)


def test_ray_method_matches_trimesh_ray_intersector():
    patella, femur, _ = bench.sphere_on_layer(1.0, depth_mm=1.5)
    res = solve(patella, femur, Material())
    expected = bench.trimesh_depth(RayMeshIntersector(femur.surface), patella, femur.normals)
    np.testing.assert_allclose(res.depth, expected, atol=1e-9)


def test_no_overlap_gives_a_valid_zero_result():
    patella, femur, _ = bench.sphere_on_layer(1.0)
    T = np.eye(4)
    T[2, 3] = 3.0  # lift the sphere 2 mm clear of the layer
    for method in ("ray", "seed"):
        res = solve(patella.transformed(T), femur, Material(), method=method)
        assert res.area_mm2 == 0.0 and res.force_n == 0.0 and res.n_over_thickness == 0
        assert not res.in_contact.any() and (res.partner == -1).all() and res.peak_mpa == 0.0
        assert np.isfinite(res.stress).all() and np.isfinite(res.h).all()


def test_depth_beyond_thickness_is_flagged_and_finite():
    patella, femur = bench.flat_on_flat(2.0, depth_mm=5.0)  # h = 4 mm < d = 5 mm
    lin = solve(patella, femur, Material())
    assert lin.n_over_thickness == patella.n_faces and (lin.faces_over_thickness == np.arange(patella.n_faces)).all()
    np.testing.assert_allclose(lin.stress, K * 5.0 / 4.0)
    log = solve(patella, femur, Material(law="log"))
    assert np.isfinite(log.stress).all() and log.n_over_thickness == patella.n_faces
    lim = LOG_LAW_LIMIT
    np.testing.assert_allclose(log.stress, -K * np.log(1 - lim) + K / (1 - lim) * (5.0 / 4.0 - lim))


def test_log_law_values_continuity_and_monotonicity():
    m = Material(law="log")
    ratio = np.linspace(0.0, 2.0, 2001)
    p = m.stress(ratio * 3.0, np.full_like(ratio, 3.0))
    below = ratio < LOG_LAW_LIMIT
    np.testing.assert_allclose(p[below], -K * np.log(1 - ratio[below]), rtol=1e-12)
    assert np.isfinite(p).all() and (np.diff(p) > 0).all()
    eps = 1e-9
    lo, hi = m.stress([3 * (LOG_LAW_LIMIT - eps), 3 * (LOG_LAW_LIMIT + eps)], [3.0, 3.0])
    assert hi - lo < 1e-4  # continuous at the switch
    # small strains: log law agrees with the linear law to first order
    assert m.stress([0.003], [3.0])[0] == pytest.approx(Material().stress([0.003], [3.0])[0], rel=1e-3)


def test_posed_copies_share_thickness_and_keep_geometry():
    patella, _, _ = bench.sphere_on_layer(1.0)
    T = trimesh.transformations.rotation_matrix(0.3, [1, 2, 3], point=[1, 0, 2])
    posed = patella.transformed(T)
    np.testing.assert_allclose(posed.centers, posed.surface.triangles_center, atol=1e-12)
    np.testing.assert_allclose(posed.normals, posed.surface.face_normals, atol=1e-12)
    np.testing.assert_allclose(posed.areas, patella.areas)
    assert posed.thickness is patella.thickness
    back = posed.transformed(np.linalg.inv(T))
    np.testing.assert_allclose(back.centers, patella.centers, atol=1e-12)


# ------------------------------------------------------------------------------------------------
# real anatomy
@pytest.fixture(scope="module")
def lenhart():
    knee = bench.lenhart_knee()
    if knee is None:
        pytest.skip("Lenhart 2015 knee geometry not present")
    return knee


def _shift(T, dx=0.0, dy=0.0, dz=0.0):
    S = np.eye(4)
    S[:3, 3] = [dx, dy, dz]
    return S @ T


def test_lenhart_thickness_is_plausible(lenhart):
    patella, femur, _ = lenhart
    assert patella.n_faces == 6052 and femur.n_faces == 29782
    assert 1.8 < patella.thickness.mean() < 2.4          # the geometry notes: about 2.1 mm
    assert 1.5 < femur.thickness.mean() < 3.0


def test_lenhart_touch_pose(lenhart):
    patella, femur, _ = lenhart
    apart = _shift(np.eye(4), dx=bench.LENHART_TOUCH_TX_MM + 0.01)
    touching = _shift(np.eye(4), dx=bench.LENHART_TOUCH_TX_MM - 0.05)
    assert solve(patella.transformed(apart), femur, Material()).area_mm2 == 0.0
    assert solve(patella.transformed(touching), femur, Material()).area_mm2 > 0.0


@pytest.mark.parametrize("method", ["ray", "seed"])
def test_lenhart_native_and_translated_poses_are_sane(lenhart, method):
    patella, femur, T = lenhart
    forces = []
    for dx in (0.0, -0.5, -1.0):
        for dy, dz in ((0.0, 0.0), (1.0, 0.0), (0.0, -1.0)):
            res = solve(patella.transformed(_shift(T, dx, dy, dz)), femur, Material(), method=method)
            for arr in (res.depth, res.stress, res.h):
                assert np.isfinite(arr).all()
            assert 0.0 < res.area_mm2 < 0.5 * patella.areas.sum()
            # seed: hole-filled faces may carry zero depth (documented); ray springs are all > 0
            assert (res.depth[res.in_contact] > (0 if method == "ray" else -1e-12)).all()
            assert res.depth.max() < 3.0
            assert (res.h[res.in_contact] >= 2.0).all()   # both thickness clamps are >= 1 mm
            assert res.peak_mpa < 3 * K
            assert res.force_vector[0] > 0.5 * res.force_n      # the femur pushes the patella anteriorly (+x)
            if (dy, dz) == (0.0, 0.0):
                forces.append(res.force_n)
    assert forces[0] < forces[1] < forces[2]                 # deeper into the trochlea, more force


def test_lenhart_methods_agree_roughly(lenhart):
    patella, femur, T = lenhart
    posed = patella.transformed(_shift(T, dx=-0.5))
    ray = solve(posed, femur, Material(), method="ray")
    seed = solve(posed, femur, Material(), method="seed")
    assert seed.area_mm2 == pytest.approx(ray.area_mm2, rel=0.35)
    assert seed.force_n == pytest.approx(ray.force_n, rel=0.35)
    both = ray.in_contact & seed.in_contact
    assert both.sum() > 0.6 * ray.in_contact.sum()


# ------------------------------------------------------------------------------------------------
# bad inputs
def _sheet():
    return trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2]])


@pytest.mark.parametrize("surface, thickness, match", [
    ("not a mesh", [1.0, 1.0], "trimesh"),
    (_sheet(), [1.0], "shape"),
    (_sheet(), [1.0, np.nan], "NaN"),
    (_sheet(), [1.0, -2.0], "> 0"),
    (_sheet(), [1.0, 0.0], "> 0"),
    (trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], [[0, 1, 2], [0, 1, 3]], process=False),
     [1.0, 1.0], "zero area"),
    (trimesh.Trimesh(np.zeros((0, 3)), np.zeros((0, 3), int)), [], "no faces"),
])
def test_cartilage_rejects_bad_input(surface, thickness, match):
    with pytest.raises(InputError, match=match):
        Cartilage(surface, thickness)


@pytest.mark.parametrize("T, match", [
    (np.diag([2.0, 2.0, 2.0, 1.0]), "orthonormal"),
    (np.diag([1.0, 1.0, -1.0, 1.0]), "reflection"),
    (np.eye(3), "shape"),
    (np.full((4, 4), np.nan), "NaN"),
])
def test_transformed_rejects_non_rigid(T, match):
    with pytest.raises(InputError, match=match):
        Cartilage(_sheet(), [1.0, 1.0]).transformed(T)


@pytest.mark.parametrize("kwargs, match", [
    ({"E": 0.0}, "E="), ({"E": -1.0}, "E="), ({"E": float("nan")}, "finite"), ({"E": "1"}, "number"),
    ({"nu": 0.5}, "nu="), ({"nu": 0.0}, "nu="), ({"nu": -0.1}, "nu="), ({"law": "cubic"}, "law="),
])
def test_material_rejects_bad_input(kwargs, match):
    with pytest.raises(InputError, match=match):
        Material(**kwargs)


@pytest.mark.parametrize("change, match", [
    ({"method": "nearest"}, "method="), ({"max_depth_mm": 0.0}, "max_depth_mm"),
    ({"max_depth_mm": float("inf")}, "max_depth_mm"), ({"max_depth_mm": "10"}, "max_depth_mm"),
    ({"patella": "x"}, "patella"), ({"femur": None}, "femur"), ({"material": 1.0}, "material"),
])
def test_solve_rejects_bad_input(change, match):
    c = Cartilage(_sheet(), [1.0, 1.0])
    kwargs = {"patella": c, "femur": c, "material": Material(), **change}
    with pytest.raises(InputError, match=match):
        solve(**kwargs)


@pytest.mark.parametrize("method", ["ray", "seed"])
def test_grazing_surfaces_make_no_springs_unless_allowed(method):
    # A patellar layer (normal +z) overlapping a femoral plane tilted 80 degrees from anti-parallel:
    # n_p . n_f = -cos(80 deg) = -0.17 > -0.7, so the default threshold rejects every spring, while
    # a flat femur (n_p . n_f = -1) at the same place is in contact. Independent of the ray tracer.
    patella, flat_femur = bench.flat_on_flat(1.0)
    tilt = trimesh.transformations.rotation_matrix(np.radians(80.0), [1, 0, 0],
                                                   point=patella.centers.mean(axis=0) + [0, 0, 0.5])
    steep = flat_femur.transformed(tilt)
    normal_dot = patella.normals[0] @ steep.normals[0]
    assert -0.7 < normal_dot < 0
    assert solve(patella, flat_femur, Material(), method=method).in_contact.any()
    assert not solve(patella, steep, Material(), method=method).in_contact.any()
    if method == "ray":
        assert solve(patella, steep, Material(), method=method, max_normal_dot=0.0).in_contact.any()


def test_max_normal_dot_is_checked():
    patella, femur = bench.flat_on_flat(1.0)
    with pytest.raises(InputError, match="max_normal_dot"):
        solve(patella, femur, Material(), max_normal_dot=0.5)
