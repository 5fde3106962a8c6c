"""Sphinx configuration of pfdea's documentation site (``make docs`` -> docs/_build/html).

Offline by construction: no intersphinx, no MathJax (math, if a docstring ever has some, is shown as
its LaTeX text), no require.js or widget scripts from a CDN, plotly.js served from ``_static``
(the notebooks' stored outputs point at cdn.plot.ly; the pages are rewritten to the local copy), and
furo's own assets only. Warnings are errors (``-W --keep-going`` in the Makefile) and ``nitpicky`` is
on: every cross-reference to a pfdea name must resolve; references to other libraries' types (there is
no intersphinx) are ignored by the patterns of ``nitpick_ignore_regex`` below. A docstring numpydoc
cannot parse (an unknown section, a wrong underline) is a Sphinx warning too, so it fails the build;
a short reference (``:class:`InputError``` written in pfdea.frames) resolves when exactly one pfdea
object ends with that name.

The API pages (from each module's ``__all__``), the tutorials (the notebooks as stored, never
executed), the data-set pages and the user guide (the README's sections) are generated at the start
of every build by ``docs/apigen.py``; nothing has to be edited when a module, a notebook or a data set
appears.
"""
from __future__ import annotations

import importlib
import inspect
import re
import shutil
import sys
import warnings
from pathlib import Path

# Some stored notebooks predate nbformat's cell ids; reading them is fine (nbval and the reports do).
warnings.filterwarnings("ignore", message="Cell is missing an id field")

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS))
sys.path.insert(0, str(DOCS.parent))

import apigen  # noqa: E402  (docs/apigen.py)
import pfdea  # noqa: E402

project = "pfdea"
author = "the pfdea developers"
copyright = "2026, the pfdea developers; MIT licence"
release = version = pfdea.__version__

extensions = [
    "sphinx.ext.autodoc",
    "numpydoc",
    "myst_nb",
]

root_doc = "index"
exclude_patterns = ["_build", "**/.ipynb_checkpoints", "Thumbs.db", ".DS_Store"]
templates_path: list[str] = []
html_static_path = ["_static"]
html_css_files = ["pfdea.css"]
html_theme = "furo"
html_title = f"pfdea {release}"
html_show_sourcelink = False      # the notebooks' sources are 10 MB of stored outputs
html_copy_source = False
html_last_updated_fmt = None
html_math_renderer = "pfdea_offline"
html_theme_options = {
    # furo's footer icons are inline SVG; no external asset is loaded.
    "top_of_page_buttons": [],
}

# --- API reference --------------------------------------------------------------------------------
add_module_names = False
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_typehints_format = "short"
autodoc_preserve_defaults = False     # its source parsing costs a tenth of the build; see _signature
autosummary_generate = False          # numpydoc loads autosummary; its stub scan of every source costs 10 %
numpydoc_show_class_members = False   # autodoc's :members: lists them once
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
numpydoc_use_plots = False

# Every pfdea name must resolve.  Without intersphinx, other libraries' types cannot: those are ignored
# by module prefix (numpy, pandas, trimesh, ...) and by the short names annotations use for them.
nitpicky = True
_EXTERNAL = (r"(numpy|np|numpy\.typing|npt|pandas|pd|scipy|trimesh|open3d|o3d|matplotlib|mpl|plotly|go|"
             r"dask|distributed|pyarrow|SimpleITK|sitk|h5py|nbformat|PIL|pathlib|os|io|typing|collections"
             r"|collections\.abc|dataclasses|enum|warnings|argparse|concurrent|contextlib|tempfile|json|"
             r"datetime|types|abc|logging|subprocess|pingouin|statsmodels|skimage|gpytoolbox|tqdm|importlib|"
             r"xml|shutil|re|hashlib|zipfile|multiprocessing|threading|functools|itertools|math|numbers|"
             r"decimal|fractions|inspect|ast|sys|socket|ssl|email|urllib|string|textwrap|struct|gzip)(\..+)?")
