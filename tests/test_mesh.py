"""pfdea.mesh: loading and its checks, remeshing quality, sphere fit, articular/subchondral split."""
import hashlib

import numpy as np
import pytest
import trimesh
from scipy.optimize import least_squares

from pfdea.errors import InputError
from pfdea.mesh import (
    edge_stats,
    fit_sphere,
    load,
    orient_away_from,
    remesh,
    split_femoral_cartilage,
    split_patellar_cartilage,
)
from pfdea.paths import knee_geometry_dir
from pfdea.thickness import closest_point_on_surface


def shell_cap(r_in=20.0, r_out=22.5, n_arc=24, sections=48):
    """Closed hemispherical cartilage shell (outer cap, inner cap, flat rim ring at z = 0).

    The revolved profile winds it inside out (negative volume) on purpose: the split must fix it.
    """
    th = np.linspace(0.0, np.pi / 2, n_arc)
    outer = np.c_[r_out * np.sin(th), r_out * np.cos(th)]          # pole -> equator
    inner = np.c_[r_in * np.sin(th[::-1]), r_in * np.cos(th[::-1])]  # equator -> pole
    return trimesh.creation.revolve(np.vstack([outer, inner]), sections=sections)


def shell_parts(mesh):
    """Face index sets of the outer cap, inner cap and rim, from geometry alone."""
    c = mesh.triangles_center
    rim = np.abs(c[:, 2]) < 1e-9
    r = np.linalg.norm(c, axis=1)
    return np.flatnonzero(~rim & (r > 21.25)), np.flatnonzero(~rim & (r < 21.25)), np.flatnonzero(rim)


def sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ------------------------------------------------------------------ load


def test_load_metres_merges_vertices_and_leaves_file_alone(tmp_path):
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.02)
    path = tmp_path / "ball.stl"
    ball.export(path)  # STL stores 3 vertices per face
    before = sha(path)
    mesh, rep = load(path, units="m", return_report=True)
    assert sha(path) == before
    np.testing.assert_allclose(mesh.extents, ball.extents * 1000.0, rtol=1e-6)
    assert len(mesh.vertices) == len(ball.vertices) and len(mesh.faces) == len(ball.faces)
    assert rep.n_vertices_read == 3 * len(ball.faces)
    assert rep.n_duplicate_vertices_merged == 3 * len(ball.faces) - len(ball.vertices)
    assert rep.is_watertight and rep.n_degenerate_faces_removed == 0
    assert mesh.metadata["pfdea_load"]["units"] == "m"
    # face order and winding are the file's: normals still point out of the ball
    assert (np.einsum("ij,ij->i", mesh.face_normals, mesh.triangles_center) > 0).all()


@pytest.mark.parametrize("suffix", [".ply", ".obj"])
def test_load_ply_and_obj(tmp_path, suffix):
    box = trimesh.creation.box(extents=(10.0, 20.0, 30.0))
    path = tmp_path / f"box{suffix}"
    box.export(path)
    mesh = load(path)
    np.testing.assert_allclose(sorted(mesh.extents), [10.0, 20.0, 30.0])
    assert len(mesh.faces) == 12 and mesh.is_watertight


def test_degenerate_faces_are_removed_and_counted(tmp_path):
    box = trimesh.creation.box(extents=(10.0, 10.0, 10.0))
    v = np.vstack([box.vertices, [[0.0, 0.0, 5.0], [1.0, 0.0, 5.0], [2.0, 0.0, 5.0]]])
    f = np.vstack([box.faces, [[8, 9, 10]], [[0, 0, 1]]])  # collinear triangle, repeated vertex
    path = tmp_path / "box_bad.stl"
    trimesh.Trimesh(v, f, process=False).export(path)
    mesh, rep = load(path, return_report=True)
    assert rep.n_degenerate_faces_removed == 2
    assert rep.degenerate_faces.tolist() == [12, 13]
    assert len(mesh.faces) == 12 and mesh.is_watertight
    with pytest.raises(InputError, match=r"box_bad\.stl: 2 degenerate"):
        load(path, degenerate="error")


