"""The landing page of the reports (``reports/index.html``): what each notebook found, at a glance.

For every numbered notebook the page shows a thumbnail of its key figure (embedded as a data URI),
its headline numbers read from the tables that notebook saved in ``data/processed`` (never typed
in), a badge saying whether its inputs are synthetic phantoms, the dissertation's own tables or a
real knee, the date of its run, the pfdea version and the inputs' SHA-256 (from the provenance JSON
beside each table), and links to its HTML report and to the notebook. The page loads nothing from
the network.

Examples
--------
>>> import tempfile
>>> out = write_index(tempfile.mkdtemp(), processed_dir=tempfile.mkdtemp())
>>> "not run yet" in out.read_text() or "headline" in out.read_text()
True
"""
from __future__ import annotations

import base64
import datetime as _dt
import hashlib
import html
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pfdea.errors import InputError
from pfdea.outputs import write_atomic
from pfdea.provenance import read_table
from pfdea.paths import NOTEBOOKS, PROCESSED, REPORTS

META_DIR = "_meta"
#: The documentation site (``make docs``), relative to ``reports/index.html``.
_DOCS_LINK = "../docs/_build/html/index.html"


def notebook_paths(folder: str | Path = NOTEBOOKS) -> list[Path]:
    """The numbered notebooks (``NN_name.ipynb``) of ``folder``, in order.

    Examples
    --------
    >>> [p.name[:2] for p in notebook_paths()] == sorted(p.name[:2] for p in notebook_paths())
    True
    """
    folder = Path(folder)
    return sorted(p for p in folder.glob("[0-9][0-9]_*.ipynb"))


def _image_outputs(cell):
    for out in cell.get("outputs", []):
        data = out.get("data", {}) if out.get("output_type") in ("display_data", "execute_result") else {}
        if "image/png" in data:
            yield data["image/png"]


def key_figure(nb, keyword: str | None = None) -> bytes | None:
    """PNG bytes of a notebook's key figure: the first image output of the first code cell whose
    source contains ``keyword`` (else the notebook's first image); None when it has no image.

    Examples
    --------
    >>> import nbformat
    >>> nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("plot_a()"), nbformat.v4.new_code_cell("plot_b()")])
    >>> nb.cells[0].outputs = [nbformat.v4.new_output("display_data", {"image/png": "QQ=="})]
    >>> nb.cells[1].outputs = [nbformat.v4.new_output("display_data", {"image/png": "Qg=="})]
    >>> key_figure(nb, "plot_b"), key_figure(nb, "nothing")
    (b'B', b'A')
    """
    cells = [c for c in nb.cells if c.cell_type == "code"]
    chosen = [c for c in cells if keyword and keyword in c.source] + cells
    for cell in chosen:
        for png in _image_outputs(cell):
            return base64.b64decode(png if isinstance(png, str) else "".join(png))
    return None


def thumbnail(png: bytes, width: int = 480) -> bytes:
    """The PNG scaled down to ``width`` pixels (kept as is when narrower).

    Examples
    --------
    >>> from PIL import Image
    >>> buf = io.BytesIO(); Image.new("RGB", (1000, 500), "white").save(buf, "PNG")
    >>> Image.open(io.BytesIO(thumbnail(buf.getvalue(), 200))).size
    (200, 100)
    """
    from PIL import Image

    img = Image.open(io.BytesIO(png))
    if img.width > width:
        img = img.resize((width, max(1, round(img.height * width / img.width))), Image.LANCZOS)
    out = io.BytesIO()
    img.save(out, "PNG", optimize=True)
    return out.getvalue()

__all__ = ["Headline", "BADGES", "KEY_FIGURES", "headlines", "provenance", "write_index", "key_figure_keyword"]

#: Badge of each notebook (by number); every other notebook is "synthetic".
BADGES = {"00": "dissertation tables", "06": "real knee", "08": "real MRI segmentation", "10": "real knee"}
_BADGE_TEXT = {"synthetic": "inputs are synthetic phantoms made by pfdea, not measurements",
               "real knee": "a real knee: the Lenhart 2015 model and JAM's published simulations",
               "dissertation tables": "the dissertation's own published tables, recomputed",
               "real MRI segmentation": "a real DESS label map of a right knee (pymskt), at the MRI pose: no motion"}
