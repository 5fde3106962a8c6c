"""The ray engines (pfdea.raycast): Embree (Open3D RaycastingScene, refined in float64) against the
exact float64 marcher, on random rays, layered surfaces, the phantom knee and the real Lenhart knee."""
import numpy as np
import pytest
import trimesh
from conftest import random_rigid

from pfdea import raycast, testing
from pfdea.contact import Cartilage, Material, solve
from pfdea.errors import InputError
from pfdea.raycast import EmbreeIndex, RayIndex

needs_embree = pytest.mark.skipif(not raycast.embree_available(), reason="open3d RaycastingScene not importable")

#: The agreement required of the two engines (issue 10): depth within DEPTH_TOL_MM on at least
#: AGREE_FRACTION of the contact faces; contact masks identical except within EDGE_TOL_MM of a
#: triangle edge (single precision may name the neighbour) or of the search depth.
DEPTH_TOL_MM = 1e-4
AGREE_FRACTION = 0.999
EDGE_TOL_MM = 1e-4


def _edge_distance(triangles, points):
    """Distance from each point to the nearest edge (segment) of its triangle."""
    best = np.full(len(points), np.inf)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        A, B = triangles[:, a], triangles[:, b]
        AB = B - A
        u = np.clip(np.einsum("ij,ij->i", points - A, AB) / np.einsum("ij,ij->i", AB, AB), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (A + u[:, None] * AB), axis=1))
    return best


def assert_engines_agree(patella, femur, **kwargs):
    """The issue-10 agreement between the Embree and the exact engine for one pose."""
    exact = solve(patella, femur, Material(), engine="exact", **kwargs)
    embree = solve(patella, femur, Material(), engine="embree", **kwargs)
    assert exact.engine == "exact" and embree.engine == "embree"
    either = exact.in_contact | embree.in_contact
    assert either.any()
    close = np.abs(exact.depth - embree.depth)[either] <= DEPTH_TOL_MM
    assert close.mean() >= AGREE_FRACTION, (close.mean(), np.abs(exact.depth - embree.depth).max())
    differ = np.flatnonzero(exact.in_contact != embree.in_contact)
    if len(differ):
        src = np.where(exact.in_contact[differ], 0, 1)
        depth = np.where(src == 0, exact.depth[differ], embree.depth[differ])
        partner = np.where(src == 0, exact.partner[differ], embree.partner[differ])
        hit = patella.centers[differ] - patella.normals[differ] * depth[:, None]
        near_edge = _edge_distance(femur.surface.triangles[partner], hit) < EDGE_TOL_MM
        near_limit = np.abs(depth - exact.max_depth_mm) < EDGE_TOL_MM
        assert (near_edge | near_limit).all(), differ[~(near_edge | near_limit)]
    np.testing.assert_array_equal(exact.beyond_search, embree.beyond_search)
    return exact, embree


# ------------------------------------------------------------------------------------------------
# the engines on their own
def _random_rays(rng, n, centre, spread):
    origins = centre + rng.uniform(-spread, spread, (n, 3))
    d = rng.standard_normal((n, 3))
    return origins, d / np.linalg.norm(d, axis=1, keepdims=True)


@needs_embree
@pytest.mark.parametrize("facing", [False, True])
def test_embree_first_hits_equal_the_exact_ones_on_random_rays(facing):
    # a closed, bumpy, moved surface: rays from inside and outside, many crossing several triangles
    rng = np.random.default_rng(3)
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=20.0)
    mesh.vertices *= 1.0 + 0.1 * np.sin(mesh.vertices[:, [0]] / 3.0)
    mesh.apply_transform(random_rigid(rng, 80.0))
    exact, embree = RayIndex.build(mesh.triangles), EmbreeIndex(mesh.vertices, mesh.faces)
    origins, dirs = _random_rays(rng, 4000, mesh.centroid, 25.0)
    max_t = rng.uniform(1.0, 60.0, len(origins))
    facing_normals = rng.standard_normal((len(origins), 3)) if facing else None
    t0, f0 = exact.first_hits(origins, dirs, max_t, facing_normals)
    t1, f1 = embree.first_hits(origins, dirs, max_t, facing_normals)
    assert np.isfinite(t0).sum() > 500
    np.testing.assert_array_equal(np.isfinite(t0), np.isfinite(t1))
    hit = np.isfinite(t0)
    np.testing.assert_allclose(t1[hit], t0[hit], rtol=0, atol=1e-9)
    assert (f1[hit] == f0[hit]).mean() > 0.999          # a different face only on a shared edge
    assert (f1[~hit] == -1).all()


