"""Contact solve: analytic verification (sphere on layer, cylinder in groove, flat on flat), an
independent ray tracer (trimesh), the stress laws, the real Lenhart knee and bad inputs."""
import warnings

import numpy as np
import pytest
import trimesh
from trimesh.ray.ray_triangle import RayMeshIntersector

from pfdea import testing
from pfdea.contact import LOG_LAW_LIMIT, Cartilage, ContactWarning, Material, solve
from pfdea.errors import InputError

K = Material().K  # (1 - 0.42) / (1.42 * 0.16) = 2.5528...


def rel_errors(method, edge, case):
    patella, femur, ref = case(edge)
    res = solve(patella, femur, Material(), method=method)
    return {k: abs(getattr(res, k) / ref[k] - 1.0) for k in ("peak_mpa", "force_n", "area_mm2")}


@pytest.fixture(scope="module")
def sphere_errors():
    return {(m, e): rel_errors(m, e, testing.sphere_on_layer) for m in ("ray", "seed") for e in (1.0, 0.5)}


def test_material_constant_matches_hand_value():
    # independent arithmetic of K = (1 - nu) E / ((1 + nu)(1 - 2 nu)) for E = 1, nu = 0.42 and 0.45
    assert Material().K == pytest.approx(0.58 / (1.42 * 0.16), rel=1e-14)
    assert Material(E=4.0, nu=0.45).K == pytest.approx(4 * 0.55 / (1.45 * 0.1), rel=1e-14)


def test_sphere_reference_small_depth_limit():
    ref = testing.sphere_reference(40.0, 1e-3, K=1.0, h=1.0)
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
    coarse = rel_errors(method, 1.0, testing.cylinder_in_groove)
    fine = rel_errors(method, 0.5, testing.cylinder_in_groove)
    assert fine["force_n"] < tol and fine["peak_mpa"] < tol, fine
    assert fine["force_n"] < coarse["force_n"]


@pytest.mark.parametrize("method", ["ray", "seed"])
def test_flat_on_flat_is_uniform(method):
    patella, femur = testing.flat_on_flat(1.0, depth_mm=0.5)
    res = solve(patella, femur, Material(), method=method)
    assert res.in_contact.all()
    np.testing.assert_allclose(res.depth, 0.5, rtol=1e-9)
    np.testing.assert_allclose(res.stress, K * 0.5 / 4.0, rtol=1e-9)
    assert res.area_mm2 == pytest.approx(100.0)
    assert res.force_n == pytest.approx(K * 0.5 / 4.0 * 100.0)
    np.testing.assert_allclose(res.force_vector, [0.0, 0.0, res.force_n], atol=1e-9)  # pushed away from the femur: +z


def test_thickness_is_taken_at_the_partner_face():
    # femoral thickness varies with x: h = 2 + (1 + x/10) at the face each patellar ray hits
    patella, femur = testing.flat_on_flat(1.0, femur_thickness=lambda c: 1.0 + c[:, 0] / 10.0 + 0.6)
    res = solve(patella, femur, Material())
    hit_x = femur.centers[res.partner, 0]
    np.testing.assert_allclose(res.h, 2.0 + femur.thickness[res.partner])
    # the partner contains the ray's foot: its centre is within one femoral edge of the patellar centre
    assert np.abs(hit_x - patella.centers[:, 0]).max() < 0.83
    np.testing.assert_allclose(res.stress, K * 0.5 / res.h)


def test_ray_method_matches_trimesh_ray_intersector():
    patella, femur, _ = testing.sphere_on_layer(1.0, depth_mm=1.5)
    res = solve(patella, femur, Material())
    expected = testing.trimesh_depth(RayMeshIntersector(femur.surface), patella, femur.normals)
    np.testing.assert_allclose(res.depth, expected, atol=1e-9)


