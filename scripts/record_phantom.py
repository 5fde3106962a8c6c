"""Record the SHA-256 of the phantom in data/raw (tests/data/phantom_sha256.json).

Run after `make phantom`, when the stored notebook outputs are re-recorded (an upgrade of a pinned
dependency, a change of the generator): `.venv/bin/python scripts/record_phantom.py`.
"""
import json
import platform
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_portability import RECORD, phantom_digests  # noqa: E402

from pfdea.paths import RAW  # noqa: E402

files = phantom_digests(RAW)
if not files:
    sys.exit(f"{RAW}: no phantom; run `make phantom` first")
record = {"what": "SHA-256 of the phantom (pfdea phantom, default seed) the notebooks' outputs were stored with",
          "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}, written under pfdea.arithmetic.fixed_env",
          "files": files}
tmp = RECORD.with_suffix(".json.tmp")
tmp.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
tmp.replace(RECORD)
print(f"recorded {len(files)} files in {RECORD}")
