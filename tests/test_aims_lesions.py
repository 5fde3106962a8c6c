"""Phantom lesions (pfdea.synth.lesions) and the lesion-aware Aim 3 study (pfdea.aims.lesions), issue 15."""
import json

import numpy as np
import pytest
import trimesh

from pfdea.errors import InputError
from pfdea.lesions import find_lesions
from pfdea.synth import lesions as sl


def _slab(thickness=3.0, half=15.0, z0=0.0):
    """A closed box slab, top face at z0, about 0.9 mm edges."""
    box = trimesh.creation.box(extents=[2 * half, 2 * half, thickness])
    box.apply_translation([0, 0, z0 - thickness / 2])
    for _ in range(5):
        box = box.subdivide()
    return box


def test_drill_makes_a_closed_tunnel_of_the_stated_size():
    slab = _slab(3.0)
    a, b = 4.0, 3.0
    holed, info = sl.drill(slab, [0, 0, 0], [0, 0, 1], [1, 0, 0], [a, b])
    assert holed.is_watertight and holed.is_winding_consistent and holed.volume > 0
    assert holed.euler_number == slab.euler_number - 2            # one tunnel: genus 1
    assert info["thickness_mm"] == pytest.approx(3.0, abs=1e-6)
    # the bone-side opening: the removed bottom faces, within 8 % of the ellipse (whole 0.9 mm faces)
    assert info["opening_area_mm2"] == pytest.approx(np.pi * a * b, rel=0.08)
    # removed volume: an elliptic frustum (semi-axes a, b at the bottom; + slope x t at the top)
    t, s = 3.0, sl.WALL_SLOPE
    A, B = a + s * t, b + s * t
    frustum = np.pi * t / 3 * (a * b + A * B + np.sqrt(a * b * A * B))
    assert slab.volume - holed.volume == pytest.approx(frustum, rel=0.10)


def test_drilled_slab_lesion_measured_by_find_lesions():
    cart = _slab(3.0)
    holed, _ = sl.drill(cart, [0, 0, 0], [0, 0, 1], [1, 0, 0], [4.0, 3.0])
    # articular side: what faces up (top and crater walls), as the patellar split rule keeps it
    keep = holed.face_normals[:, 2] > -0.3
    articular = trimesh.Trimesh(holed.vertices, holed.faces[keep], process=False)
    bone = _slab(6.0, half=16.0, z0=-3.0)          # its top is the cartilage's deep side
    thickness = np.clip(articular.triangles_center[:, 2] + 3.0, 0.05, None)
    m = find_lesions(articular, bone, thickness)
    assert m.n_lesions == 1
    assert m.lesion_area_mm2 == pytest.approx(np.pi * 4.0 * 3.0, rel=0.15)


def test_drill_refuses_holes_at_the_margin_and_open_meshes():
    slab = _slab(3.0)
    with pytest.raises(InputError, match="margin"):
        sl.drill(slab, [12.0, 0, 0], [0, 0, 1], [1, 0, 0], [3.0, 3.0])
    opened = trimesh.Trimesh(slab.vertices, slab.faces[1:], process=False)
    with pytest.raises(InputError, match="closed"):
        sl.drill(opened, [0, 0, 0], [0, 0, 1], [1, 0, 0], [3.0, 3.0])


def test_a_lesion_whose_crater_wall_folds_is_moved_inward_and_drilled():
    # seed 0, 60 subjects: p0045's planned lateral femoral lesion folds the crater wall where it was
    # planned (a 60-subject phantom of the default seed could not be written); it is moved 10 % toward
    # the facet's centre, as a lesion at the margin is, and the move is recorded in its plan
    from pfdea.synth.cohort import cohort

    subject = cohort(0, ids=["p0045"], n_subjects=60)["p0045"]
    planned = {p["name"]: p for p in sl.lesion_plan(subject.id, subject.group, subject.shape, 0)}
    mr, lesions = sl.drill_subject(subject, 0)
    moved = [les["name"] for les in lesions
             if any(les["plan"][k] != round(planned[les["name"]][k], 6) for k in ("lateral", "superior", "theta_deg")
                    if k in les["plan"])]
    assert moved == ["femur_lateral"]
    assert mr["femur_cartilage"].is_watertight and mr["patella_cartilage"].is_watertight


def test_plan_is_deterministic_per_subject_and_seed():
    from pfdea.synth.specimens import KneeShape

    shape = KneeShape(side="L")
    p = sl.lesion_plan("s18", "oa", shape, seed=0)
    assert p == sl.lesion_plan("s18", "oa", shape, seed=0)
    assert p != sl.lesion_plan("s18", "oa", shape, seed=1)
    assert p != sl.lesion_plan("s25", "oa", shape, seed=0)
    assert sl.lesion_plan("s18", "control", shape, seed=0) == []
    assert p[0]["name"] == "patella_lateral"          # every OA knee has its lateral-facet lesion
    # lateral-facet dominant: the medial lesion, when drawn, is smaller than any lateral one
    assert sl.PLAN["patella_medial"]["radius_mm"][1] < sl.PLAN["patella_lateral"]["radius_mm"][0]


@pytest.fixture(scope="module")
def cohort_pair(tmp_path_factory):
    from pfdea.synth import cohort as pc

    c = pc.cohort(seed=0, ids=["s04", "s03"])
    root = pc.write_cohort(tmp_path_factory.mktemp("lesions"), seed=0, cohort_obj=c)
    return c, root