_BADGE_COLOUR = {"synthetic": "#8a5a00", "real knee": "#1b6e20", "dissertation tables": "#29518a",
                 "real MRI segmentation": "#1b6e20"}

#: A word of the code cell that draws each notebook's key figure (first image of the notebook otherwise).
KEY_FIGURES = {"01": "plot_pressure_maps", "02": "thickness", "03": "plot_map", "04": "plot_stress_grid",
               "05": "plot_bands", "06": "comparison_figure", "08": "thickness_maps_figure", "09": "plot_scatter_matrix",
               "10": "snapshot_png"}

_STORY = {
    "00": "Every number the dissertation prints, recomputed from its own tables.",
    "01": "Aim 1: is the cadaver-rig pipeline repeatable? Trial-to-trial SD and ICC of kinematics and facet contact.",
    "02": "Aim 2, part 1: building the DEA model (cartilage split, thickness, cube posing, mesh convergence).",
    "03": "Aim 2, part 2: does the model agree with pressure film? Facet stresses, ratios, maps.",
    "04": "Aim 3: patellofemoral stress in controls and PF OA during downhill walking.",
    "05": "Appendix C: sensitivity to E, Poisson's ratio and kinematic error.",
    "06": "pfdea on a real knee: the Lenhart 2015 model against JAM's own contact outputs.",
    "07": "Beyond the dissertation: the patella seated in equilibrium under the rig loads instead of placed "
          "by the measured pose; what that does to the kinematic-error band and to the agreement with film.",
    "08": "Your own knee from MRI: a real DESS label map to closed surfaces, thickness, facets and contact.",
    "09": "Aim 3's open questions: facet stress against WOMAC and ADLS (the phantom's stated symptom rule, "
          "recovered), and how many knees a study needs (power of every Table 5.4 effect).",
    "10": "Live what-if on the real Lenhart knee: sliders move the patella and the stress map follows (JupyterLab); "
          "the report shows a picture of the view.",
}


def key_figure_keyword(stem: str) -> str | None:
    """The :data:`KEY_FIGURES` word of a notebook stem (``"03_aim2_validation"`` -> ``"plot_map"``).

    Examples
    --------
    >>> key_figure_keyword("03_aim2_validation"), key_figure_keyword("99_new")
    ('plot_map', None)
    """
    return KEY_FIGURES.get(str(stem)[:2])


@dataclass(frozen=True)
class Headline:
    """One headline number: what it is, its value as text, and the table it was read from."""

    label: str
    value: str
    table: str


def _read(processed: Path, name: str) -> pd.DataFrame:
    path = processed / f"{name}.csv"
    if not path.is_file():
        raise FileNotFoundError(path)
    try:
        # with its provenance beside it, the table is checked against it (a pair from two runs is refused)
        return read_table(path) if path.with_suffix(".json").is_file() else pd.read_csv(path)
    except pd.errors.EmptyDataError:
        return pd.DataFrame()


def _need(df: pd.DataFrame, name: str, columns) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise InputError(f"{name}.csv: missing columns {missing}")


def _span(values, fmt="{:.2f}") -> str:
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return "n/a"
    lo, hi = fmt.format(v.min()), fmt.format(v.max())
    return lo if lo == hi else f"{lo} to {hi}"


def _h00(p):
    t = _read(p, "00_published_numbers")
    _need(t, "00_published_numbers", ["status"])
    counts = t.status.value_counts()
    n = len(t)
    parts = ", ".join(f"{int(counts[s])} {s}" for s in ("reproduces", "input rounding", "differs") if s in counts)
    return [Headline("published numbers recomputed from the dissertation's tables", f"{n}: {parts}",
                     "00_published_numbers")]


