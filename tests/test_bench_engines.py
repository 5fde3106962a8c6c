"""pfdea.bench.engines: the ray-engine benchmark's per-pose row on a small analytic pair (a smoke run;
the benchmark itself prints figures and is not a timed test)."""
import numpy as np
import pytest

from pfdea import raycast
from pfdea.bench import engines
from pfdea.contact import Material, solve
from pfdea.testing import flat_on_flat

pytestmark = pytest.mark.skipif(not raycast.embree_available(), reason="open3d RaycastingScene not importable")


def test_pose_row_times_every_method_and_compares_the_engines():
    patella, femur = flat_on_flat(1.0, depth_mm=0.5)
    row = engines.pose_row("flat", patella, femur, repeats=2, trimesh_repeats=1)
    for name in ("embree", "floor", "cast_in_solve", "exact", "seed", "trimesh"):
        assert np.isfinite(row[f"{name}_ms"]) and row[f"{name}_ms"] > 0, name
    assert row["patella_faces"] == patella.n_faces and row["femur_faces"] == femur.n_faces
    assert row["contact faces"] == patella.n_faces and row["mask differences"] == 0   # the whole square touches
    assert row["max|embree-exact| mm"] < 1e-9
    assert row["area_mm2"] == pytest.approx(100.0) and row["force_n"] == pytest.approx(
        solve(patella, femur, Material(), engine="exact").force_n)


def test_cast_in_solve_refuses_a_solve_that_does_not_cast_through_the_index(monkeypatch):
    patella, femur = flat_on_flat(2.0)
    monkeypatch.setattr(engines, "solve", lambda *args, **kwargs: None)    # casts nothing
    with pytest.raises(RuntimeError, match="nothing was timed"):
        engines.cast_in_solve_ms(patella, femur, Material(), repeats=2)
    assert "cast" not in vars(femur.ray_index("embree"))                   # the timing hook is removed again


def test_alternating_row_times_the_solve_against_its_bare_cast():
    patella, femur = flat_on_flat(1.0, depth_mm=0.5)
    row = engines.alternating_row("flat", patella, femur, alternations=3, trimesh_repeats=1)
    for name in ("solve_ms", "cast_ms", "work_us", "trimesh_ms"):
        assert np.isfinite(row[name]) and row[name] > 0, name
    assert row["solve/cast"] == pytest.approx(row["solve_ms"] / row["cast_ms"])
    assert row["faces"] == patella.n_faces and row["area_mm2"] == pytest.approx(100.0)
    assert "cast" not in vars(femur.ray_index("embree"))                   # the cached cast is removed again
