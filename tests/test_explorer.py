"""The live what-if explorer (pfdea.viz.explorer, issue 25): its update callback gives
pfdea.contact.solve's numbers for the same pose, its perturbations are the joint's own coordinates,
the map shows the stresses, bad slider ranges and models without facets are refused, and the
offline sweep is a self-contained plotly figure.  No browser is needed (ipywidgets' comm is a
stand-in outside a kernel)."""
from __future__ import annotations

import io
import math

import numpy as np
import pytest
import trimesh

import pfdea.viz
from pfdea import facets, frames
from pfdea.contact import Cartilage, Material, solve
from pfdea.errors import InputError
from pfdea.model import Body, JointModel
from pfdea.viz.explorer import DEFAULT_RANGES, SWEEP_LEVELS, Explorer, explorer, explorer_sweep

FRAME = 150        # JAM's passive flexion, about 40 degrees of knee flexion


@pytest.fixture(scope="module")
def app():
    """The Lenhart knee in JAM's passive flexion, widgets built (shared; each test resets it)."""
    a = explorer("lenhart2015", vmax=3.0)
    a.controls
    return a


@pytest.fixture()
def lenhart_app(app):
    yield app
    c = app.controls
    app.reset()
    c["law"].value, c["hit_rule"].value = "linear", "first"
    c["E_mpa"].value, c["nu"].value = app.knee.material.E, app.knee.material.nu
    c["frame"].value = 0


def _reference(app, frame, material, hit_rule, **delta):
    """contact.solve at the pose rebuilt from JAM's states with the joint's coordinates changed."""
    from pfdea import opensim

    cm = app.knee.contact
    states = opensim.read_storage(opensim_states())
    coords = opensim.coordinate_values(states, cm.model, angles="rad").iloc[frame].drop("time").to_dict()
    names = {"tilt_deg": "pf_tilt_r", "spin_deg": "pf_rot_r", "flexion_deg": "pf_flex_r", "shift_mm": "pf_tz_r",
             "anterior_mm": "pf_tx_r", "superior_mm": "pf_ty_r"}
    for key, value in delta.items():
        coords[names[key]] += math.radians(value) if key.endswith("_deg") else value / 1000.0
    T = cm.pose(coords, in_degrees=False)
    ref = solve(cm.casting.transformed(T), cm.target, material, method="ray",
                max_depth_mm=cm.settings.max_proximity_mm, hit_rule=hit_rule)
    return T, ref


def opensim_states():
    from pfdea.paths import knee_geometry_dir

    return knee_geometry_dir() / "passive_flexion_states.sto"


def _check_numbers(app, ref):
    table = facets.summarize(ref, app.knee.labels).set_index("facet")
    for facet in ("lateral", "medial", "total"):
        for col in ("area_mm2", "mean_mpa", "peak_mpa", "force_n"):
            assert abs(app.numbers[f"{facet}_{col}"] - table.loc[facet, col]) <= 1e-12 * max(1.0, abs(table.loc[facet, col]))
    assert abs(app.numbers["force_n"] - np.linalg.norm(ref.force_vector)) <= 1e-12 * max(1.0, ref.force_n)


# ------------------------------------------------------------------------------------------------
def test_explorer_is_the_viz_function():
    assert pfdea.viz.explorer is explorer and callable(pfdea.viz.explorer_sweep)


def test_update_callback_equals_contact_solve_for_the_same_pose(lenhart_app):
    app = lenhart_app
    c = app.controls
    c["frame"].value = FRAME
    c["tilt_deg"].value = 2.5
    c["shift_mm"].value = 0.8
    c["spin_deg"].value = -1.5
    T, ref = _reference(app, FRAME, app.knee.material, "first", tilt_deg=2.5, shift_mm=0.8, spin_deg=-1.5)
    assert np.abs(app.pose(FRAME, tilt_deg=2.5, shift_mm=0.8, spin_deg=-1.5) - T).max() <= 1e-12
    assert ref.force_n > 10                                      # a loaded pose, not an empty one
    assert np.abs(app.result.stress - ref.stress).max() <= 1e-12
    assert np.array_equal(app.result.partner, ref.partner)
    assert abs(app.result.force_n - ref.force_n) <= 1e-12 * ref.force_n
    _check_numbers(app, ref)
    # JAM's own summary of the same result: total area and |F|
    stats = app.knee.contact.frame_stats(ref)
    assert abs(app.numbers["force_n"] - stats["force_n"]) <= 1e-9 * stats["force_n"]


