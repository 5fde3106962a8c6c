"""Tests of pfdea.registration: Kabsch landmark fit, ICP (Open3D) and the App. D MR-to-CT match.

Independent references: scipy's Rotation.align_vectors (a second Kabsch implementation), known
ground-truth motions, exact point-to-triangle distances of trimesh.
"""
import doctest

import numpy as np
import pytest
import trimesh
from conftest import random_rigid
from scipy.spatial.transform import Rotation

from pfdea import frames, registration
from pfdea.bench.kinematics import load_real_patella, patella_case
from pfdea.errors import InputError
from pfdea.registration import (
    MAX_MEAN_ERROR_MM,
    Registration,
    RegistrationWarning,
    icp,
    landmark_transform,
    match_mr_to_ct,
    surface_distances,
)


def ellipsoid():
    m = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    m.vertices *= [24.0, 16.0, 10.0]
    return m


# ------------------------------------------------------------------------- landmarks
def test_landmark_transform_recovers_random_rigid_motion():
    rng = np.random.default_rng(20)
    for _ in range(10):
        src = rng.uniform(-30, 30, (7, 3))
        T = random_rigid(rng)
        est, rms = landmark_transform(src, frames.apply(T, src), return_rms=True)
        np.testing.assert_allclose(est, T, atol=1e-9)
        assert rms < 1e-9


def test_landmark_transform_with_noise_matches_scipy():
    rng = np.random.default_rng(21)
    src = rng.uniform(-30, 30, (6, 3))
    T = random_rigid(rng)
    dst = frames.apply(T, src) + rng.normal(0, 1.0, src.shape)
    est = landmark_transform(src, dst)
    ref, _ = Rotation.align_vectors(dst - dst.mean(0), src - src.mean(0))
    np.testing.assert_allclose(est[:3, :3], ref.as_matrix(), atol=1e-9)
    np.testing.assert_allclose(est[:3, 3], dst.mean(0) - ref.as_matrix() @ src.mean(0), atol=1e-9)


def test_landmark_transform_refuses_to_reflect_a_mirrored_set():
    rng = np.random.default_rng(22)
    src = rng.uniform(-30, 30, (8, 3))
    mirrored = src * [-1.0, 1.0, 1.0]
    T, rms = landmark_transform(src, mirrored, return_rms=True)
    assert frames.is_rigid(T) and np.linalg.det(T[:3, :3]) == pytest.approx(1.0)
    # the mirror (det -1) would fit exactly; the proper rotation cannot
    assert rms > 1.0
    # and no other rotation does better (scipy's best proper rotation has the same residual)
    ref, _ = Rotation.align_vectors(mirrored - mirrored.mean(0), src - src.mean(0))
    np.testing.assert_allclose(T[:3, :3], ref.as_matrix(), atol=1e-9)


@pytest.mark.parametrize("src, dst, message", [
    (np.zeros((2, 3)), np.zeros((2, 3)), "at least 3"),
    ([[0, 0, 0], [1, 1, 1.0], [2, 2, 2], [3, 3, 3]], np.eye(4)[:, :3] * 5, "collinear"),
    (np.eye(3) * 5, np.c_[np.eye(3) * 5, np.ones(3)], "expected \\(N, 3\\)"),
    (np.r_[np.eye(3), [[1.0, 1, 1]]] * 5, np.eye(3) * 5, "paired row by row"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, np.inf]], np.eye(3), "NaN or inf"),
])
def test_landmark_transform_bad_input(src, dst, message):
    with pytest.raises(InputError, match=message):
        landmark_transform(src, dst)


# ------------------------------------------------------------------------- ICP
@pytest.mark.parametrize("method", ["point_to_plane", "point_to_point"])
def test_icp_recovers_small_motion_of_ellipsoid(method):
    fixed = ellipsoid()
    T = frames.rotation([1.0, 2.0, 0.5], 5.0)
    T[:3, 3] = [1.0, -0.5, 0.8]
    moving = fixed.copy().apply_transform(np.linalg.inv(T))
    reg = icp(moving, fixed, method=method, n_samples=6000, max_dist_mm=3.0)
    assert isinstance(reg, Registration) and reg.n_points == 6000
    # point-to-point pairs unrelated random samples of the two surfaces: slower and biased by
    # the sample spacing (~0.8 mm), hence the looser bound
    tol_deg, tol_mm = (0.05, 0.05) if method == "point_to_plane" else (0.3, 0.15)
    assert frames.rotation_angle_deg(np.linalg.inv(T) @ reg.transform) < tol_deg
    assert np.linalg.norm(reg.transform[:3, 3] - T[:3, 3]) < tol_mm
    assert reg.fitness > 0.99 and reg.mean_error_mm < 0.05 and reg.rms_error_mm >= reg.mean_error_mm