def test_no_overlap_gives_a_valid_zero_result():
    patella, femur, _ = testing.sphere_on_layer(1.0)
    T = np.eye(4)
    T[2, 3] = 3.0  # lift the sphere 2 mm clear of the layer
    for method in ("ray", "seed"):
        res = solve(patella.transformed(T), femur, Material(), method=method)
        assert res.area_mm2 == 0.0 and res.force_n == 0.0 and res.n_over_thickness == 0
        assert not res.in_contact.any() and (res.partner == -1).all() and res.peak_mpa == 0.0
        assert np.isfinite(res.stress).all() and np.isfinite(res.h).all()


def test_depth_beyond_thickness_is_flagged_and_finite():
    patella, femur = testing.flat_on_flat(2.0, depth_mm=5.0)  # h = 4 mm < d = 5 mm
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
    patella, _, _ = testing.sphere_on_layer(1.0)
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
    apart = _shift(np.eye(4), dx=testing.LENHART_TOUCH_TX_MM + 0.01)
    touching = _shift(np.eye(4), dx=testing.LENHART_TOUCH_TX_MM - 0.05)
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
        Cartilage(_sheet(), [1.0, 1.0], min_area_mm2=0, min_faces=0).transformed(T)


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
    c = Cartilage(_sheet(), [1.0, 1.0], min_area_mm2=0, min_faces=0)
    kwargs = {"patella": c, "femur": c, "material": Material(), **change}
    with pytest.raises(InputError, match=match):
        solve(**kwargs)


@pytest.mark.parametrize("method", ["ray", "seed"])
def test_grazing_surfaces_make_no_springs_unless_allowed(method):
    # A patellar layer (normal +z) overlapping a femoral plane tilted 80 degrees from anti-parallel:
    # n_p . n_f = -cos(80 deg) = -0.17 > -0.7, so the default threshold rejects every spring, while
    # a flat femur (n_p . n_f = -1) at the same place is in contact. Independent of the ray tracer.
    patella, flat_femur = testing.flat_on_flat(1.0)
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
    patella, femur = testing.flat_on_flat(1.0)
    with pytest.raises(InputError, match="max_normal_dot"):
        solve(patella, femur, Material(), max_normal_dot=0.5)


# ------------------------------------------------------------------------------------------------
# hit rules: pfdea's "facing" (default) and OpenSim JAM's "first"
def _first_hit_depth(patella, femur, max_depth_mm):
    """Reference for hit_rule="first" from trimesh's own intersector: the nearest hit in (0, max]."""
    intersector = RayMeshIntersector(femur.surface)
    origins, dirs = patella.centers, -patella.normals
    loc, ray, _ = intersector.intersects_location(origins, dirs, multiple_hits=True)
    t = np.einsum("ij,ij->i", loc - origins[ray], dirs[ray])
    ok = (t > 0) & (t <= max_depth_mm)
    best = np.full(len(origins), np.inf)
    np.minimum.at(best, ray[ok], t[ok])
    return np.where(np.isfinite(best), best, 0.0)


def _with_back_facing_sheet(femur, z, half_width):
    """The femoral layer plus a sheet at height ``z`` with the patella's own normal (-z): seen from the
    patella it faces away (n_p . n_f = +1)."""
    sq = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]) * [half_width, half_width, 0] + [0, 0, z]
    sheet = trimesh.Trimesh(sq, [[0, 2, 1], [0, 3, 2]], process=False)
    assert (sheet.face_normals[:, 2] < -0.99).all()
    merged = trimesh.util.concatenate([femur.surface, sheet])
    return Cartilage(merged, np.r_[femur.thickness, [2.0, 2.0]], name="femur + back-facing sheet")


def test_hit_rule_default_is_facing():
    patella, femur = testing.flat_on_flat(1.0, depth_mm=0.5)
    a = solve(patella, femur, Material())
    b = solve(patella, femur, Material(), hit_rule="facing")
    assert a.hit_rule == b.hit_rule == "facing"
    np.testing.assert_array_equal(a.depth, b.depth)


