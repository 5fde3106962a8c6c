"""Load-driven seating (pfdea.equilibrium): analytic depth of a sphere pressed into a layer, symmetry,
the kinematic pose as a fixed point, the load balanced at the seated pose (checked with an independent
contact solve and wrench sum), the patellar tendon's tension, and clear errors."""
import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from pfdea.contact import Cartilage, Material, solve
from pfdea.equilibrium import (FORCE_TOL, RIG_MUSCLES, PatellarTendon, SeatingError, TendonLoad,
                               contact_wrench, patellar_poles, rig_direction, rig_loads, seat, seat_joint,
                               tibial_tuberosity)
from pfdea.errors import InputError
from pfdea.testing import rect_grid, sheet, sphere_on_layer, sphere_reference

MATERIAL = Material()
H = 4.0            # sphere_on_layer: 2 mm + 2 mm of cartilage
R = 40.0


def _lift(cartilage, dz):
    T = np.eye(4)
    T[2, 3] = dz
    return cartilage.transformed(T)


@pytest.fixture(scope="module")
def sphere_half_mm():
    """Rigid sphere (R = 40 mm) over an elastic layer at 0.5 mm elements, built 1.3 mm deep."""
    sphere, layer, _ = sphere_on_layer(0.5, radius_mm=R, depth_mm=1.3)
    return sphere, layer


def _depth(seating):
    """Depth of the sphere's bottom below the layer: built at 1.3 mm, then moved by T_pose."""
    return 1.3 - seating.patella.T_pose[2, 3]


# ------------------------------------------------------------------------------ analytic depth
@pytest.mark.parametrize("lift", [0.5, 1.8])      # start 0.8 mm deep, or 0.5 mm clear of the layer
def test_sphere_reaches_the_analytic_depth_of_its_load(sphere_half_mm, lift):
    sphere, layer = sphere_half_mm
    d_target = 1.0
    load = np.pi * MATERIAL.K * R * d_target ** 2 / H        # force = pi K R d^2 / h
    s = seat(_lift(sphere, lift), layer, MATERIAL, [0.0, 0.0, -load])
    assert abs(_depth(s) / d_target - 1) < 0.01
    # and the depth that the exact integral of the linear law over the sphere gives for that load
    exact = brentq(lambda d: sphere_reference(R, d, MATERIAL.K, H)["force_n"] - load, 0.1, 2.0)
    assert abs(_depth(s) / exact - 1) < 0.01
    assert s.iterations <= 8


def test_seated_contact_force_equals_the_load(sphere_half_mm):
    sphere, layer = sphere_half_mm
    load = np.array([0.0, 0.0, -60.0])
    s = seat(_lift(sphere, 0.4), layer, MATERIAL, load)
    again = solve(s.patella, layer, MATERIAL)          # independent solve at the seated pose
    assert np.linalg.norm(again.force_vector + load) <= FORCE_TOL * np.linalg.norm(load)
    assert np.linalg.norm(again.force_vector + load) == pytest.approx(s.residual_n, abs=1e-9)
    assert np.allclose(again.stress, s.result.stress)


def test_tighter_tolerance_is_met(sphere_half_mm):
    sphere, layer = sphere_half_mm
    s = seat(_lift(sphere, 0.4), layer, MATERIAL, [0.0, 0.0, -60.0], tol=1e-6)
    assert s.residual_n <= 1e-6 * 60.0


# ------------------------------------------------------------------------------- symmetric joint
def _mirrored_grid(edge, half_width, v_range):
    """Triangulation of [-w, w] x v_range that is exactly mirror-symmetric in the first coordinate."""
    pts, tri = rect_grid(edge, (0.0, half_width), v_range)
    mirror = pts * [-1.0, 1.0]
    return np.vstack([pts, mirror]), np.vstack([tri, tri[:, ::-1] + len(pts)])


