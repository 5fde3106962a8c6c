"""pfdea.layout, the one owner of the data layout: every reader, and the wrong-input cases of the
layout (missing trials never substituted, folder naming rules, cohort tables, DSX units)."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from pfdea import layout
from pfdea.errors import InputError
from pfdea.synth.example import example_cohort_dir, example_specimen_dir


@pytest.fixture()
def specimen(tmp_path):
    """A writable copy of the example specimen (no convergence meshes)."""
    dst = tmp_path / "specimens" / "specimen_1"
    shutil.copytree(example_specimen_dir(), dst, ignore=shutil.ignore_patterns("convergence"))
    return dst


@pytest.fixture()
def cohort(tmp_path):
    dst = tmp_path / "cohort"
    shutil.copytree(example_cohort_dir(), dst)
    return dst


def test_read_specimen_finds_every_file(specimen):
    s = layout.read_specimen(specimen)
    assert s.side == "R" and s.name == "specimen_1"
    assert set(s.meshes) >= set(layout.SPECIMEN_MESHES)
    assert s.blocks_mr is not None and set(s.blocks_mr.body) >= {"femur", "patella"}
    assert s.film is not None and s.film.rows == 44


def test_film_placement_round_trips_through_specimen_json(specimen):
    film = layout.read_specimen(specimen).film
    again = layout.FilmPlacement.from_dict(film.to_dict(), "x")
    np.testing.assert_array_equal(again.T_film_patella, film.T_film_patella)


def test_ply_and_obj_meshes_are_found_where_stl_is(specimen):
    from pfdea import mesh as pmesh

    m = pmesh.load(specimen / "patella_bone.stl")
    (specimen / "patella_bone.stl").unlink()
    (specimen / "patella_bone.ply").write_bytes(m.export(file_type="ply"))
    assert layout.read_specimen(specimen).meshes["patella_bone"].suffix == ".ply"
    (specimen / "patella_bone.obj").write_text(m.export(file_type="obj"))
    with pytest.raises(InputError, match="several formats"):
        layout.read_specimen(specimen)


def test_missing_trial_1_is_named_never_substituted(specimen):
    pos = specimen / "positions" / "15_neutral"
    (pos / "trial_1" / "digitizer.csv").unlink()
    with pytest.raises(InputError, match=r"trial_1/digitizer\.csv: required file is missing"):
        layout.trial_folder(pos)
    shutil.rmtree(pos / "trial_1")
    with pytest.raises(InputError, match=r"trial_1: trial folder not found"):
        layout.trial_folder(pos, 1)


def test_trial_folder_named_Trial1_is_refused(specimen):
    pos = specimen / "positions" / "15_neutral"
    (pos / "trial_1").rename(pos / "Trial1")
    with pytest.raises(InputError, match=r"\['Trial1'\] do not follow the trial_<k> naming"):
        layout.trial_folder(pos)


def test_position_folder_names_follow_the_rule(specimen):
    (specimen / "positions" / "fifteen_neutral").mkdir()
    with pytest.raises(InputError, match="fifteen_neutral.*<flexion>_<alignment>"):
        layout.positions(specimen)
    with pytest.raises(InputError, match="alignment one of"):
        layout.parse_position("15_sideways")


def test_positions_sort_by_flexion_then_alignment(specimen):
    names = layout.positions(specimen)
    assert names == sorted(names, key=layout.position_sort_key)
    assert names.index("0_er5") < names.index("0_neutral") < names.index("15_neutral") < names.index("30_neutral")


def test_subject_groups_are_case_insensitive(cohort):
    path = cohort / "subjects.csv"
    table = pd.read_csv(path, dtype={"id": str})
    table["group"] = table.group.str.upper()          # CONTROL, OA
    table.to_csv(path, index=False)
    assert set(layout.read_subjects(cohort).group) == {"control", "oa"}


def test_non_numeric_subject_cell_names_column_and_row(cohort):
    path = cohort / "subjects.csv"
    table = pd.read_csv(path, dtype={"id": str})
    numeric = [c for c in table.columns if c not in ("id", "group", "side")][0]
    table[numeric] = table[numeric].astype(object)
    table.loc[1, numeric] = "n/a?"
    table.to_csv(path, index=False)
    with pytest.raises(InputError, match=rf"column '{numeric}' row 3 .*'n/a\?' is not a number"):
        layout.read_subjects(cohort)


def test_dsx_translations_in_metres_are_refused(cohort, tmp_path):
    path = cohort / "s04" / "dsx" / "trial_1.csv"
    df = pd.read_csv(path)
    for c in ("t03", "t13", "t23"):
        df[c] = df[c] / 1000.0
    bad = tmp_path / "trial_m.csv"
    df.to_csv(bad, index=False)
    with pytest.raises(InputError, match="look like metres"):
        layout.read_dsx_trial(bad)


def test_dsx_non_rigid_row_is_refused(cohort, tmp_path):
    path = cohort / "s04" / "dsx" / "trial_1.csv"
    df = pd.read_csv(path)
    df.loc[0, "t00"] = 2.0
    bad = tmp_path / "trial_bad.csv"
    df.to_csv(bad, index=False)
    with pytest.raises(InputError, match="not rigid"):
        layout.read_dsx_trial(bad)


def test_events_trial_names_follow_the_rule(cohort):
    path = cohort / "s04" / "dsx" / "events.json"
    raw = json.loads(path.read_text())
    raw["trials"]["Trial 4"] = {"heel_contact": 1, "end_loading_response": 5}
    path.write_text(json.dumps(raw))
    with pytest.raises(InputError, match="must be trial_<k>"):
        layout.read_events(path)


def test_read_json_names_the_file(tmp_path):
    bad = tmp_path / "x.json"
    bad.write_text("{not json")
    with pytest.raises(InputError, match=r"x\.json: not valid JSON"):
        layout.read_json(bad)


def test_pfdea_run_missing_folder_is_one_clear_line(tmp_path):
    run = subprocess.run([sys.executable, "-m", "pfdea", "run", "--raw", str(tmp_path / "nowhere"),
                          "--out", str(tmp_path / "out")], capture_output=True, text=True)
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    assert run.stderr.strip().startswith("pfdea run:") and "raw data folder not found" in run.stderr


def test_pfdea_run_skips_aims_without_inputs(tmp_path, monkeypatch):
    from pfdea.aims import study

    # the published numbers need no inputs and are checked on their own (notebook 00, study's doctest)
    monkeypatch.setattr(study, "published_numbers", lambda out_dir: {})
    raw = tmp_path / "raw"
    (raw / "cohort").mkdir(parents=True)        # cohort folder present but empty -> gait fails clearly
    lines = []
    with pytest.raises(InputError, match="subjects.csv"):
        study.run_all(raw, tmp_path / "out", log=lines.append)
    assert any("repeatability: skipped" in line for line in lines)