def _h01(p):
    t = _read(p, "01_icc")
    _need(t, "01_icc", ["outcome", "icc"])
    pooled = t[t.outcome == "all"]
    single = t[t.outcome != "all"]
    out = []
    if len(pooled):
        out.append(Headline("ICC(1,1), kinematics pooled over components (4 groups)", _span(pooled.icc, "{:.4f}"),
                            "01_icc"))
    out.append(Headline(f"ICC(1,1), single outcomes ({len(single)})", _span(single.icc, "{:.3f}"), "01_icc"))
    try:
        c = _read(p, "01_criteria")
        if "met" in c.columns:
            met = c.met.astype(str).str.lower().eq("true")
            out.append(Headline("repeatability criteria (SD limits of chapter 3) met", f"{int(met.sum())} of {len(c)}",
                                "01_criteria"))
    except FileNotFoundError:
        pass
    return out


def _h02(p):
    c = _read(p, "02_convergence_change")
    _need(c, "02_convergence_change", ["from_mm", "to_mm", "facet"])
    finest = c[c.to_mm == c.to_mm.min()]
    cols = [k for k in ("mean_change_pct", "peak_change_pct", "force_change_pct") if k in c.columns]
    worst = float(finest[cols].abs().to_numpy().max())
    out = [Headline(f"mesh convergence: largest change of mean / peak stress or force, "
                    f"{finest.from_mm.iloc[0]:g} to {finest.to_mm.iloc[0]:g} mm edge", f"{worst:.2f} %",
                    "02_convergence_change")]
    try:
        r = _read(p, "02_pose_recovery")
        _need(r, "02_pose_recovery", ["rotation_error_deg", "translation_error_mm"])
        out.append(Headline("cube posing vs the phantom's true pose, worst error",
                            f"{r.rotation_error_deg.max():.2f}° / {r.translation_error_mm.max():.2f} mm",
                            "02_pose_recovery"))
    except FileNotFoundError:
        pass
    return out


def _h03(p):
    a = _read(p, "03_agreement")
    _need(a, "03_agreement", ["method", "key", "value"])
    a = a[a.method == "ray"] if (a.method == "ray").any() else a
    method = a.method.iloc[0]
    r = a[a.key.str.endswith("_pearson_r")]
    bias = a[a.key.str.contains("ratio_mean_ba_bias")]
    out = [Headline(f"Pearson r, DEA vs film (facet mean and peak stress and their ratios, {method})",
                    _span(r.value), "03_agreement")]
    if len(bias):
        text = "; ".join(f"{k.split('_')[0].replace('spec', 'specimen ')} {v:+.2f}" for k, v in zip(bias.key, bias.value))
        out.append(Headline(f"Bland-Altman bias of the lateral / medial mean-stress ratio (DEA - film, {method})",
                            text, "03_agreement"))
    try:
        m = _read(p, "03_map_comparison")
        m = m[m.method == method]
        out.append(Headline(f"stress maps: map correlation r / contact-area Dice, median ({method})",
                            f"{m.map_r.median():.2f} / {m.dice.median():.2f}", "03_map_comparison"))
    except (FileNotFoundError, AttributeError):
        pass
    return out


def _h04(p):
    e = _read(p, "04_effect_sizes")
    _need(e, "04_effect_sizes", ["measure", "cohens_d"])
    words = {"lateral_mean_stress": "lateral mean", "lateral_peak_stress": "lateral peak",
             "medial_mean_stress": "medial mean", "medial_peak_stress": "medial peak",
             "ratio_mean_stress": "L/M mean ratio", "ratio_peak_stress": "L/M peak ratio"}
    text = ", ".join(f"{words.get(m, m)} {d:+.2f}" for m, d in zip(e.measure, e.cohens_d))
    return [Headline("Cohen's d, control vs OA (Table 5.4 layout; + = control higher)", text, "04_effect_sizes")]


