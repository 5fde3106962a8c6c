"""Tests of pfdea.frames: transforms, plane and cube fits, positioning chains, JCS angles.

Independent references: scipy.spatial.transform.Rotation (rotations, Euler decomposition),
numpy.linalg.inv, ground-truth poses of synthetic cubes and bodies.
"""
import doctest
import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pfdea import frames
from pfdea.errors import InputError
from conftest import random_rigid




# ------------------------------------------------------------------------- transforms
def test_invert_compose_apply_match_numpy():
    rng = np.random.default_rng(1)
    A, B = random_rigid(rng), random_rigid(rng)
    np.testing.assert_allclose(frames.invert(A), np.linalg.inv(A), atol=1e-12)
    np.testing.assert_allclose(frames.compose(A, B, A), A @ B @ A, atol=1e-12)
    p = rng.normal(size=(7, 3))
    np.testing.assert_allclose(frames.apply(A, p), (A @ np.c_[p, np.ones(7)].T).T[:, :3], atol=1e-12)
    np.testing.assert_allclose(frames.apply(A, p[0]), frames.apply(A, p)[0])


def test_rotation_matches_scipy_and_angle():
    axis = np.array([1.0, -2.0, 0.5])
    R = frames.rotation(axis, 37.0)[:3, :3]
    ref = Rotation.from_rotvec(np.radians(37.0) * axis / np.linalg.norm(axis)).as_matrix()
    np.testing.assert_allclose(R, ref, atol=1e-12)
    assert frames.rotation_angle_deg(frames.rotation(axis, 37.0)) == pytest.approx(37.0)
    assert frames.rotation_angle_deg(frames.rotation("y", 1e-4)) == pytest.approx(1e-4, rel=1e-6)
    assert frames.rotation_angle_deg(frames.rotation("x", 179.0)) == pytest.approx(179.0)


@pytest.mark.parametrize("T, message", [
    (np.eye(3), "shape (3, 3)"),
    (np.full((4, 4), np.nan), "NaN"),
    (np.diag([1.0, 1.0, -1.0, 1.0]), "reflection"),
    (np.diag([1.001, 1.0, 1.0, 1.0]), "not orthonormal: max |R^T R - I| = 0.002"),
    (np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]), "last row"),
    ([["a"] * 4] * 4, "T_x"),
])
def test_check_rigid_says_what_is_wrong(T, message):
    assert not frames.is_rigid(T)
    with pytest.raises(InputError, match="T_x") as err:
        frames.check_rigid(T, name="T_x")
    assert message in str(err.value)


def test_every_transform_taking_function_rejects_a_reflection():
    M = np.diag([-1.0, 1.0, 1.0, 1.0])
    for call in (lambda: frames.invert(M), lambda: frames.compose(np.eye(4), M),
                 lambda: frames.apply(M, [[0.0, 0, 0]]), lambda: frames.chain(M, np.eye(4)),
                 lambda: frames.experimental_pose(np.eye(4), M),
                 lambda: frames.joint_angles(np.eye(4), M)):
        with pytest.raises(InputError, match="reflection"):
            call()


def test_read_tfm_and_row_major(tmp_path):
    rng = np.random.default_rng(2)
    T = random_rigid(rng)
    f = tmp_path / "Patella_MRI_to_CT_Transform.tfm"
    f.write_text("\n".join(" ".join(f"{v:.17g}" for v in row) for row in T) + "\n")
    np.testing.assert_allclose(frames.read_tfm(f), T)
    stack = np.stack([T, np.eye(4), T @ T])
    np.testing.assert_allclose(frames.from_row_major(stack.reshape(3, 16)), stack)
    np.testing.assert_allclose(frames.from_row_major(T.ravel()), T)
    bad = tmp_path / "bad.tfm"
    bad.write_text("1 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n")
    with pytest.raises(InputError, match="line 1: has 3 numbers"):
        frames.read_tfm(bad)
    with pytest.raises(InputError, match="not found"):
        frames.read_tfm(tmp_path / "missing.tfm")
    scaled = stack.copy()
    scaled[1, :3, :3] *= 2
    with pytest.raises(InputError, match=r"rows\[1\]"):
        frames.from_row_major(scaled.reshape(3, 16), name="rows")