@needs_embree
def test_embree_facing_filter_passes_through_several_back_facing_layers():
    # five parallel sheets, the first four facing away from the query vector: only the fifth counts
    sheets = [trimesh.Trimesh([[-5, -5, z], [5, -5, z], [5, 5, z], [-5, 5, z]],
                              [[0, 1, 2], [0, 2, 3]] if z == 4.0 else [[0, 2, 1], [0, 3, 2]])
              for z in (0.0, 1.0, 2.0, 3.0, 4.0)]
    mesh = trimesh.util.concatenate(sheets)
    origins = np.array([[0.3, 0.1, -1.0], [2.0, -3.0, -0.5]])
    dirs = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    facing = -dirs                                     # triangles with normal . dirs > 0 count
    for index in (RayIndex.build(mesh.triangles), EmbreeIndex(mesh.vertices, mesh.faces)):
        t, f = index.first_hits(origins, dirs, 10.0, facing)
        np.testing.assert_allclose(t, [5.0, 4.5], atol=1e-12)
        assert (f >= 8).all()                          # faces of the last sheet
        t, _ = index.first_hits(origins, dirs, 10.0)
        np.testing.assert_allclose(t, [1.0, 0.5], atol=1e-12)
        t, _ = index.first_hits(origins, dirs, 4.9, facing)
        assert np.isinf(t[0]) and t[1] == pytest.approx(4.5)


@needs_embree
def test_embree_hits_just_behind_the_origin_do_not_hide_the_next_hit():
    # origins 1e-7 mm past a sheet (behind them along the ray): single precision cannot tell, the
    # float64 refinement can; the next sheet is the answer
    mesh = trimesh.util.concatenate([
        trimesh.Trimesh([[-5, -5, z], [5, -5, z], [5, 5, z], [-5, 5, z]], [[0, 1, 2], [0, 2, 3]])
        for z in (30.0, 32.0)])
    origins = np.array([[0.1, 0.2, 30.0 + 1e-7], [1.0, 1.0, 30.0 - 1e-7], [1.0, -2.0, 30.0]])
    dirs = np.tile([0.0, 0.0, 1.0], (3, 1))
    for index in (RayIndex.build(mesh.triangles), EmbreeIndex(mesh.vertices, mesh.faces)):
        t, _ = index.first_hits(origins, dirs, 10.0)
        np.testing.assert_allclose(t, [2.0 - 1e-7, 1e-7, 0.0], atol=1e-9)


def test_check_engine():
    assert raycast.check_engine("exact") == "exact"
    assert raycast.check_engine(None) == raycast.default_engine()
    with pytest.raises(InputError, match="engine="):
        raycast.check_engine("optix")


def test_without_open3d_the_default_is_exact(monkeypatch):
    monkeypatch.setattr(raycast, "embree_available", lambda: False)
    assert raycast.default_engine() == "exact"
    with pytest.raises(InputError, match="open3d"):
        raycast.check_engine("embree")
    patella, femur = testing.flat_on_flat(2.0)
    res = solve(patella, femur, Material())
    assert res.engine == "exact" and res.in_contact.all()


@needs_embree
def test_default_engine_is_embree_and_its_scene_is_built_once_per_cartilage():
    assert raycast.default_engine() == "embree"
    patella, femur = testing.flat_on_flat(2.0)
    assert solve(patella, femur, Material()).engine == "embree"
    scene = femur._ray_index("embree")
    T = random_rigid(np.random.default_rng(0))
    moved = femur.transformed(T).transformed(T)
    assert moved._ray_index("embree") is scene              # shared by every posed copy
    assert solve(patella.transformed(T), femur.transformed(T), Material()).in_contact.all()
    assert femur._ray_index("embree") is scene
    other = Cartilage(femur.surface, femur.thickness)
    assert other._ray_index("embree") is not scene           # another surface, its own scene


# ------------------------------------------------------------------------------------------------
# contact: the analytic cases, the phantom and the real knee
@needs_embree
@pytest.mark.parametrize("case", ["sphere", "cylinder", "flat"])
def test_engines_agree_on_the_analytic_cases(case):
    if case == "sphere":
        patella, femur, _ = testing.sphere_on_layer(0.5)
    elif case == "cylinder":
        patella, femur, _ = testing.cylinder_in_groove(0.5)
    else:
        patella, femur = testing.flat_on_flat(0.5)
    for rule in ("facing", "first"):
        exact, embree = assert_engines_agree(patella, femur, hit_rule=rule)
        assert embree.force_n == pytest.approx(exact.force_n, rel=1e-9)


@pytest.fixture(scope="module")
def phantom(phantom_raw_2mm):
    from pfdea.aims.validation import load_specimen

    model = load_specimen(phantom_raw_2mm / "specimens" / "specimen_1")
    poses = [np.asarray(v["T_femur_patella"], float).reshape(4, 4) for v in model.info["true_poses"].values()]
    return model.patella.cartilage, model.femur.cartilage, poses


@needs_embree
@pytest.mark.parametrize("rule, max_depth", [("facing", 10.0), ("first", 20.0)])
def test_engines_agree_on_the_phantom(phantom, rule, max_depth):
    patella, femur, poses = phantom
    assert len(poses) >= 10
    n = 0
    for T in poses:
        exact, _ = assert_engines_agree(patella.transformed(T), femur, hit_rule=rule, max_depth_mm=max_depth)
        n += exact.in_contact.sum()
    assert n > 1000