def test_material_and_hit_rule_controls(lenhart_app):
    app = lenhart_app
    c = app.controls
    c["frame"].value = FRAME
    c["anterior_mm"].value = -0.4
    c["law"].value = "log"
    c["E_mpa"].value = 5.0
    c["nu"].value = 0.3
    c["hit_rule"].value = "facing"
    material = Material(E=c["E_mpa"].value, nu=c["nu"].value, law="log")
    _, ref = _reference(app, FRAME, material, "facing", anterior_mm=-0.4)
    assert app.material == material and app.hit_rule == "facing"
    assert np.abs(app.result.stress - ref.stress).max() <= 1e-12
    _check_numbers(app, ref)
    # the change from the base pose: the base is the same frame, material and rule, unmoved
    _, base = _reference(app, FRAME, material, "facing")
    assert abs(app.base_numbers["force_n"] - np.linalg.norm(base.force_vector)) <= 1e-12 * base.force_n
    assert app.numbers["force_n"] != app.base_numbers["force_n"]


def test_map_pixels_follow_the_stress_on_a_fixed_scale(lenhart_app):
    from PIL import Image

    app = lenhart_app
    c = app.controls
    c["frame"].value = FRAME
    raster = app.raster
    img = np.asarray(Image.open(io.BytesIO(app.image.value)).convert("RGB"))
    assert img.shape == raster.shape
    flat = img.reshape(-1, 3)
    stress = app.result.stress
    face = raster.pixel_face
    loaded = np.flatnonzero(stress[face] > 0)
    assert len(loaded) > 100
    k = loaded[np.argmax(stress[face[loaded]])]                         # the most loaded pixel
    level = min(int(stress[face[k]] * raster.levels / app.vmax), raster.levels - 1)
    assert flat[raster.pixels[k]].tolist() == raster.lut[level].tolist()
    k = loaded[np.argmin(stress[face[loaded]])]                         # the least loaded one
    level = min(int(stress[face[k]] * raster.levels / app.vmax), raster.levels - 1)
    assert flat[raster.pixels[k]].tolist() == raster.lut[level].tolist()
    free = np.flatnonzero(stress[face] == 0)[0]                         # no contact: the grey surface
    grey = flat[raster.pixels[free]].tolist()
    assert grey == raster.background.reshape(-1, 3)[raster.pixels[free]].tolist() and len(set(grey)) == 1
    assert (np.abs(raster.background.reshape(-1, 3)[raster.pixels].astype(int) - grey).max()) == 0
    vmax = app.vmax
    before = app.image.value
    c["tilt_deg"].value = 4.0
    assert app.image.value != before and app.vmax == vmax                # the map moved, its scale did not


def test_frame_slider_reset_and_text_plain(lenhart_app):
    app = lenhart_app
    c = app.controls
    c["frame"].value = FRAME
    c["superior_mm"].value = 1.0
    assert app.numbers != app.base_numbers
    app.reset()
    assert all(c[k].value == 0.0 for k in app.knee.perturbations)
    assert app.numbers == app.base_numbers
    bundle = app._repr_mimebundle_()
    assert "application/vnd.jupyter.widget-view+json" in bundle
    assert bundle["text/plain"] == app.summary() and "lenhart2015 pf_contact, 251 frame(s)" in app.summary()
    assert set(app.knee.perturbations) == set(DEFAULT_RANGES) - {"E_mpa", "nu"}
    assert app.snapshot_png()[:8] == b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------------------------------------------
