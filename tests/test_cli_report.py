"""Command line, HTML report export and provenance records."""
import json
import subprocess
import sys

import nbformat
import pandas as pd
import pytest

from pfdea import cli, provenance
from pfdea.viz import report
from pfdea.errors import InputError


def test_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "pfdea", "--help"], capture_output=True, text=True, check=True)
    for cmd in ("run", "report", "phantom", "bench"):
        assert cmd in out.stdout


@pytest.fixture
def fixed_arithmetic(monkeypatch):
    """As if this process had started under pfdea.arithmetic.fixed_env (so cli.main writes in-process)."""
    from pfdea.arithmetic import FIXED_MARK

    monkeypatch.setenv(FIXED_MARK, "1")


def test_phantom_reruns_itself_under_fixed_arithmetic(tmp_path, monkeypatch):
    import subprocess as sp

    from pfdea.arithmetic import FIXED_MARK

    monkeypatch.delenv(FIXED_MARK, raising=False)
    seen = []
    monkeypatch.setattr(sp, "run", lambda cmd, env: seen.append((cmd, env)) or sp.CompletedProcess(cmd, 3))
    assert cli.main(["phantom", "--out", str(tmp_path), "--cohort"]) == 3      # the child's exit status
    (cmd, env), = seen
    assert cmd[1:] == ["-m", "pfdea", "phantom", "--out", str(tmp_path), "--cohort"]
    assert env[FIXED_MARK] == "1" and env["OPENBLAS_NUM_THREADS"] == "1"
    assert not list(tmp_path.iterdir())                                         # nothing written by this process


def test_phantom_skip_existing(tmp_path, capsys, fixed_arithmetic):
    spec = tmp_path / "specimens" / "specimen_1"
    spec.mkdir(parents=True)
    (spec / "specimen.json").write_text("{}")
    assert cli.main(["phantom", "--out", str(tmp_path), "--skip-existing"]) == 0
    assert "skipped" in capsys.readouterr().out


def _fake_specimens(files):
    """A stand-in for write_specimens that writes ``files`` (names) and records where."""
    calls = []

    def write(parent, **kwargs):
        calls.append(parent)
        for i, name in enumerate(files):
            if name is None:
                raise KeyboardInterrupt            # as if Ctrl-C arrived half way
            (parent / "specimens" / "specimen_1").mkdir(parents=True, exist_ok=True)
            (parent / "specimens" / "specimen_1" / name).write_text(str(i))
    return write, calls


def test_phantom_folder_appears_only_complete(tmp_path, monkeypatch, capsys, fixed_arithmetic):
    from pfdea.synth import specimens

    write, calls = _fake_specimens(["specimen.json", None, "femur_bone.stl"])
    monkeypatch.setattr(specimens, "write_specimens", write)
    with pytest.raises(KeyboardInterrupt):
        cli.main(["phantom", "--out", str(tmp_path), "--skip-existing"])
    assert sorted(p.name for p in tmp_path.iterdir()) == []              # nothing half-written, no staging left
    assert calls[0].name.startswith(".specimens.partial-")

    write, calls = _fake_specimens(["specimen.json", "femur_bone.stl"])
    monkeypatch.setattr(specimens, "write_specimens", write)
    (tmp_path / ".specimens.partial-99999999").mkdir()                   # left by a killed run
    assert cli.main(["phantom", "--out", str(tmp_path), "--skip-existing"]) == 0
    assert "interrupted run" in capsys.readouterr().err
    assert sorted(p.name for p in (tmp_path / "specimens" / "specimen_1").iterdir()) == ["femur_bone.stl",
                                                                                         "specimen.json"]
    assert cli.main(["phantom", "--out", str(tmp_path), "--skip-existing"]) == 0
    assert "skipped" in capsys.readouterr().out and len(calls) == 1
    assert cli.main(["phantom", "--out", str(tmp_path)]) == 0             # over pfdea's own folder: rewritten
    assert calls[-1].name.startswith(".specimens.partial-") and len(calls) == 2
    assert (tmp_path / "specimens" / "specimen_1" / "specimen.json").read_text() == "0"


def test_phantom_never_overwrites_a_users_file(tmp_path, monkeypatch, capsys, fixed_arithmetic):
    """Issue 27: a user's own specimens/specimen_1/ (or an edited phantom file) is never replaced."""
    from pfdea.synth import specimens

    write, calls = _fake_specimens(["specimen.json", "femur_bone.stl"])
    monkeypatch.setattr(specimens, "write_specimens", write)
    own = tmp_path / "specimens" / "specimen_1" / "femur_bone.stl"
    own.parent.mkdir(parents=True)
    own.write_text("my segmentation")
    assert cli.main(["phantom", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert str(own) in err and "not written by pfdea" in err
    assert own.read_text() == "my segmentation"                            # untouched
    assert sorted(p.name for p in own.parent.iterdir()) == ["femur_bone.stl"]   # nothing written beside it
    assert [p.name for p in tmp_path.iterdir()] == ["specimens"]           # no staging left

    own.unlink()
    assert cli.main(["phantom", "--out", str(tmp_path)]) == 0             # now pfdea writes, and records it
    (own.parent / "specimen.json").write_text("edited by hand")
    assert cli.main(["phantom", "--out", str(tmp_path)]) == 2             # an edited file is the user's
    assert (own.parent / "specimen.json").read_text() == "edited by hand"


def test_unknown_command_fails():
    with pytest.raises(SystemExit):
        cli.main(["frobnicate"])


def _tiny_notebook(path):
    nb = nbformat.v4.new_notebook()
    nb.cells = [
        nbformat.v4.new_markdown_cell("# Tiny report\nA test notebook."),
        nbformat.v4.new_code_cell(
            "import matplotlib\nmatplotlib.use('Agg')\nimport matplotlib.pyplot as plt\n"
            "%matplotlib inline\nplt.plot([0, 1], [1, 0]); plt.show()\nprint(6 * 7)"),
    ]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nbformat.write(nb, path)


def test_build_reports_embeds_images_and_indexes(tmp_path):
    nb_path = tmp_path / "01_tiny.ipynb"
    _tiny_notebook(nb_path)
    before = nb_path.read_text()
    written = report.build_reports([nb_path], out_dir=tmp_path / "reports", log=lambda *a: None)
    html = written[0].read_text()
    assert "data:image/png;base64" in html and "42" in html
    index = (tmp_path / "reports" / "index.html").read_text()
    assert "01_tiny.html" in index and "Tiny report" in index
    assert nb_path.read_text() == before  # the stored notebook is not modified


def test_missing_notebook_is_clear(tmp_path):
    with pytest.raises(InputError, match="notebook not found"):
        report.execute_notebook(tmp_path / "nope.ipynb")


def test_save_table_writes_provenance(tmp_path):
    src = tmp_path / "input.csv"
    src.write_text("a\n1\n")
    out = provenance.save_table(pd.DataFrame({"x": [1.5, 2.5]}), "t", {"E": 1.0}, [src], out_dir=tmp_path)
    meta = json.loads((tmp_path / "t.json").read_text())
    assert out.read_text().splitlines()[0] == "x"
    assert meta["parameters"] == {"E": 1.0} and meta["rows"] == 2
    assert list(meta["inputs_sha256"].values()) == [provenance.file_sha256(src)]
    with pytest.raises(InputError, match="no such file"):
        provenance.file_sha256(tmp_path / "missing.csv")
