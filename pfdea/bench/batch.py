"""Batch benchmark (issue 11): wall time of ``pfdea batch`` on a synthetic cohort with 1 and 2 local
Dask workers, the speed-up, the time per (subject, trial) task and its parts, and a projection for
2,000 subjects x 3 trials x 100 frames on a 64-core Dask cluster.

Run ``python -m pfdea.bench.batch`` (200 subjects, the issue's figure; about an hour of CPU on a
laptop core, plus generating the cohort once), ``python -m pfdea.bench.batch --quick`` (8 subjects)
or ``--n-subjects N``. The cohort is written once to ``--data`` (default a folder under the system
temporary folder, reused by later runs) with :func:`pfdea.synth.cohort.write_cohort`; every timed
run writes to a fresh output folder, so nothing is skipped.

How the projection is made: one subject costs ``prepare`` (read and prepare the MR model and CT
bones, :func:`pfdea.batch.prepared_subject`) + ``register`` (MR-to-CT ICP of both bones) + ``frames``
x ``t_frame`` (contact solve, facet summary and kinematics of one frame, measured on the
loading-response frames), in CPU seconds; the CPU time of the whole study divided by 64 and by
Dask's scheduling efficiency measured here with 2 workers (the share of worker-time spent in tasks)
gives the wall time on dedicated cores. On a shared machine the wall-time speed-up also reflects
the other programs running: the figures printed per run (worker CPU seconds per task, the share of
a core a busy worker got) tell the two apart. Reading the inputs on a
shared file system and the client's SHA-256 of every input file (measured here, MB/s) come on top.
"""
from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

__all__ = ["QUICK_SUBJECTS", "FULL_SUBJECTS", "cohort_folder", "task_times", "run", "main"]

#: Subjects of the quick run and of the issue's benchmark.
QUICK_SUBJECTS = 8
FULL_SUBJECTS = 200
#: The projected study.
PROJECTION = {"subjects": 2000, "trials": 3, "frames": 100, "cores": 64}


def cohort_folder(n_subjects: int, data=None) -> Path:
    """``<data>/cohort_<n>/cohort`` with a synthetic cohort of ``n_subjects`` (written once)."""
    from pfdea.synth.cohort import write_cohort

    root = Path(data) if data is not None else Path(tempfile.gettempdir()) / "pfdea-bench-batch"
    folder = root / f"cohort_{n_subjects}"
    if not (folder / "cohort" / "phantom.json").exists():    # phantom.json is written last
        t = time.perf_counter()
        write_cohort(folder, n_subjects=n_subjects)
        print(f"wrote {n_subjects} synthetic subjects to {folder / 'cohort'} in {time.perf_counter() - t:.0f} s")
    return folder / "cohort"


def task_times(cohort, ids) -> dict:
    """Median CPU seconds of the parts of a (subject, trial) task on this process, over ``ids``:
    ``prepare`` (load + model), ``register`` (ICP, both bones), ``trial`` (one trial task: the
    loading-response frames) and ``frame`` (one frame), plus ``frames_per_trial`` and
    ``trials_per_subject``."""
    from pfdea import batch
    from pfdea.aims.gait import match_subject

    tasks, _, params = batch.plan_trials(cohort, ids=ids)
    out = {"prepare": [], "register": [], "trial": [], "frame": []}
    clock = time.process_time                     # CPU seconds: what a dedicated core would take
    frames_per_trial, trials = [], {}
    for sid in ids:
        mine = [t for t in tasks if t.subject_id == sid]
        t0 = clock()
        s = batch.prepared_subject(mine[0].cohort_dir, sid, mine[0].group, mine[0].side, f"bench-{time.time()}")
        t1 = clock()
        regs = match_subject(s, **params["icp"])
        t2 = clock()
        reg = {"T_ct_mr": {b: r.transform for b, r in regs.items()},
               "mean_error_mm": {b: r.mean_error_mm for b, r in regs.items()}}
        out["prepare"].append(t1 - t0)
        out["register"].append(t2 - t1)
        trials[sid] = len(mine)
        for t in mine:
            t3 = clock()
            df = batch.trial_frames(s, reg, t.trial, params)
            dt = clock() - t3
            out["trial"].append(dt)
            out["frame"].append(dt / len(df))
            frames_per_trial.append(len(df))
    res = {k: statistics.median(v) for k, v in out.items()}
    res["frames_per_trial"] = statistics.median(frames_per_trial)
    res["trials_per_subject"] = statistics.median(trials.values())
    return res


def _timed_run(cohort, out, workers: int):
    """run_batch on a fresh local cluster: (wall of the batch, details, tasks); the cluster start and
    the workers' first imports are timed apart (``startup_s``)."""
    from distributed import Client, get_task_stream

    from pfdea import batch

    t0 = time.perf_counter()
    cluster = batch.local_cluster(workers)
    client = Client(cluster)
    try:
        client.wait_for_workers(workers)
        client.run(lambda: __import__("pfdea.aims.gait") and __import__("pfdea.registration")
                   and __import__("pfdea.contact"))
        startup = time.perf_counter() - t0
        cpu0 = client.run(time.process_time)
        with get_task_stream(client) as ts:
            res = batch.run_batch(cohort, out, client=client, progress=False)
        cpu1 = client.run(time.process_time)
        stats = client.run(lambda: dict(batch.cache_stats))
    finally:
        client.close()
        cluster.close()
    if not res.ok:
        raise RuntimeError(f"benchmark batch failed: {res.failed[:3]}")
    busy = sum(s["stop"] - s["start"] for t in ts.data for s in t["startstops"] if s["action"] == "compute")
    loads = sum(v["loads"] for v in stats.values())
    cpu = sum(cpu1[k] - cpu0[k] for k in cpu1 if k in cpu0)
    return res.wall_s, {"startup_s": startup, "busy_s": busy, "cpu_s": cpu, "loads": loads}, len(res.computed)


