import json
import math
import os

import numpy as np
import pandas as pd
import pytest

from vibench._results import (
    ResultStore,
    atomic_write_bytes,
    atomic_write_text,
    cell_id,
)
from vibench._schema import COLUMNS

CONFIG = {"case": "stretch3", "scheme": "spacetime-vi", "nodes": 3, "dt": 1e-3,
          "steps": 100, "params": {"u0": 0.5}, "rtol": None}


def _row(cid, **extra):
    row = {"cell_id": cid, "study": "long", "case": "stretch3", "scheme": "spacetime-vi",
           "nodes": 3, "dt": 0.01, "steps": 10, "status": "ok"}
    return row | extra


# --- cell_id ---------------------------------------------------------------------------


def test_cell_id_is_16_hex_and_stable_under_key_order():
    cid = cell_id(CONFIG)
    assert len(cid) == 16 and int(cid, 16) >= 0
    assert cell_id(dict(reversed(list(CONFIG.items())))) == cid


def test_cell_id_float_spelling_and_numpy_scalars_agree():
    assert cell_id(CONFIG | {"dt": 0.001}) == cell_id(CONFIG)
    assert cell_id(CONFIG | {"dt": np.float64(1e-3), "nodes": np.int64(3)}) == cell_id(CONFIG)


@pytest.mark.parametrize("key, value", [
    ("case", "free-rod-2d"), ("scheme", "diffrax-tsit5"), ("nodes", 4), ("dt", 1.0000001e-3),
    ("steps", 101), ("params", {"u0": 0.6}), ("rtol", 1e-6), ("new_field", 0),
])
def test_cell_id_changes_with_any_field(key, value):
    assert cell_id(CONFIG | {key: value}) != cell_id(CONFIG)


def test_cell_id_accepts_non_finite_floats():
    assert cell_id(CONFIG | {"dt": math.inf}) != cell_id(CONFIG | {"dt": math.nan})


# --- atomic writes -----------------------------------------------------------------------


def test_atomic_write_replaces_and_leaves_no_temp_files(tmp_path):
    target = tmp_path / "a.txt"
    atomic_write_text(target, "old")
    atomic_write_text(target, "new ✓")
    atomic_write_bytes(tmp_path / "b.bin", b"\x00\x01")
    assert target.read_text(encoding="utf-8") == "new ✓"
    assert (tmp_path / "b.bin").read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.bin"]


def test_atomic_write_gives_ordinary_file_mode(tmp_path):
    target = tmp_path / "a.txt"
    atomic_write_text(target, "x")
    mask = os.umask(0)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask


def test_atomic_write_failure_keeps_old_file_and_cleans_up(tmp_path, monkeypatch):
    target = tmp_path / "a.txt"
    atomic_write_text(target, "old")

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(OSError):
        atomic_write_text(target, "new")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


# --- store -------------------------------------------------------------------------------


def test_store_creates_its_directory_and_nothing_else(tmp_path):
    ResultStore(tmp_path / "out")
    assert (tmp_path / "out").is_dir() and not list((tmp_path / "out").iterdir())


def test_add_has_table_round_trip_with_nan_inf_none(tmp_path):
    store = ResultStore(tmp_path)
    row = _row("c1", energy_error=math.nan, momentum_error=None, volume_error=math.inf,
               energy_drift=-math.inf, reason=None, case_u0=np.float64(0.25))
    assert not store.has("c1")
    store.add(row)
    assert store.has("c1")
    stored = ResultStore(tmp_path).rows()[0]  # read back from the file
    assert math.isnan(stored["energy_error"]) and stored["momentum_error"] is None
    assert stored["volume_error"] == math.inf and stored["energy_drift"] == -math.inf
    table = store.table()
    assert len(table) == 1 and table.loc[0, "cell_id"] == "c1"
    assert np.isnan(table.loc[0, "energy_error"]) and np.isnan(table.loc[0, "momentum_error"])
    assert table.loc[0, "volume_error"] == np.inf
    assert table.loc[0, "case_u0"] == 0.25
    assert np.isnan(table.loc[0, "wall_time_s"])  # absent core column present as NaN


