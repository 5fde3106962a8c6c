"""Execute the study notebooks and export them as self-contained HTML reports.

The stored notebooks are not modified (unless ``inplace=True``): each is executed in memory with
its own folder as working directory, then written to ``reports/<name>.html`` with every image and
script embedded (nothing is fetched from the network when a report is opened: no MathJax, no
require.js, plotly.js inline), and ``reports/index.html`` (:mod:`pfdea.viz.landing`) tells the
story with each notebook's key figure and headline numbers.
"""
from __future__ import annotations

import base64
import datetime as _dt
import json
import os
import re
import time
from html.parser import HTMLParser
from pathlib import Path

from pfdea.errors import InputError
from pfdea.outputs import write_atomic
from pfdea.paths import NOTEBOOKS, REPORTS
from pfdea.viz.landing import META_DIR, key_figure, notebook_paths, thumbnail

__all__ = ["META_DIR", "execute_notebook", "inline_plotlyjs", "external_references", "export_html",
           "write_run_record", "resolve_notebook", "build_reports"]


#: Folder (inside the reports folder) of each executed notebook's key figure and run record.
def _title(nb) -> str:
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            for line in cell.source.splitlines():
                if line.startswith("#"):
                    return line.lstrip("#").strip()
    return ""


def execute_notebook(path: str | Path, timeout_s: int = 900, inplace: bool = False):
    """Execute one notebook (working directory: its folder) and return the executed nbformat object."""
    import nbformat
    from nbclient import NotebookClient

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: notebook not found")
    nb = nbformat.read(path, as_version=4)
    config, folder = _kernel_config()
    client = NotebookClient(nb, timeout=timeout_s, kernel_name="python3", config=config,
                            resources={"metadata": {"path": str(path.parent)}})
    try:
        client.execute()
    finally:
        if folder is not None:
            import shutil

            shutil.rmtree(folder, ignore_errors=True)
    if inplace:
        nbformat.write(nb, path)
    return nb


def _kernel_config():
    """Configuration that makes the notebook client talk to its kernel over local IPC sockets.

    Over the default TCP transport every kernel logs "Kernel is running over TCP without
    encryption" (ipykernel, once per notebook): harmless for a kernel on the same machine, but it
    reads like a problem. Unix-domain sockets are local-only, so the cause (and the warning) goes
    away; on Windows (no IPC transport) the default is kept. Returns the traitlets config and the
    private folder of the sockets (None on Windows), to be removed after the run. The client
    still creates and shuts down the kernel itself.
    """
    from traitlets.config import Config

    config = Config()
    if os.name == "nt":
        return config, None
    import tempfile

    folder = tempfile.mkdtemp(prefix="pfdea-kernel-")
    config.KernelManager.transport = "ipc"
    config.KernelManager.ip = os.path.join(folder, "kernel")
    return config, folder


_PLOTLY_CDN = re.compile(r'<script[^>]*src="https://cdn\.plot\.ly/[^"]*"[^>]*>\s*</script>')


def inline_plotlyjs(body: str) -> str:
    """Replace plotly.js links by the library itself (once), so interactive figures work offline.

    Examples
    --------
    >>> page = '<script charset="utf-8" src="https://cdn.plot.ly/plotly-3.0.1.min.js"></script>'
    >>> out = inline_plotlyjs(page + page)
    >>> out.startswith('<script type="text/javascript">') and 'src="https://cdn.plot.ly' not in out
    True
    >>> len(out) == len(inline_plotlyjs(page))  # the library goes in once
    True
    """
    if not _PLOTLY_CDN.search(body):
        return body
    from plotly.offline import get_plotlyjs

    library = '<script type="text/javascript">' + get_plotlyjs() + "</script>"
    first = [True]

    def replace(_match):
        if first[0]:
            first[0] = False
            return library
        return ""

    return _PLOTLY_CDN.sub(replace, body)


# The lab template without the blocks that load code from public CDNs (require.js, MathJax,
# mermaid.js, jupyter-widgets): the notebooks need none of them (no LaTeX in their markdown, no
# widgets), and a report must open offline without telling a third party that it was opened.
_OFFLINE_TEMPLATE = """{%- extends 'index.html.j2' -%}
{%- block html_head_js_requirejs -%}{%- endblock html_head_js_requirejs -%}
{%- block html_head_js_mathjax -%}{%- endblock html_head_js_mathjax -%}
{%- block html_head_js_mermaidjs -%}{%- endblock html_head_js_mermaidjs -%}
{% block jupyter_widgets %}{% endblock jupyter_widgets %}
"""

# (tag, attribute) pairs that make a browser fetch a resource; <a href> is the reader's to follow.
_FETCHING = {("script", "src"), ("link", "href"), ("img", "src"), ("img", "srcset"), ("iframe", "src"),
             ("source", "src"), ("source", "srcset"), ("video", "src"), ("video", "poster"), ("audio", "src"),
             ("embed", "src"), ("object", "data"), ("input", "src"), ("track", "src"), ("image", "href"),
             ("use", "href"), ("image", "xlink:href"), ("use", "xlink:href")}
_EXTERNAL = re.compile(r"^\s*(https?:)?//", re.IGNORECASE)
_CSS_URL = re.compile(r"(?:url\(\s*['\"]?|@import\s+['\"])\s*((?:https?:)?//[^'\")\s]+)", re.IGNORECASE)