def _h05(p):
    b = _read(p, "05_kinematic_bands")
    _need(b, "05_kinematic_bands", ["scenario", "method", "facet", "metric", "lower_pct", "upper_pct"])
    sel = b[(b.scenario == "upper") & (b.facet == "total") & (b.metric == "mean_mpa")]
    method = "ray" if (sel.method == "ray").any() else sel.method.iloc[0]
    sel = sel[sel.method == method]
    out = [Headline(f"App. C band: total mean stress, 95 % band at the upper DSX precision ({method})",
                    f"{sel.lower_pct.min():+.0f} % to {sel.upper_pct.max():+.0f} % of nominal",
                    "05_kinematic_bands")]
    try:
        r = _read(p, "05_ratio_bands")
        r = r[(r.scenario == "upper") & (r.method == method)]
        out.append(Headline(f"lateral / medial mean-stress ratio, same band ({method})",
                            f"{r.lower_pct.min():+.0f} % to {r.upper_pct.max():+.0f} %", "05_ratio_bands"))
    except FileNotFoundError:
        pass
    try:
        c = _read(p, "05_table_c")
        c = c[c.data_set == "total"]
        if len(c):
            out.append(Headline("App. C table: r of the L/M ratios, film vs DEA, both specimens",
                                ", ".join(f"{k.replace('_', ' ')} {v:.2f}" for k, v in zip(c.ratio_of, c.r)),
                                "05_table_c"))
    except (FileNotFoundError, AttributeError):
        pass
    return out


def _h06(p):
    from pfdea.jam import JAM_QUANTITIES, relative_errors

    t = _read(p, "06_jam_passive_flexion")
    err = relative_errors(t).abs()
    tol = provenance(p, ["06_jam_passive_flexion"]).get("parameters", {}).get("tolerance")
    words = {"area_mm2": "area", "force_n": "force", "mean_mpa": "mean pressure", "max_mpa": "max pressure"}
    worst = ", ".join(f"{words.get(k, k)} {100 * err[k].max():.3f} %" for k in JAM_QUANTITIES)
    out = [Headline(f"agreement with JAM, passive flexion, worst relative error over {len(err)} frames", worst,
                    "06_jam_passive_flexion")]
    if tol is not None:
        within = int((err < float(tol)).all(axis=1).sum())
        out.append(Headline(f"frames within {100 * float(tol):g} % of JAM on all four quantities",
                            f"{within} of {len(err)}", "06_jam_passive_flexion"))
    return out


def _h07(p):
    b = _read(p, "07_band_summary")
    _need(b, "07_band_summary", ["mode", "facet", "metric", "lower_pct", "upper_pct"])
    b = b[(b.facet == "total") & (b.metric == "mean_mpa")]
    out = [Headline("total mean stress, 95 % band under kinematic error, per pose mode",
                    "; ".join(f"{m.replace('_', ' ')} {lo:+.1f} % to {hi:+.1f} %"
                              for m, lo, hi in zip(b["mode"], b.lower_pct, b.upper_pct)), "07_band_summary")]
    try:
        a = _read(p, "07_agreement_summary")
        r = a[a.key.str.endswith("_pearson_r")]
        modes = [c for c in ("kinematic", "seated_translation", "seated_all") if c in r.columns]
        out.append(Headline("Pearson r, DEA vs film (facet stresses and ratios), per pose mode",
                            "; ".join(f"{m.replace('_', ' ')} {_span(r[m])}" for m in modes), "07_agreement_summary"))
    except (FileNotFoundError, AttributeError):
        pass
    return out


def _h08(p):
    s = _read(p, "08_dess_surfaces")
    _need(s, "08_dess_surfaces", ["surface", "volume error_%", "centroid offset_mm"])
    t = _read(p, "08_dess_thickness")
    _need(t, "08_dess_thickness", ["cartilage", "mean_mm"])
    worst = s["volume error_%"].abs().idxmax()
    return [Headline("surfaces vs their label's voxels: largest volume error, largest centroid offset",
                     f"{s['volume error_%'][worst]:+.1f} % ({s.surface[worst].replace('_', ' ')}), "
                     f"{s['centroid offset_mm'].max():.2f} mm", "08_dess_surfaces"),
            Headline("mean cartilage thickness, patella / femur",
                     " / ".join(f"{float(t.set_index('cartilage').loc[b, 'mean_mm']):.2f} mm" for b in ("patella", "femur")),
                     "08_dess_thickness")]