@needs_embree
@pytest.mark.parametrize("rule, max_depth", [("facing", 10.0), ("first", 20.0)])
def test_engines_agree_on_the_lenhart_knee(lenhart, rule, max_depth):
    from scipy.spatial.transform import Rotation

    patella, femur, T = lenhart
    rng = np.random.default_rng(11)
    for _ in range(6):
        S = np.eye(4)
        S[:3, :3] = Rotation.from_rotvec(0.03 * rng.standard_normal(3)).as_matrix()
        S[:3, 3] = rng.uniform(-1.0, 1.0, 3) + [-1.0, 0.0, 0.0]
        exact, embree = assert_engines_agree(patella.transformed(S @ T), femur, hit_rule=rule,
                                             max_depth_mm=max_depth)
        assert exact.in_contact.sum() > 100
        assert embree.force_n == pytest.approx(exact.force_n, rel=1e-6)


@needs_embree
def test_cartilage_with_a_built_scene_pickles():
    # Dask ships Cartilage objects to workers: the Embree scene is rebuilt there from the surface
    import pickle

    patella, femur = testing.flat_on_flat(2.0, depth_mm=0.7)
    before = solve(patella, femur, Material())
    assert femur._ray_index("embree") is not None
    femur2 = pickle.loads(pickle.dumps(femur.transformed(np.eye(4))))
    after = solve(patella, femur2, Material())
    np.testing.assert_array_equal(after.depth, before.depth)
    assert femur2._ray_index("embree") is not femur._ray_index("embree")


@needs_embree
def test_single_precision_rays_stay_well_inside_the_backoff(lenhart):
    # solve casts rays built in float32 (contact.patella_rays): each must lie within a small part of
    # the index's backoff of the double-precision ray started that far behind the face centre
    from scipy.spatial.transform import Rotation

    from pfdea.contact import patella_rays

    patella, femur, T = lenhart
    index = femur.ray_index("embree")
    S = np.eye(4)
    S[:3, :3] = Rotation.from_rotvec([0.2, -0.1, 0.3]).as_matrix()
    S[:3, 3] = [30.0, -20.0, 10.0]
    # the same patella with its root frame 5 m away from the surface, posed back to the same place
    off = np.array([4000.0, -3000.0, 2500.0])
    far = Cartilage(trimesh.Trimesh(patella.surface.vertices + off, patella.surface.faces, process=False),
                    patella.thickness)
    back = np.eye(4)
    back[:3, 3] = -off
    for body, pose in ((patella, S @ T), (far, S @ T @ back)):
        posed = body.transformed(pose)
        rays = patella_rays(posed, femur).astype(float)
        n = posed.normals
        assert np.abs(rays[:, 3:] + n).max() < 1e-6                           # along -n, unit length
        assert np.abs(rays[:, :3] - (posed.centers + index.backoff * n)).max() < index.backoff / 4


def test_result_totals_equal_the_recount_from_the_face_arrays(lenhart):
    # solve computes a result's totals from its sparse springs; ContactResult's own constructor
    # counts them again from the per-face arrays: both must give the same numbers
    import dataclasses

    patella, femur, T = lenhart
    for engine in ("exact", "embree") if raycast.embree_available() else ("exact",):
        res = solve(patella.transformed(T), femur, Material(), engine=engine)
        again = dataclasses.replace(res)
        assert res.in_contact.sum() > 100 and again is not res
        for name in ("area_mm2", "force_n", "n_over_thickness", "n_beyond_search"):
            assert getattr(again, name) == getattr(res, name), name
        np.testing.assert_array_equal(again.force_vector, res.force_vector)
        assert {f.name for f in dataclasses.fields(res)} <= set(vars(res))


@needs_embree
@pytest.mark.parametrize("facing", ["against_ray", None])
def test_embree_hits_uncut_are_the_cut_hits_and_the_rays_beyond(lenhart, facing):
    # solve asks for the hits uncut and without directions (issue 29) and makes the search cut in its
    # spring rule: the cut hits must be exactly the uncut ones within max_t
    from pfdea.contact import patella_rays

    patella, femur, T = lenhart
    index = femur.ray_index("embree")
    for dx in (0.0, -4.0):                               # -4 mm: some first hits are back-facing
        pose = T.copy()
        pose[0, 3] += dx
        posed = patella.transformed(pose)
        rays = patella_rays(posed, femur)
        origins, dirs = posed.centers, -posed.normals     # femur unposed: its root frame is the common one

        def exact(rows):
            return origins[rows], dirs[rows]

        rows, t, face, d, nd = index.hits(rays, 20.0, exact, facing)
        r2, t2, f2, d2, nd2 = index.hits(rays, 20.0, exact, facing, cut=False, directions=False)
        keep = t2 <= 20.0
        assert d2 is None and len(rows) > 200
        for a, b in ((rows, r2[keep]), (t, t2[keep]), (face, f2[keep]), (nd, nd2[keep])):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(d, dirs[rows])
        assert (np.isinf(t2[~keep]) | (t2[~keep] > 20.0)).all()
