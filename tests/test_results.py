import json
import math
import os

import numpy as np
import pandas as pd
import pytest

from vibench._results import (
    PROVENANCE_PACKAGES,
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


def test_store_creates_layout(tmp_path):
    ResultStore(tmp_path / "out")
    assert (tmp_path / "out" / "cells").is_dir()
    assert (tmp_path / "out" / "histories").is_dir()


def test_add_has_table_round_trip_with_nan_inf_none(tmp_path):
    store = ResultStore(tmp_path)
    row = _row("c1", energy_error=math.nan, momentum_error=None, volume_error=math.inf,
               energy_drift=-math.inf, reason=None, case_u0=np.float64(0.25))
    assert not store.has("c1")
    store.add(row)
    assert store.has("c1")
    stored = store.rows()[0]
    assert math.isnan(stored["energy_error"]) and stored["momentum_error"] is None
    assert stored["volume_error"] == math.inf and stored["energy_drift"] == -math.inf
    table = store.table()
    assert len(table) == 1 and table.loc[0, "cell_id"] == "c1"
    assert np.isnan(table.loc[0, "energy_error"]) and np.isnan(table.loc[0, "momentum_error"])
    assert table.loc[0, "volume_error"] == np.inf
    assert table.loc[0, "case_u0"] == 0.25
    assert np.isnan(table.loc[0, "wall_time_s"])  # absent core column present as NaN


def test_cell_files_are_strict_json(tmp_path):
    store = ResultStore(tmp_path)
    store.add(_row("c1", energy_error=math.nan))
    text = (tmp_path / "cells" / "c1.json").read_text()
    json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON token {c}"))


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
    store.add(_row("c1", case_zeta=1.0, case_alpha=2.0))
    store.add(_row("c2", case_beta=3.0))
    header = (tmp_path / "results.csv").read_text().splitlines()[0].split(",")
    assert header == list(COLUMNS) + ["case_alpha", "case_beta", "case_zeta"]
    assert list(store.table().columns) == header
    assert len(pd.read_csv(tmp_path / "results.csv")) == 2


def test_empty_store_table_has_schema_columns(tmp_path):
    table = ResultStore(tmp_path).table()
    assert table.empty and list(table.columns) == list(COLUMNS)


@pytest.mark.parametrize("content", ['{"cell_id": "bad", "status": "o', "", "[1, 2]"])
def test_corrupt_cell_is_ignored_with_warning(tmp_path, content):
    store = ResultStore(tmp_path)
    store.add(_row("good"))
    (tmp_path / "cells" / "bad.json").write_text(content)
    with pytest.warns(UserWarning, match="bad.json"):
        table = store.table()
    assert list(table["cell_id"]) == ["good"]
    with pytest.warns(UserWarning):
        assert not store.has("bad")  # treated as absent, so the sweep recomputes it


def test_corrupt_history_is_ignored_with_warning(tmp_path):
    store = ResultStore(tmp_path)
    store.add(_row("c1"))
    (tmp_path / "histories" / "c1.csv").write_text("")
    with pytest.warns(UserWarning, match="history"):
        assert store.history("c1") is None


# --- provenance --------------------------------------------------------------------------


def test_provenance_keys_and_round_trip(tmp_path):
    store = ResultStore(tmp_path)
    assert store.read_provenance() == {}
    prov = store.write_provenance({"grid": "quick", "repeats": 3})
    for key in ("time", "python", "platform", "machine", "processor", "cpu_count",
                "packages", "git"):
        assert key in prov
    assert set(prov["packages"]) == set(PROVENANCE_PACKAGES)
    assert prov["packages"]["numpy"] == np.__version__
    assert set(prov["git"]) == {"commit", "dirty"}
    assert prov["time"].endswith("+00:00")
    assert prov["grid"] == "quick" and prov["repeats"] == 3
    assert store.read_provenance() == prov
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp")]