def _write(path, text):
    path.write_text(text)
    return path


def test_bad_files(tmp_path):
    cases = []
    cases.append((tmp_path / "missing.stl", "missing.stl: file not found"))
    empty = tmp_path / "empty.stl"
    empty.write_bytes(b"")
    cases.append((empty, "empty.stl: file is empty"))
    garbage = tmp_path / "garbage.stl"
    garbage.write_bytes(b"\x00\x01 this is not an stl file" * 3)
    cases.append((garbage, "garbage.stl: "))
    cases.append((_write(tmp_path / "mesh.vtk", "# vtk DataFile"), "unsupported file type"))
    cloud = tmp_path / "cloud.ply"
    trimesh.PointCloud(np.random.default_rng(0).uniform(size=(20, 3)) * 10).export(cloud)
    cases.append((cloud, "cloud.ply: not a triangle mesh"))
    two = tmp_path / "two.stl"  # a multi-solid ASCII STL reads as a scene of two meshes
    solid_a = trimesh.creation.box(extents=(10.0, 10.0, 10.0)).export(file_type="stl_ascii").replace("solid ", "solid a", 1)
    solid_b = trimesh.creation.box(extents=(5.0, 5.0, 5.0)).export(file_type="stl_ascii").replace("solid ", "solid b", 1)
    _write(two, solid_a + solid_b)
    cases.append((two, "two.stl: file holds a scene with 2 geometries"))
    nan = _write(tmp_path / "nan.obj", "v 0 0 0\nv 10 0 0\nv nan 10 0\nv 0 0 10\nf 1 2 3\nf 1 2 4\n")
    cases.append((nan, "nan.obj: 1 vertices have NaN or infinite"))
    flat = _write(tmp_path / "flat.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    cases.append((flat, "flat.obj: all 1 faces are degenerate"))
    for path, message in cases:
        with pytest.raises(InputError, match=message.replace(".", r"\.")):
            load(path)
    assert len(cases) >= 8


def test_unit_mix_ups(tmp_path):
    path = tmp_path / "patella_in_metres.stl"
    trimesh.creation.box(extents=(0.02, 0.03, 0.04)).export(path)
    with pytest.raises(InputError, match=r"patella_in_metres\.stl: .*looks like a file in metres.*units='m'"):
        load(path)
    assert load(path, units="m").extents.max() == pytest.approx(40.0)
    mm = tmp_path / "patella_in_mm.stl"
    trimesh.creation.box(extents=(20.0, 30.0, 40.0)).export(mm)
    with pytest.raises(InputError, match=r"patella_in_mm\.stl: .*looks like a file in millimetres"):
        load(mm, units="m")
    with pytest.raises(InputError, match=r"patella_in_mm\.stl: unknown units 'inch'"):
        load(mm, units="inch")
    with pytest.raises(InputError, match="degenerate="):
        load(mm, degenerate="keep")


# ------------------------------------------------------------------ remesh


def _hemisphere_sheet(radius=15.0):
    ball = trimesh.creation.icosphere(subdivisions=3, radius=radius)
    keep = ball.triangles_center[:, 2] > 0
    return trimesh.Trimesh(ball.vertices, ball.faces[keep], process=True)


@pytest.mark.parametrize("target", [1.0, 0.6])
def test_remesh_closed_solid_is_uniform_and_keeps_shape(target):
    ball = trimesh.creation.icosphere(subdivisions=2, radius=12.0)  # 320 coarse faces, edge ~ 2.6
    out, st = remesh(ball, target, return_stats=True)
    assert out.is_watertight
    assert abs(st.mean_mm - target) < 0.05 * target
    assert st.sd_mm < 0.2 * target
    np.testing.assert_allclose(edge_stats(out)["mean_mm"], st.mean_mm)
    assert st.hausdorff_mm < 0.15 * target + 0.02
    # stays on the sphere: vertices on the input facets, which lie within 12 mm of the centre
    r = np.linalg.norm(out.vertices, axis=1)
    assert r.max() <= 12.0 + 1e-6 and r.min() > 11.0


def test_remesh_open_sheet():
    sheet = _hemisphere_sheet()
    out, st = remesh(sheet, 1.0, return_stats=True)
    assert not out.is_watertight and len(out.outline().entities) == 1  # still one rim loop
    assert abs(st.mean_mm - 1.0) < 0.08 and st.sd_mm < 0.25
    assert st.hausdorff_mm < 0.2
    _, d, _ = closest_point_on_surface(sheet, out.vertices)
    assert d.max() < 1e-6  # vertices are projected onto the input
    assert abs(out.area - sheet.area) < 0.01 * sheet.area


def test_remesh_bad_input():
    ball = trimesh.creation.icosphere()
    for edge in (0.0, -1.0, float("nan"), "1"):
        with pytest.raises(InputError, match="edge_mm="):
            remesh(ball, edge)
    with pytest.raises(InputError, match="mesh: expected a trimesh"):
        remesh(ball.vertices, 1.0)


# ------------------------------------------------------------------ sphere fit


def test_fit_sphere_exact_and_with_noise():
    rng = np.random.default_rng(3)
    u = rng.standard_normal((400, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    center = np.array([12.0, -40.0, 105.0])
    c, r = fit_sphere(center + 31.5 * u)
    np.testing.assert_allclose(c, center, atol=1e-9)
    assert r == pytest.approx(31.5, abs=1e-9)
    # a partial cap with noise: compare with the geometric (orthogonal distance) fit of scipy
    cap = u[u[:, 2] > 0.3]
    pts = center + 31.5 * cap + 0.05 * rng.standard_normal(cap.shape)
    c, r = fit_sphere(pts)
    geo = least_squares(lambda x: np.linalg.norm(pts - x[:3], axis=1) - x[3], np.r_[pts.mean(0), 10.0]).x
    np.testing.assert_allclose(c, geo[:3], atol=0.05)
    assert r == pytest.approx(geo[3], abs=0.05)
    assert r == pytest.approx(31.5, abs=0.2)


def test_fit_sphere_refuses_degenerate_point_sets():
    with pytest.raises(InputError, match="at least 4 points, got 3"):
        fit_sphere([[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    with pytest.raises(InputError, match="one plane"):
        fit_sphere([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [3, 2, 0]])
    with pytest.raises(InputError, match="NaN"):
        fit_sphere([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, np.nan]])
    with pytest.raises(InputError, match=r"\(n, 3\)"):
        fit_sphere(np.zeros((5, 2)))


# ------------------------------------------------------------------ split


def test_split_femoral_shell_by_sphere_rule():
    shell = shell_cap()
    assert shell.is_watertight and shell.volume < 0  # inside out on purpose
    outer, inner, rim = shell_parts(shell)
    art, sub = split_femoral_cartilage(shell)
    art_idx, sub_idx = art.metadata["pfdea_parent_faces"], sub.metadata["pfdea_parent_faces"]
    assert set(outer) <= set(art_idx) and set(inner) <= set(sub_idx)
    assert len(np.intersect1d(art_idx, sub_idx)) == 0 and len(art_idx) + len(sub_idx) == len(shell.faces)
    assert len(art_idx) - len(outer) <= len(rim)  # only rim faces (dot ~ 0) may go either way
    # articular normals point out of the cartilage: away from the centre, toward the opposing body
    from_outer = np.isin(art_idx, outer)
    assert (np.einsum("ij,ij->i", art.face_normals, art.triangles_center)[from_outer] > 0).all()
    from_inner = np.isin(sub_idx, inner)  # subchondral normals point out of the cartilage too: to the bone
    assert (np.einsum("ij,ij->i", sub.face_normals, sub.triangles_center)[from_inner] < 0).all()
    np.testing.assert_allclose(art.triangles_center, shell.triangles_center[art_idx])


def test_split_patellar_shell_by_normal_rule():
    shell = shell_cap()
    outer, inner, rim = shell_parts(shell)
    art, sub = split_patellar_cartilage(shell, axis=[0, 0, 2.0])  # femur along +z
    art_idx = art.metadata["pfdea_parent_faces"]
    # expected from the seed's rule with the exact (outward) normals of the solid: outer cap
    # n.z = z/r >= 0 > -0.3; inner cap n.z = -z/r, articular only near the rim where z/r < 0.3;
    # the rim ring faces -z: subchondral
    c = shell.triangles_center
    inner_component = -c[inner, 2] / np.linalg.norm(c[inner], axis=1)
    clear = np.abs(inner_component + 0.3) > 0.05  # leave faces near the cut to the faceting
    expected_inner_art = set(inner[clear & (inner_component > -0.3)])
    expected_inner_sub = set(inner[clear & (inner_component <= -0.3)])
    assert set(outer) <= set(art_idx)
    assert expected_inner_art <= set(art_idx) and not expected_inner_sub & set(art_idx)
    assert not set(rim) & set(art_idx)
    assert len(art.faces) + len(sub.faces) == len(shell.faces)
    # the threshold moves the cut: at 0.0 no inner face is articular
    art0, _ = split_patellar_cartilage(shell, axis=[0, 0, 1], threshold=0.0)
    assert set(art0.metadata["pfdea_parent_faces"]) == set(outer)


def test_open_sheets_pass_through_oriented():
    sheet = _hemisphere_sheet(radius=22.5)
    flipped = trimesh.Trimesh(sheet.vertices, sheet.faces[:, ::-1], process=False)
    for s in (sheet, flipped):
        art, sub = split_femoral_cartilage(s)
        assert sub is None and len(art.faces) == len(sheet.faces)
        assert (np.einsum("ij,ij->i", art.face_normals, art.triangles_center) > 0).all()
        art, sub = split_patellar_cartilage(s, axis=[0, 0, 1])
        assert sub is None and (art.face_normals[:, 2] > -1e-9).all()
    bone = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    for body in (bone, bone.vertices):
        fixed = orient_away_from(flipped, body)
        assert (np.einsum("ij,ij->i", fixed.face_normals, fixed.triangles_center) > 0).all()
    assert (np.einsum("ij,ij->i", flipped.face_normals, flipped.triangles_center) < 0).all()  # input untouched


def test_split_bad_input():
    shell = shell_cap()
    with pytest.raises(InputError, match="axis="):
        split_patellar_cartilage(shell, axis=[0, 0, 0])
    with pytest.raises(InputError, match="threshold="):
        split_patellar_cartilage(shell, axis=[0, 0, 1], threshold=1.5)
    with pytest.raises(InputError, match="mesh: expected a trimesh"):
        split_femoral_cartilage(shell.vertices)
    with pytest.raises(InputError, match="body: expected a mesh"):
        orient_away_from(shell, np.zeros((0, 3)))


LENHART = knee_geometry_dir()


@pytest.mark.skipif(LENHART is None, reason="../shared/data/knee-geometry/lenhart2015 not present")
def test_lenhart_files_load_in_mm_and_pass_as_articular_sheets():
    expected = {"patella-bone": (17308, True), "patella-cartilage": (6052, False),
                "femur-cartilage": (29782, False), "femur-subchondral-bone": (19229, False)}
    meshes = {}
    for name, (n_faces, closed) in expected.items():
        path = LENHART / f"lenhart2015-R-{name}.stl"
        with pytest.raises(InputError, match="looks like a file in metres"):
            load(path)
        mesh, rep = load(path, units="m", return_report=True)
        assert len(mesh.faces) == n_faces and rep.is_watertight == closed
        assert rep.n_degenerate_faces_removed == 0
        meshes[name] = mesh
    np.testing.assert_allclose(meshes["patella-bone"].extents, [20.09876, 34.4343, 42.8512], atol=1e-4)
    # the files' articular normals already point out of the cartilage: the sheets pass unchanged
    art, sub = split_femoral_cartilage(meshes["femur-cartilage"])
    assert sub is None and np.allclose(art.face_normals, meshes["femur-cartilage"].face_normals)
    art, sub = split_patellar_cartilage(meshes["patella-cartilage"], axis=[-1, 0, 0])  # X anterior
    assert sub is None and np.allclose(art.face_normals, meshes["patella-cartilage"].face_normals)