def _symmetric_joint(edge=1.0, overlap=0.5):
    """A trochlea-like groove (surface of revolution about x: radius 25 + x^2 / 60 mm) and a convex
    patella cap (y = y0 + u^2 / 40 + v^2 / 80), both mirror-symmetric about x = 0, overlapping 0.5 mm."""
    Rt, Rg, Ru, Rv = 25.0, 30.0, 20.0, 40.0
    g, gt = _mirrored_grid(edge, 20.0, (-0.8, 0.8))              # (x, theta * 1 rad)
    x, th = g[:, 0], g[:, 1]
    r = Rt + x ** 2 / (2 * Rg)
    fem = sheet(np.column_stack([x, r * np.cos(th), r * np.sin(th)]), gt, outward_from=lambda c: c * [1.0, 0, 0])
    p, pt = _mirrored_grid(edge, 14.0, (-14.0, 14.0))
    u, v = p[:, 0], p[:, 1]
    y0 = Rt - overlap
    pat = sheet(np.column_stack([u, y0 + u ** 2 / (2 * Ru) + v ** 2 / (2 * Rv), v]), pt,
                outward_from=lambda c: c + [0.0, 1.0, 0.0])
    patella = Cartilage(pat, np.full(len(pat.faces), 2.0), name="symmetric patella")
    femur = Cartilage(fem, np.full(len(fem.faces), 2.0), name="symmetric trochlea")
    loads = (TendonLoad("quadriceps", 200.0, [0.0, 0.0, 1.0], [0.0, y0 + 6.0, 14.0]),)
    tendon = PatellarTendon([0.0, y0 + 6.0, -14.0], [0.0, Rt - 4.0, -60.0])
    return patella, femur, loads, tendon


def _asymmetry(T_pose):
    """Lateral shift (mm) and the rotation (deg) that breaks the x -> -x symmetry (about y and z)."""
    rv = np.degrees(Rotation.from_matrix(T_pose[:3, :3]).as_rotvec())
    return abs(T_pose[0, 3]), float(np.hypot(rv[1], rv[2]))


@pytest.fixture(scope="module")
def symmetric_joint():
    return _symmetric_joint()


@pytest.mark.parametrize("dofs", ["translation", "all"])
def test_symmetric_load_on_symmetric_joint_gives_no_tilt_or_shift(symmetric_joint, dofs):
    patella, femur, loads, tendon = symmetric_joint
    s = seat(patella, femur, MATERIAL, None, dofs, loads=loads, tendon=tendon)
    shift, tilt = _asymmetry(s.patella.T_pose)
    assert shift < 1e-9 and tilt < 1e-7
    assert s.result.force_n > 10 and s.tension_n > 0
    # from an asymmetric start (shifted 0.6 mm, turned 2 degrees off the symmetric plane) it comes back
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(np.radians([0.0, 2.0, 1.5])).as_matrix() if dofs == "all" else np.eye(3)
    T[0, 3] = 0.6
    s2 = seat(patella.transformed(T), femur, MATERIAL, None, dofs, loads=loads, tendon=tendon)
    shift, tilt = _asymmetry(s2.patella.T_pose)
    assert shift < 0.01 and tilt < 0.05
    if dofs == "translation":
        assert np.allclose(s2.patella.T_pose[:3, :3], np.eye(3))


# ------------------------------------------------------------------------------ patellar tendon
def test_inextensible_tendon_carries_the_load_the_contact_does_not(sphere_half_mm):
    """Sphere 1.0 mm deep with a vertical tendon to a point above: the length holds the sphere where it
    is, so the tendon tension is the load minus the contact force there (analytic: both vertical)."""
    sphere, layer = sphere_half_mm
    start = _lift(sphere, 0.3)
    F0 = solve(start, layer, MATERIAL).force_vector[2]
    centre = np.array([0.0, 0.0, R - 1.3])            # sphere centre (root frame of the sphere)
    tendon = PatellarTendon(centre, centre + [0.0, 0.0, 60.0 + 0.3])
    down = TendonLoad("push", 2.0 * F0, [0.0, 0.0, -1.0], centre, frame="common")
    s = seat(start, layer, MATERIAL, None, loads=(down,), tendon=tendon)
    assert s.tension_n == pytest.approx(F0, rel=2e-3)
    assert s.moved_mm < 1e-3
    weak = TendonLoad("push", 0.5 * F0, [0.0, 0.0, -1.0], centre, frame="common")
    with pytest.raises(SeatingError, match="tendon would have to push"):
        seat(start, layer, MATERIAL, None, loads=(weak,), tendon=tendon)


