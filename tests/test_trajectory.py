"""pfdea.contact.solve_trajectory: a whole motion in one call, checked frame by frame against a
loop of solve() + pfdea.facets.summarize calls."""
import warnings

import numpy as np
import pandas as pd
import pytest
from conftest import random_rigid
from scipy.spatial.transform import Rotation

from pfdea import raycast, testing
from pfdea.contact import (
    TRAJECTORY_COLUMNS,
    ContactWarning,
    Material,
    solve,
    solve_trajectory,
)
from pfdea.errors import InputError
from pfdea.facets import summarize

ENGINES = [e for e in raycast.ENGINES if e == "exact" or raycast.embree_available()]
MATERIAL = Material(E=10.0, nu=0.45)


def _loop(patella, femur, poses, labels=None, femur_poses=None, **kw):
    """The reference: one solve() per frame (and summarize() per frame when labels are given)."""
    results, tables = [], []
    for i, T in enumerate(poses):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ContactWarning)
            if femur_poses is None:
                res = solve(patella.transformed(T), femur, MATERIAL, **kw)
                frame = None
            else:
                res = solve(patella.transformed(T), femur.transformed(femur_poses[i]), MATERIAL, **kw)
                frame = femur_poses[i]
        results.append(res)
        if labels is not None:
            tables.append(summarize(res, labels, frame=frame).assign(frame=i))
    return results, (pd.concat(tables, ignore_index=True) if tables else None)


def _check_against_loop(traj, results, table, femur_poses=None):
    f = traj.frames
    assert list(f.columns) == list(TRAJECTORY_COLUMNS) and len(f) == len(results)
    assert (f.frame.values == np.arange(len(results))).all()
    for i, res in enumerate(results):
        row = f.iloc[i]
        assert row.area_mm2 == pytest.approx(res.area_mm2, rel=1e-9, abs=1e-9)
        assert row.force_n == pytest.approx(res.force_n, rel=1e-9, abs=1e-9)
        assert row.peak_mpa == pytest.approx(res.peak_mpa, rel=1e-9, abs=1e-12)
        stress = res.stress[res.in_contact]
        assert row.mean_mpa == pytest.approx(stress.mean() if len(stress) else 0.0, rel=1e-9, abs=1e-12)
        assert row.n_faces == res.in_contact.sum() and row.n_beyond_search == res.n_beyond_search
        assert row.n_over_thickness == res.n_over_thickness
        force = res.force_vector if femur_poses is None else femur_poses[i][:3, :3].T @ res.force_vector
        np.testing.assert_allclose(row[["force_x_n", "force_y_n", "force_z_n"]].astype(float), force, atol=1e-8)
        if res.force_n > 0:
            load = res.stress * res.areas
            cop = load @ res.centers / load.sum()
            if femur_poses is not None:
                cop = (cop - femur_poses[i][:3, 3]) @ femur_poses[i][:3, :3]
            np.testing.assert_allclose(row[["cop_x", "cop_y", "cop_z"]].astype(float), cop, atol=1e-8)
        if traj.depth is not None:
            np.testing.assert_array_equal(traj.in_contact[i], res.in_contact)
            np.testing.assert_array_equal(traj.partner[i], res.partner)
            np.testing.assert_allclose(traj.depth[i], res.depth, rtol=0, atol=1e-12)
            np.testing.assert_allclose(traj.stress[i], res.stress, rtol=1e-9, atol=1e-12)
    if table is not None:
        got = traj.facets
        assert list(got.columns) == ["frame"] + list(table.columns.drop("frame"))
        want = table[got.columns]
        assert (got.facet.values == want.facet.values).all() and (got.frame.values == want.frame.values).all()
        num = got.columns.drop(["frame", "facet"])
        np.testing.assert_allclose(got[num].to_numpy(float), want[num].to_numpy(float), rtol=1e-9, atol=1e-8)


@pytest.fixture(scope="module")
def lenhart_path(lenhart):
    """The Lenhart knee (conftest) along a 24-pose path, with lateral/medial labels."""
    patella, femur, T = lenhart
    rng = np.random.default_rng(5)
    poses = []
    for k in range(24):   # a wobbly path into the trochlea and out (apart at both ends)
        S = np.eye(4)
        S[:3, :3] = Rotation.from_rotvec(0.02 * rng.standard_normal(3)).as_matrix()
        S[:3, 3] = [1.2 - 2.6 * np.sin(np.pi * k / 23), 0.3 * rng.standard_normal(), 0.3 * rng.standard_normal()]
        poses.append(S @ T)
    labels = np.where(patella.centers[:, 2] > np.median(patella.centers[:, 2]), "lateral", "medial")
    return patella, femur, np.array(poses), labels


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("rule", ["facing", "first"])
def test_lenhart_trajectory_equals_a_loop_of_solves(lenhart_path, engine, rule):
    patella, femur, poses, labels = lenhart_path
    kw = {"engine": engine, "hit_rule": rule, "max_depth_mm": 10.0 if rule == "facing" else 20.0}
    traj = solve_trajectory(patella, femur, MATERIAL, poses, labels=labels, per_face=True, **kw)
    results, table = _loop(patella, femur, poses, labels, **kw)
    assert traj.frames.area_mm2.iloc[0] == 0 and (traj.frames.area_mm2 > 0).sum() > 15
    _check_against_loop(traj, results, table)
    assert traj.engine == engine and traj.hit_rule == rule and traj.n_frames == len(poses)
    assert traj.frames_per_second > 0 and traj.warnings == ()


