"""The documentation site (``make docs``, issue 26).

Two kinds of checks:

* **without a build** (always, part of ``make test``, about a second): the API pages that
  ``docs/apigen.py`` generates name every entry of every public module's ``__all__`` (read here from the
  source, independently of the generator), a new module gets its page without anyone editing the docs,
  every shipped data set has its page and its citation, the configuration fetches nothing;
* **on the built site** (``make docs-check``: ``make docs``, then this file with ``PFDEA_DOCS_SITE`` set
  to the built folder; CI runs it): the object inventory holds every public name, no page loads anything
  from the network, every local resource a page loads exists, the tutorials show their stored figures;
  and the site's rules on a two-line project: a docstring numpydoc cannot parse, or a reference to a
  pfdea name that does not exist, fails the build.
  These tests exist only when ``PFDEA_DOCS_SITE`` is set, and then fail (not skip) when the site is
  absent: ``make test`` neither builds the site nor reports a skip.
"""
from __future__ import annotations

import ast
import importlib.util
import json
import os
import re
import sys
from html.parser import HTMLParser
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
PACKAGE = REPO / "pfdea"
DOCS = REPO / "docs"


def _load_apigen():
    spec = importlib.util.spec_from_file_location("pfdea_docs_apigen", DOCS / "apigen.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module          # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


apigen = _load_apigen()


def _module_files() -> dict[str, Path]:
    """Public module name -> file, found here on its own (no private part, no ``__main__``)."""
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(REPO).with_suffix("").parts
        if "__pycache__" in rel:
            continue
        parts = list(rel[:-1]) if rel[-1] == "__init__" else list(rel)
        if any(p.startswith("_") for p in parts):
            continue
        out[".".join(parts)] = path
    return out


def _all_of(tree: ast.Module) -> list[str] | None:
    """The module's ``__all__`` as written in its source (a literal list or tuple of strings)."""
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [getattr(node, "target", None)]
        if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets):
            return [e.value for e in node.value.elts if isinstance(e, ast.Constant)]
    return None


MODULES = _module_files()
TREES = {name: ast.parse(path.read_text(encoding="utf-8"), str(path)) for name, path in MODULES.items()}
#: dotted name -> the public names the docs must have (``pfdea`` itself: its submodules).
EXPECTED = {name: _all_of(tree) for name, tree in TREES.items()}


@pytest.fixture(scope="module")
def mods():
    return apigen.modules()


@pytest.fixture(scope="module")
def pages(mods) -> dict[str, str]:
    """The API pages as the generator writes them (in memory: nothing written, no Sphinx)."""
    documented = {m.name for m in mods} | {f"{m.name}.{n}" for m in mods for n in m.names
                                           if m.kinds[n] != "reexport"}
    return {m.name: apigen.module_page(m, documented=documented) for m in mods}


def _entries(rst: str, module: str) -> set[str]:
    names = set(re.findall(rf"^\.\. auto(?:function|class|data):: {re.escape(module)}\.(\w+)$", rst, re.M))
    names |= set(re.findall(r"^\.\. py:(?:function|class|data):: (\w+)\n   :module: " + re.escape(module) + "$",
                            rst, re.M))
    names |= set(re.findall(r"^\.\. rubric:: (\w+)\n\n``" + re.escape(module) + r"\.\1`` is ", rst, re.M))
    return names


def test_every_module_with_all_lists_literal_names():
    """The generator and these tests read ``__all__`` from the source: it must be a literal list."""
    bad = []
    for name, tree in TREES.items():
        for node in tree.body:
            if isinstance(node, ast.Assign) and any(getattr(t, "id", "") == "__all__" for t in node.targets):
                if not isinstance(node.value, (ast.List, ast.Tuple)) or not all(
                        isinstance(e, ast.Constant) and isinstance(e.value, str) for e in node.value.elts):
                    bad.append(name)
    assert bad in ([], ["pfdea"]), f"__all__ that is not a literal list of strings: {bad}"