def _h09(p):
    d = _read(p, "09_study_design")
    _need(d, "09_study_design", ["measure", "published_d", "published_n_per_group"])
    text = ", ".join(f"{m.replace('_stress', '').replace('_', ' ')} {n}" for m, n in zip(d.measure, d.published_n_per_group))
    out = [Headline("n per group for 80 % power at the published d (Table 5.4)", text, "09_study_design")]
    c = _read(p, "09_correlation_design")
    _need(c, "09_correlation_design", ["r", "n_needed"])
    out.append(Headline("knees to detect r = 0.1 / 0.3 / 0.5 (80 % power)",
                        " / ".join(str(int(n)) for n in c.n_needed.iloc[:3]), "09_correlation_design"))
    return out


_HEADLINES = {"00": _h00, "01": _h01, "02": _h02, "03": _h03, "04": _h04, "05": _h05, "06": _h06, "07": _h07,
              "08": _h08, "09": _h09}


def headlines(number: str, processed_dir=PROCESSED) -> list[Headline]:
    """Headline numbers of notebook ``number`` (``"00"``-``"06"``), read from its tables in
    ``processed_dir``; empty when that notebook has none (or its tables are not there yet).

    Examples
    --------
    >>> import tempfile, pandas as pd
    >>> d = Path(tempfile.mkdtemp())
    >>> pd.DataFrame({"outcome": ["a", "b", "all"], "icc": [0.5, 0.9, 0.99]}).to_csv(d / "01_icc.csv", index=False)
    >>> [(h.label[:16], h.value) for h in headlines("01", d)]
    [('ICC(1,1), kinema', '0.9900'), ('ICC(1,1), single', '0.500 to 0.900')]
    """
    fn = _HEADLINES.get(str(number))
    if fn is None:
        return []
    try:
        return fn(Path(processed_dir))
    except FileNotFoundError:
        return []


def provenance(processed_dir, tables) -> dict:
    """What the provenance JSONs of ``tables`` (stems) in ``processed_dir`` say together:
    ``pfdea_version`` (sorted set), ``written_utc`` (newest JSON), ``inputs`` (path -> SHA-256,
    all tables), ``inputs_digest`` (SHA-256 of the sorted ``path  hash`` lines, 16 hex digits),
    ``parameters`` (of the first table) and ``tables`` (those found).

    Examples
    --------
    >>> import tempfile, json
    >>> d = Path(tempfile.mkdtemp())
    >>> _ = (d / "01_a.json").write_text(json.dumps({"pfdea_version": "0.1", "inputs_sha256": {"x": "ab"}}))
    >>> p = provenance(d, ["01_a"]); p["pfdea_version"], p["inputs"], len(p["inputs_digest"])
    (['0.1'], {'x': 'ab'}, 16)
    """
    processed_dir = Path(processed_dir)
    versions, inputs, found, params, newest = set(), {}, [], None, None
    for name in tables:
        path = processed_dir / f"{name}.json"
        if not path.is_file():
            continue
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as err:
            raise InputError(f"{path}: not valid JSON ({err})") from None
        found.append(name)
        versions.add(str(record.get("pfdea_version", "?")))
        inputs.update(record.get("inputs_sha256", {}))
        params = record.get("parameters", {}) if params is None else params
        stamp = record.get("created_utc") or _dt.datetime.fromtimestamp(path.stat().st_mtime, _dt.timezone.utc) \
            .strftime("%Y-%m-%d %H:%M UTC")
        newest = stamp if newest is None or stamp > newest else newest
    lines = "".join(f"{k}  {inputs[k]}\n" for k in sorted(inputs))
    return {"pfdea_version": sorted(versions), "written_utc": newest, "inputs": inputs,
            "inputs_digest": hashlib.sha256(lines.encode()).hexdigest()[:16] if inputs else None,
            "parameters": params or {}, "tables": found}


def _title(path: Path) -> str:
    try:
        nb = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return path.stem
    for cell in nb.get("cells", []):
        if cell.get("cell_type") == "markdown":
            for line in "".join(cell.get("source", "")).splitlines():
                if line.startswith("#"):
                    return line.lstrip("#").strip()
    return path.stem


