"""Tests of pfdea.synth.specimens: shapes, thickness targets (seed 4.1.2), poses, film, determinism."""
import json

import numpy as np
import pytest

from pfdea.synth import specimens as ph
from pfdea.errors import InputError

CONVERGENCE = (4.0, 2.0)


@pytest.fixture(scope="module")
def surfaces():
    return ph.knee_surfaces(ph.KneeShape.specimen(1), edge_mm=1.0)


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    out = tmp_path_factory.mktemp("phantom")
    # two convergence sizes, enough to check that the float64 PLY files are deterministic too
    return out, ph.write_specimens(out, seed=3, numbers=(1, 2), edge_mm=2.0, convergence_edges=CONVERGENCE)


def test_surfaces_closed_and_sized(surfaces):
    for name, m in surfaces.items():
        assert m.is_watertight and m.is_winding_consistent, name
        assert m.volume > 0, name
    # ovoid patella about 45 mm wide (seed: adult patella), femur about 80 mm wide
    pb = surfaces["patella_bone"].extents
    assert 42 < pb[0] < 48
    assert 70 < surfaces["femur_bone"].extents[0] < 90
    # triangle edge follows edge_mm on the cartilage
    assert 0.8 < surfaces["patella_cartilage"].edges_unique_length.mean() < 1.2


@pytest.mark.parametrize("edge", [4.0, 0.25])
def test_edge_range_watertight(edge):
    s = ph.knee_surfaces(ph.KneeShape.specimen(2), edge_mm=edge, bone_edge_mm=max(edge, 2.0))
    assert all(m.is_watertight for m in s.values())
    e = s["patella_cartilage"].edges_unique_length.mean()
    assert 0.7 * edge < e < 1.3 * edge


def test_left_knee_is_mirror():
    r = ph.knee_surfaces(ph.KneeShape(), edge_mm=3.0)
    left = ph.knee_surfaces(ph.KneeShape(side="L"), edge_mm=3.0)
    for k in r:
        assert left[k].is_watertight and left[k].volume > 0
        assert np.allclose(np.sort(left[k].vertices[:, 0]), np.sort(-r[k].vertices[:, 0]))


def test_lateral_trochlear_facet_higher_and_wider():
    s = ph.KneeShape()
    x = np.linspace(-35, 35, 701)
    r = ph.femur_bone_radius(s, x, np.radians(20.0))
    floor = x[np.argmin(np.where(np.abs(x) < 10, r, np.inf))]
    assert floor == pytest.approx(s.groove_x_mm, abs=0.5)
    lat_peak, med_peak = r[x > floor].max(), r[x < floor].max()
    assert lat_peak > med_peak + 1.5


def test_thickness_fields_taper_and_medial():
    s = ph.KneeShape.specimen(1)
    t_c = ph.patella_cartilage_thickness(s, s.patella_ridge_u_mm, ph._PC_V0)
    t_rim = ph.patella_cartilage_thickness(s, s.patella_ridge_u_mm, ph._PC_V0, rho=1.0)
    assert t_rim < 0.3 * t_c
    assert ph.patella_cartilage_thickness(s, -10.0, 2.0) > ph.patella_cartilage_thickness(s, 10.0, 2.0)
    s2 = ph.KneeShape.specimen(2)
    sup_lat = (0.5 * s2.patella_half_width_mm, 0.45 * s2.patella_half_height_mm)
    ratio2 = ph.patella_cartilage_thickness(s2, *sup_lat) / ph.patella_cartilage_thickness(s2, -sup_lat[0], sup_lat[1])
    ratio1 = ph.patella_cartilage_thickness(s, *sup_lat) / ph.patella_cartilage_thickness(s, -sup_lat[0], sup_lat[1])
    assert ratio2 < 0.75 * ratio1   # superior-lateral thinning of specimen 2


def test_poses_trends_and_force():
    s = ph.KneeShape.specimen(1)
    c, n, a, t, _ = ph.patella_samples(s, 1.0)
    lat = ph.femur_to_patella_local(s, c)[:, 0] > s.patella_ridge_u_mm

    def facet(pos):
        _, p, F = ph.analytic_contact(s, ph.pf_pose(s, *pos)["T_femur_patella"], c, n, a, t)
        return p, F

    p0, F0 = facet((15, "neutral"))
    pi, _ = facet((15, "ir5"))
    pe, _ = facet((15, "er5"))
    assert F0 == pytest.approx(ph.target_force(s, 15), rel=0.05)  # solved on a coarser mesh
    assert pi[lat].mean() > p0[lat].mean() > pe[lat].mean()       # IR loads the lateral facet
    assert pe[~lat].mean() > p0[~lat].mean() > pi[~lat].mean()    # ER the medial
    area = [a[facet((f, "neutral"))[0] > 0].sum() for f in (0, 45, 75)]
    assert area[0] < area[1] < area[2]                             # contact grows with flexion
    for pos in ph.validation_positions():
        p, _ = facet(pos)
        assert 0.15 < p[p > 0].mean() < 1.3 and p.max() < 1.6, pos
    # the scan pose leaves a clearance: no contact
    assert ph.analytic_contact(s, np.eye(4), c, n, a, t)[2] == 0.0