def test_every_public_name_has_an_api_entry(pages):
    missing, extra = [], []
    for module, names in EXPECTED.items():
        if module == "pfdea":
            continue
        assert module in pages, f"{module} has no API page"
        found = _entries(pages[module], module)
        if names is None:        # no __all__: what the module defines (documented as such on the page)
            assert "has no ``__all__``" in pages[module], module
            continue
        missing += [f"{module}.{n}" for n in names if n not in found]
        extra += [f"{module}.{n}" for n in found - set(names)]
    assert not missing, f"public names without an API entry: {missing}"
    assert not extra, f"API entries that are not in __all__: {extra}"


def test_the_package_lists_every_submodule_and_each_has_a_page(mods, pages):
    subs = next(ast.literal_eval(n.value) for n in TREES["pfdea"].body if isinstance(n, ast.Assign)
                and getattr(n.targets[0], "id", "") == "_SUBMODULES")
    assert set(subs) <= {m.split(".")[1] for m in pages}, set(subs) - {m.split(".")[1] for m in pages}
    index = apigen.api_index(mods)
    for module in pages:
        assert f"   {module}\n" in index, f"{module} is not in the API index's toctree"


def test_modules_are_grouped_as_the_architecture_note_groups_them(mods):
    groups = [m.group for m in mods]
    assert groups == sorted(groups, key=[g[0] for g in apigen.GROUPS].index), "groups out of order"
    group_of = {m.name: m.group for m in mods}
    assert group_of["pfdea.contact"] == "toolkit" and group_of["pfdea.aims.gait"] == "aims"
    assert group_of["pfdea.cli"] == "entry" and group_of["pfdea.viz.report"] == "viz"
    toolkit = [m.name for m in mods if m.group == "toolkit"]
    assert toolkit.index("pfdea.mesh") < toolkit.index("pfdea.contact") < toolkit.index("pfdea.errors")


def test_a_new_module_gets_its_page_without_editing_the_docs(tmp_path, monkeypatch):
    """Like pfdea/jam.py or a new aim appearing: the next build writes its page and indexes it."""
    package = tmp_path / "pfdea"
    (package / "aims").mkdir(parents=True)
    (package / "__init__.py").write_text('"""pkg"""\n')
    (package / "aims" / "__init__.py").write_text('"""The study."""\n')
    (package / "aims" / "newaim.py").write_text(
        '"""A new aim."""\nfrom pfdea.layout import read_subjects\n__all__ = ["build", "DEFAULTS", "Result", '
        '"read_subjects"]\n#: its defaults.\nDEFAULTS = {}\n\n\ndef build(raw_dir):\n    """Build it."""\n\n\n'
        'class Result:\n    """What it returns."""\n\n\ndef _private():\n    pass\n')
    (package / "jam.py").write_text('"""JAM."""\n\n\ndef run():\n    """Run. It has no __all__."""\n')
    monkeypatch.setattr(apigen, "PACKAGE", package)
    monkeypatch.setattr(apigen, "REPO", tmp_path)
    monkeypatch.setattr(apigen, "API_DIR", tmp_path / "api")
    mods = apigen.write_api()
    assert [m.name for m in mods] == ["pfdea.jam", "pfdea.aims", "pfdea.aims.newaim"]
    page = (tmp_path / "api" / "pfdea.aims.newaim.rst").read_text()
    assert ".. autofunction:: pfdea.aims.newaim.build" in page
    assert ".. autoclass:: pfdea.aims.newaim.Result" in page
    assert ".. autodata:: pfdea.aims.newaim.DEFAULTS" in page
    assert "_private" not in page
    assert _entries(page, "pfdea.aims.newaim") == {"build", "DEFAULTS", "Result", "read_subjects"}
    jam = (tmp_path / "api" / "pfdea.jam.rst").read_text()
    assert ".. autofunction:: pfdea.jam.run" in jam and "has no ``__all__``" in jam
    index = (tmp_path / "api" / "index.rst").read_text()
    assert "   pfdea.aims.newaim\n" in index and "   pfdea.jam\n" in index
    (package / "jam.py").unlink()              # a module that disappears loses its page
    apigen.write_api()
    assert not (tmp_path / "api" / "pfdea.jam.rst").exists()


