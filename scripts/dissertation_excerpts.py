"""Write (or check) tests/data/dissertation_excerpts.txt: the lines of the dissertation's text that the
transcription tests (tests/test_datasets.py) compare the transcribed tables against, so that those
tests run on a clone that does not have the full text.

The excerpt keeps, verbatim and in the text's order, the caption line of each table in the list of
tables, each table's caption and the BLOCK lines after it, the Appendix C correlation block, and the
lines that hold each quote of ``pfdea/data/dissertation/reported_statistics.csv``. Nothing else.

    python scripts/dissertation_excerpts.py PATH/TO/dissertation.txt           # write
    python scripts/dissertation_excerpts.py PATH/TO/dissertation.txt --check   # exit 1 if it differs
"""
from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "tests" / "data" / "dissertation_excerpts.txt"
TABLES = ("3.1", "3.2", "3.3", "4.1", "4.2", "5.1", "5.2", "5.3", "5.4", "D.1")
BLOCK = 100                    # lines kept after a table's caption (the tests read at most 90)
CORRELATION = ("Correlation Analysis of Lateral to Medial Ratio", 60)


def _normal(line: str) -> str:
    return " ".join(line.split())


def excerpt(lines: list[str]) -> list[str]:
    keep: set[int] = set()
    norm = [_normal(line) for line in lines]
    for name in TABLES:
        starts = [i for i, line in enumerate(norm) if line.startswith(f"Table {name}.")]
        if len(starts) != 2:
            raise SystemExit(f"caption 'Table {name}.' found {len(starts)} times, expected 2")
        keep.add(starts[0])
        keep.update(range(starts[1], min(starts[1] + BLOCK, len(lines))))
    start = next(i for i, line in enumerate(norm) if line.startswith(CORRELATION[0]))
    keep.update(range(start, start + CORRELATION[1]))
    # each quote: the lines that its words span in the whitespace-joined text
    offsets, joined = [], ""
    for line in norm:
        offsets.append(len(joined))
        joined += line + " " if line else ""          # as the tests join them: blank lines vanish
    quotes = pd.read_csv(ROOT / "pfdea" / "data" / "dissertation" / "reported_statistics.csv", dtype=str).quote
    for quote in quotes:
        at = joined.find(_normal(quote))
        if at < 0:
            raise SystemExit(f"quote not in the text: {quote[:60]!r}")
        end = at + len(_normal(quote))
        keep.update(i for i, o in enumerate(offsets) if o <= end and o + len(norm[i]) >= at)
    return [lines[i] for i in sorted(keep)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("text", type=Path, help="the dissertation's full text (UTF-8)")
    parser.add_argument("--check", action="store_true", help="compare with the shipped excerpt, write nothing")
    args = parser.parse_args(argv)
    raw = args.text.read_bytes()
    content = "\n".join(excerpt(raw.decode("utf-8").splitlines())) + "\n"
    if args.check:
        same = OUT.is_file() and OUT.read_text(encoding="utf-8") == content
        print(f"{OUT}: {'matches' if same else 'DIFFERS from'} {args.text} (sha256 {hashlib.sha256(raw).hexdigest()})")
        return 0 if same else 1
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(content, encoding="utf-8")
    print(f"wrote {OUT}: {content.count(chr(10))} lines from {args.text} (sha256 {hashlib.sha256(raw).hexdigest()})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
