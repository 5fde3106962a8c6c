"""Ray-engine benchmark: Embree against the exact float64 engine, the seed method, trimesh and the
bare Embree cast, per pose and over a whole trajectory (``python -m pfdea.bench``).

Printed in one run, so that every ratio compares timings of the same process on the same machine:

* per pose, on the Lenhart 2015 knee (6,052 patellar x 29,782 femoral faces, the benchmark's native
  pose of :func:`pfdea.testing.lenhart_knee`) and on the phantom knee of :mod:`pfdea.synth` at a
  0.25 mm edge (about 50k x 160k faces, specimen 1 at 30 degrees, neutral):

  - ``embree``: :func:`pfdea.contact.solve` as a user calls it (default ray method and engine);
  - ``floor``: a bare ``RaycastingScene.cast_rays`` of the same rays, repeated back to back (what
    the engine cannot beat), timed in blocks alternating with those of ``embree`` so that a busy
    spell of the host falls on both;
  - ``cast_in_solve``: the same bare cast timed inside ``embree`` (the solve's own call of it). Embree
    casts on all cores through TBB, whose worker threads are still spinning when casts follow each
    other at once but must be woken when other work ran in between, as in any solve: on the 2-core
    machine this raised the bare cast from 0.145 to 0.21 ms on the Lenhart knee (6,052 rays; at the
    phantom's 50k rays 3.25 against 3.30 ms), so ``floor`` is a floor that no caller doing anything
    between casts reaches; both ratios are printed;
  - ``exact``: the same solve with the float64 reference engine (``engine="exact"``);
  - ``seed``: the dissertation's method (``method="seed"``);
  - ``trimesh``: trimesh's own intersector (``trimesh.ray.ray_triangle``) answering the same
    depth query (:func:`pfdea.testing.trimesh_depth`);

  with the agreement of the two engines (largest depth difference, faces whose contact differs);
* issue 29, the light and the loaded pose: the default solve against the bare cast of its rays timed
  **alternately** (cast, solve, cast, solve...; medians of 300 alternations) at the Lenhart native
  pose (261 contacting faces) and at a loaded pose (:func:`loaded_pose`: frame 167, 60 degrees, of
  JAM's passive flexion pressed 2.39 mm into the trochlea, 2,399 of the 6,052 patellar faces in
  contact), with the solve's own CPU work (the cast answered from a cache) and trimesh's intersector
  at the loaded pose; and the same figures from apart to about 3,000 contacting faces
  (:func:`contact_growth`);
* frames per second of :func:`pfdea.contact.solve_trajectory` (per-frame and per-facet summaries
  included) over the 251 frames of OpenSim JAM's passive flexion of the same knee (its model's
  kinematics, read with :mod:`pfdea.opensim`; a synthetic 251-frame path when that is unavailable),
  and of the 101-frame smith2019 COMAK walking run (:func:`walking_run`, when :mod:`pfdea.jam` has
  ``read_jam_h5`` and ``shipped_contact_model``).

Targets (issue 10): Lenhart default ray <= 2 x the bare cast, >= 100 x faster than trimesh,
<= 2 ms a pose; phantom at 0.25 mm <= 50 ms a pose; trajectory >= 300 frames a second.  Issue 29: at
the loaded pose the default solve <= 2 x the alternately timed bare cast and >= 100 x faster than
trimesh.
"""
from __future__ import annotations

import time
import warnings

import numpy as np
import pandas as pd

from pfdea.contact import (
    ContactWarning,
    Material,
    patella_rays,
    solve,
    solve_trajectory,
)

__all__ = ["run", "pose_row", "cast_in_solve_ms", "lenhart_trajectory", "phantom_case", "loaded_pose",
           "alternating_row", "contact_growth", "walking_run", "LOADED_FRAME", "LOADED_FACES", "GROWTH_PRESSES"]

#: The loaded pose of issue 29: frame 167 of JAM's passive flexion of the Lenhart knee (60 degrees) ...
LOADED_FRAME = 167
#: ... pressed along the femoral x (anterior-posterior) axis until this many patellar faces carry a spring
#: (of 6,052; about 560 mm^2, the contact of loaded walking and stairs).
LOADED_FACES = 2399


def _median_ms(fn, repeats: int, warm_up: bool = True) -> float:
    """Median wall time (ms) of ``repeats`` calls (after one warm-up call unless told otherwise)."""
    return _interleaved_ms({"fn": fn}, repeats, rounds=1, warm_up=warm_up)["fn"]