def test_pf_pose_rejects_bad_input():
    with pytest.raises(InputError, match="alignment"):
        ph.pf_pose(ph.KneeShape(), 15, "sideways")
    with pytest.raises(InputError, match="flexion"):
        ph.pf_pose(ph.KneeShape(), np.nan)
    with pytest.raises(InputError, match="side"):
        ph.KneeShape(side="X")
    with pytest.raises(InputError, match="number"):
        ph.KneeShape.specimen(3)


def test_film_frame_properties():
    s = ph.KneeShape.specimen(1)
    film = ph.FilmModel()
    T = ph.pf_pose(s, 15, "ir5")["T_femur_patella"]
    f = ph.film_frame(s, T, film, np.random.default_rng(1))
    assert f.shape == (44, 44)
    nz = f[f > 0]
    assert nz.min() >= film.threshold_mpa and f.max() <= film.saturation_mpa
    # quantised to the 8-bit levels
    q = nz / (film.saturation_mpa / film.levels)
    assert np.allclose(q, np.round(q))
    # lateral (high columns for a right knee) carries more load at IR
    assert f[:, 22:].sum() > f[:, :22].sum()
    again = ph.film_frame(s, T, film, np.random.default_rng(1))
    assert np.array_equal(f, again)


def test_written_layout_and_determinism(written, tmp_path):
    out, folders = written
    ph.simulate_experiments.cache_clear()   # recompute: the second write must not reuse the first
    ph.write_specimens(tmp_path, seed=3, numbers=(2,), edge_mm=2.0, convergence_edges=CONVERGENCE)
    files = sorted(p.relative_to(out) for p in (out / "specimens" / "specimen_2").rglob("*") if p.is_file())
    files2 = sorted(p.relative_to(tmp_path) for p in (tmp_path / "specimens" / "specimen_2").rglob("*") if p.is_file())
    assert len(files) > 50
    assert files == files2
    for rel in files:
        assert (out / rel).read_bytes() == (tmp_path / rel).read_bytes(), rel
    d = folders[0]
    info = json.loads((d / "specimen.json").read_text())
    assert info["synthetic"] is True and info["side"] == "R" and info["age"] == 52
    assert 0.35 < info["medial_facet_width_fraction"] < 0.5
    assert info["film_model"]["law"] == "log"
    trials = sorted(p.relative_to(d / "positions").as_posix() for p in (d / "positions").glob("*/trial_*"))
    assert len(trials) == 14 + 4 * 2
    assert "15_ir5/trial_3" in trials and "0_valgus5/trial_1" in trials


def test_written_files_read_back(written):
    from pfdea.mesh import load
    from pfdea.model import read_points
    from pfdea.sensor import read_iscan

    _, folders = written
    for d in folders:
        for stl in d.glob("*.stl"):
            m = load(stl)
            assert m.is_watertight, stl
        film = read_iscan(d / "positions" / "45_neutral" / "trial_2" / "pressure.csv")
        assert film.pressure.shape == (1, 44, 44) and film.spacing_mm == (1.27, 1.27)
        assert film.pressure.max() > 0.1
        dig = read_points(d / "positions" / "0_neutral" / "trial_1" / "digitizer.csv")
        per_face = dig.groupby(["body", "face"]).size()
        assert len(per_face) == 9 and per_face.between(25, 50).all()


def test_seed_changes_noise_not_geometry():
    T = np.eye(4)
    a = ph.block_points(T, 30, np.random.default_rng(1), 0.05)
    b = ph.block_points(T, 30, np.random.default_rng(2), 0.05)
    assert not a.equals(b)
    s = ph.KneeShape.specimen(2)
    pose = ph.pf_pose(s, 0, "neutral")["T_femur_patella"]
    f1 = ph.film_frame(s, pose, ph.FilmModel(), np.random.default_rng(1))
    f2 = ph.film_frame(s, pose, ph.FilmModel(), np.random.default_rng(2))
    assert not np.array_equal(f1, f2) and abs(f1.sum() - f2.sum()) < 0.1 * f1.sum()
