"""Benchmark: the live explorer's update rate on the Lenhart knee (issue 25: at least 30 updates a second).

One update is measured from a slider's value change (``slider.value = x``, as the kernel does when
the browser sends a drag) to the new figure data in the kernel (the image widget's PNG set, the
numbers' HTML set): :meth:`pfdea.viz.explorer.Explorer.update`, run by the widget's observer.
Three hundred moves of the pose sliders (tilt, spin, shift, flexion, anterior, superior at random
within half their range) at the frame nearest 60 degrees of JAM's passive flexion; then moves of
the frame slider and of E (these also solve the base pose once, as its numbers are not cached yet).
Outside a kernel, ipywidgets' comm is a stand-in that sends nothing, so the message's framing and
the socket (both small next to a 10-20 kB PNG) are not in these numbers.  The browser's part is
measured apart (:func:`browser`) when playwright and a Chromium are installed (neither is a
dependency of pfdea): a page replays the image widget's updates and plotly's.

Then the renderers the choice was made between, each redrawing the same map 100 times: the
face-index raster to a palette PNG (what the explorer does) and to an RGB PNG, a matplotlib redraw of the map to PNG (an image
widget of a matplotlib raster; ipympl, not installed, redraws with the same Agg renderer), and
plotly's Mesh3d restyle (the intensity validated and serialized to JSON, what a ``FigureWidget``
would send; plotly's ``FigureWidget`` itself needs ``anywidget``, not installed).
"""
from __future__ import annotations

import io
import time

import numpy as np

from pfdea.viz.explorer import Explorer

#: Pose-slider moves of the headline figure.
N_MOVES = 300
#: Sliders moved, in turn.
MOVED = ("tilt_deg", "spin_deg", "shift_mm", "flexion_deg", "anterior_mm", "superior_mm")


def _moves(app: Explorer, controls: dict, names, n: int, rng) -> list[dict]:
    """Set ``n`` slider values in turn; one timing row per move."""
    rows = []
    for i in range(n):
        name = names[i % len(names)]
        slider = controls[name]
        if name == "frame":
            value = int(rng.integers(slider.min, slider.max + 1))
        elif name == "E_mpa":
            value = float(10 ** rng.uniform(0.5, 1.5))
        else:
            lo, hi = app.ranges[name][:2]
            value = float(np.round(rng.uniform(lo / 2, hi / 2), 2))
        if value == slider.value:
            continue
        t0 = time.perf_counter()
        slider.value = value
        total = time.perf_counter() - t0
        rows.append({"slider": name, "total_s": total, **app.timing})
    return rows


def _table(label, rows) -> dict:
    total = np.array([r["total_s"] for r in rows])
    med = float(np.median(total))
    share = {k: float(np.median([r[k] for r in rows])) for k in ("solve_s", "figure_s", "numbers_s")}
    return {"moves": label, "n": len(rows), "median_ms": 1e3 * med, "p90_ms": 1e3 * float(np.percentile(total, 90)),
            "updates_per_s": 1.0 / med, "solve_ms": 1e3 * share["solve_s"], "figure_ms": 1e3 * share["figure_s"],
            "numbers_ms": 1e3 * share["numbers_s"],
            "widgets_ms": 1e3 * float(np.median([r["total_s"] - r["solve_s"] - r["figure_s"] - r["numbers_s"]
                                                 for r in rows])),
            "solve_share": share["solve_s"] / med, "figure_share": share["figure_s"] / med}