nitpick_ignore_regex = [
    (r"py:(class|obj|data|func|meth|attr|exc|mod)", _EXTERNAL),
    # short names of external types, as `from __future__ import annotations` leaves them in signatures
    (r"py:(class|obj)", r"(ndarray|DataFrame|Series|Index|Trimesh|Figure|Axes|Path|PathLike|ArrayLike|"
                        r"NDArray|Iterable|Iterator|Sequence|Mapping|MutableMapping|Callable|Hashable|"
                        r"Generator|Any|Literal|Self|TypeVar|Client|LocalCluster|Future|Security|Table|"
                        r"Dataset|Image|RaycastingScene|Tensor|Namespace|ArgumentParser|Enum|Axes3D|"
                        r"np\.floating|np\.generic|dtype|TextIO|BinaryIO|IO|Pattern|Match|timedelta|"
                        r"datetime|date|Decimal|Fraction|Counter|OrderedDict|defaultdict|deque|partial)"),
    # private helpers named in public signatures (pfdea's own ``_name``s have no page, by design)
    (r"py:(class|obj|func|data)", r"pfdea(\.\w+)*\._\w+"),
    # numpy-style type words numpydoc leaves as text in signatures' annotations
    (r"py:(class|obj)", r"(optional|array_like|array-like|scalar|file-like|callable|iterable)"),
]

# --- the notebooks: rendered from their stored outputs, never executed ------------------------------
nb_execution_mode = "off"
nb_ipywidgets_js: dict = {}           # no require.js / @jupyter-widgets scripts from a CDN
nb_mime_priority_overrides = [
    # a stored tqdm widget has no state to show offline: its text/plain line is rendered instead
    ("html", "application/vnd.jupyter.widget-view+json", None),
    ("html", "application/vnd.jupyter.widget-state+json", None),
]
nb_merge_streams = True
myst_enable_extensions: list[str] = []   # no dollar math: the notebooks' markdown has none
myst_heading_anchors = 3
# Objects stay out of the pages' tables of contents (each page's "Contents" table lists them): with
# them in, furo's navigation tree, rebuilt for every page, copies every object of every page.
toc_object_entries = False
suppress_warnings: list[str] = []


def _origins(mod: apigen.Module) -> dict[str, tuple[str, str]]:
    """Where each re-exported public name of ``mod`` is defined, and its kind (imports the module)."""
    module = importlib.import_module(mod.name)
    out = {}
    for name, kind in mod.kinds.items():
        if kind != "reexport":
            continue
        obj = getattr(module, name)
        where = getattr(obj, "__module__", "") or ""
        if inspect.ismodule(obj):
            out[name] = (obj.__name__, "module")
            continue
        kind_of = "class" if inspect.isclass(obj) else "function" if callable(obj) else "data"
        out[name] = (where, kind_of)
    return out


def _generate(app) -> None:
    from pfdea.viz.landing import BADGES

    apigen.write_api(_origins)
    apigen.write_tutorials(BADGES)
    apigen.write_data()
    apigen.write_guide()


_PLOTLY_CDN = re.compile(r'<script[^>]*src="https://cdn\.plot\.ly/[^"]*"[^>]*>\s*</script>')


def _local_plotly(app, pagename, templatename, context, doctree) -> None:
    """The notebooks' plotly outputs load plotly.js from cdn.plot.ly: point them at _static."""
    body = context.get("body", "")
    if "cdn.plot.ly" not in body:
        return
    src = context["pathto"]("_static/plotly.min.js", 1)
    first = [True]

    def replace(_match):
        if first[0]:
            first[0] = False
            return f'<script src="{src}"></script>'
        return ""

    context["body"] = _PLOTLY_CDN.sub(replace, body)


def _copy_plotly(app, exception) -> None:
    if exception is None and app.builder.format == "html":
        import plotly

        source = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
        target = Path(app.outdir) / "_static" / "plotly.min.js"
        if not target.is_file() or target.stat().st_size != source.stat().st_size:
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)


_EXTERNAL_RE = re.compile(_EXTERNAL)
_SUFFIXES: dict[int, tuple[int, dict[str, list[str]]]] = {}