def test_icp_point_arrays_estimates_normals_and_is_deterministic():
    fixed = ellipsoid()
    pts_fixed = trimesh.sample.sample_surface(fixed, 8000, seed=1)[0]
    T = frames.rotation("z", 3.0)
    T[:3, 3] = [0.5, 0.5, 0.0]
    pts_moving = frames.apply(np.linalg.inv(T), trimesh.sample.sample_surface(fixed, 4000, seed=2)[0])
    a = icp(pts_moving, pts_fixed)
    b = icp(pts_moving, pts_fixed)
    np.testing.assert_array_equal(a.transform, b.transform)
    assert frames.rotation_angle_deg(np.linalg.inv(T) @ a.transform) < 0.1
    assert np.linalg.norm(a.transform[:3, 3] - T[:3, 3]) < 0.1


def test_surface_distances_exact_on_a_box():
    box = trimesh.creation.box(extents=[10.0, 20.0, 30.0])
    d = surface_distances([[0, 0, 20.0], [8.0, 0, 0], [0, 0, 0], [6.0, 11.0, 0]], box)
    np.testing.assert_allclose(d, [5.0, 3.0, 5.0, np.hypot(1.0, 1.0)], atol=1e-9)


@pytest.mark.parametrize("kwargs, message", [
    ({"init": np.diag([1.0, 1, -1, 1])}, "icp\\(init\\).*reflection"),
    ({"method": "plane"}, "point_to_plane"),
    ({"max_dist_mm": -1.0}, "positive number"),
    ({"n_samples": 0}, "positive integer"),
    ({"init": frames.from_rt(np.eye(3), [500.0, 0, 0])}, "no moving point lies within"),
])
def test_icp_bad_input(kwargs, message):
    with pytest.raises(InputError, match=message):
        icp(ellipsoid(), ellipsoid(), **kwargs)


def test_icp_and_match_bad_models():
    with pytest.raises(InputError, match="icp\\(fixed\\): mesh has no faces"):
        icp(ellipsoid(), trimesh.Trimesh())
    with pytest.raises(InputError, match="icp\\(moving\\).*\\(N, 3\\)"):
        icp(np.zeros((10, 2)), ellipsoid())
    with pytest.raises(InputError, match="share 2 names"):
        match_mr_to_ct(ellipsoid(), ellipsoid(), {"a": [0, 0, 0], "b": [1, 0, 0]},
                       {"a": [0, 0, 0], "b": [1, 0, 0], "c": [0, 1, 0]})
    with pytest.raises(InputError, match="expected a trimesh.Trimesh"):
        match_mr_to_ct(np.zeros((5, 3)), ellipsoid(), np.eye(3), np.eye(3))


