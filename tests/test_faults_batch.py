"""pfdea.batch faults: what ``pfdea batch --out`` may delete, and who may use its local Dask cluster."""
from __future__ import annotations

import asyncio
import json
import os
import shutil
import socket

import pandas as pd
import psutil
import pytest

from pfdea import batch
from pfdea.synth.example import example_cohort_dir


# ------------------------------------------------------------------- only pfdea's files are deleted
def _drop_trial(cohort, subject: str, trial: str) -> None:
    events = cohort / subject / "dsx" / "events.json"
    data = json.loads(events.read_text())
    del data["trials"][trial]
    events.write_text(json.dumps(data, indent=2))
    (cohort / subject / "dsx" / f"{trial}.csv").unlink()


def test_users_parquet_files_survive_with_a_warning(tmp_path, capsys):
    from pfdea.cli import main

    raw = tmp_path / "raw"
    shutil.copytree(example_cohort_dir(), raw / "cohort")
    out = tmp_path / "out"
    out.mkdir()
    notes = out / "notes.parquet"                               # a user's own file, plain pandas
    pd.DataFrame({"note": ["mine"]}).to_parquet(notes)
    junk = out / "junk.parquet"                                 # and one that is not Parquet at all
    junk.write_bytes(b"not parquet")
    before = {p: p.read_bytes() for p in (notes, junk)}

    with pytest.warns(batch.BatchWarning, match="not written by pfdea batch"):
        res = batch.run_batch(raw, out, {"percents": [50]}, ids=["s04"], workers=0, progress=False)
    assert res.ok and len(res.computed) == 3 and res.removed == []
    kept = {w["partition"]: w["warnings"][0] for w in res.warnings if w["subject_id"] is None}
    assert sorted(kept) == ["junk.parquet", "notes.parquet"]
    assert str(notes) in kept["notes.parquet"] and "no pfdea metadata" in kept["notes.parquet"]
    assert str(junk) in kept["junk.parquet"] and "unreadable" in kept["junk.parquet"]
    assert json.loads((out / batch.PROVENANCE).read_text())["not_pfdea_files"] == kept

    # trial_3 leaves the cohort: its partition (pfdea's own) goes, the user's files stay
    _drop_trial(raw / "cohort", "s04", "trial_3")
    with pytest.warns(batch.BatchWarning, match="not written by pfdea batch"):
        rc = main(["batch", "--raw", str(raw), "--out", str(out), "--workers", "0", "--no-progress",
                   "--percents", "50", "--ids", "s04"])
    err = capsys.readouterr().err
    assert rc == 0
    assert f"pfdea batch: removed {out / 's04__trial_3.parquet'}" in err
    assert f"WARNING notes.parquet: {notes}: not written by pfdea batch" in err
    assert not (out / "s04__trial_3.parquet").exists()
    assert {p: p.read_bytes() for p in (notes, junk)} == before
    assert sorted(p.name for p in out.glob("s04__*.parquet")) == ["s04__trial_1.parquet", "s04__trial_2.parquet"]


def test_stale_partition_is_listed_in_removed(tmp_path):
    raw = tmp_path / "raw"
    shutil.copytree(example_cohort_dir(), raw / "cohort")
    out = tmp_path / "out"
    assert batch.run_batch(raw, out, {"percents": [50]}, ids=["s04"], workers=0, progress=False).ok
    _drop_trial(raw / "cohort", "s04", "trial_2")
    res = batch.run_batch(raw, out, {"percents": [50]}, ids=["s04"], workers=0, progress=False)
    assert res.ok and res.removed == ["s04__trial_2.parquet"] and res.warnings == []
    assert sorted(p.name for p in out.glob("*.parquet")) == ["s04__trial_1.parquet", "s04__trial_3.parquet"]


def test_user_file_in_a_partitions_place_is_not_overwritten(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    mine = out / "s04__trial_2.parquet"
    pd.DataFrame({"note": ["mine"]}).to_parquet(mine)
    before = mine.read_bytes()
    res = batch.run_batch(example_cohort_dir(), out, {"percents": [50]}, ids=["s04"], workers=0,
                          progress=False)
    assert not res.ok and [f["partition"] for f in res.failed] == ["s04__trial_2.parquet"]
    assert str(mine) in res.failed[0]["reason"] and "not overwritten" in res.failed[0]["reason"]
    assert mine.read_bytes() == before and res.removed == []
    assert sorted(res.computed) == ["s04__trial_1.parquet", "s04__trial_3.parquet"]


# ------------------------------------------------------------------------ the local Dask cluster
def _listening_ports(pids) -> set[int]:
    ports = set()
    for pid in pids:
        for c in psutil.Process(pid).net_connections("inet"):
            if c.status == psutil.CONN_LISTEN:
                assert c.laddr.ip == "127.0.0.1", c                # loopback only
                ports.add(c.laddr.port)
    return ports


def _answers_http(port: int) -> bool:
    with socket.create_connection(("127.0.0.1", port), timeout=3) as s:
        s.sendall(b"GET /health HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n")
        try:
            return s.recv(16).startswith(b"HTTP/")
        except OSError:                                           # reset or timed out: no HTTP
            return False


@pytest.fixture(scope="module")
def cluster():
    from distributed import Client

    cluster = batch.local_cluster(2)
    client = Client(cluster)
    try:
        yield cluster, client
    finally:
        client.close()
        cluster.close()


def test_local_cluster_refuses_clients_without_its_credentials(cluster):
    from distributed import Client
    from distributed.comm import connect
    from distributed.security import Security

    cluster, client = cluster
    address = cluster.scheduler_address
    assert address.startswith("tls://127.0.0.1:")
    assert client.security is cluster.security and client.submit(sum, [1, 2]).result() == 3
    plain = address.replace("tls://", "tcp://")
    with pytest.raises(OSError):                                   # no TLS
        Client(plain, timeout=5)
    with pytest.raises(OSError):                                   # TLS, but not this cluster's key
        Client(address, security=Security.temporary(), timeout=5)

    async def plain_connect(port):
        comm = await connect(f"tcp://127.0.0.1:{port}", timeout=5)
        await comm.close()

    workers = client.run(os.getpid)
    for port in _listening_ports([os.getpid(), *workers.values()]):    # scheduler, nannies, workers
        with pytest.raises(OSError):
            asyncio.run(plain_connect(port))


def test_local_cluster_serves_no_http(cluster):
    cluster, client = cluster
    assert cluster.dashboard_link == ""
    info = client.scheduler_info()
    assert info["services"] == {} and all(w["services"] == {} for w in info["workers"].values())
    workers = client.run(os.getpid)
    ports = _listening_ports([os.getpid(), *workers.values()])
    assert len(ports) >= 1 + 2 * 2                                   # scheduler, 2 nannies, 2 workers
    assert not [p for p in ports if _answers_http(p)]


def test_dashboard_only_when_asked():
    cluster = batch.local_cluster(1, dashboard_address="127.0.0.1:0")
    try:
        port = int(cluster.dashboard_link.split(":")[2].split("/")[0])
        assert _answers_http(port)                                 # the probe sees HTTP where there is some
    finally:
        cluster.close()