def test_hit_rule_first_takes_a_back_facing_hit_facing_passes_it():
    # flat patella (normal -z) at z = -0.6, femoral layer at z = 0 (normal +z, facing it) and a sheet
    # at z = -0.4 facing away (normal -z): the patella's rays (+z) cross the sheet at t = 0.2 mm
    # before they reach the layer at t = 0.6 mm.
    patella, femur = testing.flat_on_flat(1.0, depth_mm=0.6)
    both = _with_back_facing_sheet(femur, z=-0.4, half_width=3.0)
    sheet_faces = np.arange(femur.n_faces, both.n_faces)
    assert (patella.normals @ both.normals[sheet_faces].T > 0.99).all()  # it faces away from the patella
    facing = solve(patella, both, Material())
    first = solve(patella, both, Material(), hit_rule="first")
    np.testing.assert_allclose(facing.depth, 0.6, rtol=1e-12)             # passed through the sheet
    under = (np.abs(patella.centers[:, :2]) < 3.0).all(axis=1)
    assert under.any() and (~under).any()
    np.testing.assert_allclose(first.depth[under], 0.2, rtol=1e-9)        # stopped at the sheet
    np.testing.assert_allclose(first.depth[~under], 0.6, rtol=1e-12)
    assert np.isin(first.partner[under], sheet_faces).all()
    np.testing.assert_allclose(first.depth, _first_hit_depth(patella, both, 10.0), atol=1e-9)
    assert first.hit_rule == "first" and first.in_contact.all()


def test_hit_rule_first_keeps_grazing_hits():
    # the 80-degree femoral plane: rejected by the facing rule, kept by JAM's rule at the ray's
    # exact distance to the plane (t = m . (q - o) / (m . u), q a point of the plane, m its normal).
    patella, flat_femur = testing.flat_on_flat(1.0)
    centre = patella.centers.mean(axis=0) + [0, 0, 0.5]
    tilt = trimesh.transformations.rotation_matrix(np.radians(80.0), [1, 0, 0], point=centre)
    steep = flat_femur.transformed(tilt)
    assert not solve(patella, steep, Material()).in_contact.any()
    first = solve(patella, steep, Material(), hit_rule="first", max_depth_mm=20.0)
    m, u = steep.normals[0], -patella.normals[0]
    t = (centre - patella.centers) @ m / (m @ u)
    expected = np.where((t > 0) & (t <= 20.0), t, 0.0)
    np.testing.assert_allclose(first.depth, _first_hit_depth(patella, steep, 20.0), atol=1e-9)
    covered = first.in_contact
    assert covered.sum() > 10
    np.testing.assert_allclose(first.depth[covered], expected[covered], atol=1e-9)


@pytest.mark.parametrize("change, match", [
    ({"hit_rule": "nearest"}, "hit_rule="), ({"hit_rule": "first", "method": "seed"}, "method='ray'"),
])
def test_hit_rule_is_checked(change, match):
    patella, femur = testing.flat_on_flat(2.0)
    with pytest.raises(InputError, match=match):
        solve(patella, femur, Material(), **change)


def test_lenhart_hit_rule_first_matches_trimesh_and_differs_from_facing_only_where_it_should(lenhart):
    patella, femur, T = lenhart
    posed = patella.transformed(_shift(T, dx=-0.5))
    first = solve(posed, femur, Material(), hit_rule="first", max_depth_mm=20.0)
    np.testing.assert_allclose(first.depth, _first_hit_depth(posed, femur, 20.0), atol=1e-9)
    facing = solve(posed, femur, Material(), max_depth_mm=20.0)
    assert first.in_contact.sum() >= facing.in_contact.sum() > 100
    # where both rules find a spring on the same triangle they agree exactly; every other difference
    # is a hit the facing rule refuses: back-facing or grazing (n_p . n_f >= -0.7)
    same = facing.in_contact & first.in_contact & (facing.partner == first.partner)
    np.testing.assert_array_equal(facing.depth[same], first.depth[same])
    differ = first.in_contact & ~same
    dots = np.einsum("ij,ij->i", posed.normals[differ], femur.normals[first.partner[differ]])
    assert (dots >= -0.7).all()
    assert not (facing.in_contact & ~first.in_contact).any()


