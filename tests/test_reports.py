"""HTML reports open offline, the landing page reads its numbers from the tables, figures follow one style."""
from __future__ import annotations

import base64
import io
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pfdea.errors import InputError
from pfdea.paths import REPORTS
from pfdea.viz import landing, report, style


def _png(width=300, height=150, colour="red") -> str:
    from PIL import Image

    buf = io.BytesIO()
    Image.new("RGB", (width, height), colour).save(buf, "PNG")
    return base64.b64encode(buf.getvalue()).decode()


def _notebook_with_outputs():
    """A notebook as nbclient leaves it: a markdown cell with maths and a link, a matplotlib PNG and
    a plotly figure written with include_plotlyjs="cdn" (what pfdea.viz.plots.show_interactive does)."""
    import nbformat
    import trimesh

    from pfdea.viz import plots

    m = trimesh.creation.icosphere(subdivisions=1)
    fig = plots.mesh3d_figure(m, np.linspace(0, 1, len(m.faces)), colorbar_title="MPa")
    nb = nbformat.v4.new_notebook(cells=[
        nbformat.v4.new_markdown_cell("# Demo\n\nInline $p = K d / h$ and a [reference](https://doi.org/10.1/x)."),
        nbformat.v4.new_code_cell("plot_maps()"),
        nbformat.v4.new_code_cell("show_interactive(fig)"),
    ])
    nb.cells[1].outputs = [nbformat.v4.new_output("display_data", {"image/png": _png(), "text/plain": "<Figure>"})]
    nb.cells[2].outputs = [nbformat.v4.new_output(
        "display_data", {"text/html": fig.to_html(include_plotlyjs="cdn", full_html=False)})]
    return nb


def _all_reports():
    return sorted(REPORTS.glob("*.html")) if REPORTS.is_dir() else []


# ------------------------------------------------------------------------------------ offline pages
def test_external_references_finds_fetches_not_hyperlinks():
    page = ('<html><head><script src="https://cdnjs.cloudflare.com/mathjax.js"></script>'
            '<link rel="stylesheet" href="//fonts.example/f.css"><style>body{background:url(http://x.org/b.png)}</style>'
            '</head><body><a href="https://doi.org/10.1">a paper</a><a href="other.html">local</a>'
            '<img src="data:image/png;base64,AAAA"><img src="local.png"><script>var u="https://not.a/fetch";</script>'
            '</body></html>')
    found = report.external_references(page)
    assert [(t, a) for t, a, _ in found] == [("script", "src"), ("link", "href"), ("style", "css")]


def test_exported_report_is_self_contained(tmp_path):
    out = report.export_html(_notebook_with_outputs(), tmp_path / "demo.html")
    page = out.read_text(encoding="utf-8")
    assert report.external_references(page) == []
    low = page.lower()
    assert "cdnjs.cloudflare.com" not in low                                     # no MathJax loader
    assert "require.js" not in low and "require.min.js" not in low
    assert 'src="https://cdn.plot.ly' not in low
    assert page.count("Plotly.newPlot") >= 1 and len(page) > 1_000_000          # plotly.js is inline
    assert 'href="https://doi.org/10.1/x"' in page                               # reader links stay


_NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("[0-9][0-9]_*.ipynb"))


@pytest.mark.parametrize("notebook", _NOTEBOOKS, ids=lambda p: p.stem)
def test_every_notebook_exports_a_report_that_loads_nothing_from_the_network(notebook, tmp_path):
    """Each stored notebook (with its outputs) exported as a collaborator gets it; and every report
    already written by `make report`, when there are some."""
    import nbformat

    out = report.export_html(nbformat.read(notebook, as_version=4), tmp_path / f"{notebook.stem}.html")
    assert report.external_references(out.read_text(encoding="utf-8")) == [], notebook
    written = [p for p in _all_reports() if p.stem == notebook.stem]
    for path in written:
        assert report.external_references(path.read_text(encoding="utf-8")) == [], path


def test_kernel_is_quiet_and_local(tmp_path, capfd):
    import nbformat

    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell("print(6 * 7)")])
    path = tmp_path / "99_quiet.ipynb"
    nbformat.write(nb, path)
    done = report.execute_notebook(path, timeout_s=120)
    assert done.cells[0].outputs[0]["text"].strip() == "42"
    err = capfd.readouterr().err
    assert "without encryption" not in err, err