# ------------------------------------------------------------------------- planes and cubes
def test_fit_plane_exact_and_noisy():
    rng = np.random.default_rng(3)
    n_true = np.array([1.0, 2.0, -2.0]) / 3.0
    u = np.cross(n_true, [1.0, 0, 0]); u /= np.linalg.norm(u)
    v = np.cross(n_true, u)
    ab = rng.uniform(-10, 10, (400, 2))
    pts = ab[:, :1] * u + ab[:, 1:] * v + 5.0 * n_true
    n, c, rms = frames.fit_plane(pts, return_rms=True)
    assert abs(n @ n_true) == pytest.approx(1.0, abs=1e-12)
    assert c @ n_true == pytest.approx(5.0)
    assert rms == pytest.approx(0.0, abs=1e-9)
    noisy = pts + rng.normal(0, 0.05, (400, 1)) * n_true
    _, _, rms = frames.fit_plane(noisy, return_rms=True)
    assert rms == pytest.approx(0.05, rel=0.15)


@pytest.mark.parametrize("pts, message", [
    ([[0, 0, 0], [1, 1, 1.0]], "at least 3"),
    ([[0, 0, 0], [1, 1, 1.0], [2, 2, 2]], "collinear"),
    ([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], "NaN"),
    (np.zeros((5, 2)), "expected \\(N, 3\\)"),
])
def test_fit_plane_bad_input(pts, message):
    with pytest.raises(InputError, match=message):
        frames.fit_plane(pts)


def cube_faces(rng, T_world_cube, n_per_face=50, noise_mm=0.02):
    """Digitised points on the faces x=0, y=0, z=0 of the cube [0, 10]^3 moved by T_world_cube."""
    return frames.digitized_cube_faces(T_world_cube, n_per_face=n_per_face, noise_mm=noise_mm,
                                       seed=int(rng.integers(2**31)))


def test_block_frame_noise_free_recovers_pose_exactly():
    T = random_rigid(np.random.default_rng(4))
    faces = cube_faces(np.random.default_rng(5), T, noise_mm=0.0)
    est, rms = frames.block_frame(*faces, return_rms=True)
    np.testing.assert_allclose(est, T, atol=1e-9)
    assert np.all(rms < 1e-9)


def test_block_frame_noisy_cube_within_digitiser_accuracy():
    """10 mm cube, 50 points a face, 0.02 mm noise: corner within 0.05 mm and the motion between
    two poses within 0.35 degrees over 40 random pose pairs; the estimated motion moves the
    cube's 8 vertices to within 0.1 mm of where the true motion moves them."""
    rng = np.random.default_rng(6)
    corner_err, motion_rot, motion_trans = [], [], []
    for _ in range(40):
        A, B = random_rigid(rng), random_rigid(rng)
        TA = frames.block_frame(*cube_faces(rng, A))
        TB = frames.block_frame(*cube_faces(rng, B))
        corner_err += [np.linalg.norm(TA[:3, 3] - A[:3, 3]), np.linalg.norm(TB[:3, 3] - B[:3, 3])]
        err = np.linalg.inv(B @ np.linalg.inv(A)) @ (TB @ np.linalg.inv(TA))
        motion_rot.append(frames.rotation_angle_deg(err))
        cube = frames.apply(A, 10.0 * np.array(list(itertools.product([0, 1], repeat=3))))
        moved_true = frames.apply(B @ np.linalg.inv(A), cube)
        moved_est = frames.apply(TB @ np.linalg.inv(TA), cube)
        motion_trans.append(np.linalg.norm(moved_est - moved_true, axis=1).max())
    assert max(corner_err) < 0.05
    assert max(motion_rot) < 0.35
    assert max(motion_trans) < 0.1
    assert np.median(motion_rot) > 1e-4  # the noise is really there


def test_block_frame_same_cube_same_frame_in_mr_and_lab_any_labelling():
    """Rigid equivariance (MR vs lab) for both handedness cases of the face labelling."""
    rng = np.random.default_rng(7)
    T_mr_cube, T_lab_mr = random_rigid(rng), random_rigid(rng)
    fx, fy, fz = cube_faces(rng, T_mr_cube, noise_mm=0.0)
    for labelled in ((fx, fy, fz), (fy, fx, fz), (fz, fx, fy), (fx, fz, fy)):
        T_mr = frames.block_frame(*labelled)
        T_lab = frames.block_frame(*[frames.apply(T_lab_mr, f) for f in labelled])
        assert np.linalg.det(T_mr[:3, :3]) == pytest.approx(1.0)
        np.testing.assert_allclose(T_lab, T_lab_mr @ T_mr, atol=1e-9)
        np.testing.assert_allclose(T_mr[:3, 3], T_mr_cube[:3, 3], atol=1e-9)  # corner
    # right-handed labelling: axes along the cube edges, cube in the positive octant
    np.testing.assert_allclose(frames.block_frame(fx, fy, fz), T_mr_cube, atol=1e-9)
    # left-handed labelling (x <-> y): outward normals
    swapped = frames.block_frame(fy, fx, fz)
    np.testing.assert_allclose(swapped[:3, :3], -T_mr_cube[:3, :3][:, [1, 0, 2]], atol=1e-9)


