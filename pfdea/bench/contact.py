"""Contact-solve benchmark: time per pose of each method against trimesh's intersector, and the
analytic error table (the cases come from :mod:`pfdea.testing`).

Prints, in one run (so that ratios compare like with like):

* the Lenhart 2015 knee: faces, time per pose (median of repeats) of ``method="ray"`` and
  ``method="seed"``, and of trimesh's own ray intersector (``trimesh.ray.ray_triangle``) answering
  the same depth query, as ratios;
* a rigid sphere pressed into a flat layer at 1.0, 0.5 and 0.25 mm edges (about 100k faces a side
  at 0.25 mm): the same timings;
* the analytic error table (method x edge size) of peak stress, force and contact area.
"""
from __future__ import annotations

import time

import numpy as np
import pandas as pd

from pfdea.contact import Material, solve
from pfdea.testing import lenhart_knee, sphere_on_layer, trimesh_depth

__all__ = ["median_time", "analytic_error_table", "main"]


def median_time(fn, repeats=7):
    """Median wall time (s) of ``repeats`` calls of ``fn()`` after one warm-up call.

    Examples
    --------
    >>> from pfdea.bench.contact import median_time
    >>> median_time(lambda: sum(range(10)), repeats=3) >= 0
    True
    """
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _timing_row(case, patella, femur, repeats, trimesh_repeats):
    from trimesh.ray.ray_triangle import RayMeshIntersector

    material = Material()
    t_ray = median_time(lambda: solve(patella, femur, material, method="ray"), repeats)
    t_seed = median_time(lambda: solve(patella, femur, material, method="seed"), repeats)
    intersector = RayMeshIntersector(femur.surface)
    depth_tm = trimesh_depth(intersector, patella, femur.normals)
    t_tm = median_time(lambda: trimesh_depth(intersector, patella, femur.normals), trimesh_repeats)
    ray = solve(patella, femur, material, method="ray")
    return {
        "case": case, "patella_faces": patella.n_faces, "femur_faces": femur.n_faces,
        "ray_ms": 1e3 * t_ray, "seed_ms": 1e3 * t_seed, "trimesh_ms": 1e3 * t_tm,
        "trimesh/ray": t_tm / t_ray, "seed/ray": t_seed / t_ray,
        "max|ray-trimesh| mm": float(np.abs(ray.depth - depth_tm).max()),
        "area_mm2": ray.area_mm2, "force_n": ray.force_n,
    }


def analytic_error_table(edges=(1.0, 0.5, 0.25), methods=("ray", "seed")) -> pd.DataFrame:
    """Relative errors of peak stress, force and area, sphere on layer (R 40 mm, d 1 mm), per method x edge.

    Examples
    --------
    >>> from pfdea.bench.contact import analytic_error_table
    >>> table = analytic_error_table(edges=(1.0,), methods=("ray",))
    >>> bool(table.loc[0, "force_err"] < 0.02)
    True
    """
    rows = []
    for edge in edges:
        patella, femur, ref = sphere_on_layer(edge)
        for method in methods:
            res = solve(patella, femur, Material(), method=method)
            rows.append({
                "method": method, "edge_mm": edge, "patella_faces": patella.n_faces,
                "peak_err": res.peak_mpa / ref["peak_mpa"] - 1.0,
                "force_err": res.force_n / ref["force_n"] - 1.0,
                "area_err": res.area_mm2 / ref["area_mm2"] - 1.0,
            })
    return pd.DataFrame(rows)


def main(repeats: int = 7) -> None:
    """Run the benchmark and print its tables (see the module docstring)."""
    pd.set_option("display.width", 200)
    pd.set_option("display.max_columns", 20)
    rows = []
    patella, femur, T = lenhart_knee()
    rows.append(_timing_row("Lenhart native", patella.transformed(T), femur, repeats, 3))
    for edge in (1.0, 0.5, 0.25):
        patella, femur, _ = sphere_on_layer(edge, patch_radius_mm=28.0, layer_half_width_mm=28.0)
        rows.append(_timing_row(f"sphere-on-layer {edge} mm", patella, femur, repeats if edge > 0.3 else 3, 1))
    print("Time per pose (median of repeats; trimesh = trimesh.ray.ray_triangle, same depth query)")
    print(pd.DataFrame(rows).round(4).to_string(index=False))
    print()
    print("Analytic errors, sphere (R 40 mm) 1 mm into a flat layer (relative; linear law)")
    print(analytic_error_table().round(5).to_string(index=False))