# ---------------------------------------------------------------------- phantom specimen position
@pytest.fixture(scope="module")
def phantom_position(phantom_raw_2mm):
    from pfdea.aims.validation import load_specimen, position_pose

    folder = phantom_raw_2mm / "specimens" / "specimen_1"
    model = load_specimen(folder)
    return model, position_pose(model, folder / "positions" / "30_neutral")


@pytest.mark.parametrize("dofs", ["translation", "all"])
def test_the_force_of_the_kinematic_pose_returns_that_pose(phantom_position, dofs):
    model, pose = phantom_position
    T_kin = pose["T_femur_patella"]
    patella, femur = model.patella.cartilage.transformed(T_kin), model.femur.cartilage
    res = solve(patella, femur, MATERIAL)
    A = patella.areas
    centre = (A[:, None] * patella.centers).sum(axis=0) / A.sum()
    F0, M0 = contact_wrench(res, centre)
    kw = {"moment_nmm": -M0} if dofs == "all" else {}
    at_once = seat(patella, femur, MATERIAL, -F0, dofs, **kw)
    assert at_once.iterations == 0 and np.allclose(at_once.T_delta, np.eye(4))
    # from a perturbed start it finds the kinematic pose again
    T = np.eye(4)
    if dofs == "all":
        T[:3, :3] = Rotation.from_rotvec(np.radians([0.4, -0.3, 0.5])).as_matrix()
    T[:3, 3] = [0.25, -0.2, 0.15]
    P = T_kin[:3, 3]
    T[:3, 3] += P - T[:3, :3] @ P           # turn about the patella, not about the femoral origin
    s = seat(patella.transformed(T), femur, MATERIAL, -F0, dofs, **kw)
    err = np.linalg.inv(T_kin) @ s.patella.T_pose
    assert np.linalg.norm(s.patella.T_pose[:3, 3] - T_kin[:3, 3]) < 0.02
    assert np.degrees(Rotation.from_matrix(err[:3, :3]).magnitude()) < 0.05
    assert s.residual_n <= FORCE_TOL * np.linalg.norm(F0)


@pytest.mark.parametrize("dofs", ["translation", "all"])
def test_rig_loads_on_a_phantom_position_balance_at_the_seated_pose(phantom_position, dofs):
    from pfdea.frames import anatomical_frame

    model, pose = phantom_position
    s = seat_joint(model, pose["T_femur_patella"], pose["T_femur_tibia"], dofs=dofs)
    # independent check: contact solve at the seated pose + every load, summed about an arbitrary point
    res = solve(s.patella, model.femur.cartilage, MATERIAL)
    Q = np.array([7.0, -40.0, 25.0])
    faces = -(res.stress * res.areas)[:, None] * res.normals         # spring forces on the patella
    F, M = res.force_vector.copy(), np.cross(res.centers - Q, faces).sum(axis=0)
    lm, Tp = model.landmarks, s.patella.T_pose
    R_f = anatomical_frame("femur", lm["femur"], model.side)[:3, :3]
    superior, inferior = patellar_poles(model.patella.bone, anatomical_frame("patella", lm["patella"], model.side))
    sup, inf = Tp[:3, :3] @ superior + Tp[:3, 3], Tp[:3, :3] @ inferior + Tp[:3, 3]
    for m in RIG_MUSCLES:
        f = m.force_n * (R_f @ rig_direction(m, model.side))
        F, M = F + f, M + np.cross(sup - Q, f)
    T_ft = pose["T_femur_tibia"]
    tub = T_ft[:3, :3] @ tibial_tuberosity(model.tibia.bone, lm["tibia"], model.side) + T_ft[:3, 3]
    f = s.tension_n * (tub - inf) / np.linalg.norm(tub - inf)
    F, M = F + f, M + np.cross(inf - Q, f)
    load = np.linalg.norm(s.load_n)
    assert np.linalg.norm(F) <= FORCE_TOL * load
    assert s.tension_n > 0 and res.force_n > 0
    T0 = pose["T_femur_patella"]
    length0 = np.linalg.norm(tub - (T0[:3, :3] @ inferior + T0[:3, 3]))
    assert np.linalg.norm(tub - inf) == pytest.approx(length0, abs=1e-3)
    if dofs == "all":
        assert np.linalg.norm(M) <= 2 * FORCE_TOL * load * 30.0      # lever of a ~30 mm-wide patella
    else:
        assert np.allclose(s.patella.T_pose[:3, :3], T0[:3, :3])
    assert set(s.pose_change) >= {"d_flexion_deg", "d_tilt_deg", "d_shift_mm", "moved_mm", "moved_deg"}
    assert s.pose_change["moved_mm"] >= 0 and np.isfinite(s.moved_deg)