def test_block_frame_bad_input():
    rng = np.random.default_rng(8)
    fx, fy, fz = cube_faces(rng, np.eye(4), noise_mm=0.0)
    with pytest.raises(InputError, match="face_y_pts.*collinear"):
        frames.block_frame(fx, np.c_[np.arange(5.0), np.zeros(5), np.zeros(5)], fz)
    with pytest.raises(InputError, match="perpendicular"):
        frames.block_frame(fx, fx + [0.0, 20.0, 0.0], fz)
    with pytest.raises(InputError, match="face_z_pts.*at least 3"):
        frames.block_frame(fx, fy, fz[:2])


def test_block_fit_diagnostics_of_good_cubes_and_options():
    """Digitised 10 mm cubes (0.02 mm noise, 8-50 points a face) give no FrameWarning; block_fit and
    block_frame give the same frame; the residual and the outliers are in the BlockFit. (With 3-5
    random points a face the planes can tilt by degrees: the squareness check then warns, rightly.)"""
    import warnings

    rng = np.random.default_rng(11)
    with warnings.catch_warnings():
        warnings.simplefilter("error", frames.FrameWarning)
        for n in (8, 50):
            for _ in range(20):
                faces = cube_faces(rng, random_rigid(rng), n_per_face=n)
                fit = frames.block_fit(*faces)
                np.testing.assert_array_equal(fit.transform, frames.block_frame(*faces))
                np.testing.assert_array_equal(fit.rms_mm, frames.block_frame(*faces, return_rms=True)[1])
                assert fit.plausible and fit.n_outliers == (0, 0, 0) and fit.n_points.tolist() == [n] * 3
                assert fit.max_cos < frames.MAX_FACE_COS and fit.spread_mm.min() > 2.0
    with pytest.raises(InputError, match="return_rms or return_fit, not both"):
        frames.block_frame(*faces, return_rms=True, return_fit=True)
    with pytest.raises(InputError, match="block_size_mm"):
        frames.block_fit(*faces, block_size_mm=-1.0)
    tiny = [f / 1000 for f in faces]
    assert frames.is_rigid(frames.block_frame(*tiny, block_size_mm=None))   # None: the size is not checked


@pytest.mark.parametrize("kwargs, message", [
    ({"T_world_block": np.diag([2.0, 1, 1, 1])}, "T_world_block: rotation part is not orthonormal"),
    ({"noise_mm": -0.1}, "noise_mm"),
    ({"n_per_face": 2}, "n_per_face"),
    ({"margin_mm": 6.0}, "margin_mm"),
])
def test_digitized_cube_faces_bad_input(kwargs, message):
    with pytest.raises(InputError, match=message):
        frames.digitized_cube_faces(**({"T_world_block": np.eye(4)} | kwargs))


# ------------------------------------------------------------------------- positioning chains
def test_experimental_pose_from_cube_digitisation():
    """Eq. 4.5: cube digitised in MR and in the lab gives the MR->lab transform of the body."""
    rng = np.random.default_rng(9)
    T_mr_cube, T_lab_mr = random_rigid(rng), random_rigid(rng)
    faces_mr = cube_faces(rng, T_mr_cube, noise_mm=0.0)
    faces_lab = cube_faces(rng, T_lab_mr @ T_mr_cube, noise_mm=0.0)
    est = frames.experimental_pose(frames.block_frame(*faces_mr), frames.block_frame(*faces_lab))
    np.testing.assert_allclose(est, T_lab_mr, atol=1e-9)
    # vectorised: one MR pose, several lab poses
    lab = np.stack([T_lab_mr @ T_mr_cube, T_mr_cube])
    out = frames.experimental_pose(T_mr_cube, lab)
    np.testing.assert_allclose(out[0], T_lab_mr, atol=1e-9)
    np.testing.assert_allclose(out[1], np.eye(4), atol=1e-9)