def test_tutorial_copies_keep_the_stored_outputs_and_show_the_badge():
    stored = REPO / "notebooks" / "01_aim1_repeatability.ipynb"
    original = json.loads(stored.read_text(encoding="utf-8"))
    copy = json.loads(apigen.with_badge(stored.read_text(encoding="utf-8"), "synthetic"))
    code = [(c["source"], c.get("outputs")) for c in original["cells"] if c["cell_type"] == "code"]
    assert [(c["source"], c.get("outputs")) for c in copy["cells"] if c["cell_type"] == "code"] == code
    title = "".join(copy["cells"][0]["source"])
    assert title.startswith("# 01") and '<span class="pfdea-badge synthetic">synthetic</span>' in title


def test_every_shipped_data_set_has_a_source_and_a_citation():
    cite = (DOCS / "cite.md").read_text(encoding="utf-8")
    cff = (REPO / "CITATION.cff").read_text(encoding="utf-8")
    sets = apigen.dataset_docs()
    assert {name for name, _ in sets} == {p.name for p in (PACKAGE / "data").iterdir() if p.is_dir()
                                          and not p.name.startswith((".", "_"))}
    for name, doc in sets:
        assert doc is not None and doc.is_file(), f"pfdea/data/{name} has no SOURCE.md (or README.md)"
        assert f"pfdea/data/{name}/" in cite, f"docs/cite.md does not say how to cite pfdea/data/{name}"
    assert "Gustafson" in cite and "Gustafson" in cff and "University of Pittsburgh" in cff


def test_every_readme_section_has_a_guide_page():
    titles = [line[3:].strip() for line in (REPO / "README.md").read_text(encoding="utf-8").splitlines()
              if line.startswith("## ")]
    sections = apigen.readme_sections()
    assert [t for _, t, _ in sections] == titles
    assert len({s for s, _, _ in sections}) == len(sections), "two README sections share a page name"
    own = next(body for _, t, body in sections if t == "Using your own data")
    assert own.startswith("# Using your own data") and "\n## The folder layout" in own


def test_the_configuration_fetches_nothing():
    conf = (DOCS / "conf.py").read_text(encoding="utf-8")
    extensions = re.search(r"^extensions = \[(.*?)\]", conf, re.M | re.S).group(1)
    assert "intersphinx" not in extensions and not re.search(r"^intersphinx_mapping", conf, re.M)
    assert re.search(r'^nb_execution_mode = "off"$', conf, re.M)
    assert re.search(r'^html_math_renderer = "pfdea_offline"$', conf, re.M)
    assert re.search(r"^nitpicky = True$", conf, re.M)
    make = (REPO / "Makefile").read_text(encoding="utf-8")
    assert re.search(r"sphinx-build .*-W --keep-going", make)
    ignored = (REPO / ".gitignore").read_text(encoding="utf-8").split()
    for folder in ("docs/_build/", *(f"docs/{p.name}/" for p in apigen.GENERATED)):
        assert folder in ignored, f"{folder} is generated: .gitignore should name it"


def test_the_command_line_the_reports_and_the_readme_point_to_the_site():
    from pfdea.cli import build_parser

    assert "docs/_build/html/index.html" in build_parser().format_help()
    landing = (PACKAGE / "viz" / "landing.py").read_text(encoding="utf-8")
    link = re.search(r"_DOCS_LINK = \"([^\"]+)\"", landing).group(1)
    assert (REPO / "reports" / link).resolve() == (DOCS / "_build" / "html" / "index.html").resolve()
    assert "\n## Documentation\n" in (REPO / "README.md").read_text(encoding="utf-8")


# --- the built site (make docs-check) -------------------------------------------------------------

SITE = os.environ.get("PFDEA_DOCS_SITE")

