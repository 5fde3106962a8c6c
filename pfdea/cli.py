"""Command line: ``pfdea run``, ``pfdea report``, ``pfdea phantom``, ``pfdea import-labels``, ``pfdea bench``,
``pfdea batch``."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pfdea.paths import PROCESSED, RAW, REPORTS


def _cmd_phantom(args) -> int:
    from pfdea.arithmetic import fixed_env, is_fixed

    if not is_fixed():
        # the phantom's meshes depend on the last bits of numpy's and OpenBLAS's CPU-specific kernels:
        # write them under one fixed arithmetic, so that every machine writes the same files
        import subprocess
        return subprocess.run([sys.executable, "-m", "pfdea", *args.argv], env=fixed_env()).returncode
    out = Path(args.out)
    seed = {"seed": args.seed} if args.seed is not None else {}
    if args.cohort:
        target = out / "cohort"
        if args.skip_existing and (target / "subjects.csv").exists():
            print(f"{target} exists; skipped (delete it to regenerate)")
            return 0
        from pfdea.synth.cohort import write_cohort
        extra = {"n_subjects": args.n_subjects} if args.n_subjects is not None else {}
        write = lambda parent: write_cohort(parent, **seed, **extra)  # noqa: E731
    else:
        if args.n_subjects is not None:
            print("pfdea phantom: --n-subjects needs --cohort", file=sys.stderr)
            return 2
        target = out / "specimens"
        if args.skip_existing and target.exists() and any(target.glob("*/specimen.json")):
            print(f"{target} exists; skipped (delete it to regenerate)")
            return 0
        from pfdea.synth.specimens import write_specimens
        write = lambda parent: write_specimens(parent, **seed)  # noqa: E731
    from pfdea.errors import InputError

    try:
        from pfdea.outputs import write_folder

        write_folder(out, target.name, write, who="pfdea phantom")
    except InputError as err:
        print(f"pfdea phantom: {err}", file=sys.stderr)
        return 2
    print(f"wrote synthetic phantom data to {target}")
    return 0


def _parse_labels(text: str) -> dict:
    """``"femur=5,patella=7"`` -> ``{"femur": 5, "patella": 7}`` (InputError naming the bad pair)."""
    from pfdea.errors import InputError

    labels = {}
    for pair in (p.strip() for p in text.split(",") if p.strip()):
        name, sep, value = pair.partition("=")
        if not sep or not name.strip() or not value.strip().isdigit():
            raise InputError(f"--labels: {pair!r} must be NAME=INTEGER (e.g. femur=5,patella=7)")
        labels[name.strip()] = int(value)
    if not labels:
        raise InputError("--labels: no NAME=INTEGER pairs given")
    return labels


def _cmd_import_labels(args) -> int:
    from pfdea.errors import InputError
    from pfdea.imaging import import_labels

    try:
        out = import_labels(args.seg, _parse_labels(args.labels), args.side, args.out, edge_mm=args.edge_mm,
                            smooth=args.smooth, side_check=args.side_check)
    except InputError as err:
        print(f"pfdea import-labels: {err}", file=sys.stderr)
        return 2
    import json

    info = json.loads((out / "specimen.json").read_text())
    print(f"wrote specimen {out} (LPS mm, landmarks automatic)")
    for message in info.get("warnings", []):
        print(f"  warning: {message}")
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


def _cmd_batch(args) -> int:
    from pfdea import batch
    from pfdea.errors import InputError

    params = {}
    if args.percents is not None:
        params["percents"] = [float(p) for p in args.percents.split(",")]
    if args.method is not None:
        params["method"] = args.method
    mc = {"n_draws": args.mc_draws, "chunk": args.mc_chunk} if args.mc_draws else None
    try:
        res = batch.run_batch(Path(args.raw), Path(args.out), params, workers=args.workers,
                              scheduler=args.scheduler, ids=args.ids.split(",") if args.ids else None,
                              mc=mc, force=args.force, progress=None if args.progress is None else args.progress)
    except InputError as err:
        print(f"pfdea batch: {err}", file=sys.stderr)
        return 2
    batch.report_failures(res)
    print(f"pfdea batch: {len(res.computed)} partitions computed, {len(res.skipped)} up to date, "
          f"{len(res.failed)} failed, {len(res.removed)} removed, in {res.wall_s:.1f} s -> {res.out_dir}")
    return 0 if res.ok else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pfdea",
        description="Kinematically-driven discrete element analysis (DEA) of the patellofemoral joint.",
        epilog="Documentation (API reference, tutorials, user guide): `make docs` in the repository builds it "
               "into docs/_build/html/index.html, which opens offline; the README and docs/architecture.md "
               "are its sources.")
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
    p.add_argument("--n-subjects", type=int, default=None,
                   help="with --cohort: number of subjects (default the 11 of Table D.1; past 11, synthetic "
                        "subjects p0012, p0013, ... each deterministic per id)")
    p.set_defaults(func=_cmd_phantom)

    p = sub.add_parser("import-labels", help="import an MRI/CT segmentation label map (NRRD, NIfTI, MetaImage) as "
                                             "a specimen folder of the data layout")
    p.add_argument("seg", help="the label map (.nrrd/.nhdr, .nii/.nii.gz, .mha/.mhd)")
    p.add_argument("--labels", required=True,
                   help="label values, e.g. femur=5,femoral_cartilage=1,patella=7,patellar_cartilage=4[,tibia=6,fibula=8]")
    p.add_argument("--side", required=True, choices=("R", "L"), help="knee side (checked against the anatomy)")
    p.add_argument("--out", required=True, help="the specimen folder to write")
    p.add_argument("--edge-mm", type=float, default=1.0, help="cartilage remeshing edge (mm, default 1.0)")
    p.add_argument("--smooth", type=int, default=20, help="Taubin smoothing iterations (default 20)")
    p.add_argument("--side-check", choices=("raise", "warn", "off"), default="raise",
                   help="what a side that contradicts the anatomy does (default raise)")
    p.set_defaults(func=_cmd_import_labels)

    p = sub.add_parser("batch", help="Aim 3 DEA of every (subject, trial) of a cohort on Dask into a resumable "
                                     "Parquet dataset (exit status 1 when a task failed)")
    p.add_argument("--out", required=True, help="output folder (Parquet partitions + _provenance.json)")
    p.add_argument("--raw", default=str(RAW), help="folder holding cohort/ (default: data/raw)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None,
                       help="worker processes of a local Dask cluster on 127.0.0.1 (default: the number of "
                            "cores; 0: run in this process without Dask)")
    where.add_argument("--scheduler", default=None,
                       help="address of a running Dask scheduler (e.g. tcp://10.0.0.5:8786) instead of a "
                            "local cluster; workers must see --raw and --out at the same paths")
    p.add_argument("--ids", default=None, help="comma-separated subject ids (default: all of subjects.csv)")
    p.add_argument("--percents", default=None, help="loading-response time points, e.g. 0,25,50,75,100")
    p.add_argument("--method", choices=("ray", "seed"), default=None, help="contact method (default ray)")
    p.add_argument("--mc-draws", type=int, default=0,
                   help="also run the Appendix C kinematic Monte Carlo with this many draws (default 0: no)")
    p.add_argument("--mc-chunk", type=int, default=25, help="Monte Carlo draws per task (default 25)")
    p.add_argument("--force", action="store_true", help="recompute every partition")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar (default: only on a terminal)")
    p.set_defaults(func=_cmd_batch)

    p = sub.add_parser("bench", help="print the contact and kinematics benchmarks")
    p.set_defaults(func=_cmd_bench)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``pfdea`` command."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.argv = argv
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