def _hash_rate(cohort, ids) -> float:
    from pfdea import batch

    t = time.perf_counter()
    _, inputs, _ = batch.plan_trials(cohort, ids=ids)
    dt = time.perf_counter() - t
    size = sum((Path(cohort) / rel).stat().st_size for rel, sha in inputs.items() if sha)
    return size / 1e6 / dt, size / 1e6 / len(ids)


def run(n_subjects: int = FULL_SUBJECTS, workers=(1, 2), data=None, parts_subjects: int = 4) -> dict:
    """Time ``run_batch`` on an ``n_subjects`` cohort with each worker count; print the figures."""
    from pfdea.layout import read_subjects

    cohort = cohort_folder(n_subjects, data)
    ids = read_subjects(cohort).id.tolist()
    print(f"cohort: {len(ids)} synthetic subjects x 3 trials, {os.cpu_count()} cores on this machine, "
          f"load average {os.getloadavg()[0]:.1f} before the runs")
    walls, details = {}, {}
    n_tasks = None
    for w in workers:
        with tempfile.TemporaryDirectory(prefix="pfdea-bench-batch-out-") as out:
            walls[w], details[w], n_tasks = _timed_run(cohort, out, w)
        d = details[w]
        print(f"  {w} worker{'s' if w > 1 else ' '}: wall {walls[w]:7.1f} s for {n_tasks} (subject, trial) tasks "
              f"= {walls[w] / n_tasks:.2f} s per task, {walls[w] / len(ids):.2f} s per subject; "
              f"+ {d['startup_s']:.1f} s to start the cluster; workers busy {d['busy_s']:.0f} s "
              f"(concurrency {d['busy_s'] / walls[w]:.2f}), worker CPU {d['cpu_s']:.0f} s "
              f"({d['cpu_s'] / n_tasks:.2f} CPU s per task; {d['cpu_s'] / d['busy_s']:.2f} of a core while busy), "
              f"subject loads {d['loads']} for {len(ids)} subjects; load avg {os.getloadavg()[0]:.1f}")
    base = min(workers)
    speedups = {w: walls[base] * base / walls[w] for w in workers}
    for w in workers:
        if w != base:
            print(f"  speed-up {w} vs {base} worker(s): {speedups[w]:.2f}x (goal 1.7x for 2 vs 1)")

    parts = task_times(cohort, ids[:parts_subjects])
    per_task = (parts["prepare"] + parts["register"]) / parts["trials_per_subject"] + parts["trial"]
    print(f"  parts of a task (median CPU s over {parts_subjects} subjects, this process): prepare {parts['prepare']:.2f} s "
          f"+ register {parts['register']:.2f} s per subject; {parts['trial']:.3f} s per trial task "
          f"({parts['frames_per_trial']:.0f} frames, {parts['frame'] * 1e3:.1f} ms per frame); "
          f"{per_task:.2f} s per (subject, trial) with the subject's share")
    rate, mb_per_subject = _hash_rate(cohort, ids[:parts_subjects])
    p = PROJECTION
    cpu_subject = parts["prepare"] + parts["register"] + p["trials"] * p["frames"] * parts["frame"]
    cpu_total = p["subjects"] * cpu_subject
    two = max(workers)
    # Dask's scheduling efficiency: the share of worker-time spent computing (machine load aside)
    efficiency = min(1.0, details[two]["busy_s"] / (two * walls[two]))
    wall = cpu_total / p["cores"] / efficiency
    hashing = p["subjects"] * mb_per_subject / rate
    print(f"  projection {p['subjects']} subjects x {p['trials']} trials x {p['frames']} frames: "
          f"{cpu_subject:.1f} CPU s per subject, {cpu_total / 3600:.1f} CPU h; on {p['cores']} dedicated cores at "
          f"the measured scheduling efficiency {efficiency:.2f} (busy share of {two} workers): {wall / 60:.1f} min "
          f"(+ {hashing:.0f} s of SHA-256 on the client, {mb_per_subject:.1f} MB per subject at {rate:.0f} MB/s)")
    return {"walls": walls, "details": details, "speedups": speedups, "parts": parts, "n_tasks": n_tasks,
            "per_task_s": per_task, "projection_min": wall / 60, "cpu_h": cpu_total / 3600}


def main(argv=None) -> None:
    """Command line of the benchmark; without arguments from the benchmark suite: the quick run."""
    parser = argparse.ArgumentParser(prog="python -m pfdea.bench.batch", description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help=f"{QUICK_SUBJECTS} subjects")
    parser.add_argument("--n-subjects", type=int, default=None, help=f"cohort size (default {FULL_SUBJECTS})")
    parser.add_argument("--workers", default="1,2", help="worker counts to time (default 1,2)")
    parser.add_argument("--data", default=None, help="folder for the synthetic cohort (kept between runs)")
    args = parser.parse_args([] if argv is None else argv)
    n = args.n_subjects or (QUICK_SUBJECTS if args.quick or argv is None else FULL_SUBJECTS)
    run(n, tuple(int(w) for w in args.workers.split(",")), args.data)


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