def _short_reference(app, env, node, contnode):
    """A docstring's short reference (``:class:`InputError``` in pfdea.frames, ``:meth:`StudyTables.save```
    in an aim) resolves to the one pfdea object whose dotted name ends with it; none or several: the
    warning stands (and fails the build)."""
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "").lstrip(".~")
    if not target or target.startswith("pfdea.") or _EXTERNAL_RE.fullmatch(target):
        return None
    domain = env.get_domain("py")
    index = _SUFFIXES.get(id(env))
    if index is None or index[0] != len(domain.objects):      # one index per build, not one scan per reference
        by_last: dict[str, list[str]] = {}
        for name in domain.objects:
            if name.startswith("pfdea."):
                by_last.setdefault(name.rsplit(".", 1)[-1], []).append(name)
        index = _SUFFIXES[id(env)] = (len(domain.objects), by_last)
    last = target.rsplit(".", 1)[-1]
    found = [name for name in index[1].get(last, []) if name.endswith("." + target)]
    if len(found) != 1:
        return None
    return domain.resolve_xref(env, node["refdoc"], app.builder, node["reftype"], found[0], node, contnode)


def _math_inline(self, node):
    from docutils import nodes

    self.body.append(self.starttag(node, "code", "", CLASS="math"))
    self.body.append(self.encode(node.astext()))
    self.body.append("</code>")
    raise nodes.SkipNode


def _math_block(self, node):
    from docutils import nodes

    self.body.append(self.starttag(node, "pre", "", CLASS="math"))
    self.body.append(self.encode(node.astext()))
    self.body.append("</pre>")
    raise nodes.SkipNode


def _signature(app, what, name, obj, options, signature, return_annotation):
    """Defaults that are pfdea's folder constants (``raw_dir=RAW``) are shown by name, not as this
    machine's absolute path."""
    if not signature or "Path(" not in signature:
        return None
    from pfdea import paths

    for const in ("RAW", "PROCESSED", "REPORTS", "NOTEBOOKS", "ROOT"):
        value = getattr(paths, const, None)
        if value is not None:
            signature = re.sub(rf"\w*Path\('{re.escape(str(value))}'\)", f"pfdea.paths.{const}", signature)
    signature = re.sub(r"\w*Path\('" + re.escape(str(DOCS.parent)) + r"/([^']*)'\)", r"'\1'", signature)
    return signature, return_annotation


def _drop_numpydoc_signature_hook(app) -> None:
    """numpydoc re-parses every docstring to look for a signature in it (for C functions, which pfdea
    has none of): a fifth of the build's time, for nothing."""
    listeners = app.events.listeners.get("autodoc-process-signature", [])
    for listener in list(listeners):
        if getattr(listener.handler, "__name__", "") == "mangle_signature":
            app.disconnect(listener.id)


def _numpydoc_warnings_are_sphinx_warnings(app) -> None:
    """numpydoc reports a docstring it cannot parse (an unknown section, a wrong underline, ...) as a
    Python warning, which ``-W`` does not see: each becomes a Sphinx warning, so that it fails the build."""
    from sphinx.util import logging

    logger = logging.getLogger("pfdea.docs")
    for listener in list(app.events.listeners.get("autodoc-process-docstring", [])):
        handler = listener.handler
        if getattr(handler, "__name__", "") != "mangle_docstrings":
            continue

        def checked(app, what, name, obj, options, lines, _handler=handler):
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                _handler(app, what, name, obj, options, lines)
            for w in caught:
                logger.warning("numpydoc, %s: %s", name, " ".join(str(w.message).split()),
                               location=app.env.docname, type="numpydoc", subtype="docstring")

        app.disconnect(listener.id)
        app.connect("autodoc-process-docstring", checked, priority=listener.priority)


def setup(app):
    app.connect("builder-inited", _drop_numpydoc_signature_hook)
    app.connect("builder-inited", _numpydoc_warnings_are_sphinx_warnings)
    app.connect("autodoc-process-signature", _signature)
    app.add_html_math_renderer("pfdea_offline", (_math_inline, None), (_math_block, None))
    app.connect("builder-inited", _generate)
    app.connect("html-page-context", _local_plotly)
    app.connect("build-finished", _copy_plotly)
    app.connect("missing-reference", _short_reference)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