class _References(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.found, self._style = [], False

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if value and (tag, name) in _FETCHING and _EXTERNAL.match(value):
                self.found.append((tag, name, value))
            if value and name == "style":
                self.found += [(tag, "style", u) for u in _CSS_URL.findall(value)]
        self._style = tag == "style"

    handle_startendtag = handle_starttag

    def handle_endtag(self, tag):
        self._style = False

    def handle_data(self, data):
        if self._style:
            self.found += [("style", "css", u) for u in _CSS_URL.findall(data)]


def external_references(page: str) -> list[tuple[str, str, str]]:
    """Every resource an HTML page would fetch from another host when opened: ``(tag, attribute,
    url)`` for ``<script src>``, ``<link href>``, ``<img src>`` and the like, and CSS ``url()`` /
    ``@import`` in ``<style>``. Plain hyperlinks (``<a href>``), which only a reader follows, and
    ``data:`` URIs are not references.

    Examples
    --------
    >>> external_references('<script src="https://cdn.example/x.js"></script><a href="https://doi.org/1">paper</a>')
    [('script', 'src', 'https://cdn.example/x.js')]
    >>> external_references('<style>@import url("https://fonts.example/f.css");</style><img src="data:image/png;base64,AA">')
    [('style', 'css', 'https://fonts.example/f.css')]
    """
    parser = _References()
    parser.feed(page)
    parser.close()
    return parser.found


def export_html(nb, out_path: str | Path) -> Path:
    """Write an executed notebook as one self-contained HTML file (images and plotly.js inline,
    no script, style or image from the network).

    Raises
    ------
    InputError
        If the page would still fetch something from another host (naming the references).
    """
    import jinja2
    from nbconvert import HTMLExporter

    exporter = HTMLExporter(embed_images=True, template_name="lab",
                            extra_loaders=[jinja2.DictLoader({"pfdea_offline.html.j2": _OFFLINE_TEMPLATE})],
                            template_file="pfdea_offline.html.j2")
    body, _ = exporter.from_notebook_node(nb)
    body = inline_plotlyjs(body)
    out_path = Path(out_path)
    left = external_references(body)
    if left:
        raise InputError(f"{out_path}: the report would load {len(left)} resource(s) from the network: "
                         f"{left[:3]}")
    write_atomic(out_path, body, check_owner=False)     # reports/ is pfdea's own (generated) folder
    return out_path


def write_run_record(nb, path: Path, out_dir: Path, seconds: float) -> Path:
    """``<out_dir>/_meta/<stem>.json``: title, execution time (UTC), seconds and the key figure's
    thumbnail (base64 PNG) of one executed notebook, for the landing page."""
    from pfdea import __version__
    from pfdea.viz import landing

    png = key_figure(nb, landing.key_figure_keyword(path.stem))
    record = {"notebook": path.name, "title": _title(nb) or path.stem,
              "executed_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
              "seconds": round(seconds, 1), "pfdea_version": __version__,
              "thumbnail_png_base64": base64.b64encode(thumbnail(png)).decode() if png else None}
    meta = Path(out_dir) / META_DIR / f"{path.stem}.json"
    write_atomic(meta, json.dumps(record, indent=1) + "\n", check_owner=False)
    return meta


def resolve_notebook(name: str | Path, folder: str | Path = NOTEBOOKS) -> Path:
    """A notebook given as a path, a file name or a stem (``00_published_numbers``) or its number (``00``).

    Examples
    --------
    >>> resolve_notebook("00").name
    '00_published_numbers.ipynb'
    """
    p = Path(name)
    if p.is_file():
        return p
    folder = Path(folder)
    for candidate in (folder / p.name, folder / f"{p.name}.ipynb"):
        if candidate.is_file():
            return candidate
    hits = sorted(folder.glob(f"{p.name}_*.ipynb")) if re.fullmatch(r"\d\d", p.name) else []
    if len(hits) == 1:
        return hits[0]
    raise InputError(f"{name}: no such notebook (give a path, or a name from {folder}: "
                     f"{[q.stem for q in notebook_paths(folder)]})")


def build_reports(notebooks=None, out_dir: str | Path = REPORTS, inplace: bool = False,
                  log=print) -> list[Path]:
    """Execute the notebooks in order, write ``out_dir/<name>.html`` and ``out_dir/index.html``.

    ``notebooks`` are paths, names or numbers (:func:`resolve_notebook`); default: all numbered
    notebooks. The landing page lists every numbered notebook of the folder the notebooks come
    from, with the figures and tables of its latest run. Returns the list of written HTML files (index last).
    """
    from pfdea.viz import landing

    paths = [resolve_notebook(p) for p in notebooks] if notebooks else notebook_paths()
    if not paths:
        raise InputError(f"{NOTEBOOKS}: no numbered notebooks found")
    out_dir = Path(out_dir)
    written = []
    for path in paths:
        start = time.perf_counter()
        log(f"executing {path.name} ...")
        nb = execute_notebook(path, inplace=inplace)
        html_path = export_html(nb, out_dir / (path.stem + ".html"))
        seconds = time.perf_counter() - start
        write_run_record(nb, path, out_dir, seconds)
        log(f"  wrote {html_path} ({seconds:.0f} s)")
        written.append(html_path)
    folders = {p.resolve().parent for p in paths}
    written.append(landing.write_index(out_dir, notebooks_dir=folders.pop() if len(folders) == 1 else NOTEBOOKS))
    return written
