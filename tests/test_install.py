"""A regular (non-editable) install works: the wheel carries every dataset the API offers."""
from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

CHECK = r"""
import sys, pathlib
import pfdea
from pfdea import datasets
here = pathlib.Path(pfdea.__file__).resolve()
assert str(here).startswith(sys.argv[1]), f"imported the repository's pfdea, not the wheel's: {here}"
for name in datasets.list_dissertation_tables():
    assert len(datasets.dissertation_table(name)) > 0, name
shipped = sorted(p.name for p in datasets.data_path().iterdir())
for folder in shipped:
    files = [p for p in datasets.data_path(folder).rglob("*") if p.is_file()]
    assert files, folder
print("ok", shipped)
"""


@pytest.mark.slow
def test_wheel_installs_and_reads_every_dataset(tmp_path):
    wheel_dir, site = tmp_path / "wheel", tmp_path / "site"
    build = subprocess.run([sys.executable, "-m", "pip", "wheel", str(REPO), "--no-deps", "--no-build-isolation",
                            "-q", "-w", str(wheel_dir)], capture_output=True, text=True, cwd=tmp_path)
    assert build.returncode == 0, build.stderr[-2000:]
    wheel = next(wheel_dir.glob("pfdea-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    in_repo = sorted(p.relative_to(REPO).as_posix() for p in (REPO / "pfdea" / "data").rglob("*") if p.is_file())
    missing = [n for n in in_repo if n not in names]
    assert not missing, f"package data missing from the wheel: {missing[:5]}"
    install = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site),
                              str(wheel)], capture_output=True, text=True, cwd=tmp_path)
    assert install.returncode == 0, install.stderr[-2000:]
    run = subprocess.run([sys.executable, "-c", CHECK, str(site.resolve())], capture_output=True, text=True,
                         cwd=tmp_path, env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.startswith("ok") and "dissertation" in run.stdout