def test_relative_pose_equals_moving_both_bodies():
    rng = np.random.default_rng(10)
    Fm, Pm, Tf, Tp = (random_rigid(rng) for _ in range(4))  # MR blocks, lab motions of the bodies
    rel = frames.relative_experimental_pose(Fm, Tf @ Fm, Pm, Tp @ Pm)
    np.testing.assert_allclose(rel, np.linalg.inv(Tf) @ Tp, atol=1e-9)
    # a patellar point ends where it is relative to the femur in the lab
    p = rng.normal(size=(5, 3))
    lab_rel = frames.apply(np.linalg.inv(Tf), frames.apply(Tp, p))
    np.testing.assert_allclose(frames.apply(rel, p), lab_rel, atol=1e-9)


def test_chain_is_vectorised_matmul():
    rng = np.random.default_rng(11)
    lab_ct = np.stack([random_rigid(rng) for _ in range(6)])
    ct_mr = random_rigid(rng)
    out = frames.chain(lab_ct, ct_mr)
    for k in range(6):
        np.testing.assert_allclose(out[k], lab_ct[k] @ ct_mr, atol=1e-12)
    with pytest.raises(InputError, match="T_lab_ct has 6 transforms but T_ct_mr has 2"):
        frames.chain(lab_ct, np.stack([ct_mr, ct_mr]))
    with pytest.raises(InputError, match="T_mr_block has 2 transforms but T_lab_block has 6"):
        frames.experimental_pose(np.stack([ct_mr, ct_mr]), lab_ct)


# ------------------------------------------------------------------------- anatomical frames
def right_knee_landmarks():
    """A right knee in a world frame equal to the anatomical one (x = lateral = right)."""
    return {
        "femur": {"medial_epicondyle": [-40.0, 0, 0], "lateral_epicondyle": [40.0, 0, 0],
                  "shaft_proximal": [2.0, 5.0, 100.0], "shaft_distal": [2.0, 5.0, 10.0],
                  "extra_point": [0, 0, 0]},
        "tibia": {"medial_condyle": [-35.0, 0, -25], "lateral_condyle": [35.0, 0, -25],
                  "shaft_proximal": [0, 0, -30.0], "shaft_distal": [0, 0, -130.0]},
        "patella": {"superior": [0, 40.0, 22], "inferior": [0, 40.0, -18],
                    "medial": [-20.0, 38, 2], "lateral": [20.0, 38, 2]},
    }


def mirror(landmarks):
    return {k: (np.asarray(v, float) * [-1, 1, 1]).tolist() for k, v in landmarks.items()}


@pytest.mark.parametrize("body", ["femur", "tibia", "patella"])
def test_anatomical_frame_axes_and_mirror(body):
    lm = right_knee_landmarks()[body]
    T_R = frames.anatomical_frame(body, lm, side="R")
    np.testing.assert_allclose(T_R[:3, :3], np.eye(3), atol=1e-12)
    T_L = frames.anatomical_frame(body, mirror(lm), side="L")
    M = np.diag([-1.0, 1, 1, 1])
    np.testing.assert_allclose(T_L, M @ T_R @ M, atol=1e-12)  # x still points to the right
    assert np.linalg.det(T_L[:3, :3]) == pytest.approx(1.0)


def test_anatomical_frame_origins_and_bad_input():
    lm = right_knee_landmarks()
    np.testing.assert_allclose(frames.anatomical_frame("femur", lm["femur"])[:3, 3], [0, 0, 0])
    np.testing.assert_allclose(frames.anatomical_frame("tibia", lm["tibia"])[:3, 3], [0, 0, -25])
    np.testing.assert_allclose(frames.anatomical_frame("patella", lm["patella"])[:3, 3], [0, 38, 2])
    with pytest.raises(InputError, match=r"missing \['lateral_epicondyle', 'shaft_distal'\]"):
        frames.anatomical_frame("femur", {"medial_epicondyle": [0, 0, 0], "shaft_proximal": [0, 0, 1]})
    with pytest.raises(InputError, match="'R' or 'L'"):
        frames.anatomical_frame("femur", lm["femur"], side="right")
    with pytest.raises(InputError, match="not one of"):
        frames.anatomical_frame("fibula", lm["femur"])
    parallel = dict(lm["patella"], medial=[0, 40.0, -30], lateral=[0, 40.0, 30])
    with pytest.raises(InputError, match="parallel"):
        frames.anatomical_frame("patella", parallel)