def _stored_figure(path: Path):
    """Key figure of the notebook's stored outputs (used when it was not run by ``pfdea report``)."""
    import nbformat


    try:
        nb = nbformat.read(path, as_version=4)
    except Exception:   # an unreadable notebook just has no thumbnail on the landing page
        return None
    png = key_figure(nb, key_figure_keyword(path.stem))
    return base64.b64encode(thumbnail(png)).decode() if png else None


def _input_summary(inputs: dict) -> str:
    if not inputs:
        return "<p class='meta'>no input files recorded</p>"
    folders = {}
    for k in inputs:
        parts = Path(k).parts
        top = "/".join(parts[:3]) if len(parts) > 3 else "/".join(parts[:-1]) or k
        folders[top] = folders.get(top, 0) + 1
    rows = "".join(f"<tr><td><code>{html.escape(k)}</code></td><td><code>{html.escape(v[:16])}…</code></td></tr>"
                   for k, v in sorted(inputs.items()))
    where = ", ".join(f"{html.escape(f)} ({n})" for f, n in sorted(folders.items()))
    return (f"<details><summary>{len(inputs)} input files: {where}</summary>"
            f"<table class='hashes'><tr><th>file</th><th>SHA-256 (first 16)</th></tr>{rows}</table></details>")


_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;max-width:72em;margin:1.5em auto;padding:0 1em;
color:#222;line-height:1.4}
h1{margin-bottom:.2em} .lead{font-size:1.05em;max-width:60em}
.card{display:grid;grid-template-columns:360px 1fr;gap:1.2em;border:1px solid #ddd;border-radius:8px;padding:1em;
margin:1em 0;background:#fff}
.card img{width:360px;max-height:440px;object-fit:contain;object-position:top;border:1px solid #eee;border-radius:4px;background:#fff}
.noimg{width:360px;height:180px;display:flex;align-items:center;justify-content:center;color:#888;background:#f6f6f6;
border-radius:4px}
.card h2{margin:0 0 .2em 0;font-size:1.15em} .story{margin:.1em 0 .6em 0;color:#444}
.badge{display:inline-block;font-size:.75em;font-weight:600;color:#fff;border-radius:1em;padding:.1em .7em;
margin-left:.5em;vertical-align:middle}
table.hl{border-collapse:collapse;width:100%;font-size:.92em} table.hl td{border-top:1px solid #eee;padding:.25em .4em;
vertical-align:top} table.hl td:first-child{width:46%} table.hl td.v{font-weight:600}
table.hl td.src{color:#888;font-size:.8em;white-space:nowrap}
.meta{color:#555;font-size:.85em;margin:.4em 0} .links a{margin-right:1em}
details{font-size:.82em;color:#555} table.hashes{font-size:.95em} table.hashes td{padding:0 .6em 0 0}
.missing{color:#a00}
"""


def write_index(out_dir=REPORTS, processed_dir=PROCESSED, notebooks_dir=NOTEBOOKS) -> Path:
    """Write ``<out_dir>/index.html``, the landing page of the reports (see the module docstring).

    Uses the run records :func:`pfdea.viz.report.build_reports` leaves in ``<out_dir>/_meta``;
    a notebook never run by it shows the key figure of its stored outputs (said so on the page).
    """
    from pfdea import __version__

    out_dir, processed_dir = Path(out_dir), Path(processed_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cards = []
    for path in notebook_paths(notebooks_dir):
        number, stem = path.stem[:2], path.stem
        meta_path = out_dir / META_DIR / f"{stem}.json"
        meta = json.loads(meta_path.read_text(encoding="utf-8")) if meta_path.is_file() else {}
        badge = BADGES.get(number, "synthetic")
        thumb = meta.get("thumbnail_png_base64")
        figure_note = ""
        if thumb is None and not meta:
            thumb = _stored_figure(path)
            figure_note = " (figure from the notebook as stored; run <code>pfdea report</code> to refresh)"
        title = meta.get("title") or _title(path)
        tables = sorted(p.stem for p in processed_dir.glob(f"{number}_*.json"))
        prov = provenance(processed_dir, tables)
        try:
            heads = headlines(number, processed_dir)
            head_error = ""
        except (InputError, KeyError, ValueError, IndexError) as err:
            heads, head_error = [], f"<p class='missing'>headline numbers unavailable: {html.escape(str(err))}</p>"
        rows = "".join(f"<tr><td>{html.escape(h.label)}</td><td class='v'>{html.escape(h.value)}</td>"
                       f"<td class='src'>{html.escape(h.table)}.csv</td></tr>" for h in heads)
        if heads:
            head_html = f"<table class='hl'>{rows}</table>"
        elif _HEADLINES.get(number) is not None and not head_error:
            head_html = (f"<p class='missing'>no tables of this notebook in data/processed yet (not run yet): "
                         f"run <code>pfdea report {html.escape(stem)}</code></p>")
        else:
            head_html = head_error
        img = (f"<img alt='key figure of {html.escape(stem)}' src='data:image/png;base64,{thumb}'>" if thumb
               else "<div class='noimg'>no figure</div>")
        report = out_dir / f"{stem}.html"
        links = [f"<a href='{html.escape(report.name)}'>full report</a>"] if report.is_file() else \
            ["<span class='missing'>no HTML report yet</span>"]
        links.append(f"<a href='../notebooks/{html.escape(path.name)}'>notebook</a>")
        run = (f"run {html.escape(meta['executed_utc'])} ({meta.get('seconds', 0):.0f} s)" if meta.get("executed_utc")
               else "not run by <code>pfdea report</code> here")
        tables_when = f"; tables written {html.escape(prov['written_utc'])}" if prov["written_utc"] else ""
        version = ", ".join(prov["pfdea_version"]) or meta.get("pfdea_version") or "?"
        digest = (f"; inputs digest <code>{prov['inputs_digest']}</code>" if prov["inputs_digest"] else "")
        cards.append(
            f"<section class='card' id='nb{number}'><div>{img}<div class='meta'>key figure{figure_note}</div></div>"
            f"<div><h2>{html.escape(title)}<span class='badge' style='background:{_BADGE_COLOUR[badge]}' "
            f"title='{html.escape(_BADGE_TEXT[badge])}'>{html.escape(badge)}</span></h2>"
            f"<p class='story'>{html.escape(_STORY.get(number, ''))}</p>{head_html}"
            f"<p class='meta'>{run}{tables_when}; pfdea {html.escape(version)}; {len(prov['tables'])} tables"
            f"{digest}</p>{_input_summary(prov['inputs'])}<p class='links'>{' '.join(links)}</p></div></section>")
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    page = (
        "<!doctype html><html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width, initial-scale=1'><title>pfdea study reports</title>"
        f"<style>{_CSS}</style></head><body>"
        "<h1>pfdea: patellofemoral discrete element analysis</h1>"
        "<p class='lead'>A reproduction, in open code, of Gustafson (2017): a kinematically-driven discrete "
        "element model of the patellofemoral joint, checked for repeatability on a cadaver rig (Aim 1), validated "
        "against pressure film (Aim 2) and applied to a gait cohort (Aim 3). The dissertation's specimens, film and "
        "patients are not public: the notebooks marked <i>synthetic</i> run the real pipeline on <b>synthetic phantoms</b> made by pfdea, "
        "so their numbers test the pipeline, not cartilage. Notebook 00 recomputes the dissertation's own printed "
        "numbers from its tables, and notebook 06 runs pfdea on a <b>real knee</b> (Lenhart 2015) against the "
        "contact results JAM published for it.</p>"
        "<p class='meta'>Every number below is read from the tables the notebooks saved in "
        "<code>data/processed</code>; each table has a JSON beside it with the parameters and the SHA-256 of every "
        f"input. Page written {stamp} by pfdea {html.escape(__version__)}. The reports open offline: nothing is "
        "loaded from the network.</p>"
        f"<p class='meta'>Documentation: <a href='{_DOCS_LINK}'>pfdea's documentation site</a> (API reference, "
        "the notebooks as tutorials, user guide; <code>make docs</code> builds it, offline too).</p>"
        + "".join(cards) + "</body></html>\n")
    index = out_dir / "index.html"
    write_atomic(index, page, check_owner=False)     # reports/ is pfdea's own (generated) folder
    return index