# ------------------------------------------------------------------------------------- errors
def test_a_load_pulling_the_patella_off_gives_a_clear_error(sphere_half_mm):
    sphere, layer = sphere_half_mm
    with pytest.raises(SeatingError, match="no contact can carry the load") as err:
        seat(_lift(sphere, 0.4), layer, MATERIAL, [0.0, 0.0, 50.0])
    assert err.value.residual_n == pytest.approx(50.0, rel=1e-6)
    assert isinstance(err.value, InputError)
    with pytest.raises(SeatingError, match="no contact can carry the load"):
        seat(_lift(sphere, 2.0), layer, MATERIAL, [0.0, 0.0, 50.0])     # no contact at the start either


def test_a_load_a_frictionless_flat_cannot_carry_gives_the_residual(sphere_half_mm):
    sphere, layer = sphere_half_mm
    with pytest.raises(SeatingError, match=r"did not converge.*force residual") as err:
        seat(_lift(sphere, 0.4), layer, MATERIAL, [20.0, 0.0, -50.0], max_evaluations=15)
    assert err.value.residual_n == pytest.approx(20.0, rel=0.05)     # the tangential part stays unbalanced


@pytest.mark.parametrize("kwargs, match", [
    ({"dofs": "rotation"}, "dofs"),
    ({"force_n": [1.0, 2.0]}, "force_n"),
    ({"force_n": [0.0, np.nan, 1.0]}, "force_n"),
    ({"force_n": [0.0, 0.0, 0.0]}, "no load"),
    ({"moment_nmm": [1.0, 0.0, 0.0]}, "moment_nmm"),
    ({"loads": ["quads"]}, "TendonLoad"),
    ({"tol": 0.0}, "tol"),
    ({"femur_frame": np.diag([1.0, 1.0, -1.0, 1.0])}, "femur_frame"),
])
def test_bad_input_is_refused(sphere_half_mm, kwargs, match):
    sphere, layer = sphere_half_mm
    args = {"force_n": [0.0, 0.0, -10.0], **kwargs}
    with pytest.raises(InputError, match=match):
        seat(sphere, layer, MATERIAL, **args)
    with pytest.raises(InputError, match="Cartilage"):
        seat(sphere.surface, layer, MATERIAL, [0.0, 0.0, -1.0])


def test_tendon_load_and_tendon_validate():
    with pytest.raises(InputError, match="direction"):
        TendonLoad("x", 10.0, [0, 0, 0], [0, 0, 0])
    with pytest.raises(InputError, match="force_n"):
        TendonLoad("x", -1.0, [0, 0, 1], [0, 0, 0])
    with pytest.raises(InputError, match="frame"):
        TendonLoad("x", 1.0, [0, 0, 1], [0, 0, 0], frame="tibia")
    with pytest.raises(InputError, match="length_mm"):
        PatellarTendon([0, 0, 0], [0, 0, -50], length_mm=0.0)