# ------------------------------------------------------------------------- Grood & Suntay JCS
def rot(axis, deg):
    return frames.from_rt(Rotation.from_euler(axis, deg, degrees=True).as_matrix(), np.zeros(3))


PF_KEYS = ("flexion_deg", "spin_deg", "tilt_deg", "shift_mm", "anterior_mm", "superior_mm")


@pytest.mark.parametrize("side", ["R", "L"])
def test_pure_rotations(side):
    s = 1.0 if side == "R" else -1.0
    rng = np.random.default_rng(12)
    P = random_rigid(rng)
    # flexion: the patellar long axis turns anteriorly, same sign on both sides
    a = frames.joint_angles(P, P @ rot("x", -35.0), "PF", side)
    assert a == pytest.approx(dict.fromkeys(PF_KEYS, 0.0) | {"flexion_deg": 35.0}, abs=1e-9)
    # lateral tilt: the anterior axis turns laterally (+x on a right knee, -x on a left knee)
    D = P @ rot("z", -s * 8.0)
    assert (P[:3, :3].T @ D[:3, 1])[0] * s > 0
    a = frames.joint_angles(P, D, "PF", side)
    assert a == pytest.approx(dict.fromkeys(PF_KEYS, 0.0) | {"tilt_deg": 8.0}, abs=1e-9)
    # lateral spin: the inferior pole (-z) moves laterally
    D = P @ rot("y", -s * 6.0)
    assert (P[:3, :3].T @ -D[:3, 2])[0] * s > 0
    a = frames.joint_angles(P, D, "PF", side)
    assert a == pytest.approx(dict.fromkeys(PF_KEYS, 0.0) | {"spin_deg": 6.0}, abs=1e-9)
    # TF: external rotation turns the tibia's anterior axis laterally; valgus moves its distal
    # end laterally
    a = frames.joint_angles(P, P @ rot("z", -s * 5.0), "TF", side)
    assert a["external_rotation_deg"] == pytest.approx(5.0) and a["valgus_deg"] == pytest.approx(0.0)
    D = P @ rot("y", -s * 4.0)
    assert (P[:3, :3].T @ -D[:3, 2])[0] * s > 0
    assert frames.joint_angles(P, D, "TF", side)["valgus_deg"] == pytest.approx(4.0)


@pytest.mark.parametrize("side", ["R", "L"])
def test_pure_translations(side):
    s = 1.0 if side == "R" else -1.0
    P = random_rigid(np.random.default_rng(16))
    move = lambda local: P @ frames.from_rt(np.eye(3), local)  # noqa: E731 - offset in P's axes
    a = frames.joint_angles(P, move([s * 2.0, 0, 0]), "PF", side)  # patella moves laterally
    assert a == pytest.approx(dict.fromkeys(PF_KEYS, 0.0) | {"shift_mm": 2.0}, abs=1e-9)
    a = frames.joint_angles(P, move([0, 3.0, 4.0]), "PF", side)
    assert (a["anterior_mm"], a["superior_mm"]) == pytest.approx((3.0, 4.0))
    a = frames.joint_angles(P, move([-s * 1.5, 0, -30.0]), "TF", side)  # tibia medial, distal
    assert (a["lateral_mm"], a["distraction_mm"]) == pytest.approx((-1.5, 30.0))


def test_combined_rotation_matches_scipy_intrinsic_xyz():
    rng = np.random.default_rng(13)
    for _ in range(20):
        a, b, g = rng.uniform(-80, 80), rng.uniform(-60, 60), rng.uniform(-80, 80)
        P = random_rigid(rng)
        D = P @ rot("XYZ", [a, b, g])  # intrinsic x, then floating y, then distal z
        D[:3, 3] = P[:3, 3] + P[:3, :3] @ rng.uniform(-20, 20, 3)
        out = frames.joint_angles(P, D, "PF", "R")
        assert out["flexion_deg"] == pytest.approx(-a)
        assert out["spin_deg"] == pytest.approx(-b)
        assert out["tilt_deg"] == pytest.approx(-g)
        # translations: the origin offset rebuilt on the (non-orthogonal) JCS basis
        R = P[:3, :3].T @ D[:3, :3]
        e1, e3 = np.array([1.0, 0, 0]), R[:, 2]
        e2 = np.cross(e3, e1) / np.linalg.norm(np.cross(e3, e1))
        rebuilt = out["shift_mm"] * e1 + out["anterior_mm"] * e2 + out["superior_mm"] * e3
        np.testing.assert_allclose(P[:3, :3] @ rebuilt, D[:3, 3] - P[:3, 3], atol=1e-9)
        np.testing.assert_allclose(frames.pose_from_joint_angles(out, "PF", "R", P), D, atol=1e-9)