if SITE:
    SITE_DIR = Path(SITE) if Path(SITE).is_absolute() else REPO / SITE

    class _Resources(HTMLParser):
        """Every URL a page loads (``src`` of any element, ``srcset``, ``<link href>``, ``<object
        data>``, CSS ``url()`` and ``@import`` in ``<style>`` and ``style=``); plain ``<a href>`` is
        navigation and left out."""

        def __init__(self):
            super().__init__(convert_charrefs=True)
            self.urls: list[tuple[str, str]] = []
            self._in_style = False

        def handle_starttag(self, tag, attrs):
            a = dict(attrs)
            for key in ("src", "data-src", "poster"):
                if a.get(key):
                    self.urls.append((f"<{tag} {key}>", a[key]))
            if a.get("srcset"):
                self.urls += [(f"<{tag} srcset>", part.split()[0]) for part in a["srcset"].split(",") if part.strip()]
            if tag == "link" and a.get("href"):
                self.urls.append((f"<link rel={a.get('rel')}>", a["href"]))
            if tag == "object" and a.get("data"):
                self.urls.append(("<object data>", a["data"]))
            if a.get("style"):
                self.urls += [(f"<{tag} style>", u) for u in _css_urls(a["style"])]
            self._in_style = tag == "style"

        def handle_endtag(self, tag):
            if tag == "style":
                self._in_style = False

        def handle_data(self, data):
            if self._in_style:
                self.urls += [("<style>", u) for u in _css_urls(data)]

    def _css_urls(css: str) -> list[str]:
        return re.findall(r"url\(\s*['\"]?([^'\")]+)", css) + re.findall(r"@import\s+['\"]([^'\"]+)", css)

    def _external(url: str) -> bool:
        return bool(re.match(r"^(https?:)?//", url.strip(), re.I))

    @pytest.fixture(scope="module")
    def site() -> Path:
        index = SITE_DIR / "index.html"
        assert index.is_file(), (f"PFDEA_DOCS_SITE={SITE}: no built site there ({index} is missing); "
                                 "run `make docs` first (make docs-check does both)")
        return SITE_DIR

    @pytest.fixture(scope="module")
    def html_pages(site) -> dict[Path, list[tuple[str, str]]]:
        out = {}
        for page in sorted(site.rglob("*.html")):
            parser = _Resources()
            parser.feed(page.read_text(encoding="utf-8", errors="replace"))
            out[page] = parser.urls
        return out

    def test_site_loads_nothing_from_the_network(site, html_pages):
        bad = [f"{page.relative_to(site)}: {what} {url}" for page, urls in html_pages.items()
               for what, url in urls if _external(url)]
        for css in sorted((site / "_static").rglob("*.css")):
            bad += [f"{css.relative_to(site)}: url {u}" for u in _css_urls(css.read_text(errors="replace"))
                    if _external(u)]
        assert not bad, "resources loaded from the network:\n" + "\n".join(bad[:50])
        assert not any(p.name.lower().startswith(("mathjax", "require")) for p in site.rglob("*.js"))

    def test_every_local_resource_a_page_loads_exists(site, html_pages):
        missing = []
        for page, urls in html_pages.items():
            for what, url in urls:
                if _external(url) or url.startswith(("data:", "#", "mailto:", "javascript:")):
                    continue
                target = (page.parent / url.split("#")[0].split("?")[0]).resolve()
                if not target.exists():
                    missing.append(f"{page.relative_to(site)}: {what} {url}")
        assert not missing, "missing local resources:\n" + "\n".join(missing[:50])

    def test_inventory_has_every_public_name(site):
        from sphinx.util.inventory import InventoryFile

        with open(site / "objects.inv", "rb") as f:
            inventory = InventoryFile.load(f, "", lambda base, uri: uri)
        data = getattr(inventory, "data", inventory)
        names = {name for role, entries in data.items() if role.startswith("py:") for name in entries}
        modules = set(data.get("py:module", {}))
        missing = [m for m in EXPECTED if m not in modules]
        for module, public in EXPECTED.items():
            if module == "pfdea" or public is None:
                continue
            missing += [f"{module}.{n}" for n in public if f"{module}.{n}" not in names]
        assert not missing, f"public names missing from the site's inventory: {missing}"

    def test_tutorials_show_their_stored_figures(site):
        notebooks = sorted((REPO / "notebooks").glob("[0-9][0-9]_*.ipynb"))
        assert notebooks
        for nb_path in notebooks:
            page = site / "tutorials" / f"{nb_path.stem}.html"
            assert page.is_file(), f"{nb_path.name} has no tutorial page"
            nb = json.loads(nb_path.read_text(encoding="utf-8"))
            n_png = sum("image/png" in out.get("data", {}) for cell in nb["cells"] for out in cell.get("outputs", []))
            html = page.read_text(encoding="utf-8")
            n_img = len(re.findall(r"<img [^>]*src=\"[^\"]*\.png\"", html))
            assert n_img >= n_png, f"{page.name}: {n_img} images for {n_png} stored figures"

    def test_api_pages_render_the_docstrings_examples(site):
        html = (site / "api" / "pfdea.contact.html").read_text(encoding="utf-8")
        assert "pfdea.contact.solve" in html and "&gt;&gt;&gt;" in html
        for page in ("architecture.html", "changelog.html", "cite.html", "data/index.html",
                     "guide/using-your-own-data.html", "tutorials/index.html"):
            assert (site / page).is_file(), page

    def test_a_broken_docstring_or_reference_fails_the_build(tmp_path):
        """The site's own rules on a two-line project: numpydoc's parse problems and a reference to a
        pfdea name that does not exist are warnings, and ``-W`` turns them into a failed build."""
        import subprocess
        import sys as _sys

        (tmp_path / "badmod.py").write_text(
            'def f(a):\n    """Summary, see :func:`pfdea.contact.no_such_function`.\n\n'
            '    Exmaples\n    --------\n    >>> 1\n    1\n    """\n')
        (tmp_path / "conf.py").write_text(
            "import sys\n"
            f"sys.path.insert(0, {str(tmp_path)!r}); sys.path.insert(0, {str(DOCS)!r})\n"
            "import importlib.util\n"
            f"spec = importlib.util.spec_from_file_location('pfdea_docs_conf', {str(DOCS / 'conf.py')!r})\n"
            "site = importlib.util.module_from_spec(spec); spec.loader.exec_module(site)\n"
            "extensions = ['sphinx.ext.autodoc', 'numpydoc']\n"
            "nitpicky = True\nnitpick_ignore_regex = site.nitpick_ignore_regex\n"
            "def setup(app):\n"
            "    app.connect('builder-inited', site._numpydoc_warnings_are_sphinx_warnings)\n"
            "    app.connect('missing-reference', site._short_reference)\n")
        (tmp_path / "index.rst").write_text("T\n=\n\n.. autofunction:: badmod.f\n")
        run = subprocess.run([_sys.executable, "-m", "sphinx", "-b", "html", "-W", "--keep-going", "-q",
                              str(tmp_path), str(tmp_path / "_build")], capture_output=True, text=True)
        assert run.returncode != 0
        assert "Unknown section Exmaples" in run.stderr and "[numpydoc.docstring]" in run.stderr
        assert "pfdea.contact.no_such_function" in run.stderr

    def test_summaries_cannot_break_a_page():
        """A docstring's first sentence goes into a table cell: reST markup in it is neutralised (docutils comes
        with the ``docs`` extra, so this runs with the site's checks)."""
        from docutils.core import publish_doctree

        hostile = ("Solve *p* for |d| at T_lab_ with :func:`pfdea.contact.solve` and ``a_b_ | *c*``; "
                   "see `x`_ or [1]_ ::")
        cell = apigen.cell_text(hostile)
        rst = f".. list-table::\n\n   * - name\n     - {cell}\n"
        doctree = publish_doctree(rst, settings_overrides={"report_level": 5, "halt_level": 5, "warning_stream": False})
        messages = [m for m in doctree.findall() if m.tagname == "system_message" and m["level"] >= 2]
        assert not messages, [m.astext() for m in messages]
        assert "``pfdea.contact.solve``" in cell and "T_lab\\_" in cell
        assert apigen.first_sentence("Seed App. B.1.4 (e.g. ``a. b``). Then more.") == "Seed App. B.1.4 (e.g. ``a. b``)."