# ------------------------------------------------------------------------------------------------
# springs deeper than the search depth are reported, not silently dropped
@pytest.mark.parametrize("method, rule", [("ray", "facing"), ("ray", "first"), ("seed", "facing")])
def test_springs_beyond_the_search_depth_are_reported(method, rule):
    patella, femur = testing.flat_on_flat(1.0, depth_mm=12.0)     # 12 mm overlap, 10 mm search
    with pytest.warns(UserWarning, match="deeper than max_depth_mm=10"):
        res = solve(patella, femur, Material(), method=method, hit_rule=rule)
    assert res.n_beyond_search == patella.n_faces and res.beyond_search.all()
    assert (res.faces_beyond_search == np.arange(patella.n_faces)).all()
    assert res.area_mm2 == 0.0 and res.max_depth_mm == 10.0
    assert len(res.warnings) == 1 and "beyond_search" in res.warnings[0]
    # searching deep enough finds them all, with their true depth, and warns of nothing
    import warnings as _w
    with _w.catch_warnings():
        _w.simplefilter("error")
        deep = solve(patella, femur, Material(), method=method, hit_rule=rule, max_depth_mm=15.0)
    assert deep.in_contact.all() and deep.n_beyond_search == 0 and deep.warnings == ()
    np.testing.assert_allclose(deep.depth, 12.0, rtol=1e-9)


def test_springs_lost_below_the_search_depth_are_the_ones_reported():
    # issue 14: springs deeper than max_depth_mm vanished without a word
    patella, femur, _ = testing.sphere_on_layer(1.0, depth_mm=3.0)
    shallow = solve(patella, femur, Material())
    T = np.eye(4)
    T[2, 3] = -9.0                                                # 12 mm into the layer
    with pytest.warns(UserWarning, match="max_depth_mm"):
        deep = solve(patella.transformed(T), femur, Material())
    assert shallow.n_beyond_search == 0
    assert deep.n_beyond_search > 0
    # the radial ray from a point at distance r from the axis meets the plane after
    # t = R - (R - 12) R / sqrt(R^2 - r^2) (sphere of radius R = 40 with its lowest point 12 mm deep):
    # the faces reported are those with 10 < t (within a face's sag), the springs kept have t <= 10
    R = 40.0
    r2 = (deep.centers[:, :2] ** 2).sum(axis=1)
    t = R - (R - 12.0) * R / np.sqrt(R * R - r2)
    assert (t[deep.beyond_search] > 10.0 - 0.01).all() and (t[deep.in_contact] <= 10.0 + 0.01).all()
    assert (deep.depth <= 10.0).all()
    # searching deeper finds exactly the reported springs
    deeper = solve(patella.transformed(T), femur, Material(), max_depth_mm=13.0)
    np.testing.assert_array_equal(deeper.in_contact, deep.in_contact | deep.beyond_search)
    assert deeper.force_n > 1.5 * deep.force_n


def test_far_partners_are_not_reported():
    # 25 mm into the layer: beyond BEYOND_SEARCH_FACTOR * max_depth_mm, nothing is looked for there
    from pfdea.contact import BEYOND_SEARCH_FACTOR

    assert BEYOND_SEARCH_FACTOR == 2.0
    patella, femur = testing.flat_on_flat(1.0, depth_mm=25.0)
    with pytest.warns(ContactWarning, match="pushed through each other"):     # issue 27: zero is not silent
        res = solve(patella, femur, Material())
    assert res.n_beyond_search == 0 and res.area_mm2 == 0.0
    assert res.status == "interpenetrating" and res.gap_mm == pytest.approx(-25.0, abs=1e-6)