def test_rows_are_strict_json_lines_appended(tmp_path):
    store = ResultStore(tmp_path)
    store.add(_row("c1", energy_error=math.nan))
    store.add(_row("c2"))
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    assert len(lines) == 2
    for line in lines:
        json.loads(line, parse_constant=lambda c: pytest.fail(f"non-standard JSON token {c}"))


def test_adding_writes_no_view(tmp_path):
    store = ResultStore(tmp_path)
    store.add(_row("c1"))
    assert not (tmp_path / "results.csv").exists()  # views are derived once per sweep


def test_code_version_check_and_a_later_row_supersedes(tmp_path):
    store = ResultStore(tmp_path)
    store.add(_row("c1", code_version="aaaa", energy_error=1.0))
    assert store.has("c1", "aaaa") and not store.has("c1", "bbbb")
    store.add(_row("c1", code_version="bbbb", energy_error=2.0))
    again = ResultStore(tmp_path)
    assert len(again) == 1 and again.get("c1")["energy_error"] == 2.0
    again.compact()
    assert len((tmp_path / "results.jsonl").read_text().splitlines()) == 1


def test_add_requires_cell_id(tmp_path):
    with pytest.raises(ValueError, match="cell_id"):
        ResultStore(tmp_path).add({"case": "x"})


def test_history_round_trip(tmp_path):
    store = ResultStore(tmp_path)
    hist = pd.DataFrame({"t": [0.0, 0.5, 1.0], "energy_error": [0.0, 1e-12, -2e-12],
                         "momentum_error": [np.nan] * 3})
    store.add(_row("c1"), hist)
    store.add(_row("c2", scheme="diffrax-tsit5"))
    back = store.history("c1")
    assert back is not None
    pd.testing.assert_frame_equal(back, hist)
    assert store.history("c2") is None
    assert list(store.histories(["c1", "c2", "missing"])) == ["c1"]


def test_results_csv_column_order(tmp_path):
    store = ResultStore(tmp_path)
    store.add(_row("c1", case_zeta=1.0, case_alpha=2.0, provenance={"git": {}}))
    store.add(_row("c2", case_beta=3.0))
    store.write_csv()
    header = (tmp_path / "results.csv").read_text().splitlines()[0].split(",")
    schema = [c for c in COLUMNS if c != "provenance"]
    assert header == schema + ["case_alpha", "case_beta", "case_zeta"]
    assert len(pd.read_csv(tmp_path / "results.csv")) == 2


def test_empty_store_table_has_schema_columns(tmp_path):
    table = ResultStore(tmp_path).table()
    assert table.empty and list(table.columns) == list(COLUMNS)


@pytest.mark.parametrize("content", ['{"cell_id": "bad", "status": "o', "[1, 2]", '{"x": 1}',
                                     "\xff\xfe"])
def test_a_line_that_is_not_a_row_is_reported_set_aside_and_recomputed(tmp_path, content):
    store = ResultStore(tmp_path)
    store.add(_row("good"))
    with open(tmp_path / "results.jsonl", "a", encoding="utf-8", errors="surrogateescape") as fh:
        fh.write(content)  # a torn last line: no newline
    fresh = ResultStore(tmp_path)
    with pytest.warns(UserWarning, match="results.jsonl:2"):
        table = fresh.table()
    assert list(table["cell_id"]) == ["good"] and not fresh.has("bad")  # so it is recomputed
    fresh.add(_row("next"))  # appended on a line of its own, after the torn one
    with pytest.warns(UserWarning):
        assert {r["cell_id"] for r in ResultStore(tmp_path).rows()} == {"good", "next"}
    with pytest.warns(UserWarning):
        again = ResultStore(tmp_path)
        again.compact()
    assert sorted(r["cell_id"] for r in ResultStore(tmp_path).rows()) == ["good", "next"]
    assert (tmp_path / "rejected.jsonl").read_text(encoding="utf-8", errors="replace").strip()


