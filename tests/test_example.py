"""pfdea.synth.example: the example phantom is written once, also when processes share it."""
import json
import os
import subprocess
import sys

from pfdea.synth import example
from pfdea.synth.specimens import write_specimens

#: A cheap phantom: specimen 2 at a 4 mm edge, no convergence meshes.
ARGS = (4.0, (2,), ())

_CHILD = """
import json, sys
from pfdea.synth.example import phantom_raw_dir
raw = phantom_raw_dir(4.0, (2,), ())
info = (raw / "specimens" / "specimen_2" / "specimen.json").stat()
print(json.dumps({"raw": str(raw), "mtime_ns": info.st_mtime_ns, "inode": info.st_ino}))
"""


def _files(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_processes_sharing_the_cache_write_it_once(tmp_path):
    shared = tmp_path / "shared"
    env = {**os.environ, example.SHARED_CACHE_VARIABLE: str(shared)}
    children = [subprocess.Popen([sys.executable, "-c", _CHILD], env=env, stdout=subprocess.PIPE, text=True)
                for _ in range(2)]
    reports = [json.loads(c.communicate(timeout=300)[0].strip().splitlines()[-1]) for c in children]
    assert all(c.returncode == 0 for c in children)
    raw = shared / reports[0]["raw"].split(os.sep)[-1]
    assert {r["raw"] for r in reports} == {str(raw)}
    final = (raw / "specimens" / "specimen_2" / "specimen.json").stat()
    # the one who came second read the first one's files: the same file, never rewritten
    assert {(r["mtime_ns"], r["inode"]) for r in reports} == {(final.st_mtime_ns, final.st_ino)}
    assert (raw / ".specimens.complete").is_file()
    direct = write_specimens(tmp_path / "direct", numbers=(2,), edge_mm=4.0, convergence_edges=())[0].parent
    assert _files(raw / "specimens") == _files(direct)


def test_a_killed_writer_leaves_nothing_that_is_read_as_complete(tmp_path, monkeypatch):
    monkeypatch.setenv(example.SHARED_CACHE_VARIABLE, str(tmp_path))
    make = example.phantom_raw_dir.__wrapped__          # past this process's memo
    raw = make(*ARGS)
    assert raw.parent == tmp_path
    spec = raw / "specimens" / "specimen_2" / "specimen.json"
    (raw / ".specimens.complete").unlink()              # as if the writer died before finishing
    (raw / "specimens" / "half_written.stl").write_bytes(b"solid")
    assert make(*ARGS) == raw
    assert not (raw / "specimens" / "half_written.stl").exists() and spec.is_file()
    written = spec.stat().st_mtime_ns
    make(*ARGS)                                         # complete now: read, not written again
    assert spec.stat().st_mtime_ns == written


def test_without_the_variable_each_process_has_its_own_copy(tmp_path, monkeypatch):
    monkeypatch.delenv(example.SHARED_CACHE_VARIABLE, raising=False)
    raw = example.phantom_raw_dir.__wrapped__(*ARGS)
    assert tmp_path not in raw.parents and (raw / "specimens" / "specimen_2" / "specimen.json").is_file()
