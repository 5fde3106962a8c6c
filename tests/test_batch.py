"""pfdea.batch: Dask batch runs of the Aim 3 DEA into a resumable Parquet dataset."""
from __future__ import annotations

import json
import os
import shutil
import signal
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pfdea import batch
from pfdea.provenance import file_sha256
from pfdea.synth.example import example_cohort_dir


def _stats(folder: Path) -> dict:
    """Every file under ``folder`` -> (inode, size, mtime_ns): a rewrite changes at least one."""
    return {str(p.relative_to(folder)): (p.stat().st_ino, p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(folder.rglob("*")) if p.is_file()}


#: Subjects of the Dask runs (one per group keeps them short).
IDS = ["s04", "s03"]


def _subset(frames: pd.DataFrame) -> pd.DataFrame:
    return frames[frames.subject_id.isin(IDS)].reset_index(drop=True)


@pytest.fixture(scope="module")
def cohort():
    return example_cohort_dir()


@pytest.fixture(scope="module")
def serial(cohort, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    res = batch.run_batch(cohort, out, workers=0, progress=False)
    assert res.ok and len(res.computed) == 12 and not res.skipped
    return out, batch.read_frames(out)


def test_table_layout_and_provenance(serial, cohort):
    out, frames = serial
    assert list(frames.columns) == list(batch.FRAME_COLUMNS)
    assert len(frames) == 4 * 3 * 5                       # subjects x trials x time points
    assert not frames.duplicated(["subject_id", "trial", "frame"]).any()
    whole = pd.read_parquet(out)                           # the dataset reads whole with pandas
    assert len(whole) == len(frames)
    # the facets add up and the centre of pressure of the total lies between the facets' ones
    assert np.allclose(frames.lateral_force_n + frames.medial_force_n, frames.total_force_n)
    assert np.allclose(frames.lateral_area_mm2 + frames.medial_area_mm2, frames.total_area_mm2)
    w = frames.lateral_force_n / frames.total_force_n
    assert np.allclose(w * frames.lateral_cop_x + (1 - w) * frames.medial_cop_x, frames.total_cop_x)
    prov = json.loads((out / batch.PROVENANCE).read_text())
    assert sorted(prov["partitions"]) == sorted(p.name for p in out.glob("*.parquet"))
    assert prov["inputs_sha256"]["s04/dsx/trial_1.csv"] == file_sha256(cohort / "s04" / "dsx" / "trial_1.csv")
    assert prov["parameters"]["material"] == {"E": 2.0, "nu": 0.45, "law": "linear"}
    assert {"pfdea", "dask", "pyarrow"} <= set(prov["versions"]) and prov["failures"] == []


def test_same_numbers_as_gait_analyze_cohort(serial, cohort):
    """The batch frame table is the notebook 04 path (gait.analyze_cohort) row for row."""
    from pfdea.aims import gait

    frames = serial[1]
    ids = IDS
    a = gait.analyze_cohort(cohort, ids=ids, progress=False)
    long = batch.frames_to_facets(frames[frames.subject_id.isin(ids)])
    m = a.facets.merge(long, on=["subject_id", "trial", "time_pct", "facet"], suffixes=("_gait", "_batch"))
    assert len(m) == len(a.facets) == len(long)
    for c in ("frame", "area_mm2", "mean_mpa", "peak_mpa", "force_n", "n_faces", "n_over_thickness"):
        np.testing.assert_array_equal(m[f"{c}_gait"].to_numpy(float), m[f"{c}_batch"].to_numpy(float), err_msg=c)
    k = a.kinematics.merge(frames, on=["subject_id", "trial", "frame"])
    for c in gait.KINEMATIC_MEASURES:
        np.testing.assert_array_equal(k[f"{c}_x"], k[f"{c}_y"])


def test_dask_workers_give_the_serial_table(serial, cohort, tmp_path):
    # two workers (one worker is the same code path; the killed-worker test below also runs two)
    res = batch.run_batch(cohort, tmp_path, workers=2, ids=IDS, progress=False)
    assert res.ok and len(res.computed) == 6
    pd.testing.assert_frame_equal(batch.read_frames(tmp_path), _subset(serial[1]))


def test_killed_worker_still_gives_the_complete_table(serial, cohort, tmp_path):
    from distributed import Client

    cluster = batch.local_cluster(2)
    client = Client(cluster)
    try:
        pids = client.run(os.getpid)
        assert all(a.startswith("tls://127.0.0.1:") for a in pids)       # local only, TLS
        assert client.security is cluster.security
        assert "stealing" not in cluster.scheduler.extensions             # trials stay with their subject
        box = {}
        runner = threading.Thread(target=lambda: box.update(res=batch.run_batch(
            cohort, tmp_path, client=client, ids=IDS, progress=False)))
        runner.start()
        deadline = time.time() + 120
        while not list(tmp_path.glob("*.parquet")) and time.time() < deadline and runner.is_alive():
            time.sleep(0.05)
        assert runner.is_alive(), "the run ended before a worker could be killed"
        os.kill(next(iter(pids.values())), signal.SIGKILL)               # one worker dies mid-run
        runner.join(300)
        res = box["res"]
        assert all(w["services"] == {} for w in client.scheduler_info()["workers"].values())   # no HTTP
    finally:
        client.close()
        cluster.close()
    assert res.ok, res.failed
    assert len(list(tmp_path.glob("*.parquet"))) == 6
    assert not list(tmp_path.glob(".*"))                                 # no temporary files left
    pd.testing.assert_frame_equal(batch.read_frames(tmp_path), _subset(serial[1]))


def test_rerun_writes_nothing(serial, cohort, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(serial[0], out)
    before = _stats(out)
    res = batch.run_batch(cohort, out, workers=0, progress=False)
    assert res.ok and res.computed == [] and len(res.skipped) == 12
    assert _stats(out) == before


def test_deleted_partition_is_the_only_one_rewritten(serial, cohort, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(serial[0], out)
    (out / "s07__trial_2.parquet").unlink()
    before = _stats(out)
    res = batch.run_batch(cohort, out, workers=0, progress=False)
    assert res.computed == ["s07__trial_2.parquet"]
    after = _stats(out)
    assert set(after) - set(before) == {"s07__trial_2.parquet"}
    assert {k: after[k] for k in before} == before                       # provenance not rewritten either
    pd.testing.assert_frame_equal(batch.read_frames(out), serial[1])


def test_changed_input_recomputes_only_what_depends_on_it(serial, cohort, tmp_path):
    raw = tmp_path / "raw"
    shutil.copytree(cohort, raw / "cohort")
    out = tmp_path / "out"
    shutil.copytree(serial[0], out)
    with open(raw / "cohort" / "s04" / "dsx" / "trial_2.csv", "a") as fh:   # same numbers, other bytes
        fh.write("\n")
    res = batch.run_batch(raw, out, workers=0, progress=False)
    assert res.computed == ["s04__trial_2.parquet"] and res.ok
    res = batch.run_batch(raw, out, {"percents": [0, 50, 100]}, ids=["s04"], workers=0, progress=False)
    assert len(res.computed) == 3                                        # parameters changed: all of s04


def test_partitions_of_another_pfdea_version_are_recomputed(serial, cohort, tmp_path, monkeypatch):
    out = tmp_path / "out"
    shutil.copytree(serial[0], out)
    monkeypatch.setattr(batch, "__version__", "0.0.0+another")
    res = batch.run_batch(cohort, out, ids=["s04"], workers=0, progress=False)
    assert res.ok and res.computed == [f"s04__trial_{i}.parquet" for i in (1, 2, 3)] and not res.skipped


def test_corrupted_subject_fails_alone(cohort, tmp_path, capsys):
    from pfdea.cli import main

    raw = tmp_path / "raw"
    shutil.copytree(cohort, raw / "cohort")
    bad = raw / "cohort" / "s06" / "dsx" / "trial_1.csv"
    bad.write_text(bad.read_text().replace(",patella,", ",tibia,", 1))
    shutil.rmtree(raw / "cohort" / "s07")                                # and one subject folder lost
    out = tmp_path / "out"
    rc = main(["batch", "--raw", str(raw), "--out", str(out), "--workers", "0", "--no-progress",
               "--percents", "50"])
    err = capsys.readouterr().err
    assert rc == 1
    prov = json.loads((out / batch.PROVENANCE).read_text())
    failures = {(f["subject_id"], f["trial"]): f["reason"] for f in prov["failures"]}
    assert sorted(failures) == [("s06", f"trial_{k}") for k in (1, 2, 3)] + [("s07", "trials")]
    assert all("trial_1.csv" in r and "unknown bodies" in r for k, r in failures.items() if k[0] == "s06")
    assert "s07: subject folder not found" in failures[("s07", "trials")]
    assert "FAILED subject s06, trial_2:" in err and "unknown bodies ['tibia']" in err
    assert sorted(p.name.split("__")[0] for p in out.glob("*.parquet")) == ["s03"] * 3 + ["s04"] * 3


def test_monte_carlo_tasks_equal_sensitivity(tmp_path):
    from pfdea.aims import sensitivity as sens
    from pfdea.synth.example import example_raw_dir

    raw = example_raw_dir()
    mc = {"n_draws": 3, "chunk": 2, "positions": ["30_neutral"], "methods": ["ray"]}
    res = batch.run_batch(raw, tmp_path, ids=[], mc=mc, workers=0, progress=False)
    assert res.ok and len(res.computed) == 4                             # 2 scenarios x 2 chunks of draws
    model = sens.load_specimen(raw)
    ref = sens.kinematic_uncertainty(model, sens.position_poses(model, ["30_neutral"]), 3, seed=0,
                                     methods=["ray"], progress=False)
    got = batch.read_montecarlo(tmp_path)
    ref = ref.sort_values(["method", "scenario", "position", "draw"], kind="stable").reset_index(drop=True)
    pd.testing.assert_frame_equal(got[list(ref.columns)], ref, check_dtype=False)
    assert batch.run_batch(raw, tmp_path, ids=[], mc=mc, workers=0, progress=False).computed == []


def test_bad_arguments_are_input_errors(cohort, tmp_path):
    from pfdea.errors import InputError

    with pytest.raises(InputError, match="unknown parameters"):
        batch.run_batch(cohort, tmp_path, {"E": 2.0}, workers=0)
    with pytest.raises(InputError, match="unknown subjects"):
        batch.run_batch(cohort, tmp_path, ids=["s99"], workers=0)
    with pytest.raises(InputError, match="must be at least 1"):
        batch.local_cluster(-1)


def test_cohort_size_is_deterministic_per_subject(tmp_path):
    import hashlib

    from pfdea.errors import InputError
    from pfdea.synth.cohort import cohort_table, subjects_table, write_cohort

    pd.testing.assert_frame_equal(cohort_table(0), subjects_table(0))           # default: the 11
    small, big = cohort_table(0, 20), cohort_table(0, 60)
    pd.testing.assert_frame_equal(small, big.loc[small.index])                 # same rows, any size
    assert big.id.is_unique and set(big.group) == {"control", "oa"} and len(big) == 60
    assert cohort_table(0, 4).group.value_counts().to_dict() == {"control": 2, "oa": 2}
    with pytest.raises(InputError, match="n_subjects"):
        cohort_table(0, 3)

    def digest(folder):
        return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted(folder.rglob("*")) if p.is_file()}

    a = write_cohort(tmp_path / "a", ids=["p0013"], n_subjects=13)
    b = write_cohort(tmp_path / "b", ids=["p0013"], n_subjects=2000)
    assert digest(a / "p0013") == digest(b / "p0013")


def test_warnings_on_the_worker_reach_the_client(cohort, tmp_path, monkeypatch):
    from pfdea.contact import ContactWarning

    original = batch.trial_frames

    def warning_frames(subject, registration, trial, parameters):
        if trial == "trial_2":
            warnings.warn("3 patellar faces have their spring deeper than max_depth_mm", ContactWarning)
        return original(subject, registration, trial, parameters)

    monkeypatch.setattr(batch, "trial_frames", warning_frames)
    with pytest.warns(batch.BatchWarning, match="s04, trial_2: ContactWarning: 3 patellar faces"):
        res = batch.run_batch(cohort, tmp_path, {"percents": [50]}, ids=["s04"], workers=0, progress=False)
    assert res.ok and len(res.computed) == 3
    assert [(w["subject_id"], w["trial"]) for w in res.warnings] == [("s04", "trial_2")]
    assert (batch.read_frames(tmp_path).total_n_beyond_search >= 0).all()
