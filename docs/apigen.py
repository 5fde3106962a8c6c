"""The generated parts of the documentation site: written by ``conf.py`` at the start of every build.

Nothing here is edited by hand when pfdea grows, and nothing generated is committed (``.gitignore``):

* ``docs/api/``: one page per public module of pfdea, listing every name of the module's ``__all__``
  (a module without ``__all__`` documents the functions, classes and constants it defines whose names
  do not start with ``_``), grouped as ``docs/architecture.md`` groups the modules (the toolkit,
  ``aims``, ``synth``, ``viz``, ``bench``, the entry points) and in that note's order; a module the
  note does not name yet comes last in its group. A new module (``pfdea/jam.py``, an aim) gets its
  page on the next build.
* ``docs/tutorials/``: the numbered notebooks (``notebooks/NN_*.ipynb``), copied as stored, with their
  outputs (the site never executes them), and an index with the badge of each (``BADGES`` of
  :mod:`pfdea.viz.landing`).
* ``docs/data/``: the sources of every shipped data set, one page per ``pfdea/data/<name>/SOURCE.md``
  (or ``README.md``).
* ``docs/guide/``: the README's ``##`` sections, one page each (the README stays the one text; its
  links into ``docs/`` are made relative).

The public names are read from the source with :mod:`ast` (no import), so ``tests/test_docs.py`` can
compare them with ``__all__`` in a second, without a build.
"""
from __future__ import annotations

import ast
import re
from dataclasses import dataclass, field
from pathlib import Path

DOCS = Path(__file__).resolve().parent
REPO = DOCS.parent
PACKAGE = REPO / "pfdea"
NOTEBOOKS = REPO / "notebooks"
API_DIR, TUTORIALS_DIR, DATA_DIR = DOCS / "api", DOCS / "tutorials", DOCS / "data"
GUIDE_DIR = DOCS / "guide"
#: The folders this module writes (ignored by git, rewritten by every build).
GENERATED = (API_DIR, TUTORIALS_DIR, DATA_DIR, GUIDE_DIR)

#: The layers of docs/architecture.md, in its order: (key, title, what the layer is).
GROUPS = (
    ("toolkit", "The toolkit",
     "What a user imports: flat modules, one job each (``pfdea.contact``, ``pfdea.mesh``, ...)."),
    ("aims", "The study (pfdea.aims)",
     "One module per aim of the dissertation, each ``build(raw_dir, params) -> StudyTables``."),
    ("synth", "Synthetic data (pfdea.synth)",
     "The phantom generator: writes the documented data layout and nothing else."),
    ("viz", "Figures and reports (pfdea.viz)",
     "Figure primitives and style, the self-contained HTML reports and their landing page."),
    ("bench", "Benchmarks (pfdea.bench)",
     "``python -m pfdea.bench``: speed and accuracy figures, printed, never asserted."),
    ("entry", "Entry points",
     "The ``pfdea`` command and the Dask cohort runs; they may use every layer."),
)
FAMILIES = ("aims", "synth", "viz", "bench")
ENTRY_POINTS = ("cli", "batch")


@dataclass
class Module:
    """One public module: its dotted name, source file, public names and where they come from."""

    name: str
    path: Path
    names: list[str]
    has_all: bool
    #: public name -> "function" | "class" | "data" | "reexport" (defined in another module)
    kinds: dict[str, str] = field(default_factory=dict)
    summary: str = ""
    #: public name -> the first sentence of its docstring (or ``#:`` comment), from the source
    summaries: dict[str, str] = field(default_factory=dict)

    @property
    def group(self) -> str:
        parts = self.name.split(".")
        if len(parts) > 1 and parts[1] in FAMILIES:
            return parts[1]
        if len(parts) == 2 and parts[1] in ENTRY_POINTS:
            return "entry"
        return "toolkit"


