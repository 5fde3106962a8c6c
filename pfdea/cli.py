"""Command line: ``pfdea run``, ``pfdea report``, ``pfdea phantom``, ``pfdea bench``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pfdea.paths import PROCESSED, RAW, REPORTS


def _cmd_phantom(args) -> int:
    out = Path(args.out)
    if args.cohort:
        target = out / "cohort"
        if args.skip_existing and (target / "subjects.csv").exists():
            print(f"{target} exists; skipped (delete it to regenerate)")
            return 0
        from pfdea.synth.cohort import write_cohort
        write_cohort(out, seed=args.seed) if args.seed is not None else write_cohort(out)
    else:
        target = out / "specimens"
        if args.skip_existing and target.exists() and any(target.glob("*/specimen.json")):
            print(f"{target} exists; skipped (delete it to regenerate)")
            return 0
        from pfdea.synth.specimens import write_specimens
        write_specimens(out, seed=args.seed) if args.seed is not None else write_specimens(out)
    print(f"wrote synthetic phantom data to {target}")
    return 0


def _cmd_report(args) -> int:
    from pfdea.viz.report import build_reports
    written = build_reports(args.notebooks or None, out_dir=args.out, inplace=args.inplace)
    print("reports written:")
    for p in written:
        print(f"  {p}")
    return 0


def _cmd_run(args) -> int:
    from pfdea.aims import study
    from pfdea.errors import InputError

    try:
        study.run_all(raw=Path(args.raw), out_dir=Path(args.out))
    except InputError as err:
        print(f"pfdea run: {err}", file=sys.stderr)
        return 2
    return 0


def _cmd_bench(args) -> int:
    from pfdea import bench
    bench.main()
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pfdea",
        description="Kinematically-driven discrete element analysis (DEA) of the patellofemoral joint.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("run", help="run the whole pipeline into data/processed (tidy CSV + provenance JSON)")
    p.add_argument("--raw", default=str(RAW), help="raw data folder (default: data/raw)")
    p.add_argument("--out", default=str(PROCESSED), help="output folder (default: data/processed)")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("report", help="execute the notebooks and write reports/*.html + index.html")
    p.add_argument("notebooks", nargs="*", help="notebooks to run (default: all numbered notebooks)")
    p.add_argument("--out", default=str(REPORTS), help="output folder (default: reports)")
    p.add_argument("--inplace", action="store_true", help="also store the fresh outputs in the notebooks")
    p.set_defaults(func=_cmd_report)

    p = sub.add_parser("phantom", help="write synthetic phantom specimens (or the gait cohort) in the data layout")
    p.add_argument("--out", default=str(RAW), help="output folder (default: data/raw)")
    p.add_argument("--cohort", action="store_true", help="write the Aim 3 gait cohort instead of specimens")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the generator's own)")
    p.add_argument("--skip-existing", action="store_true", help="do nothing when the output already exists")
    p.set_defaults(func=_cmd_phantom)

    p = sub.add_parser("bench", help="print the contact and kinematics benchmarks")
    p.set_defaults(func=_cmd_bench)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``pfdea`` command."""
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