@pytest.mark.parametrize("rule, max_depth", [("facing", 10.0), ("first", 20.0)])
def test_lenhart_native_pose_has_nothing_beyond_the_search(lenhart, rule, max_depth):
    # the far side of the femur (30-55 mm along some rays) is no spring and must not be reported
    patella, femur, T = lenhart
    for dx in (0.0, -1.0, -3.0):
        res = solve(patella.transformed(_shift(T, dx=dx)), femur, Material(), hit_rule=rule,
                    max_depth_mm=max_depth)
        assert res.n_beyond_search == 0 and res.in_contact.sum() > 100


def test_per_face_arrays_are_built_when_read_and_equal_the_springs(lenhart):
    # solve keeps its sparse springs and builds each per-face array on first access (issue 29): the
    # arrays, a pickled copy and a result built eagerly from them must all say the same
    import dataclasses
    import pickle

    from pfdea.contact import ContactResult

    patella, femur, T = lenhart
    res = solve(patella.transformed(_shift(T, dx=-2.0)), femur, Material())
    lazy = ("depth", "stress", "in_contact", "partner", "h", "over_thickness")
    assert not set(lazy) & set(vars(res))                                  # nothing built yet
    peak = res.peak_mpa                                                    # from the springs
    copy = pickle.loads(pickle.dumps(res))
    rows = np.flatnonzero(res.in_contact)
    assert len(rows) > 500 and res.stress.max() == peak
    assert set(lazy) & set(vars(res)) == {"in_contact", "stress"}            # only what was read
    assert (res.depth[rows] > 0).all() and not res.depth[~res.in_contact].any()
    assert (res.partner[rows] >= 0).all() and (res.partner[~res.in_contact] == -1).all()
    np.testing.assert_array_equal(res.h[rows], patella.thickness[rows] + femur.thickness[res.partner[rows]])
    np.testing.assert_array_equal(res.stress, Material().stress(res.depth, res.h))
    np.testing.assert_array_equal(res.over_thickness, res.in_contact & (res.depth >= res.h))
    eager = ContactResult(**{f.name: getattr(res, f.name) for f in dataclasses.fields(res) if f.init})
    for name in lazy + ("beyond_search",):
        np.testing.assert_array_equal(getattr(copy, name), getattr(res, name), err_msg=name)
    for name in ("area_mm2", "force_n", "n_over_thickness", "n_beyond_search", "peak_mpa"):
        assert getattr(eager, name) == getattr(res, name) == getattr(copy, name), name
    with pytest.raises(AttributeError, match="no attribute 'not_a_field'"):
        res.not_a_field  # noqa: B018


def test_zero_contact_status_with_the_cached_tree_equals_a_fresh_tree(lenhart):
    # a pose without springs is classified from the nearest femoral centre; the femur's tree is built
    # once in its root frame (issue 29), also for a posed femur: the same answer as a tree of the posed centres
    from scipy.spatial import cKDTree

    patella, femur, T = lenhart
    X = np.eye(4)
    X[:3, :3] = trimesh.transformations.rotation_matrix(0.7, [1.0, 2.0, 3.0])[:3, :3]
    X[:3, 3] = [5.0, -3.0, 12.0]
    for dx, status in ((3.0, "separated"), (-40.0, "interpenetrating")):
        for fem, pat in ((femur, patella.transformed(_shift(T, dx=dx))),
                         (femur.transformed(X), patella.transformed(X @ _shift(T, dx=dx)))):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ContactWarning)
                res = solve(pat, fem, Material())
            distance, nearest = cKDTree(fem.centers).query(pat.centers, k=1)
            i = int(np.argmin(distance))
            behind = np.einsum("ij,ij->i", pat.centers - fem.centers[nearest], fem.normals[nearest]).min()
            assert res.status == status and res.area_mm2 == 0.0
            assert res.gap_mm == pytest.approx(distance[i] if status == "separated" else behind, abs=1e-9)
    assert "center_tree" in femur._root.__dict__["_geometry"]