def test_temporary_files_are_never_rows(tmp_path):
    store = ResultStore(tmp_path)
    store.add(_row("c1"))
    (tmp_path / ".tmpabc.jsonl").write_text(json.dumps(_row("ghost")) + "\n")
    (tmp_path / "histories").mkdir(exist_ok=True)
    (tmp_path / "histories" / ".tmpx.csv").write_text("t\n0\n")
    assert [r["cell_id"] for r in ResultStore(tmp_path).rows()] == ["c1"]


def test_compact_retires_rows_outside_the_grid_without_losing_them(tmp_path):
    store = ResultStore(tmp_path)
    for cid in ("a", "b", "c"):
        store.add(_row(cid))
    assert store.compact(keep={"a", "c"}) == 1
    assert sorted(r["cell_id"] for r in ResultStore(tmp_path).rows()) == ["a", "c"]
    retired = [json.loads(x) for x in (tmp_path / "retired.jsonl").read_text().splitlines()]
    assert [r["cell_id"] for r in retired] == ["b"]


def test_compact_keeps_a_row_on_disk_that_the_index_never_saw(tmp_path):
    # a Ctrl-C between ``add``'s append and its index entry, or another writer: the file
    # is the source of truth, so compaction reads it again
    store = ResultStore(tmp_path)
    store.add(_row("a"))
    with open(tmp_path / ResultStore.ROWS, "a") as fh:
        fh.write(json.dumps(_row("b")) + "\n{torn\n")
    with pytest.warns(UserWarning, match="not a result row") as seen:
        store.compact()
    assert len(seen) == 1
    assert sorted(r["cell_id"] for r in ResultStore(tmp_path).rows()) == ["a", "b"]
    assert (tmp_path / ResultStore.REJECTED).read_text() == "{torn\n"


def test_corrupt_history_is_ignored_with_warning(tmp_path):
    store = ResultStore(tmp_path)
    store.add(_row("c1"), pd.DataFrame({"t": [0.0]}))
    (tmp_path / "histories" / "c1.csv").write_text("")
    with pytest.warns(UserWarning, match="history"):
        assert store.history("c1") is None


# --- provenance --------------------------------------------------------------------------


def test_provenance_summarizes_the_rows_commits_and_environments(tmp_path):
    store = ResultStore(tmp_path)
    assert store.read_provenance() == {}
    env = {"git": {"commit": "abc", "dirty": False}, "packages": {"jax": "1"},
           "jax_backend": "cpu", "jax_device": "cpu", "x64": True,
           "xla_options": {"xla_cpu_use_fusion_emitters": False}, "python": "3.11",
           "platform": "linux"}
    store.add(_row("c1", provenance=env))
    store.add(_row("c2", provenance=env | {"git": {"commit": "def", "dirty": True}}))
    prov = store.write_provenance({"grid": "quick"})
    assert prov["commits"] == {"abc": 1, "def (dirty)": 1} and prov["rows"] == 2
    assert prov["environments"] == [{k: env[k] for k in ("packages", "jax_backend",
                                                         "jax_device", "x64", "xla_options",
                                                         "python", "platform")}]
    assert prov["grid"] == "quick" and store.read_provenance() == prov
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp")]


def test_environment_names_every_library_and_the_backend():
    from vibench._provenance import PACKAGES, environment

    env = environment()
    assert set(env["packages"]) == set(PACKAGES) and env["packages"]["numpy"] == np.__version__
    assert env["x64"] is True and env["jax_backend"] and set(env["git"]) == {"commit", "dirty"}
    # the options every executable was compiled with: vibench's own, where this jaxlib takes them
    from vibench._jax import CPU_OPTIONS

    assert env["xla_options"] in ({}, CPU_OPTIONS)
