"""Invariance properties of the contact solve and the facet split (verification ladder rung 2)."""
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from pfdea import testing
from pfdea.contact import Material, solve
from pfdea.facets import label_facets, patellar_frame

SETTINGS = settings(max_examples=12, deadline=None, derandomize=True)
SPHERE = testing.sphere_on_layer(1.0, depth_mm=1.2)


def rigid(rotvec, shift):
    angle = float(np.linalg.norm(rotvec))
    T = trimesh.transformations.rotation_matrix(angle, rotvec if angle > 0 else [0, 0, 1])
    T[:3, 3] = shift
    return T


vectors = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3)
shifts = st.lists(st.floats(-100.0, 100.0), min_size=3, max_size=3)


@SETTINGS
@given(rotvec=vectors, shift=shifts, method=st.sampled_from(["ray", "seed"]))
def test_moving_both_bodies_changes_nothing(rotvec, shift, method):
    patella, femur, _ = SPHERE
    T = rigid(rotvec, shift)
    ref = solve(patella, femur, Material(), method=method)
    moved = solve(patella.transformed(T), femur.transformed(T), Material(), method=method)
    np.testing.assert_array_equal(moved.in_contact, ref.in_contact)
    np.testing.assert_allclose(moved.depth, ref.depth, atol=1e-9)
    np.testing.assert_allclose(moved.stress, ref.stress, atol=1e-9)
    assert moved.force_n == pytest.approx(ref.force_n, rel=1e-9)
    np.testing.assert_allclose(moved.force_vector, T[:3, :3] @ ref.force_vector, atol=1e-6)


@SETTINGS
@given(lifts=st.lists(st.floats(0.0, 1.1), min_size=2, max_size=2, unique=True),
       law=st.sampled_from(["linear", "log"]))
def test_force_increases_with_depth(lifts, law):
    patella, femur, _ = SPHERE
    lo, hi = sorted(lifts)
    forces = []
    for lift in (hi, lo):  # smaller lift = deeper
        T = np.eye(4)
        T[2, 3] = lift
        forces.append(solve(patella.transformed(T), femur, Material(law=law)).force_n)
    assert forces[1] > forces[0] > 0


@SETTINGS
@given(E1=st.floats(0.1, 20.0), E2=st.floats(0.1, 20.0), nu=st.floats(0.05, 0.49),
       method=st.sampled_from(["ray", "seed"]))
def test_stress_is_linear_in_E(E1, E2, nu, method):
    patella, femur, _ = SPHERE
    a = solve(patella, femur, Material(E=E1, nu=nu), method=method)
    b = solve(patella, femur, Material(E=E2, nu=nu), method=method)
    np.testing.assert_allclose(b.stress, a.stress * (E2 / E1), rtol=1e-12)
    np.testing.assert_array_equal(a.in_contact, b.in_contact)


def _patella_like(seed):
    """An asymmetric dome (wider lateral facet), normals toward -y (posterior), landmarks, right knee."""
    rng = np.random.default_rng(seed)
    pts, tri = testing.hex_lattice(1.5, 20.0)
    x, z = pts[:, 0], pts[:, 1]
    keep = (x / 22) ** 2 + (z / 20) ** 2 <= 1
    tri = tri[keep[tri].all(axis=1)]
    y = 0.04 * (x - 4) ** 2 + 0.01 * z ** 2 + 0.2 * rng.standard_normal(len(x))  # rims anterior of the ridge
    mesh = testing.sheet(np.column_stack([x, -10 + y, z]), tri, normal_sign_z=None,
                        outward_from=lambda c: c + [0.0, 1.0, 0.0])
    mesh.remove_unreferenced_vertices()
    v = mesh.vertices
    marks = {"sup": v[v[:, 2].argmax()], "inf": v[v[:, 2].argmin()], "med": v[v[:, 0].argmin()], "lat": v[v[:, 0].argmax()]}
    return mesh, marks


@settings(max_examples=8, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), rotvec=vectors, shift=shifts)
def test_mirrored_left_knee_swaps_facet_sides(seed, rotvec, shift):
    right, marks = _patella_like(seed)
    T_r = patellar_frame(**marks, side="R")
    labels_r = label_facets(right, T_r, side="R")
    assert {"medial", "lateral"} == set(labels_r)
    # mirror through the sagittal plane (faces re-wound so normals stay out of the cartilage), then move
    M = np.diag([-1.0, 1.0, 1.0])
    left = trimesh.Trimesh(right.vertices @ M, right.faces[:, ::-1], process=False)
    P = rigid(rotvec, shift)
    left.apply_transform(P)
    marks_l = {k: P[:3, :3] @ (M @ v) + P[:3, 3] for k, v in marks.items()}
    T_l = patellar_frame(**marks_l, side="L")
    labels_l = label_facets(left, T_l, side="L")
    np.testing.assert_array_equal(labels_l, labels_r)             # anatomy is kept face by face...
    x_r = (right.triangles_center - T_r[:3, 3]) @ T_r[:3, 0]
    x_l = (left.triangles_center - T_l[:3, 3]) @ T_l[:3, 0]
    np.testing.assert_allclose(x_l, -x_r, atol=1e-9)               # ...and the facets swap sides of x
    swapped = label_facets(left, T_l, side="R")                    # read as a right knee: labels swap
    np.testing.assert_array_equal(swapped == "lateral", labels_r == "medial")
