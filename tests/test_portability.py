"""The study's inputs and numbers are the same on every machine (issue 28; docs/architecture.md,
"Portable numbers").

The stored notebook outputs were computed from the phantom that ``pfdea phantom`` writes.  That
phantom is written under one fixed arithmetic (:mod:`pfdea.arithmetic`), so it must be
byte-identical on any x86-64 CPU with FMA; here its files are compared with the SHA-256 recorded
when the outputs were stored (``tests/data/phantom_sha256.json``, rewritten by
``scripts/record_phantom.py``).  Where they differ, this test names the files, so that a user sees
"your phantom differs" instead of a dozen notebook cells that disagree in the third digit.
The notebooks themselves are checked under forced arithmetic paths by ``make check-portability``.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pfdea.arithmetic import FIXED_MARK, dispatched_features, fixed_env
from pfdea.outputs import RECORD_NAME
from pfdea.paths import RAW
from pfdea.provenance import file_sha256

RECORD = Path(__file__).parent / "data" / "phantom_sha256.json"
PARTS = ("specimens", "cohort")


def phantom_digests(raw: Path) -> dict:
    """{relative path: SHA-256} of every file of the phantom's specimens and cohort under ``raw``."""
    return {p.relative_to(raw).as_posix(): file_sha256(p)
            for part in PARTS for p in sorted((raw / part).rglob("*"))
            if p.is_file() and not p.name.startswith(RECORD_NAME)}


def test_phantom_is_the_recorded_one():
    recorded = json.loads(RECORD.read_text())
    if not all((RAW / part).is_dir() for part in PARTS):
        pytest.fail(f"{RAW}: no phantom specimens/cohort; run `make phantom` (make test does) first")
    here = phantom_digests(RAW)
    missing = sorted(set(recorded["files"]) - set(here))
    differ = sorted(k for k in set(recorded["files"]) & set(here) if here[k] != recorded["files"][k])
    assert not missing and not differ, (
        f"the phantom in {RAW} is not the one the notebooks' outputs were stored with "
        f"({len(differ)} files differ, {len(missing)} missing; first: {(differ + missing)[:5]}). "
        f"Was it written by an older pfdea, by `pfdea phantom` with another --seed, or on a machine whose "
        f"arithmetic differs from the record's ({recorded['machine']})? Delete data/raw/specimens and "
        f"data/raw/cohort and run `make phantom`; if this test still fails, this machine's arithmetic "
        f"gives another phantom, and the stored notebook outputs will not match it")


def test_fixed_env_turns_off_dispatch_in_a_child():
    """The child process really runs numpy without its dispatched kernels and OpenBLAS on one thread."""
    code = ("import numpy as np, json; from numpy._core._multiarray_umath import __cpu_features__ as f;"
            "from pfdea.arithmetic import dispatched_features as d;"
            "print(json.dumps(sorted(k for k in d() if f.get(k))))")
    env = fixed_env()
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == [] and env[FIXED_MARK] == "1"
    assert set(env["NPY_DISABLE_CPU_FEATURES"].split()) == set(dispatched_features())


def test_fixed_env_leaves_the_parent_alone():
    before = dict(os.environ)
    fixed_env()
    assert dict(os.environ) == before