def test_phantom_oa_cartilage_has_stated_holes_controls_untouched(cohort_pair):
    from pfdea.mesh import load

    c, root = cohort_pair
    truth = json.loads((root / "phantom.json").read_text())["truth"]
    assert "lesions" not in truth["s04"]
    stated = truth["s03"]["lesions"]
    assert {x["body"] for x in stated} <= {"patella", "femur"} and stated[0]["facet"] == "lateral"
    for sid, body in (("s04", "patella"), ("s04", "femur"), ("s03", "patella")):
        written = load(root / sid / "mr" / f"{body}_cartilage.stl")
        n_holes = sum(x["body"] == body for x in truth[sid].get("lesions", []))
        assert written.is_watertight and written.is_winding_consistent
        assert written.euler_number == 2 - 2 * n_holes, (sid, body)
    # a control's files are those of its in-memory meshes (nothing drilled)
    intact = load(root / "s04" / "mr" / "patella_cartilage.stl")
    assert len(intact.faces) == len(c["s04"].mr["patella_cartilage"].faces)


def test_phantom_lesion_found_at_its_stated_size(cohort_pair):
    from pfdea.aims import gait
    from pfdea.aims.lesions import subject_surfaces

    _, root = cohort_pair
    truth = json.loads((root / "phantom.json").read_text())["truth"]
    s = gait.load_subject(root, "s03", "oa", "L")
    surf = subject_surfaces(s)
    for body in ("patella", "femur"):
        stated = [x for x in truth["s03"]["lesions"] if x["body"] == body]
        found = surf[body].lesions.lesions
        assert len(found) == len(stated), body
        if stated:
            # found at the stated place, of about the stated area: the outline is whole bone faces,
            # and on the femur the sphere rule of the articular split puts the crater wall's far side
            # on the subchondral side, so the bone under it counts as bare too (measured 30-50 % above)
            centre = np.array(stated[0]["centre_mm"])
            got = found[["centroid_x", "centroid_y", "centroid_z"]].to_numpy()[0]
            assert np.linalg.norm(got - centre) < 1.5 + stated[0]["thickness_mm"]
            assert found.area_mm2.iloc[0] == pytest.approx(stated[0]["area_mm2"], rel=0.45)
    assert surf["patella"].lesions.lesions.facet.iloc[0] == "lateral"
    patella_stated = next(x for x in truth["s03"]["lesions"] if x["body"] == "patella")
    assert surf["patella"].lesion_area_mm2 == pytest.approx(patella_stated["area_mm2"], rel=0.15)


def test_study_build_on_the_example_cohort():
    from pfdea.aims import lesions as al
    from pfdea.synth.example import example_cohort_dir

    st = al.build(example_cohort_dir().parent, {"percents": [25]})
    assert st.name == "04_lesion_contact" and all(k.startswith("04_lesion_") for k in st)
    exp = st["04_lesion_exposed_load"]
    assert set(exp.model) == {"exposed_bone", "lesion_aware"}
    tot = exp[(exp.facet == "total") & (exp.model == "lesion_aware")]
    assert (tot[tot.group == "control"].exposed_force_n == 0).all()
    assert ((tot.exposed_force_n >= 0) & (tot.exposed_force_n <= tot.force_n + 1e-9)).all()
    parts = tot[["patella_bone_force_n", "femur_bone_force_n", "bone_on_bone_force_n"]].sum(axis=1)
    assert np.allclose(parts, tot.exposed_force_n)
    areas = st["04_lesion_area_check"]
    assert (areas[areas.group == "control"].lesion_area_mm2 == 0).all()
    oa_pat = areas[(areas.group == "oa") & (areas.body == "patella")]
    assert (oa_pat.lesion_area_mm2 > 0).all()
    assert np.allclose(oa_pat.lesion_area_mm2, oa_pat.stated_area_mm2, rtol=0.15)
    # femoral lesions too: their crater walls lie partly on the subchondral side of the sphere-rule
    # split (find_lesions' subchondral argument); without it they came out 31-52 % too large
    oa_fem = areas[(areas.group == "oa") & (areas.body == "femur") & (areas.stated_n > 0)]
    assert len(oa_fem) >= 1 and (oa_fem.lesion_area_mm2 > 0).all()
    assert np.allclose(oa_fem.lesion_area_mm2, oa_fem.stated_area_mm2, rtol=0.15)
    comp = st["04_lesion_comparison"]
    assert len(comp) == 6 and np.isfinite(comp.filter(like="cohens_d").to_numpy()).all()
    # the cartilage-only arm is Aim 3's own computation (pfdea.aims.gait.subject_contact)
    fs = st["04_lesion_facet_stress"]
    co = fs[fs.model == "cartilage_only"]
    la = fs[fs.model == "lesion_aware"]
    assert len(co) == len(la)
    # without lesions the lesion surfaces are the articular ones: the controls' exposed-bone model
    # (same material, solved the same way) gives exactly the cartilage-only numbers
    eb = fs[fs.model == "exposed_bone"]
    cols = ["area_mm2", "mean_mpa", "peak_mpa", "force_n"]
    ctrl = co.group == "control"
    assert ctrl.any()
    np.testing.assert_array_equal(co[ctrl][cols].to_numpy(), eb[eb.group == "control"][cols].to_numpy())
    # with lesions the bare bone adds springs: never less force on an OA knee
    oa_tot = (co.group == "oa") & (co.facet == "total")
    assert (eb[(eb.group == "oa") & (eb.facet == "total")].force_n.to_numpy()
            >= co[oa_tot].force_n.to_numpy() - 1e-9).all()
    with pytest.raises(InputError, match="unknown parameters"):
        al.build(example_cohort_dir().parent, {"nope": 1})
