"""Seating benchmark: time of a load-driven seating solve (:func:`pfdea.equilibrium.seat_joint`, rig
loads of seed 3.1.2) on phantom specimen positions, against one contact solve of the same pose.

The specimen is the study's phantom specimen 1 (``data/raw/specimens/specimen_1``, 1 mm cartilage
edges) when it has been generated, otherwise the same specimen written to a temporary folder.
The pose is the cube-frame pose of the position's first trial, as in Aim 2.  Per position and
choice of unknowns it prints the median wall time of repeated seatings (after the first, which
also builds the femur's ray index, reported on its own line), the contact solves and Newton steps
they took, how far the patella moved, and the time of one contact solve, for the contact solve's
default ray engine and for the exact (pure numpy) one.  Target (issue 12): a seating solve takes at
most 0.5 s.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["POSITIONS", "TARGET_S", "run", "main"]

#: Positions timed (first trial each).
POSITIONS = ("0_neutral", "15_ir5", "45_neutral", "75_neutral")
#: Issue 12's goal for one seating solve on a phantom specimen position (s).
TARGET_S = 0.5


def _specimen_dir() -> Path:
    from pfdea.paths import RAW

    folder = RAW / "specimens" / "specimen_1"
    if (folder / "specimen.json").is_file():
        return folder
    from pfdea.synth.specimens import write_specimens

    return write_specimens(tempfile.mkdtemp(prefix="pfdea-bench-seating-"), numbers=(1,), edge_mm=1.0)[0]


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def run(positions=POSITIONS, repeats: int = 5, engines=(None, "exact")) -> pd.DataFrame:
    """Time seatings on phantom specimen positions; print and return the table.

    Parameters
    ----------
    positions : sequence of str
    repeats : int
        Seatings per (position, dofs, engine); the median is reported.
    engines : sequence of str or None
        Ray engines of :func:`pfdea.contact.solve` to time (None: its default).

    Returns
    -------
    pandas.DataFrame
        One row per (engine, position, dofs): ``seat_s`` (median), ``solve_s`` (one contact solve),
        ``seat/solve``, ``evaluations``, ``iterations``, ``moved_mm``, ``moved_deg``,
        ``residual_pct`` (force residual, % of the load) and ``tension_n``.

    The benchmark runs on ``data/raw/specimens/specimen_1`` (written by ``pfdea phantom``); its
    figures are printed, never asserted: ``python -m pfdea.bench.seating``.
    """
    from pfdea.aims.validation import load_specimen, position_pose
    from pfdea.contact import Material, solve
    from pfdea.equilibrium import seat_joint

    folder = _specimen_dir()
    model = load_specimen(folder)
    material = Material()
    femur = model.femur.cartilage
    poses = {pos: position_pose(model, folder / "positions" / pos) for pos in positions}
    first = positions[0]
    t0 = time.perf_counter()
    seat_joint(model, poses[first]["T_femur_patella"], poses[first]["T_femur_tibia"], dofs="all")
    first_s = time.perf_counter() - t0
    rows = []
    for engine in engines:
        kw = {} if engine is None else {"engine": engine}
        label = "default" if engine is None else engine
        for pos in positions:
            T_fp, T_ft = poses[pos]["T_femur_patella"], poses[pos]["T_femur_tibia"]
            patella = model.patella.cartilage.transformed(T_fp)
            solve(patella, femur, material, **kw)            # builds this engine's index once
            solve_s, _ = _median_time(lambda p=patella, k=kw: solve(p, femur, material, **k), repeats)
            for dofs in ("translation", "all"):
                seat_s, s = _median_time(lambda a=T_fp, b=T_ft, d=dofs, k=kw: seat_joint(
                    model, a, b, dofs=d, solve_kwargs=k), repeats)
                rows.append({"engine": label, "position": pos, "dofs": dofs, "seat_s": seat_s, "solve_s": solve_s,
                             "seat/solve": seat_s / solve_s, "evaluations": s.evaluations,
                             "iterations": s.iterations, "moved_mm": s.moved_mm, "moved_deg": s.moved_deg,
                             "residual_pct": 100 * s.residual_n / np.linalg.norm(s.load_n),
                             "tension_n": s.tension_n})
    df = pd.DataFrame(rows)
    print(f"phantom {model.name} ({folder}), patella {model.patella.cartilage.n_faces} faces, "
          f"femur {femur.n_faces} faces; rig loads of seed 3.1.2, cube-frame poses (first trial)")
    print(f"first seating in the process (builds the femur's ray index): {first_s:.3f} s")
    with pd.option_context("display.width", 160, "display.max_columns", 20, "display.precision", 4):
        print(df.to_string(index=False))
    for label, g in df.groupby("engine", sort=False):
        worst = float(g.seat_s.max())
        print(f"engine {label}: slowest seating (median of {repeats}) {worst:.3f} s; target <= {TARGET_S} s: "
              f"{'met' if worst <= TARGET_S else 'NOT met'}")
    return df


def main() -> None:
    """Entry point of ``python -m pfdea.bench`` (section ``seating``)."""
    run()


if __name__ == "__main__":  # pragma: no cover
    main()
