"""pfdea.mesh: loading and its checks, remeshing quality, sphere fit, articular/subchondral split."""
import hashlib
import struct

import numpy as np
import pytest
import trimesh
from scipy.optimize import least_squares

from pfdea.errors import InputError
from pfdea.mesh import (
    MeshWarning,
    boundary_loops,
    check_cartilage_size,
    diagnose,
    duplicate_faces,
    edge_stats,
    fill_holes,
    fit_sphere,
    load,
    orient_away_from,
    orientation_advice,
    remesh,
    remove_duplicate_faces,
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


def test_load_merges_vertices_as_matlab_unique_rows(tmp_path):
    """Vertex merging equals MATLAB ``unique(v, 'rows')`` by numpy.unique, kept in first-seen order.

    A float32 triangle soup whose faces share corners, some written as -0.0 and some as 0.0 (equal:
    one vertex), as a binary STL written by hand; the reference is numpy.unique(axis=0) here.
    """
    rng = np.random.default_rng(7)
    grid = np.stack(np.meshgrid(*[np.arange(-3, 4)] * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    corners = grid[rng.choice(len(grid), 30, replace=False)].astype(np.float32) * np.float32(2.5)
    corners[0] = 0.0
    corners = np.vstack([corners, -corners[:1]])                     # corner 30: -0.0, the same vertex as 0
    triples = np.unique(np.sort(rng.integers(0, 30, size=(400, 3)), axis=1), axis=0)
    triples = triples[(triples[:, 0] < triples[:, 1]) & (triples[:, 1] < triples[:, 2])]
    rng.shuffle(triples)
    triples[(triples == 0) & (rng.random(triples.shape) < 0.5)] = 30
    tri = corners[triples]
    tri = tri[np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1) > 0]
    path = tmp_path / "soup.stl"
    with open(path, "wb") as out:
        out.write(b"\0" * 80 + struct.pack("<I", len(tri)))
        for t in tri:
            out.write(struct.pack("<12fH", 0.0, 0.0, 0.0, *t.ravel().tolist(), 0))
    mesh, rep = load(path, anatomy=None, return_report=True)
    soup = tri.reshape(-1, 3).astype(np.float64)
    assert np.signbit(soup).any()
    _, first, inverse = np.unique(soup, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    assert len(mesh.faces) == len(tri) and rep.n_vertices_read == len(soup)
    np.testing.assert_array_equal(mesh.vertices, soup[first[order]])
    assert np.array_equal(np.signbit(mesh.vertices), np.signbit(soup[first[order]]))   # first row's sign kept
    np.testing.assert_array_equal(mesh.faces, rank[inverse.reshape(-1)].reshape(-1, 3))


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



# ------------------------------------------------------------------ centimetres, inches, anatomy
@pytest.mark.parametrize("name, anatomy, extents_mm, unit, factor, word", [
    ("patella_bone.stl", "patella", (43.0, 35.0, 20.0), "cm", 10.0, "centimetres"),
    ("patella_cartilage.stl", "patella_cartilage", (42.0, 30.0, 8.0), "in", 25.4, "inches"),
    ("femur_bone.stl", "femur", (80.0, 54.0, 138.0), "cm", 10.0, "centimetres"),
    ("lenhart2015-R-femur-cartilage.stl", "femur_cartilage", (69.0, 48.0, 66.0), "in", 25.4, "inches"),
])
def test_centimetres_and_inches_are_caught_and_converted(tmp_path, name, anatomy, extents_mm, unit, factor, word):
    path = tmp_path / name
    trimesh.creation.box(extents=np.array(extents_mm) / factor).export(path)  # the file is in cm / in
    escaped = name.replace(".", r"\.")
    with pytest.raises(InputError, match=escaped + r": largest extent .* mm \(read as mm\) is implausible for a "
                                          r"human .*" + word + r" .*units='" + unit + "'"):
        load(path)
    mesh, rep = load(path, units=unit, return_report=True)
    np.testing.assert_allclose(sorted(mesh.extents), sorted(extents_mm), rtol=1e-6)
    assert rep.units == unit and rep.scale == factor and rep.largest_extent_mm == pytest.approx(max(extents_mm))
    assert rep.anatomy == anatomy
    assert load(path, anatomy=None).extents.max() == pytest.approx(max(extents_mm) / factor)  # check off


def test_implausible_sizes_for_the_named_body(tmp_path):
    big = tmp_path / "patella_bone.stl"
    trimesh.creation.box(extents=(430.0, 350.0, 200.0)).export(big)  # 0.1 mm units: no unit fits
    with pytest.raises(InputError, match=r"implausible for a human patella \(25-80 mm\); no unit pfdea knows"):
        load(big)
    box = tmp_path / "thing.stl"  # no body in the name: the wide knee range (5-1000 mm)
    trimesh.creation.box(extents=(3.0, 2.0, 2.0)).export(box)
    with pytest.raises(InputError, match="human knee body"):
        load(box)
    assert load(box, anatomy=None).extents.max() == pytest.approx(3.0)
    with pytest.raises(InputError, match="anatomy="):
        load(box, anatomy="elbow")


# ------------------------------------------------------------------ PLY and OBJ written by hand
OCTA_V = 20.0 * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
OCTA_F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])


def ply_ascii():
    head = ("ply\nformat ascii 1.0\ncomment written by hand, like a scanner export\n"
            f"element vertex {len(OCTA_V)}\nproperty float x\nproperty float y\nproperty float z\n"
            f"element face {len(OCTA_F)}\nproperty list uchar int vertex_indices\nend_header\n")
    return (head + "".join(f"{x:g} {y:g} {z:g}\n" for x, y, z in OCTA_V)
            + "".join(f"3 {a} {b} {c}\n" for a, b, c in OCTA_F)).encode()


def ply_binary():
    head = ("ply\nformat binary_little_endian 1.0\n"
            f"element vertex {len(OCTA_V)}\nproperty float x\nproperty float y\nproperty float z\n"
            f"element face {len(OCTA_F)}\nproperty list uchar int vertex_indices\nend_header\n").encode()
    body = b"".join(struct.pack("<3f", *v) for v in OCTA_V)
    body += b"".join(struct.pack("<B3i", 3, *f) for f in OCTA_F)
    return head + body


def obj_text():
    # comments, an object and a group name, normals, v//vn faces, a material line; two faces
    # written as one quad (0, 2, 1, 3 around the equator is not planar, so quads use the top caps)
    lines = ["# hand-written OBJ", "mtllib none.mtl", "o patella", "g bone"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in OCTA_V]
    lines += ["vn 0 0 1"]
    lines += ["usemtl bone"] + [f"f {a + 1}//1 {b + 1}//1 {c + 1}//1" for a, b, c in OCTA_F]
    return ("\n".join(lines) + "\n").encode()


@pytest.mark.parametrize("suffix, data", [(".ply", ply_ascii()), (".ply", ply_binary()), (".obj", obj_text())],
                         ids=["ply-ascii", "ply-binary", "obj"])
def test_hand_written_ply_and_obj_load_like_stl(tmp_path, suffix, data):
    path = tmp_path / f"patella_bone{suffix}"
    path.write_bytes(data)
    stl = tmp_path / "patella_bone.stl"
    trimesh.Trimesh(OCTA_V, OCTA_F, process=False).export(stl)
    mesh, rep = load(path, return_report=True)
    ref = load(stl)
    np.testing.assert_allclose(mesh.triangles, ref.triangles, atol=1e-5)  # same faces, same order and winding
    np.testing.assert_allclose(mesh.vertices, OCTA_V, atol=1e-5)        # the file's vertex order
    np.testing.assert_array_equal(mesh.faces, OCTA_F)
    assert rep.is_watertight and rep.anatomy == "patella" and mesh.volume == pytest.approx(ref.volume, rel=1e-6)
    assert mesh.volume > 0  # winding (outward normals) as written


# ------------------------------------------------------------------ duplicated faces
def test_duplicated_faces_are_counted_removed_and_refused(tmp_path):
    ball = trimesh.creation.icosphere(subdivisions=3, radius=20.0)
    faces = np.vstack([ball.faces, ball.faces[[5, 17, 300]], ball.faces[[40]][:, ::-1]])  # 4 copies, one flipped
    doubled = trimesh.Trimesh(ball.vertices, faces, process=False)
    assert duplicate_faces(doubled).tolist() == [1280, 1281, 1282, 1283]
    assert doubled.area == pytest.approx(ball.area + 4 * ball.area_faces[[5, 17, 300, 40]].mean(), rel=0.01)
    path = tmp_path / "patella_bone.stl"
    doubled.export(path)
    with pytest.warns(MeshWarning, match=r"patella_bone\.stl: 4 duplicated faces .*count twice .*removed"):
        mesh, rep = load(path, return_report=True)
    assert rep.n_duplicate_faces_removed == 4 and rep.duplicate_faces.tolist() == [1280, 1281, 1282, 1283]
    assert len(mesh.faces) == 1280 and mesh.is_watertight and mesh.area == pytest.approx(ball.area)
    assert mesh.metadata["pfdea_load"]["n_duplicate_faces_removed"] == 4
    with pytest.raises(InputError, match=r"4 duplicated faces.*duplicates='remove'"):
        load(path, duplicates="error")
    # in memory: diagnosed, and the split says which fix applies (not "inside out")
    d = diagnose(doubled, "patella_cartilage")
    assert d.n_duplicate_faces == 4 and d.shape == "closed" and "remove_duplicate_faces" in d.advice
    with pytest.raises(InputError, match=r"4 duplicated faces.*remove_duplicate_faces") as err:
        split_patellar_cartilage(doubled, axis=[0, 0, 1])
    assert "orient_away_from" not in str(err.value)
    with pytest.raises(InputError, match="4 duplicated faces"):
        split_femoral_cartilage(doubled, sheet=False)
    fixed = remove_duplicate_faces(doubled)
    assert len(fixed.faces) == 1280 and fixed.is_watertight and diagnose(fixed).problems == ()


# ------------------------------------------------------------------ holes: a solid is not a sheet
def holed_shell(n_holes=3, seed=0):
    shell = shell_cap()
    outer, inner, _ = shell_parts(shell)
    rng = np.random.default_rng(seed)
    drop = np.r_[rng.choice(outer, n_holes - n_holes // 2, replace=False), rng.choice(inner, n_holes // 2, replace=False)]
    return shell, trimesh.Trimesh(shell.vertices, np.delete(shell.faces, drop, axis=0), process=False), drop


def test_closed_cartilage_with_holes_is_diagnosed_not_called_inside_out():
    shell, holed, drop = holed_shell(3)
    assert not holed.is_watertight
    d = diagnose(holed, "femur_cartilage")
    assert d.shape == "closed_with_holes" and not d.is_sheet and d.two_sided_fraction > 0.9
    assert [h["n_edges"] for h in d.holes] == [3, 3, 3]
    assert sum(h["area_mm2"] for h in d.holes) == pytest.approx(shell.area_faces[drop].sum(), rel=0.35)
    for split in (lambda m: split_femoral_cartilage(m), lambda m: split_patellar_cartilage(m, axis=[0, 0, 1])):
        with pytest.raises(InputError, match=r"closed cartilage solid .* with 3 holes \(boundary loops of 3, 3, 3 "
                                             r"edges.*fill_holes") as err:
            split(holed)
        assert "inside out" not in str(err.value)
    # orienting cannot fix it, and says so (the advice it used to get led back to the same error)
    with pytest.raises(InputError, match=r"flipping its normals cannot orient it.*fill_holes"):
        orient_away_from(holed, np.zeros((1, 3)))
    # following the advice works: the filled solid splits like the intact one
    filled = fill_holes(holed)
    assert filled.is_watertight and filled.metadata["pfdea_filled_holes"] == 3
    assert filled.volume == pytest.approx(shell.volume, rel=0.01)
    art, sub = split_femoral_cartilage(filled)
    art0, sub0 = split_femoral_cartilage(shell)
    assert abs(art.area - art0.area) < 0.02 * art0.area and abs(sub.area - sub0.area) < 0.02 * sub0.area
    # and sheet=False splits it as a solid, holes and all
    art1, _ = split_femoral_cartilage(holed, sheet=False)
    assert abs(art1.area - art0.area) < 0.02 * art0.area


def test_fill_holes_pinched_hole_and_open_sheet_rim():
    ball = trimesh.creation.icosphere(subdivisions=2, radius=20.0)
    pinched = trimesh.Trimesh(ball.vertices, np.delete(ball.faces, [0, 1, 2], axis=0), process=False)
    loops = boundary_loops(pinched)
    assert len(loops) == 1 and loops[0]["n_edges"] == 9  # one hole whose rim touches itself
    fixed = fill_holes(pinched)
    assert fixed.is_watertight and fixed.is_winding_consistent
    assert fixed.volume == pytest.approx(ball.volume, rel=0.01)
    sheet = _hemisphere_sheet(radius=22.5)
    (rim,) = boundary_loops(sheet)
    assert rim["length_mm"] == pytest.approx(sheet.outline().length, rel=1e-9)  # trimesh's own outline
    assert rim["n_edges"] == len(sheet.outline().entities[0].points) - 1
    assert fill_holes(sheet, max_edges=10).metadata["pfdea_filled_holes"] == 0  # a rim is no hole
    d = diagnose(sheet)
    assert d.is_sheet and d.shape == "open_sheet" and d.two_sided_fraction < 0.05 and "orient_away_from" in d.advice


# ------------------------------------------------------------------ too small to be a cartilage
def test_check_cartilage_size():
    tri = trimesh.Trimesh([[0, 0, 0], [1.2, 0, 0], [0, 1.0, 0], [1.2, 1.0, 0]], [[0, 1, 2], [1, 3, 2], [0, 2, 3]],
                          process=False)  # 3 faces (one overlapping), ~1.8 mm^2
    with pytest.raises(InputError, match=r"patella: 3 faces and 1\.8 mm\^2 is too small for a knee cartilage.*"
                                         r"min_area_mm2=0, min_faces=0"):
        check_cartilage_size(tri, "patella")
    assert check_cartilage_size(tri, "patella", min_area_mm2=0, min_faces=0) is tri
    sheet = _hemisphere_sheet(radius=15.0)  # ~1400 mm^2: the size of a patellar surface
    assert check_cartilage_size(sheet) is sheet
    with pytest.raises(InputError, match="too small"):
        check_cartilage_size(sheet, min_area_mm2=5000)
    doubled = trimesh.Trimesh(sheet.vertices, np.vstack([sheet.faces, sheet.faces[:2]]), process=False)
    with pytest.raises(InputError, match=r"femur: 2 duplicated faces .* count twice in contact area and force"):
        check_cartilage_size(doubled, "femur")
    with pytest.raises(InputError, match="min_faces"):
        check_cartilage_size(sheet, min_faces=-1)


def test_lenhart_sheets_are_diagnosed_as_open_sheets():
    for name in ("patella-cartilage", "femur-cartilage"):
        mesh = load(LENHART / f"lenhart2015-R-{name}.stl", units="m")
        d = diagnose(mesh, name)
        assert d.is_sheet and len(d.holes) == 1 and d.n_duplicate_faces == 0 and d.two_sided_fraction < 0.05
        check_cartilage_size(mesh, name)


def test_orientation_advice_names_the_fix_that_applies():
    shell, holed, _ = holed_shell(2)
    assert "fill_holes" in orientation_advice(holed) and "orient_away_from(articular" not in orientation_advice(holed)
    assert "split it first" in orientation_advice(shell)  # a whole closed solid given as "articular"
    doubled = trimesh.Trimesh(shell.vertices, np.vstack([shell.faces, shell.faces[:2]]), process=False)
    assert "remove_duplicate_faces" in orientation_advice(doubled)
    sheet = _hemisphere_sheet(radius=22.5)
    assert "orient_away_from(articular, bone)" in orientation_advice(sheet)