# a JointModel: perturbations in the patellar facet frame (Grood & Suntay)
@pytest.fixture(scope="module")
def joint_model(lenhart):
    patella, femur, T_native = lenhart
    v = np.asarray(patella.surface.vertices)
    F = facets.patellar_frame(v[np.argmax(v[:, 1])], v[np.argmin(v[:, 1])], v[np.argmin(v[:, 2])],
                              v[np.argmax(v[:, 2])], side="R")
    labels = facets.label_facets(patella, F, side="R")
    knee = JointModel(femur=Body("femur", femur.surface, cartilage=femur),
                      patella=Body("patella", patella.surface, cartilage=patella, facet_labels=labels, frame=F),
                      side="R", name="Lenhart as a JointModel")
    return knee, T_native


def test_joint_model_perturbation_is_grood_suntay_in_the_facet_frame(joint_model):
    from scipy.spatial.transform import Rotation

    knee, T_native = joint_model
    app = Explorer(knee, T_native, vmax=2.0)
    F = knee.patella.frame
    delta = {"flexion_deg": 3.0, "tilt_deg": -2.0, "shift_mm": 0.5, "anterior_mm": -0.3}
    T = app.pose(**delta)
    got = frames.joint_angles(T_native @ F, T @ F, "PF", "R")
    assert set(got) == set(app.knee.perturbations)
    for key in got:
        assert abs(got[key] - delta.get(key, 0.0)) < 1e-9, key
    # independently: a pure shift moves the patella along the facet frame's x axis; a pure tilt turns it
    # about its own long (z) axis, lateral tilt negative about +z for a right knee (scipy's rotation)
    shift = app.pose(shift_mm=0.7)
    assert np.allclose(shift[:3, 3] - T_native[:3, 3], 0.7 * (T_native[:3, :3] @ F[:3, 0]), atol=1e-12)
    tilt = app.pose(tilt_deg=4.0)
    axis = T_native[:3, :3] @ F[:3, 2]
    R = Rotation.from_rotvec(-math.radians(4.0) * axis).as_matrix()
    assert np.allclose(tilt[:3, :3], R @ T_native[:3, :3], atol=1e-12)
    result = app.solve(**delta)
    ref = solve(knee.patella.cartilage.transformed(T), knee.femur.cartilage, Material(), method="ray",
                max_depth_mm=10.0, hit_rule="facing")
    assert ref.force_n > 1 and np.abs(result.stress - ref.stress).max() <= 1e-12


# ------------------------------------------------------------------------------------------------
# bad input
def _toy(labels=("medial", "lateral"), frame=np.eye(4)):
    square = np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    fem = trimesh.Trimesh(10 * square, [[0, 1, 2], [0, 2, 3]])
    pat = trimesh.Trimesh(5 * square - [0, 0, 0.5], [[0, 2, 1], [0, 3, 2]])

    def cart(m, n):
        return Cartilage(m, [2.0, 2.0], name=n, min_area_mm2=0, min_faces=0)

    return JointModel(femur=Body("femur", fem, cartilage=cart(fem, "femur")),
                      patella=Body("patella", pat, cartilage=cart(pat, "patella"),
                                   facet_labels=None if labels is None else np.array(labels), frame=frame))


@pytest.mark.parametrize("ranges, words", [
    ({"tilt_deg": (5.0, -5.0)}, "tilt_deg"),                         # low above high
    ({"tilt_deg": (1.0, 5.0)}, "base value"),                        # 0 (the base pose) outside
    ({"shift_mm": (-1.0, 1.0, 0.0)}, "step"),
    ({"shift_mm": (-1.0, 1.0, 5.0)}, "step"),
    ({"E_mpa": (0.0, 10.0)}, "E_mpa"),
    ({"E_mpa": (2.0, 10.0)}, "base value"),                          # the model's E = 1 MPa outside
    ({"nu": (0.1, 0.6)}, "nu"),
    ({"spin_deg": (-1.0, float("nan"))}, "finite"),
    ({"twist_deg": (-1.0, 1.0)}, "unknown slider"),
    ({"tilt_deg": "wide"}, "tilt_deg"),
    (["tilt_deg"], "ranges"),
])
def test_bad_slider_ranges_are_refused_by_name(ranges, words):
    with pytest.raises(InputError, match=words):
        Explorer(_toy(), ranges=ranges, vmax=1.0)