def test_seed_method_trajectory_equals_a_loop_of_solves(lenhart_path):
    patella, femur, poses, labels = lenhart_path
    traj = solve_trajectory(patella, femur, MATERIAL, poses[::4], labels=labels, per_face=True, method="seed")
    results, table = _loop(patella, femur, poses[::4], labels, method="seed")
    _check_against_loop(traj, results, table)
    assert traj.method == "seed" and traj.engine == ""


@pytest.mark.parametrize("engine", ENGINES)
def test_both_bodies_posed_in_a_common_frame(engine):
    patella, femur, _ = testing.sphere_on_layer(1.0, depth_mm=1.0)
    rng = np.random.default_rng(2)
    lifts = np.linspace(1.5, -0.8, 12)
    rel = np.tile(np.eye(4), (len(lifts), 1, 1))
    rel[:, 2, 3] = lifts
    world_femur = np.array([random_rigid(rng) for _ in lifts])
    world_patella = world_femur @ rel
    traj = solve_trajectory(patella, femur, MATERIAL, (world_patella, world_femur), engine=engine,
                            labels=np.where(patella.centers[:, 0] > 0, "lateral", "medial"))
    results, table = _loop(patella, femur, world_patella, np.where(patella.centers[:, 0] > 0, "lateral", "medial"),
                           femur_poses=world_femur, engine=engine)
    _check_against_loop(traj, results, table, femur_poses=world_femur)
    # the same motion given relative to the femur: the same numbers, in the same (femur) frame
    same = solve_trajectory(patella, femur, MATERIAL, rel, engine=engine)
    np.testing.assert_allclose(same.frames.to_numpy(float), traj.frames.to_numpy(float), rtol=1e-9, atol=1e-7)
    force = traj.frames.force_n.to_numpy()
    assert force[0] == 0 and (np.diff(force[force > 0]) > 0).all()    # deeper, more force


def test_phantom_trajectory(phantom_raw_2mm):
    from pfdea.aims.validation import load_specimen

    model = load_specimen(phantom_raw_2mm / "specimens" / "specimen_1")
    poses = np.array([np.asarray(v["T_femur_patella"], float).reshape(4, 4) for v in model.info["true_poses"].values()])
    patella, femur = model.patella.cartilage, model.femur.cartilage
    traj = solve_trajectory(patella, femur, MATERIAL, poses, per_face=True)
    results, _ = _loop(patella, femur, poses)
    _check_against_loop(traj, results, None)
    assert (traj.frames.force_n > 0).all()


def test_frames_beyond_the_search_give_one_warning():
    patella, femur = testing.flat_on_flat(1.0, depth_mm=0.0)
    T = np.tile(np.eye(4), (5, 1, 1))
    T[:, 2, 3] = [-1.0, -11.0, -2.0, -12.0, 0.5]      # 1, 11, 2, 12 mm deep, then apart
    with pytest.warns(ContactWarning) as caught:
        traj = solve_trajectory(patella, femur, Material(), T)
    assert len(caught) == 1 and "2 of 5 frames (frames 1, 3)" in str(caught[0].message)
    assert traj.frames.n_beyond_search.tolist() == [0, patella.n_faces, 0, patella.n_faces, 0]
    assert traj.warnings and "n_beyond_search" in traj.warnings[0]
    assert traj.frames.n_faces.tolist() == [patella.n_faces, 0, patella.n_faces, 0, 0]


def test_progress_bar_is_shown_on_request(capsys):
    patella, femur = testing.flat_on_flat(2.0)
    T = np.tile(np.eye(4), (3, 1, 1))
    solve_trajectory(patella, femur, Material(), T, progress=True)
    assert "contact frames" in capsys.readouterr().err
    solve_trajectory(patella, femur, Material(), T)            # 3 frames: no bar by default
    assert "contact frames" not in capsys.readouterr().err


@pytest.mark.parametrize("poses, kwargs, match", [
    (np.eye(4), {}, "shape"),
    (np.zeros((0, 4, 4)), {}, "no frames"),
    (np.array([np.eye(4), np.diag([1.0, 1.0, -1.0, 1.0])]), {}, r"T_femur_patella\[1\]"),
    (np.array([np.eye(4), 2 * np.eye(4)]), {}, "orthonormal|last row"),
    ((np.tile(np.eye(4), (3, 1, 1)), np.tile(np.eye(4), (2, 1, 1))), {}, "differ in shape"),
    (np.tile(np.eye(4), (2, 1, 1)), {"max_depth": 3.0}, "unknown keyword"),
    (np.tile(np.eye(4), (2, 1, 1)), {"hit_rule": "last"}, "hit_rule="),
    (np.tile(np.eye(4), (2, 1, 1)), {"labels": ["medial"]}, "labels"),
])
def test_bad_input_is_refused(poses, kwargs, match):
    patella, femur = testing.flat_on_flat(2.0)
    with pytest.raises(InputError, match=match):
        solve_trajectory(patella, femur, Material(), poses, **kwargs)
