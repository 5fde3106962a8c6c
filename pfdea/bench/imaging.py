"""Benchmark: importing the shipped DESS knee label map (issue 22 target: at most 20 s on 2 cores).

Times each step of :func:`pfdea.imaging.knee_from_labels` (read, surfaces, label split, thickness,
landmarks) as the import records them, over a few repeats, and the surfaces' checks against their
voxels.  Printed, never asserted.
"""
from __future__ import annotations

import time
import warnings

import numpy as np

#: The DESS knee's labels (pymskt's own examples).
LABELS = {"femur": 5, "femoral_cartilage": 1, "patella": 7, "patellar_cartilage": 4, "tibia": 6, "fibula": 8}


def run(repeats: int = 2, edge_mm: float = 1.0) -> list[dict]:
    """Import the DESS knee ``repeats`` times; print and return one row per repeat."""
    from pfdea import imaging

    rows = []
    for r in range(repeats):
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", imaging.ImagingWarning)     # femur and tibia cut by the field of view
            knee = imaging.knee_from_labels(imaging.dess_knee_path(), LABELS, "R", edge_mm=edge_mm)
        total = time.perf_counter() - t0
        rows.append({"repeat": r + 1, "total_s": total, **{f"{k}_s": v for k, v in knee.seconds.items()}})
        if r == 0:
            worst = max(knee.reports.values(), key=lambda rep: abs(rep.volume_error))
            print(f"surfaces: largest volume error {100 * worst.volume_error:+.2f} % ({worst.name}), largest "
                  f"centroid offset {max(rep.centroid_error_mm for rep in knee.reports.values()):.3f} mm")
    keys = [k for k in rows[0] if k != "repeat"]
    print("DESS knee import (s):  " + "  ".join(f"{k[:-2]} {np.median([row[k] for row in rows]):.2f}" for k in keys)
          + f"   (median of {repeats}; target total <= 20 s on the 2-core machine)")
    return rows


main = run