def _renderers(app: Explorer, n: int = 100) -> list[dict]:
    """Time per redraw of the same map by the three candidate renderers."""
    import plotly.graph_objects as go
    import plotly.io as pio
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import PolyCollection
    from matplotlib.figure import Figure

    stress = app.result.stress
    xy = app.knee.view_vertices
    faces = np.asarray(app.knee.patella.surface.faces)
    rng = np.random.default_rng(0)

    def timed(fn):
        fn()
        out = []
        for _ in range(n):
            s = stress * rng.uniform(0.9, 1.1)
            t0 = time.perf_counter()
            size = len(fn(s))
            out.append(time.perf_counter() - t0)
        return float(np.median(out)), size

    raster = app.raster
    rows = []
    med, size = timed(lambda s=stress: raster.png(s))
    rows.append({"renderer": "face-index raster -> palette PNG (chosen)", "median_ms": 1e3 * med, "bytes": size})

    def rgb_png(s=stress):
        from PIL import Image

        buffer = io.BytesIO()
        Image.fromarray(raster.rgb(s)).save(buffer, format="png", compress_level=1)
        return buffer.getvalue()

    med, size = timed(rgb_png)
    rows.append({"renderer": "face-index raster -> RGB PNG", "median_ms": 1e3 * med, "bytes": size})

    fig = Figure(figsize=(raster.shape[1] / 100, raster.shape[0] / 100), dpi=100, layout="none")
    FigureCanvasAgg(fig)
    ax = fig.add_axes([0.11, 0.15, 0.64, 0.75])
    pc = PolyCollection(xy[faces], cmap="viridis", edgecolors="none")
    pc.set_array(stress)
    pc.set_clim(0, app.vmax)
    ax.add_collection(pc)
    ax.autoscale_view()
    ax.set_aspect("equal", adjustable="box")
    fig.colorbar(pc, cax=fig.add_axes([0.80, 0.15, 0.03, 0.75]), extend="max")

    def mpl(s=stress):
        pc.set_array(s)
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png")
        return buffer.getvalue()

    med, size = timed(mpl)
    rows.append({"renderer": "matplotlib redraw of the map -> PNG", "median_ms": 1e3 * med, "bytes": size})

    v = np.asarray(app.knee.patella.surface.vertices)
    g = go.Figure(go.Mesh3d(x=v[:, 0], y=v[:, 1], z=v[:, 2], i=faces[:, 0], j=faces[:, 1], k=faces[:, 2],
                            intensity=stress, intensitymode="cell", cmin=0, cmax=app.vmax))

    def plotly_restyle(s=stress):
        g.data[0].intensity = s
        return pio.json.to_json_plotly({"data": [{"intensity": g.data[0].intensity}], "traces": [0]}).encode()

    med, size = timed(plotly_restyle)
    rows.append({"renderer": "plotly Mesh3d restyle (validate + JSON; no WebGL)", "median_ms": 1e3 * med,
                 "bytes": size})
    return rows


#: The browser's half, run in a headless Chromium when playwright and a Chromium are there.
_BROWSER_JS = r"""
async () => {
  const D = window.DATA, N = 300, frame = () => new Promise(r => requestAnimationFrame(() => r()));
  const med = a => { const b = [...a].sort((x, y) => x - y); return b[Math.floor(b.length / 2)]; };
  const img = document.getElementById("map");
  const bytes = D.pngs.map(s => Uint8Array.from(atob(s), c => c.charCodeAt(0)));
  const painted = [], decoded = [], empty = [];
  let url = null;
  for (let n = 0; n < N + 20; n++) {          // the image widget's path: bytes -> blob URL -> decoded -> painted
    const t0 = performance.now();
    const u = URL.createObjectURL(new Blob([bytes[n % bytes.length]], {type: "image/png"}));
    img.src = u; await img.decode(); if (url) URL.revokeObjectURL(url); url = u;
    const t1 = performance.now();
    await frame();
    if (n >= 20) { decoded.push(t1 - t0); painted.push(performance.now() - t0); }
  }
  for (let n = 0; n < 120; n++) { const t0 = performance.now(); await frame(); empty.push(performance.now() - t0); }
  const gd = document.getElementById("plot");   // plotly: Mesh3d restyle of the intensity, then painted
  await Plotly.newPlot(gd, [{type: "mesh3d", x: D.x, y: D.y, z: D.z, i: D.i, j: D.j, k: D.k,
     intensity: D.intens[0], intensitymode: "cell", cmin: 0, cmax: D.vmax, flatshading: true}], {});
  const restyled = [], repainted = [];
  for (let n = 0; n < 120; n++) {
    const t0 = performance.now();
    await Plotly.restyle(gd, {intensity: [D.intens[n % D.intens.length]]}, [0]);
    const t1 = performance.now();
    await frame();
    if (n >= 20) { restyled.push(t1 - t0); repainted.push(performance.now() - t0); }
  }
  const gl = document.createElement("canvas").getContext("webgl");
  return {image_decode_ms: med(decoded), image_painted_ms: med(painted), empty_frame_ms: med(empty),
          plotly_restyle_ms: med(restyled), plotly_painted_ms: med(repainted),
          webgl: gl ? String(gl.getParameter(gl.RENDERER)) : "none"};
}
"""