def test_models_without_facets_or_frame_are_refused():
    with pytest.raises(InputError, match="facet labels"):
        Explorer(_toy(labels=None), vmax=1.0)
    with pytest.raises(InputError, match="facet frame"):
        Explorer(_toy(frame=None), vmax=1.0)
    with pytest.raises(InputError, match="shape"):
        Explorer(_toy(labels=None), facets=np.array(["medial"]), vmax=1.0)
    with pytest.raises(InputError, match="unknown labels"):
        Explorer(_toy(labels=("medial", "middle")), vmax=1.0)
    with pytest.raises(InputError, match="JointModel"):
        Explorer(object(), vmax=1.0)
    app = Explorer(_toy())
    assert app.vmax == pytest.approx(Material().K * 0.5 / 4.0)       # the default scale: its peak, p = K d / h
    with pytest.raises(InputError, match="frames 0..0"):
        app.solve(frame=3)
    with pytest.raises(InputError, match="unknown"):
        app.solve(twist_deg=1.0)
    with pytest.raises(InputError, match="vmax"):
        Explorer(_toy(), vmax=0.0)


# ------------------------------------------------------------------------------------------------
# the offline sweep
def test_sweep_is_a_plotly_figure_of_the_solved_steps(app):
    model = app.knee.contact
    sweeps = {"flexion": [{"frame": 0, "label": "0"}, {"frame": FRAME, "label": "40"}],
              "tilt": [{"frame": FRAME, "tilt_deg": 3.0}]}
    fig, table = explorer_sweep(model, opensim_states(), sweeps=sweeps, vmax=2.0, return_table=True)
    assert len(fig.frames) == 3 and len(fig.layout.sliders) == 2
    assert [b.label for b in fig.layout.updatemenus[0].buttons][:2] == ["▶ flexion", "▶ tilt"]
    _, ref = _reference(app, FRAME, app.knee.material, "first", tilt_deg=3.0)
    levels = np.asarray(fig.frames[2].data[0].intensity)
    assert levels.dtype == np.uint16 and np.array_equal(levels, np.round(ref.stress / 2.0 * SWEEP_LEVELS))
    assert abs(table.force_n.iloc[2] - np.linalg.norm(ref.force_vector)) <= 1e-12 * ref.force_n
    assert fig.data[0].cmax == SWEEP_LEVELS and fig.data[0].colorbar.ticktext[-1] == "2"
    assert table.label.tolist() == ["0", "40", "0"]


def test_default_sweep_is_passive_flexion_0_to_90_and_a_tilt_sweep(app):
    fig = explorer_sweep(app.knee.contact, opensim_states())
    names = [s.currentvalue.prefix for s in fig.layout.sliders]
    assert [len(s.steps) for s in fig.layout.sliders] == [46, 21] and "pf_tilt_r" in names[1]
    assert [fig.layout.sliders[0].steps[i].label for i in (0, -1)] == ["0°", "90°"]
    assert [fig.layout.sliders[1].steps[i].label for i in (0, -1)] == ["-5°", "+5°"]
    assert len(fig.frames) == 67 and len(fig.to_json()) < 3e6      # the reports' offline export: test_reports


def test_bench_says_when_the_browser_was_not_measured():
    try:
        import playwright  # noqa: F401
    except ImportError:
        from pfdea.bench.explorer import browser

        assert browser(Explorer(_toy(), vmax=1.0)).startswith("not measured: playwright")
    else:
        pytest.skip("playwright is installed here: the bench measures the browser")


def test_show_sweep_does_not_autoplay(monkeypatch):
    import IPython.display

    from pfdea.viz.explorer import show_sweep

    shown = []
    monkeypatch.setattr(IPython.display, "display", shown.append)
    fig = explorer_sweep(_toy(), sweeps={"press": [{"superior_mm": -d} for d in (0.0, 0.1)]}, vmax=1.0)
    show_sweep(fig)
    html = shown[0].data
    assert "Plotly.addFrames" in html and "Plotly.animate" not in html       # frames there, not played on opening
    assert 'src="https://cdn.plot.ly' in html                               # linked here; the reports inline it