# ------------------------------------------------------------------------- real patella (App. D)
@pytest.mark.slow
def test_match_mr_to_ct_real_patella():
    """A known 4 degree / 3 mm motion of the Lenhart patella is recovered from a 1 mm-noisy
    6-landmark start to within 0.1 mm and 0.2 degrees, with 0.1 mm noise on a differently
    triangulated fixed (CT) surface."""
    mr = load_real_patella()
    assert 20 < mr.extents.max() < 80  # mm
    case = patella_case(mr, rotation_deg=4.0, translation_mm=3.0, surface_noise_mm=0.1,
                        landmark_noise_mm=1.0, seed=23)
    T_true, ct = case["T_ct_mr"], case["ct"]
    assert frames.rotation_angle_deg(T_true) == pytest.approx(4.0)
    assert np.linalg.norm(T_true[:3, 3]) == pytest.approx(3.0)
    assert len(ct.faces) != len(mr.faces)  # a different triangulation

    lm_mr, lm_ct = (np.array(list(case[k].values())) for k in ("landmarks_mr", "landmarks_ct"))
    init = landmark_transform(lm_mr, lm_ct)
    reg = match_mr_to_ct(mr, ct, case["landmarks_mr"], case["landmarks_ct"])

    def errors(T):
        disp = np.linalg.norm(frames.apply(T, mr.vertices) - frames.apply(T_true, mr.vertices), axis=1)
        return np.sqrt(np.mean(disp**2)), frames.rotation_angle_deg(np.linalg.inv(T_true) @ T)

    init_mm, init_deg = errors(init)
    reg_mm, reg_deg = errors(reg.transform)
    print(f"landmark start: {init_mm:.3f} mm RMS, {init_deg:.3f} deg; "
          f"ICP: {reg_mm:.4f} mm RMS, {reg_deg:.4f} deg; mean/RMS surface error "
          f"{reg.mean_error_mm:.4f}/{reg.rms_error_mm:.4f} mm, fitness {reg.fitness:.4f}")
    assert init_mm > 0.3  # the start really is off
    assert reg_mm < 0.1 and reg_deg < 0.2
    # surface errors: those of the true pose (the noise only), independently evaluated
    sample = trimesh.sample.sample_surface(mr, 20000, seed=0)[0]
    true_err = surface_distances(frames.apply(T_true, sample), ct).mean()
    assert reg.mean_error_mm == pytest.approx(true_err, abs=0.01)
    assert 0.03 < reg.mean_error_mm < 0.1 and reg.fitness > 0.99


# ------------------------------------------------------------------------- plausibility
def test_icp_between_unrelated_shapes_is_flagged_whatever_its_fitness():
    """A box matched onto an ellipsoid with a generous max_dist_mm: fitness 1.00, mean error ~9 mm."""
    box = trimesh.creation.box(extents=(30.0, 60.0, 20.0))
    with pytest.warns(RegistrationWarning, match=r"implausible registration: mean surface error .* exceeds "
                                                 r"max_mean_error_mm=2 mm \(fitness 1\.00"):
        reg = icp(box, ellipsoid(), max_dist_mm=30.0, n_samples=1500, max_iter=40)
    assert reg.fitness > 0.99 and not reg.plausible and reg.max_mean_error_mm == MAX_MEAN_ERROR_MM == 2.0
    assert reg.warnings and "implausible" in reg.warnings[0]
    # the error it is judged by is the point-to-surface distance of the moved samples (checked with
    # pfdea's own exact closest-point code, a second implementation)
    from pfdea.thickness import closest_point_on_surface
    moved = frames.apply(reg.transform, trimesh.sample.sample_surface(box, 1500, seed=0)[0])
    independent = closest_point_on_surface(ellipsoid(), moved)[1].mean()
    assert reg.mean_error_mm == pytest.approx(independent, rel=1e-6) and reg.mean_error_mm > 5.0
    # the threshold is a parameter, stated in the result
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error", RegistrationWarning)
        lenient = icp(box, ellipsoid(), max_dist_mm=30.0, n_samples=1500, max_iter=40, max_mean_error_mm=np.inf)
        assert lenient.plausible and lenient.warnings == () and lenient.max_mean_error_mm == np.inf
        # a genuine match of the same shape is plausible at the default
        T = frames.rotation("z", 3.0)
        good = icp(ellipsoid().apply_transform(np.linalg.inv(T)), ellipsoid(), n_samples=1500)
    assert good.plausible and good.mean_error_mm < 0.2 and good.warnings == ()
    with pytest.raises(InputError, match="max_mean_error_mm"):
        icp(box, ellipsoid(), max_mean_error_mm=0.0)
    with pytest.warns(RegistrationWarning):  # match_mr_to_ct passes the threshold on
        r = match_mr_to_ct(ellipsoid(), ellipsoid(), np.eye(3) * 10, np.eye(3) * 10, n_samples=1000,
                           max_mean_error_mm=1e-6)
    assert not r.plausible and r.max_mean_error_mm == 1e-6


def test_docstring_examples_run():
    result = doctest.testmod(registration, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 8 and result.failed == 0