def _chromium():
    import shutil

    for name in ("chromium-headless-shell", "chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def browser(app: Explorer) -> dict | str:
    """What the browser adds to an update, in a headless Chromium (playwright): the image widget's
    path (PNG bytes -> blob URL -> decoded -> painted on the next frame) against plotly's (a Mesh3d
    ``restyle`` of the intensity -> painted), 300 and 100 updates.  Returns the medians (ms), or a
    sentence saying why it was not measured (no playwright, no Chromium)."""
    import base64
    import json
    import tempfile
    from pathlib import Path

    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return "not measured: playwright is not installed (pip install playwright; a Chromium on PATH)"
    chromium = _chromium()
    if chromium is None:
        return "not measured: no Chromium on PATH (e.g. Debian's chromium-headless-shell)"
    from plotly.offline import get_plotlyjs

    from pfdea.outputs import write_atomic

    pngs, intens = [], []
    for t in np.linspace(-5, 5, 30):
        r = app.solve(tilt_deg=float(t))
        pngs.append(base64.b64encode(app.raster.png(r.stress)).decode())
        intens.append(np.round(r.stress, 4).tolist())
    v, f = np.asarray(app.knee.patella.surface.vertices), np.asarray(app.knee.patella.surface.faces)
    data = {"pngs": pngs, "intens": intens, "vmax": app.vmax, **{a: v[:, k].tolist() for k, a in enumerate("xyz")},
            **{a: f[:, k].tolist() for k, a in enumerate("ijk")}}
    page = (f"<html><head><script>{get_plotlyjs()}</script></head><body><img id='map'>"
            f"<div id='plot' style='width:600px;height:500px'></div>"
            f"<script>window.DATA = {json.dumps(data)};</script></body></html>")
    with tempfile.TemporaryDirectory() as folder:
        path = write_atomic(Path(folder) / "explorer_browser.html", page, check_owner=False)
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=chromium, args=["--use-gl=angle", "--use-angle=swiftshader",
                                                                  "--enable-unsafe-swiftshader"])
            try:
                tab = b.new_page()
                tab.goto(path.as_uri())
                out = tab.evaluate(_BROWSER_JS)
                out["browser"] = f"{Path(chromium).name} {b.version}"
            finally:
                b.close()
    return out


def run(n_moves: int = N_MOVES, seed: int = 0) -> dict:
    """Time the explorer on the Lenhart knee; returns ``{"updates": [...], "renderers": [...]}``."""
    import warnings

    from pfdea.viz.explorer import explorer
    from pfdea.viz.jam import nearest_frames

    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        app = explorer("lenhart2015")
    frame = nearest_frames(app.knee.frame_values, [60])[0]
    controls = app.controls
    controls["frame"].value = frame
    start_s = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    _moves(app, controls, MOVED, 20, rng)                         # warm-up (caches, first PNGs)
    pose = _moves(app, controls, MOVED, n_moves, rng)
    app.reset()
    frames = _moves(app, controls, ("frame",), 100, rng)
    controls["frame"].value = frame
    controls["tilt_deg"].value = 2.0
    material = _moves(app, controls, ("E_mpa",), 100, rng)
    updates = [_table(f"pose sliders at frame {frame} (knee flexion {app.knee.frame_values[frame]:.0f} deg)", pose),
               _table("frame slider (no perturbation: one solve)", frames),
               _table("E slider, tilted 2 deg (base pose solved too: two solves)", material)]
    return {"updates": updates, "renderers": _renderers(app), "browser": browser(app), "start_s": start_s,
            "n_faces": app.knee.patella.n_faces, "n_pixels": int(len(app.raster.pixels)),
            "faces_seen": int(len(np.unique(app.raster.pixel_face))), "png_bytes": len(app.png)}


def main() -> None:
    """Print the update-rate and renderer tables."""
    import pandas as pd

    out = run()
    print(f"Lenhart knee: {out['n_faces']} patellar faces; explorer started in {out['start_s']:.2f} s; map "
          f"{out['n_pixels']} pixels covering {out['faces_seen']} faces (the others are smaller than a pixel "
          f"or hidden at the rim); PNG {out['png_bytes'] / 1e3:.1f} kB")
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(pd.DataFrame(out["updates"]).round(3).to_string(index=False))
        print()
        print(pd.DataFrame(out["renderers"]).round(2).to_string(index=False))
    worst = min(r["updates_per_s"] for r in out["updates"])
    print(f"slowest kind of move: {worst:.0f} updates/s (target >= 30), from a value change to the new figure data "
          f"in the kernel")
    b = out["browser"]
    if isinstance(b, str):
        print(f"the browser's part: {b}")
    else:
        print(f"the browser's part ({b['browser']}, WebGL: {b['webgl']}): image widget PNG decoded in "
              f"{b['image_decode_ms']:.1f} ms, painted by the next frame, {b['image_painted_ms']:.1f} ms after the "
              f"change (an empty frame: {b['empty_frame_ms']:.1f} ms); plotly Mesh3d restyle {b['plotly_restyle_ms']:.1f} "
              f"ms, painted {b['plotly_painted_ms']:.1f} ms after it")


if __name__ == "__main__":  # pragma: no cover
    main()
