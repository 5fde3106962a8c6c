"""Issue 27, item 1: outputs are written atomically, table and provenance together, and a file pfdea did
not write is never replaced (pfdea.outputs, pfdea.provenance)."""
import json
import os

import pandas as pd
import pytest

from pfdea import outputs, provenance
from pfdea.errors import InputError


def _pair(tmp_path, value):
    return provenance.save_table(pd.DataFrame({"a": [value]}), "t", {"v": value}, out_dir=tmp_path)


def test_a_crash_while_writing_leaves_the_old_pair(tmp_path, monkeypatch):
    _pair(tmp_path, 1.0)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def crash(tmp, data):                      # as if the process died while writing the new bytes
        tmp.write_bytes(b"a\n")
        raise KeyboardInterrupt

    monkeypatch.setattr(outputs, "_fill", crash)
    with pytest.raises(KeyboardInterrupt):
        _pair(tmp_path, 2.0)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before      # old pair, no temporary left
    assert provenance.read_table(tmp_path / "t.csv").a.tolist() == [1.0]


def test_a_crash_between_the_two_renames_is_detected(tmp_path, monkeypatch):
    _pair(tmp_path, 1.0)
    real = os.replace
    calls = []

    def replace_once(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise KeyboardInterrupt              # killed after the provenance, before its table
        real(src, dst)

    monkeypatch.setattr(outputs.os, "replace", replace_once)
    with pytest.raises(KeyboardInterrupt):
        _pair(tmp_path, 2.0)
    monkeypatch.setattr(outputs.os, "replace", real)
    with pytest.raises(InputError, match=r"t\.csv: does not match its provenance t\.json"):
        provenance.read_table(tmp_path / "t.csv")
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    _pair(tmp_path, 3.0)                          # the next run repairs it
    assert provenance.read_table(tmp_path / "t.csv").a.tolist() == [3.0]


def test_a_users_table_is_never_replaced(tmp_path):
    mine = tmp_path / "t.csv"
    mine.write_text("my,own\n1,2\n")
    with pytest.raises(InputError, match=r"t\.csv: exists and was not written by pfdea"):
        _pair(tmp_path, 1.0)
    assert mine.read_text() == "my,own\n1,2\n" and not (tmp_path / "t.json").exists()


def test_an_edited_table_is_the_users(tmp_path):
    csv = _pair(tmp_path, 1.0)
    csv.write_text("a\n99\n")                    # edited by hand after pfdea wrote it
    assert not outputs.is_ours(csv)
    with pytest.raises(InputError, match="not written by pfdea"):
        _pair(tmp_path, 2.0)


def test_provenance_records_the_tables_digest(tmp_path):
    csv = _pair(tmp_path, 1.0)
    record = json.loads(csv.with_suffix(".json").read_text())
    assert record["table_sha256"] == provenance.file_sha256(csv)


def test_an_older_pfdea_table_without_digest_is_ours(tmp_path):
    csv = _pair(tmp_path, 1.0)
    meta = csv.with_suffix(".json")
    record = json.loads(meta.read_text())
    del record["table_sha256"]
    meta.write_text(json.dumps(record))
    assert outputs.is_ours(csv) and outputs.is_ours(meta)
    _pair(tmp_path, 2.0)


def test_written_files_record(tmp_path):
    f = tmp_path / "sub" / "x.bin"
    outputs.write_atomic(f, b"123")
    assert not outputs.is_ours(f)
    outputs.record_written(tmp_path, [f])
    assert outputs.is_ours(f)
    outputs.write_atomic(f, b"456")              # pfdea's own: replaced
    assert not outputs.is_ours(f)                # (until recorded again: the record holds the old digest)
    with pytest.raises(InputError):
        outputs.write_atomic(f, b"789")