def _interleaved_ms(fns: dict, repeats: int, rounds: int = 10, warm_up: bool = True) -> dict:
    """Median wall time (ms) of each callable over about ``repeats`` calls, timed in ``rounds``
    alternating blocks (after one warm-up call each unless told otherwise), so that a busy spell of
    the host falls on all of them alike and their ratio stays put."""
    if warm_up:
        for fn in fns.values():
            fn()
    samples = {name: [] for name in fns}
    per = max(1, repeats // rounds)
    for _ in range(rounds):
        for name, fn in fns.items():
            for _ in range(per):
                t0 = time.perf_counter()
                fn()
                samples[name].append(time.perf_counter() - t0)
    return {name: 1e3 * float(np.median(v)) for name, v in samples.items()}


def _floor(patella, femur):
    """The bare Embree cast of the rays ``solve`` casts for this pose (a callable)."""
    index = femur.ray_index("embree")
    rays = patella_rays(patella, femur)
    return lambda: index.cast(rays)


def cast_in_solve_ms(patella, femur, material, repeats: int) -> float:
    """Median time (ms) of the bare cast as :func:`pfdea.contact.solve` makes it, timed inside the solve.

    ``femur``'s Embree index times its own ``cast`` during ``repeats + 1`` solves (the first is left
    out); the hook is removed afterwards.

    Raises
    ------
    RuntimeError
        When the solves did not cast through that index (nothing was timed).
    """
    index = femur.ray_index("embree")
    cast, times = index.cast, []

    def timed(rays32):
        t0 = time.perf_counter()
        out = cast(rays32)
        times.append(time.perf_counter() - t0)
        return out

    index.cast = timed                   # an instance attribute: solve's call of index.cast lands here
    try:
        for _ in range(max(1, repeats) + 1):
            solve(patella, femur, material)
    finally:
        del index.cast
    if len(times) < 2:
        raise RuntimeError("solve did not cast through the femur's Embree index: nothing was timed")
    return 1e3 * float(np.median(times[1:]))


def phantom_case(edge_mm: float = 0.25, flexion_deg: float = 30.0):
    """``(patella posed, femur)`` of phantom specimen 1 at ``edge_mm`` and a true position pose.

    Examples
    --------
    >>> p, f = phantom_case(3.0)
    >>> p.n_faces < f.n_faces
    True
    """
    from pfdea.model import JointModel
    from pfdea.synth.specimens import KneeShape, knee_surfaces, landmarks, pf_pose

    shape = KneeShape.specimen(1)
    meshes = knee_surfaces(shape, float(edge_mm), bone_edge_mm=max(float(edge_mm), 1.5))
    model = JointModel.from_meshes(meshes, landmarks(shape), side=shape.side, name="phantom")
    T = pf_pose(shape, flexion_deg, "neutral")["T_femur_patella"]
    return model.patella.cartilage.transformed(T), model.femur.cartilage


def lenhart_trajectory(patella):
    """``(T_femur_patella (251, 4, 4), source)``: JAM's passive flexion of the Lenhart knee.

    Falls back to a synthetic 251-frame path (the native pose pressed in and out) when
    :mod:`pfdea.opensim` or the JAM files are not available.
    """
    from pfdea import paths
    from pfdea.testing import LENHART_NATIVE_OVERLAP_MM, LENHART_TOUCH_TX_MM

    try:
        from pfdea import opensim

        folder = paths.knee_geometry_dir()
        model = opensim.read_model(folder / "lenhart2015.osim")
        coords = opensim.coordinate_values(opensim.read_storage(folder / "passive_flexion_states.sto"), model)
        T = opensim.body_transform(model, "femur_distal_r", "patella_r", coords=coords)
        return np.asarray(T, dtype=float), "OpenSim JAM passive flexion, 0-90 deg"
    except Exception as err:  # noqa: BLE001 - any failure: use the synthetic path, and say so
        n = 251
        T = np.tile(np.eye(4), (n, 1, 1))
        T[:, 0, 3] = LENHART_TOUCH_TX_MM - LENHART_NATIVE_OVERLAP_MM * np.sin(np.linspace(0, np.pi, n)) * 2.0
        return T, f"synthetic press in and out ({type(err).__name__}: {err})"


def _pressed(T, press_mm: float) -> np.ndarray:
    """``T`` with the patella moved ``press_mm`` along the femoral -x axis (into the trochlea)."""
    T = np.array(T, dtype=float)
    T[0, 3] -= press_mm
    return T


def loaded_pose(patella, femur, n_faces: int = LOADED_FACES, frame: int = LOADED_FRAME):
    """``(T_femur_patella, press_mm, faces)``: frame ``frame`` of JAM's passive flexion
    (:func:`lenhart_trajectory`) pressed along the femoral -x axis until ``n_faces`` patellar faces
    carry a spring (bisection on the press; ``faces`` is the count reached, ``n_faces`` when found).
    With the defaults: 2.39 mm, 2,399 faces.
    """
    T0 = lenhart_trajectory(patella)[0][frame]

    def count(press):
        return int(solve(patella.transformed(_pressed(T0, press)), femur, Material()).in_contact.sum())

    lo, hi = -5.0, 5.0
    press, faces = hi, -1
    for _ in range(40):
        press = 0.5 * (lo + hi)
        faces = count(press)
        if faces == n_faces:
            break
        lo, hi = (press, hi) if faces < n_faces else (lo, press)
    return _pressed(T0, press), float(press), faces


def _work_us(patella, femur, material, repeats: int) -> float:
    """Median thread CPU time (us) of :func:`solve` with the femur's Embree cast answered from a cache:
    the solve's own per-face work, without the cast (CPU time: robust on a busy machine)."""
    index = femur.ray_index("embree")
    answer = index.cast(patella_rays(patella, femur))
    index.cast = lambda rays32: answer       # an instance attribute, removed again below
    try:
        times = []
        for _ in range(max(1, repeats) + 1):
            t0 = time.thread_time_ns()
            solve(patella, femur, material)
            times.append(time.thread_time_ns() - t0)
    finally:
        del index.cast
    return float(np.median(times[1:])) / 1e3


def alternating_row(case, patella, femur, alternations: int = 200, trimesh_repeats: int = 0) -> dict:
    """The default solve against the bare Embree cast of its rays, timed alternately (cast, solve,
    cast, solve, ...: both meet the same thread and cache state, issue 10), one pose.

    Returns
    -------
    dict
        ``faces`` (contacting), ``area_mm2``, ``solve_ms`` and ``cast_ms`` (medians over
        ``alternations``), ``solve/cast``, ``work_us`` (``_work_us``: the solve's own work, the
        cast answered from a cache), and with ``trimesh_repeats`` trimesh's intersector answering
        the same depth query (``trimesh_ms``, ``trimesh/solve``).
    """
    from trimesh.ray.ray_triangle import RayMeshIntersector

    from pfdea.testing import trimesh_depth

    material = Material()
    res = solve(patella, femur, material)
    times = _interleaved_ms({"solve": lambda: solve(patella, femur, material), "cast": _floor(patella, femur)},
                            alternations, rounds=alternations)
    row = {"case": case, "faces": int(res.in_contact.sum()), "area_mm2": res.area_mm2,
           "solve_ms": times["solve"], "cast_ms": times["cast"], "solve/cast": times["solve"] / times["cast"],
           "work_us": _work_us(patella, femur, material, alternations)}
    if trimesh_repeats:
        intersector = RayMeshIntersector(femur.surface)
        row["trimesh_ms"] = _median_ms(lambda: trimesh_depth(intersector, patella, femur.normals), trimesh_repeats)
        row["trimesh/solve"] = row["trimesh_ms"] / row["solve_ms"]
    return row


#: Presses (mm) of :func:`contact_growth`: from apart to about 3,000 contacting faces.
GROWTH_PRESSES = (-3.0, -1.5, -0.75, 0.0, 0.5, 1.0, 1.5, 2.0, 2.4, 3.0, 4.0, 6.0)


def contact_growth(patella, femur, presses=GROWTH_PRESSES, frame: int = LOADED_FRAME,
                   alternations: int = 100) -> pd.DataFrame:
    """How the solve's cost grows with the contact: :func:`alternating_row` at frame ``frame`` of the
    passive flexion pressed by each of ``presses`` (mm; negative: pulled out), 0 to about 3,000 faces."""
    T0 = lenhart_trajectory(patella)[0][frame]
    rows = [alternating_row(f"press {press:+.2f} mm", patella.transformed(_pressed(T0, press)), femur, alternations)
            for press in presses]
    return pd.DataFrame(rows)


def walking_run(repeats: int = 3):
    """Frames per second of the 101-frame smith2019 COMAK walking run (JAM's own HDF5 output, its
    contact model solved with :meth:`pfdea.jam.ContactModel.run`), or None when :mod:`pfdea.jam`
    lacks ``read_jam_h5`` or ``shipped_contact_model``.  Best of ``repeats`` runs after a warm-up."""
    try:
        from pfdea import jam
        from pfdea.datasets import data_path

        read, shipped = jam.read_jam_h5, jam.shipped_contact_model
    except (ImportError, AttributeError):
        return None
    walk = read(data_path("jam_resources", "smith2019_walking_0.h5"))
    model = shipped("smith2019")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model.run(walk.states.iloc[:3])
        best, out = np.inf, None
        for _ in range(max(1, repeats)):
            t0 = time.perf_counter()
            out = model.run(walk.states)
            best = min(best, time.perf_counter() - t0)
    return {"case": "smith2019 COMAK walking (JAM's HDF5, pfdea.jam.ContactModel.run)", "engine": "embree",
            "frames": len(out), "seconds": best, "frames_per_s": len(out) / best,
            "frames in contact": int((out.n_contact_faces > 0).sum()), "peak force_n": float(out.force_n.max())}


def pose_row(case, patella, femur, repeats, trimesh_repeats) -> dict:
    """One row of the per-pose table: every method timed on ``patella`` (posed) against ``femur``.

    Parameters
    ----------
    case : str
        The row's name.
    patella, femur : pfdea.contact.Cartilage
        Posed in one frame.
    repeats : int
        Timed calls of the Embree solve and the bare cast (a tenth of them, at least one, for
        the exact engine and the seed method).
    trimesh_repeats : int
        Timed calls of trimesh's intersector (0: not timed, NaN).

    Returns
    -------
    dict
        The timings (``*_ms``), their ratios, the engines' agreement (largest depth difference,
        faces whose contact differs), the contact faces, area and force.
    """
    from trimesh.ray.ray_triangle import RayMeshIntersector

    from pfdea.testing import trimesh_depth

    material = Material()
    embree = solve(patella, femur, material, engine="embree")
    exact = solve(patella, femur, material, engine="exact")
    times = {
        **_interleaved_ms({"embree": lambda: solve(patella, femur, material), "floor": _floor(patella, femur)},
                          repeats),
        "cast_in_solve": cast_in_solve_ms(patella, femur, material, repeats),
        "exact": _median_ms(lambda: solve(patella, femur, material, engine="exact"), max(1, repeats // 10)),
        "seed": _median_ms(lambda: solve(patella, femur, material, method="seed"), max(1, repeats // 10)),
    }
    if trimesh_repeats:
        intersector = RayMeshIntersector(femur.surface)
        times["trimesh"] = _median_ms(lambda: trimesh_depth(intersector, patella, femur.normals), trimesh_repeats,
                                      warm_up=trimesh_repeats > 1)
    else:
        times["trimesh"] = float("nan")
    either = embree.in_contact | exact.in_contact
    return {
        "case": case, "patella_faces": patella.n_faces, "femur_faces": femur.n_faces,
        **{f"{k}_ms": v for k, v in times.items()},
        "embree/floor": times["embree"] / times["floor"],
        "embree/cast_in_solve": times["embree"] / times["cast_in_solve"],
        "trimesh/embree": times["trimesh"] / times["embree"],
        "exact/embree": times["exact"] / times["embree"],
        "seed/embree": times["seed"] / times["embree"],
        "max|embree-exact| mm": float(np.abs(embree.depth - exact.depth)[either].max(initial=0.0)),
        "contact faces": int(exact.in_contact.sum()),
        "mask differences": int((embree.in_contact != exact.in_contact).sum()),
        "area_mm2": embree.area_mm2, "force_n": embree.force_n,
    }


def run(quick: bool = False) -> pd.DataFrame:
    """Run the benchmark, print its tables, return the per-pose table (trajectory rows appended).

    Parameters
    ----------
    quick : bool
        Fewer repeats, the phantom at 1 mm instead of 0.25 mm, trimesh on the Lenhart knee only
        (a smoke run; the figures of the issue need ``quick=False``).

    Returns
    -------
    pandas.DataFrame
        One row per case: the timings (ms), their ratios, the engines' agreement; the rows of the
        light and loaded poses (:func:`alternating_row`) and of :func:`contact_growth`; then one row
        per trajectory (each engine over the passive flexion, and the smith2019 walking run when
        :mod:`pfdea.jam` reads it) with ``frames``, ``seconds`` and ``frames_per_s``.
    """
    from pfdea import raycast
    from pfdea.testing import lenhart_knee

    pd.set_option("display.width", 250)
    pd.set_option("display.max_columns", 30)
    if not raycast.embree_available():
        print("Embree (open3d.t.geometry.RaycastingScene) is not importable: nothing to benchmark")
        return pd.DataFrame()
    repeats = 20 if quick else 200
    rows = []
    patella, femur, T = lenhart_knee()
    rows.append(pose_row("Lenhart native", patella.transformed(T), femur, repeats, 1 if quick else 3))
    edge = 1.0 if quick else 0.25
    patella_ph, femur_ph = phantom_case(edge)
    rows.append(pose_row(f"phantom {edge:g} mm, 30 deg", patella_ph, femur_ph, max(3, repeats // 10),
                           0 if quick else 1))
    table = pd.DataFrame(rows)
    print("Time per pose (ms, median of repeats; floor = bare RaycastingScene.cast_rays of the same rays back to "
          "back; cast_in_solve = that cast timed inside the solve)")
    shown = table.round(4)
    shown["max|embree-exact| mm"] = table["max|embree-exact| mm"].map("{:.1e}".format)
    print(shown.to_string(index=False))

    # issue 29: the light and the loaded pose against the bare cast timed alternately
    patella, femur, T = lenhart_knee()
    T_loaded, press, faces = loaded_pose(patella, femur)
    alternations = 30 if quick else 300
    loaded = [alternating_row("Lenhart native (light)", patella.transformed(T), femur, alternations),
              alternating_row(f"JAM passive flexion frame {LOADED_FRAME} (60 deg) pressed {press:.2f} mm (loaded)",
                              patella.transformed(T_loaded), femur, alternations, trimesh_repeats=1 if quick else 3)]
    print()
    print(f"Light and loaded pose (issue 29): default solve and the bare cast of its rays timed alternately (cast, "
          f"solve, ...; medians of {alternations} alternations); work_us = the solve's CPU time with the cast "
          f"answered from a cache; trimesh = trimesh.ray.ray_triangle, same depth query")
    print(pd.DataFrame(loaded).round(3).to_string(index=False))
    growth = contact_growth(patella, femur, alternations=20 if quick else 100,
                            presses=(-1.5, 0.0, 2.4) if quick else GROWTH_PRESSES)
    print()
    print(f"Cost against contact size: frame {LOADED_FRAME} pressed in and out (medians of alternations)")
    print(growth.round(3).to_string(index=False))
    table = pd.concat([table, pd.DataFrame(loaded), growth], ignore_index=True)

    traj_rows = []
    patella, femur = lenhart_knee()[:2]
    poses, source = lenhart_trajectory(patella)
    labels = np.where(patella.centers[:, 2] > np.median(patella.centers[:, 2]), "lateral", "medial")
    for engine in ("embree", "exact"):
        if engine == "exact" and quick:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ContactWarning)
            solve_trajectory(patella, femur, Material(), poses[:3], labels=labels, engine=engine)  # warm-up
            best = min((solve_trajectory(patella, femur, Material(), poses, labels=labels, engine=engine)
                        for _ in range(1 if engine == "exact" or quick else 3)), key=lambda t: t.seconds)
        traj_rows.append({"case": f"Lenhart trajectory ({source})", "engine": engine, "frames": best.n_frames,
                          "seconds": best.seconds, "frames_per_s": best.frames_per_second,
                          "frames in contact": int((best.frames.n_faces > 0).sum()),
                          "peak force_n": float(best.frames.force_n.max())})
    walk = walking_run(1 if quick else 3)
    if walk is not None:
        traj_rows.append(walk)
    print()
    print("Whole trajectory, solve_trajectory with per-frame and per-facet summaries (best of runs)")
    print(pd.DataFrame(traj_rows).round(3).to_string(index=False))
    return pd.concat([table, pd.DataFrame(traj_rows)], ignore_index=True)


def main() -> None:
    """``python -m pfdea.bench`` entry: the full benchmark."""
    run(quick=False)


if __name__ == "__main__":
    main()