# ---------------------------------------------------------------------------------- rig preset
@pytest.mark.parametrize("side", ["R", "L"])
def test_rig_preset_is_the_seed_loads_in_the_femur_frame(side):
    loads = {ld.name: ld for ld in rig_loads([1.0, 2.0, 3.0], side)}
    assert {k: v.force_n for k, v in loads.items()} == {
        "vastus_medialis": 51.0, "vastus_intermedius_rectus_femoris": 87.0, "vastus_lateralis": 77.0}
    angle = {k: np.degrees(np.arccos(v.direction[2])) for k, v in loads.items()}
    assert angle["vastus_medialis"] == pytest.approx(47.0)
    assert angle["vastus_lateralis"] == pytest.approx(19.0)
    assert angle["vastus_intermedius_rectus_femoris"] == pytest.approx(0.0, abs=1e-9)
    medial = -1.0 if side == "R" else 1.0           # x points to the subject's right
    assert np.sign(loads["vastus_medialis"].direction[0]) == medial
    assert np.sign(loads["vastus_lateralis"].direction[0]) == -medial
    assert all(ld.direction[1] == 0.0 and ld.frame == "femur" for ld in loads.values())
    assert all(np.allclose(ld.point, [1.0, 2.0, 3.0]) for ld in loads.values())


def test_femur_frame_turns_the_rig_directions(sphere_half_mm):
    """A load given in the femur frame is rotated by femur_frame: 60 N along femur-z with the femur frame
    turned 180 degrees about x presses the sphere down exactly like 60 N along -z in the common frame."""
    sphere, layer = sphere_half_mm
    start = _lift(sphere, 0.4)
    flip = np.diag([1.0, -1.0, -1.0, 1.0])
    up = TendonLoad("cable", 60.0, [0.0, 0.0, 1.0], [0.0, 0.0, R - 1.3])
    a = seat(start, layer, MATERIAL, None, loads=(up,), femur_frame=flip)
    b = seat(start, layer, MATERIAL, [0.0, 0.0, -60.0])
    assert np.allclose(a.T_delta, b.T_delta, atol=1e-9)


def test_a_load_beyond_the_cartilage_is_seated_with_a_warning():
    # 5 mm deep into 4 mm of cartilage: the linear law still balances it, but the springs are over-compressed
    load = sphere_reference(R, 5.0, MATERIAL.K, H)["force_n"]
    big_sphere, big_layer, _ = sphere_on_layer(1.0, radius_mm=R, depth_mm=5.5)
    with pytest.warns(UserWarning, match="beyond the total cartilage thickness"):
        s = seat(_lift(big_sphere, 0.5), big_layer, MATERIAL, [0.0, 0.0, -load])
    assert s.result.n_over_thickness > 0 and any("beyond" in w for w in s.warnings)


def test_a_floating_equilibrium_is_seated_by_continuation(phantom_raw_2mm):
    # Appendix C draw 182 at 0_neutral (notebook 07's seeds): seated with every DOF free, the first
    # solve ends with the tendon balancing the rig loads and the patella off the femur.  The
    # continuation (translations first) must reach the seated pose of the unperturbed start, which
    # with all DOFs free does not depend on the start (notebook 07: every other draw lands there)
    from pfdea.aims import seating, sensitivity, validation

    folder = phantom_raw_2mm / "specimens" / "specimen_1"
    model = validation.load_specimen(folder)
    pose = validation.position_pose(model, folder / "positions" / "0_neutral")
    T, T_tibia = pose["T_femur_patella"], pose["T_femur_tibia"]
    tendon = seating.tendon_geometry(model, T, T_tibia)
    draws = sensitivity.draw_perturbations(200, 0.7, 0.9, 0)
    c = draws.loc[draws.draw == 182, list(sensitivity.PERTURBATION_AXES)].to_numpy()[0]
    delta = sensitivity.perturbation(c[:3], c[3:], sensitivity.patella_centre(model, T), sensitivity.femoral_axes(model))
    seated, info = seating.seat_pose(model, delta @ T, T_tibia, "all", tendon=tendon)
    nominal, info0 = seating.seat_pose(model, T, T_tibia, "all", tendon=tendon)
    assert info["converged"] and info0["converged"] and seated.result.force_n > 0
    assert "floating equilibrium" in info["warnings"] and "continuation" in info["warnings"]
    assert "floating" not in info0["warnings"]
    A, B = np.asarray(info["T_seated"]), np.asarray(info0["T_seated"])
    assert np.linalg.norm(A[:3, 3] - B[:3, 3]) < 1e-2 and np.abs(A[:3, :3] - B[:3, :3]).max() < 1e-3
    assert info["residual_pct"] <= 100 * FORCE_TOL