def test_sequence_independence():
    """Rotating about the JCS axes in any order (each axis taken in the current pose: e1 fixed
    in the proximal body, e3 fixed in the distal body, e2 = e3 x e1 floating) gives the same pose
    and the same angles."""
    flex, spin, tilt = 40.0, 7.0, -12.0
    results = []
    for order in itertools.permutations("abg"):
        R = np.eye(3)
        for step in order:
            if step == "a":   # about e1, the proximal x axis (fixed)
                R = Rotation.from_rotvec(np.radians(-flex) * np.array([1.0, 0, 0])).as_matrix() @ R
            elif step == "g":  # about e3, the distal z axis (moves with the distal body)
                R = R @ Rotation.from_euler("z", -tilt, degrees=True).as_matrix()
            else:             # about the floating axis in the current pose
                e2 = np.cross(R[:, 2], [1.0, 0, 0])
                e2 /= np.linalg.norm(e2)
                R = Rotation.from_rotvec(np.radians(-spin) * e2).as_matrix() @ R
        out = frames.joint_angles(np.eye(4), frames.from_rt(R, [1.0, 2.0, 3.0]), "PF", "R")
        results.append([out["flexion_deg"], out["spin_deg"], out["tilt_deg"]])
    np.testing.assert_allclose(results, [[flex, spin, tilt]] * 6, atol=1e-9)


@pytest.mark.parametrize("joint", ["PF", "TF"])
def test_left_knee_is_mirror_of_right(joint):
    """The mirror image of a right knee, framed with side='L', gives identical clinical numbers."""
    lm = right_knee_landmarks()
    distal = "patella" if joint == "PF" else "tibia"
    rng = np.random.default_rng(14)
    motion = frames.from_rt(Rotation.from_euler("XYZ", [-30, 5, -7], degrees=True).as_matrix(),
                            [3.0, -2.0, -4.0])
    moved = {k: frames.apply(motion, v).tolist() for k, v in lm[distal].items()}
    world = random_rigid(rng)  # the left knee is digitised in some other lab frame
    right = frames.joint_angles(frames.anatomical_frame("femur", lm["femur"], "R"),
                                frames.anatomical_frame(distal, moved, "R"), joint, "R")
    left_world = {b: {k: frames.apply(world, p).tolist() for k, p in d.items()}
                  for b, d in (("femur", mirror(lm["femur"])), (distal, mirror(moved)))}
    left = frames.joint_angles(frames.anatomical_frame("femur", left_world["femur"], "L"),
                               frames.anatomical_frame(distal, left_world[distal], "L"), joint, "L")
    assert left == pytest.approx(right, abs=1e-9)
    assert abs(right["flexion_deg"]) > 20 and abs(right[frames._ANGLE_KEYS[joint][2]]) > 5


@pytest.mark.parametrize("joint", ["PF", "TF"])
@pytest.mark.parametrize("side", ["R", "L"])
def test_pose_from_joint_angles_round_trip(joint, side):
    rng = np.random.default_rng(15)
    keys = frames._ANGLE_KEYS[joint]
    for _ in range(10):
        values = dict(zip(keys, np.r_[rng.uniform(-70, 70, 3) * [1, 0.6, 1], rng.uniform(-30, 30, 3)]))
        P = random_rigid(rng)
        D = frames.pose_from_joint_angles(values, joint, side, P)
        assert frames.joint_angles(P, D, joint, side) == pytest.approx(values, abs=1e-9)
    with pytest.raises(InputError, match="unknown keys"):
        frames.pose_from_joint_angles({"flexion": 10.0}, joint, side)


def test_joint_angles_bad_input():
    with pytest.raises(InputError, match="'PF' or 'TF'"):
        frames.joint_angles(np.eye(4), np.eye(4), joint="HIP")
    with pytest.raises(InputError, match="T_world_dist: has shape"):
        frames.joint_angles(np.eye(4), np.eye(3))
    with pytest.raises(InputError, match="undefined"):
        frames.joint_angles(np.eye(4), rot("y", 90.0))


def test_docstring_examples_run():
    result = doctest.testmod(frames, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 20 and result.failed == 0