# ------------------------------------------------------------------------------------- landing page
def _processed(tmp_path: Path) -> Path:
    d = tmp_path / "processed"
    d.mkdir()
    tables = {
        "00_published_numbers": pd.DataFrame({"status": ["reproduces"] * 3 + ["differs"]}),
        "01_icc": pd.DataFrame({"outcome": ["flexion", "tilt", "all", "all"], "icc": [0.41, 0.87, 0.991, 0.995]}),
        "03_agreement": pd.DataFrame({"method": "ray", "key": ["spec1_lateral_mean_pearson_r",
                                                               "spec1_ratio_mean_pearson_r",
                                                               "spec1_ratio_mean_ba_bias"],
                                      "value": [0.61, 0.83, -0.123]}),
        "04_effect_sizes": pd.DataFrame({"measure": ["lateral_mean_stress"], "cohens_d": [0.7654]}),
        "05_kinematic_bands": pd.DataFrame({"scenario": "upper", "method": "ray", "facet": "total",
                                            "metric": "mean_mpa", "lower_pct": [-61.2, -50.0],
                                            "upper_pct": [30.0, 44.6]}),
    }
    for name, df in tables.items():
        df.to_csv(d / f"{name}.csv", index=False)
        (d / f"{name}.json").write_text(json.dumps({"pfdea_version": "9.9.9",
                                                    "inputs_sha256": {f"data/raw/{name}.csv": "ab" * 32}}))
    return d


def test_headlines_come_from_the_tables(tmp_path):
    d = _processed(tmp_path)
    h = {n: [x.value for x in landing.headlines(n, d)] for n in ("00", "01", "03", "04", "05")}
    assert h["00"] == ["4: 3 reproduces, 1 differs"]
    assert h["01"] == ["0.9910 to 0.9950", "0.410 to 0.870"]
    assert h["03"][0] == "0.61 to 0.83" and h["03"][1] == "specimen 1 -0.12"
    assert h["04"] == ["lateral mean +0.77"]
    assert h["05"] == ["-61 % to +45 % of nominal"]
    # change a table: the headline follows it (nothing is typed in)
    pd.DataFrame({"measure": ["lateral_mean_stress"], "cohens_d": [-1.5]}).to_csv(d / "04_effect_sizes.csv",
                                                                                     index=False)
    assert [x.value for x in landing.headlines("04", d)] == ["lateral mean -1.50"]
    assert landing.headlines("02", d) == []          # no 02 tables: nothing invented


def test_headline_of_a_malformed_table_is_an_input_error(tmp_path):
    d = tmp_path / "p"
    d.mkdir()
    pd.DataFrame({"wrong": [1]}).to_csv(d / "01_icc.csv", index=False)
    with pytest.raises(InputError, match="01_icc.csv: missing columns"):
        landing.headlines("01", d)


def test_landing_page(tmp_path):
    import nbformat

    d = _processed(tmp_path)
    nbs = tmp_path / "notebooks"
    nbs.mkdir()
    for stem in ("01_aim1_repeatability", "04_aim3_cohort_gait", "06_real_knee_jam"):
        nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell(f"# Title of {stem}"),
                                             nbformat.v4.new_code_cell("plot_stress_grid()")])
        nb.cells[1].outputs = [nbformat.v4.new_output("display_data", {"image/png": _png(900, 300)})]
        nbformat.write(nb, nbs / f"{stem}.ipynb")
    out = tmp_path / "reports"
    # a run record, as build_reports leaves it, for notebook 04
    report.write_run_record(nbformat.read(nbs / "04_aim3_cohort_gait.ipynb", as_version=4),
                            nbs / "04_aim3_cohort_gait.ipynb", out, 12.0)
    (out / "04_aim3_cohort_gait.html").write_text("<html></html>")
    page = landing.write_index(out, d, nbs).read_text(encoding="utf-8")
    assert report.external_references(page) == []
    assert page.count("<section class='card'") == 3
    assert page.count("src='data:image/png;base64,") == 3                      # a thumbnail per notebook
    assert "Title of 04_aim3_cohort_gait" in page and "lateral mean +0.77" in page
    assert page.count(">synthetic</span>") == 2 and page.count(">real knee</span>") == 1
    assert "pfdea 9.9.9" in page and "inputs digest" in page
    assert "href='04_aim3_cohort_gait.html'" in page
    assert "no HTML report yet" in page                                         # 01 and 06 were not run here
    assert "not run yet" in page                                                # 06 has no tables
    rec = json.loads((out / "_meta" / "04_aim3_cohort_gait.json").read_text())
    from PIL import Image
    assert Image.open(io.BytesIO(base64.b64decode(rec["thumbnail_png_base64"]))).width == 480