def module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def public_module_paths() -> list[Path]:
    """Every public module file of pfdea: not private (``_x``), not ``__main__``; the subpackages
    (``pfdea/aims/__init__.py``, ...) are modules too. ``pfdea/__init__.py`` itself is documented
    on the API index (its ``__all__`` is the list of submodules)."""
    out = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).parts
        if "__pycache__" in rel or len(rel) == 1 and rel[0] == "__init__.py":
            continue
        if any(p.startswith("_") for p in rel[:-1]) or rel[-1].startswith("_") and rel[-1] != "__init__.py":
            continue
        out.append(path)
    return out


def _literal_all(tree: ast.Module) -> list[str] | None:
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else \
            [node.target] if isinstance(node, ast.AnnAssign) else []
        if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets):
            return [e.value for e in getattr(node.value, "elts", [])
                    if isinstance(e, ast.Constant) and isinstance(e.value, str)]
    return None


def _defined(tree: ast.Module) -> dict[str, str]:
    """Names bound at module level -> their kind ("function", "class", "data", "import")."""
    kinds: dict[str, str] = {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            kinds[node.name] = "function"
        elif isinstance(node, ast.ClassDef):
            kinds[node.name] = "class"
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            for t in (node.targets if isinstance(node, ast.Assign) else [node.target]):
                for n in ast.walk(t):
                    if isinstance(n, ast.Name):
                        kinds.setdefault(n.id, "data")
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            for a in node.names:
                kinds.setdefault((a.asname or a.name).split(".")[0], "import")
    return kinds


def first_sentence(doc: str) -> str:
    """The first sentence of a docstring's first paragraph, on one line."""
    para = " ".join(doc.strip().split("\n\n")[0].split())
    depth, literal = 0, False
    for i, ch in enumerate(para):
        if para.startswith("``", i):
            literal = not literal
        elif not literal and ch in "([":
            depth += 1
        elif not literal and ch in ")]":
            depth -= 1
        elif (ch == "." and not literal and depth <= 0 and (i + 1 == len(para) or para[i + 1] == " ")
              and not re.search(r"(\be\.g|\bi\.e|\bvs|\bApp|\bch|\bFig|\bet al|\bno|\bp|\bpp|\bcf)$",
                                para[:i])):
            return para[: i + 1]
    return para


def _summaries(tree: ast.Module, source: str) -> dict[str, str]:
    lines = source.splitlines()
    out = {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out[node.name] = first_sentence(ast.get_docstring(node) or "")
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            comment = []
            k = node.lineno - 2
            while k >= 0 and lines[k].lstrip().startswith("#:"):
                comment.insert(0, lines[k].lstrip()[2:].strip())
                k -= 1
            if comment:
                for t in (node.targets if isinstance(node, ast.Assign) else [node.target]):
                    if isinstance(t, ast.Name):
                        out[t.id] = first_sentence(" ".join(comment))
    return out


def read_module(path: Path) -> Module:
    """The public names of one module, read from its source: ``__all__`` when it has one, else
    what it defines (functions, classes, constants) with a name not starting with ``_``."""
    source = path.read_text(encoding="utf-8")
    tree = ast.parse(source, str(path))
    defined = _defined(tree)
    names = _literal_all(tree)
    has_all = names is not None
    if names is None:
        names = [n for n, k in defined.items() if k != "import" and not n.startswith("_")]
    kinds = {n: ("reexport" if defined.get(n, "import") == "import" else defined[n]) for n in names}
    doc = ast.get_docstring(tree) or ""
    summary = " ".join(doc.strip().split("\n\n")[0].split()) if doc else ""
    return Module(module_name(path), path, list(names), has_all, kinds, summary, _summaries(tree, source))


def architecture_order(note: Path = DOCS / "architecture.md") -> dict[str, tuple[int, str]]:
    """Module stem -> (position, description) from the "Layers" block of the architecture note."""
    text = note.read_text(encoding="utf-8") if note.is_file() else ""
    block = re.search(r"## Layers\s*```(.*?)```", text, re.S)
    out: dict[str, tuple[int, str]] = {}
    family = ""
    last = None
    for line in (block.group(1) if block else "").splitlines():
        m = re.match(r"^  (\s*)(\w+)(\.py|/)((?:,\s*\w+\.py)*)\s*(.*)$", line)
        if m:
            indent, stem, kind, more, desc = m.groups()
            if kind == "/":
                family = stem
                out[stem] = (len(out), desc.strip())
                last = stem
                continue
            prefix = f"{family}." if indent else ""
            if not indent:
                family = ""
            for s in [stem] + re.findall(r"(\w+)\.py", more):
                key = prefix + s
                out[key] = (len(out), desc.strip())
                last = key
        elif last and line.strip() and re.match(r"^\s{20,}\S", line):
            pos, desc = out[last]
            out[last] = (pos, f"{desc} {line.strip()}")
    return out


def modules() -> list[Module]:
    """The public modules in the order of the site: by group, then the architecture note's order."""
    order = architecture_order()
    found = [read_module(p) for p in public_module_paths()]
    groups = [g[0] for g in GROUPS]

    def key(m: Module):
        stem = m.name.split(".", 1)[1]
        first = 0 if m.path.name == "__init__.py" else 1      # a family's package opens its group
        return groups.index(m.group), first, order.get(stem, (10_000, ""))[0], m.name

    return sorted(found, key=key)


def _heading(text: str, char: str = "=") -> str:
    return f"{text}\n{char * len(text)}\n"


def _directive(mod: Module, name: str, kind: str) -> str:
    full = f"{mod.name}.{name}"
    if kind == "class":
        return f".. autoclass:: {full}\n   :members:\n   :undoc-members:\n   :show-inheritance:\n"
    if kind == "function":
        return f".. autofunction:: {full}\n"
    if kind == "data":
        return f".. autodata:: {full}\n   :no-value:\n"
    raise ValueError(kind)


def module_page(mod: Module, origins: dict[str, tuple[str, str]] | None = None,
                documented: set[str] | None = None, summaries: dict[str, str] | None = None) -> str:
    """The reST of one module's page. ``origins`` (found by importing, at build time) gives each
    re-exported name its defining module and kind: its entry links to the documented object
    (``documented``: the dotted names other pages describe), or describes it here when its own module
    does not list it, or (a name that is also a submodule's, ``pfdea.viz.explorer``) is a sentence."""
    origins = origins or {}
    documented = documented if documented is not None else set()
    lines = [f".. This page is generated by docs/apigen.py from {mod.path.relative_to(REPO).as_posix()}; "
             "do not edit.\n",
             _heading(mod.name),
             f".. automodule:: {mod.name}\n   :no-members:\n"]
    if not mod.has_all:
        lines.append(".. rubric:: Public names\n\n"
                     "This module has no ``__all__``: the names below are what it defines without a leading "
                     "underscore.\n")
    if mod.names:
        summaries = summaries or {}
        rows = []
        for n in mod.names:
            text = mod.summaries.get(n) or summaries.get(f"{origins.get(n, ('', ''))[0]}.{n}", "")
            rows.append(f"   * - :py:obj:`~{mod.name}.{n}`\n     - {cell_text(text)}".rstrip() + "\n")
        lines.append(".. rubric:: Contents\n\n.. list-table::\n   :widths: 30 70\n   :class: pfdea-contents\n\n"
                     + "".join(rows))
    for name in mod.names:
        kind = mod.kinds[name]
        if kind == "reexport":
            origin, origin_kind = origins.get(name, ("", "data"))
            role = {"class": "class", "function": "func", "module": "mod"}.get(origin_kind, "obj")
            target = f"{origin}.{name}"
            if origin_kind == "module" or f"{mod.name}.{name}" in documented:
                # the name is also a module's (pfdea.viz.explorer): a sentence, not a second object
                shown = origin if origin_kind == "module" else target
                lines.append(f".. rubric:: {name}\n\n``{mod.name}.{name}`` is :py:{role}:`{shown}`, "
                             "re-exported here.\n")
            elif target in documented:
                directive = {"class": "class", "function": "function"}.get(origin_kind, "data")
                lines.append(f".. py:{directive}:: {name}\n   :module: {mod.name}\n\n"
                             f"   The same object as :py:{role}:`{target}`, re-exported here.\n")
            else:
                lines.append(_directive(mod, name, origin_kind if origin_kind in ("class", "function") else "data"))
        else:
            lines.append(_directive(mod, name, kind))
    return "\n".join(lines)


def api_index(mods: list[Module]) -> str:
    order = architecture_order()
    out = [".. This page is generated by docs/apigen.py; do not edit.\n",
           _heading("API reference"),
           "Every public name of pfdea: for each module, the names of its ``__all__``. The modules are grouped "
           "as the :doc:`architecture note </architecture>` groups them; imports run one way, from the "
           "entry points down to the toolkit. ``import pfdea`` then ``pfdea.contact.solve(...)`` works "
           "without importing each module (submodules load on first use).\n",
           ".. automodule:: pfdea\n   :no-members:\n"]
    for key, title, what in GROUPS:
        members = [m for m in mods if m.group == key]
        if not members:
            continue
        out.append(_heading(title, "-"))
        out.append(what + "\n")
        out.append(".. list-table::\n   :widths: 30 70\n\n")
        for m in members:
            desc = order.get(m.name.split(".", 1)[1], (0, ""))[1] or m.summary
            desc = desc.replace("|", "\\|").replace("*", "\\*")
            out.append(f"   * - :mod:`{m.name}`\n     - {_rst_text(desc)}\n")
        out.append("\n.. toctree::\n   :hidden:\n\n" + "".join(f"   {m.name}\n" for m in members))
    return "\n".join(out)


def _rst_text(text: str) -> str:
    """A plain description made safe for one reST table cell (backticks kept as literals)."""
    text = re.sub(r"``([^`]+)``", r"`\1`", text)
    text = re.sub(r":\w+:`([^`]+)`", r"`\1`", text)
    text = re.sub(r"`([^`]+)`", r"``\1``", text)
    return text


def cell_text(text: str) -> str:
    """A docstring's first sentence as the text of one table cell: roles become literals, and reST
    markup characters outside literals are escaped, so that no summary can break the page."""
    text = re.sub(r":[\w:]+:`~?([^`]+)`", r"``\1``", text)
    parts = re.split(r"(``[^`]+``)", text)
    out = []
    for i, part in enumerate(parts):
        if i % 2:
            out.append(part)
            continue
        part = part.replace("\\", "\\\\").replace("`", "'")
        part = re.sub(r"([*|])", r"\\\1", part)
        part = re.sub(r"_(?=\W|$)", r"\\_", part)
        out.append(part)
    return "".join(out).replace("::", ":").strip().lstrip("-+#=").strip()


def _write(path: Path, text: str | bytes) -> None:
    """Write only when the content changed (keeps Sphinx's incremental build), through pfdea's one
    atomic writer: it refuses to overwrite a file pfdea did not write, and each page written is
    listed in its folder's written-files record (:func:`pfdea.outputs.record_written`)."""
    from pfdea.outputs import record_written, write_atomic

    data = text.encode("utf-8") if isinstance(text, str) else text
    if path.is_file() and path.read_bytes() == data:
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, data)
    record_written(path.parent, [path])


def _prune(folder: Path, keep: set[str]) -> None:
    """Remove the pages of modules, notebooks, data sets or sections that are gone: only files this
    generator wrote (a file someone else put there is left, and Sphinx then names it)."""
    from pfdea.outputs import RECORD_NAME, is_ours

    for p in folder.iterdir() if folder.is_dir() else []:
        if p.name not in keep | {RECORD_NAME} and p.is_file() and is_ours(p):
            p.unlink()


def write_api(origins_of=None) -> list[Module]:
    """Write ``docs/api/*.rst``; ``origins_of(module) -> {name: (module, kind)}`` (at build time, by
    importing) says where each re-exported name is defined."""
    mods = modules()
    documented = {m.name for m in mods} | {f"{m.name}.{n}" for m in mods for n in m.names
                                           if m.kinds[n] != "reexport"}
    summaries = {f"{m.name}.{n}": t for m in mods for n, t in m.summaries.items()}
    keep = {"index.rst"}
    for m in mods:
        _write(API_DIR / f"{m.name}.rst",
               module_page(m, origins_of(m) if origins_of else None, documented, summaries))
        keep.add(f"{m.name}.rst")
    _write(API_DIR / "index.rst", api_index(mods))
    _prune(API_DIR, keep)
    return mods


BADGE_CLASS = {"synthetic": "synthetic", "dissertation tables": "tables", "real knee": "real",
               "real MRI segmentation": "real"}


def notebook_title(path: Path) -> str:
    import json

    nb = json.loads(path.read_text(encoding="utf-8"))
    for cell in nb.get("cells", []):
        if cell.get("cell_type") == "markdown":
            for line in "".join(cell.get("source", "")).splitlines():
                if line.startswith("# "):
                    return line[2:].strip()
    return path.stem


#: What each badge says about a notebook's inputs (shown under its title on the tutorial page).
BADGE_TEXT = {"synthetic": "the inputs are synthetic phantoms made by pfdea: the numbers test the software, "
                           "not cartilage",
              "dissertation tables": "the dissertation's own published tables, recomputed",
              "real knee": "a real knee: the Lenhart 2015 model and OpenSim JAM's published simulations",
              "real MRI segmentation": "a real DESS MRI label map of a right knee (pymskt), at the MRI pose"}


def badge_html(badge: str) -> str:
    return f'<span class="pfdea-badge {BADGE_CLASS.get(badge, "synthetic")}">{badge}</span>'


def with_badge(notebook_json: str, badge: str) -> str:
    """The notebook as stored, with the badge of its inputs under its title (a paragraph added to the
    title's markdown cell, or a cell of its own). Outputs and code are untouched (the page shows what
    ``make test`` checks)."""
    import json

    nb = json.loads(notebook_json)
    cell = {"cell_type": "markdown", "id": "pfdea-docs-badge", "metadata": {},
            "source": [f"{badge_html(badge)} {BADGE_TEXT.get(badge, '')}. Rendered from the notebook's stored "
                       "outputs (`make report` runs it; `make test` checks them)."]}
    cells = nb.get("cells", [])
    if nb.get("nbformat_minor", 0) < 5 or not all("id" in c for c in cells):
        del cell["id"]                  # cell ids exist from nbformat 4.5 on
    first_md = next((i for i, c in enumerate(cells) if c.get("cell_type") == "markdown"), None)
    if first_md is not None:
        text = "".join(cells[first_md].get("source", ""))
        title, _, rest = text.partition("\n")
        if title.startswith("# "):         # right under the title, in the copy only
            cells[first_md]["source"] = f"{title}\n\n{cell['source'][0]}\n\n{rest.lstrip()}"
            return json.dumps(nb, ensure_ascii=False, indent=1) + "\n"
    cells.insert(0 if first_md is None else first_md + 1, cell)
    return json.dumps(nb, ensure_ascii=False, indent=1) + "\n"


def write_tutorials(badges: dict[str, str]) -> list[Path]:
    """Copy the notebooks (as stored) into ``docs/tutorials`` and write its index with their badges."""
    paths = sorted(NOTEBOOKS.glob("[0-9][0-9]_*.ipynb"))
    keep = {"index.md"}
    rows = []
    for p in paths:
        badge = badges.get(p.name[:2], "synthetic")
        _write(TUTORIALS_DIR / p.name, with_badge(p.read_text(encoding="utf-8"), badge))
        keep.add(p.name)
        rows.append(f"| {{doc}}`{notebook_title(p)} <{p.stem}>` | {badge_html(badge)} |")
    index = ["<!-- This page is generated by docs/apigen.py; do not edit. -->", "# Tutorials: the notebooks", "",
             "The study's notebooks, rendered from their stored outputs (the site never runs them; "
             "`make report` does, and `make test` checks the stored outputs digit for digit). Each starts "
             "with a `# PARAMETERS` cell; `make lab` opens them to step through. The badge says what the "
             "inputs are: **synthetic** phantoms made by pfdea (their numbers test the software, not "
             "cartilage), the **dissertation tables**, or a **real** knee.", "",
             "| notebook | inputs |", "|---|---|", *rows, "",
             "```{toctree}", ":hidden:", "", *[p.stem for p in paths], "```", ""]
    _write(TUTORIALS_DIR / "index.md", "\n".join(index))
    _prune(TUTORIALS_DIR, keep)
    return paths


def dataset_docs() -> list[tuple[str, Path]]:
    """(name, SOURCE.md or README.md) of every shipped data set (``pfdea/data/<name>/``)."""
    out = []
    for folder in sorted(p for p in (PACKAGE / "data").iterdir() if p.is_dir() and not p.name.startswith((".", "_"))):
        doc = next((folder / n for n in ("SOURCE.md", "README.md") if (folder / n).is_file()), None)
        out.append((folder.name, doc))
    return out


def write_data() -> list[tuple[str, Path]]:
    """One page per shipped data set: its SOURCE.md included as it is."""
    sets = dataset_docs()
    keep = {"index.md"}
    for name, doc in sets:
        if doc is None:
            text = f"# `{name}`\n\n`pfdea/data/{name}/` has no SOURCE.md.\n"
        else:
            rel = Path("..", "..", doc.relative_to(REPO)).as_posix()
            text = (f"<!-- generated by docs/apigen.py from {doc.relative_to(REPO)}; do not edit. -->\n"
                    f"```{{include}} {rel}\n```\n")
        _write(DATA_DIR / f"{name}.md", text)
        keep.add(f"{name}.md")
    index = ["<!-- This page is generated by docs/apigen.py; do not edit. -->", "# Shipped data sets", "",
             "Every data set shipped inside the package (`pfdea/data/<name>/`, found with "
             "{func}`pfdea.datasets.data_path`), with its origin, licence and SHA-256 as its own "
             "`SOURCE.md` states them:", "",
             *[f"- [`{name}`]({name}): `pfdea/data/{name}/{doc.name if doc else '(no SOURCE.md)'}`"
               for name, doc in sets], "",
             "```{toctree}", ":hidden:", "", *[name for name, _ in sets], "```", ""]
    _write(DATA_DIR / "index.md", "\n".join(index))
    _prune(DATA_DIR, keep)
    return sets



def slug(title: str) -> str:
    """A page name from a heading: its words before any colon, without parentheses."""
    words = re.findall(r"[a-z0-9]+", re.sub(r"\(.*?\)", "", title.lower().split(":")[0]))
    return "-".join(words) or "section"


def readme_sections(readme: Path = REPO / "README.md") -> list[tuple[str, str, str]]:
    """(slug, title, markdown) of each ``## `` section of the README, its headings raised one level
    (``##`` -> ``#``) and its links into ``docs/`` made relative to ``docs/guide``."""
    text = readme.read_text(encoding="utf-8")
    out = []
    fence = False
    current: list[str] | None = None
    title = ""
    for line in text.splitlines():
        if line.startswith("```"):
            fence = not fence
        if not fence and line.startswith("## "):
            if current is not None:
                out.append((slug(title), title, "\n".join(current)))
            title, current = line[3:].strip(), []
        if current is not None:
            if not fence and re.match(r"^#{2,6} ", line):
                line = line[1:]
            current.append(line)
    if current is not None:
        out.append((slug(title), title, "\n".join(current)))
    fixed = []
    for s, t, body in out:
        body = re.sub(r"\]\(docs/", "](../", body)
        fixed.append((s, t, body.rstrip() + "\n"))
    return fixed


def write_guide() -> list[tuple[str, str, str]]:
    """``docs/guide/<slug>.md``: the README's sections, one page each, in the README's order."""
    sections = readme_sections()
    keep = {"index.md"}
    for s, _title, body in sections:
        _write(GUIDE_DIR / f"{s}.md", f"<!-- generated by docs/apigen.py from README.md; do not edit. -->\n{body}")
        keep.add(f"{s}.md")
    index = ["<!-- This page is generated by docs/apigen.py from README.md; do not edit. -->", "# User guide", "",
             "The README's sections, one page each: installing and running the study, reading the reports, "
             "your own data, cohort runs, the conventions and how the science is checked.", "",
             "```{toctree}", ":maxdepth: 2", "", *[s for s, _, _ in sections], "```", ""]
    _write(GUIDE_DIR / "index.md", "\n".join(index))
    _prune(GUIDE_DIR, keep)
    return sections