def test_resolve_notebook_names(tmp_path):
    (tmp_path / "03_x.ipynb").write_text("{}")
    assert report.resolve_notebook("03", tmp_path).name == "03_x.ipynb"
    assert report.resolve_notebook("03_x", tmp_path).name == "03_x.ipynb"
    with pytest.raises(InputError, match="no such notebook"):
        report.resolve_notebook("07", tmp_path)


# ------------------------------------------------------------------------------------- figure style
def test_color_scale_is_capped_at_a_percentile_of_loaded_values():
    film = np.zeros((44, 44))
    film[10:20, 10:20] = np.linspace(0.1, 0.8, 100).reshape(10, 10)
    model = np.zeros(50)
    model[:5] = [0.2, 0.3, 0.5, 0.7, 3.0]          # one outlier spring
    s = style.color_scale([film, model], percentile=99)
    loaded = np.r_[film[film > 0], model[model > 0]]
    assert s.vmin == 0.0 and s.vmax == pytest.approx(np.percentile(loaded, 99))
    assert s.capped and s.peak == 3.0 and s.vmax < 1.0
    assert "99th percentile" in s.note("MPa") and "peak 3" in s.note("MPa")
    with pytest.raises(InputError):
        style.color_scale([np.array([np.nan])])


def test_style_use_and_units():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    style.use()
    assert plt.rcParams["figure.dpi"] >= 120 and plt.rcParams["savefig.dpi"] >= 120
    fig = plt.figure()
    assert fig.get_layout_engine() is not None
    plt.close(fig)
    import trimesh

    from pfdea.viz import plots
    m = trimesh.creation.icosphere(subdivisions=1)
    fig3 = plots.mesh3d_figure(m, np.linspace(0, 2, len(m.faces)), colorbar_title="MPa", frame="patella frame")
    scene = fig3.layout.scene
    assert [a.title.text for a in (scene.xaxis, scene.yaxis, scene.zaxis)] == \
        ["x (mm, patella frame)", "y (mm, patella frame)", "z (mm, patella frame)"]
    assert "percentile" in fig3.data[0].colorbar.title.text


def test_film_vs_model_maps_share_a_data_driven_scale():
    """Notebook 03's maps: one colour bar for the comparison, capped from the data (not 1.6 MPa),
    one y label per row, medial / lateral on every map, no overlapping panels."""
    import matplotlib
    matplotlib.use("Agg")

    from pfdea.aims import validation
    from pfdea.synth.specimens import specimen

    m = specimen(1, edge_mm=3.0)
    results, films = {}, {}
    for pos in ("15_ir5", "0_neutral"):
        tr = m.experiments[pos][1]
        results[pos] = validation.solve_pose(m, tr["pose"]["T_femur_patella"])
        films[pos] = tr["pressure"]
    fig = validation.plot_map_grid(m, results, films)
    maps = fig.axes[:6]
    vmax = maps[0].images[0].get_clim()[1]
    assert all(ax.images[0].get_clim()[1] == vmax for ax in (maps[0], maps[1], maps[3], maps[4]))
    assert all(ax.collections[-1].get_clim()[1] == vmax for ax in (maps[2], maps[5]))
    # the cap is the 99th percentile of every loaded value the six panels show, computed here independently
    shown = []
    for pos in results:
        grid = validation.model_to_sensel_grid(results[pos], m)
        shown += [np.ravel(films[pos]), np.ravel(grid), results[pos].stress[results[pos].in_contact]]
    shown = np.concatenate(shown)
    assert vmax == pytest.approx(np.percentile(shown[shown > 0], 99))
    assert "percentile" in fig.axes[-1].get_ylabel()                      # the cap is stated
    assert [ax.get_ylabel() for ax in maps[:3]] == ["film row (mm)", "", ""]
    assert all({"← medial", "lateral →"} <= {t.get_text() for t in ax.texts} for ax in maps)
    fig.canvas.draw()
    boxes = [ax.get_tightbbox(fig.canvas.get_renderer()) for ax in maps[:3]]
    assert boxes[0].x1 <= boxes[1].x0 + 1 and boxes[1].x1 <= boxes[2].x0 + 1   # labels do not overlap
