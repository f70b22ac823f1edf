"""``vibench compare``: a planted degradation fails, an unchanged rerun passes."""

import json
import shutil

import pytest

from vibench._bench import bench
from vibench._compare import compare
from vibench.cli import main


@pytest.fixture(scope="module")
def baseline(tmp_path_factory):
    out = tmp_path_factory.mktemp("stores") / "baseline"
    assert bench(out, quick=True, study_names=["long"], schemes=["spacetime-vi"],
                 cases=["free-rod-2d"], log=lambda _: None, report=False) == 0
    return out


def _planted(src, dst, column, factor):
    shutil.copytree(src, dst)
    path = dst / "results.jsonl"
    rows = [json.loads(x) for x in path.read_text().splitlines()]
    for row in rows:
        if isinstance(row.get(column), float):
            row[column] *= factor
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return dst


@pytest.mark.xdist_group("free-rod-2d")
def test_a_momentum_error_multiplied_by_1000_fails(baseline, tmp_path, capsys):
    worse = _planted(baseline, tmp_path / "worse", "momentum_error", 1000.0)
    result = compare(baseline, worse)
    assert not result.ok and set(result.degraded["metric"]) == {"momentum_error"}
    assert main(["compare", str(baseline), str(worse)]) == 1
    assert "momentum_error" in capsys.readouterr().out


@pytest.mark.xdist_group("free-rod-2d")
def test_an_unchanged_rerun_passes_and_small_round_off_is_not_a_degradation(baseline, tmp_path):
    again = tmp_path / "again"
    assert bench(again, quick=True, study_names=["long"], schemes=["spacetime-vi"],
                 cases=["free-rod-2d"], log=lambda _: None, report=False) == 0
    assert main(["compare", str(baseline), str(again)]) == 0
    # three times a round-off momentum error stays below ten times it and 1e-12
    noisy = _planted(baseline, tmp_path / "noisy", "momentum_error", 3.0)
    assert compare(baseline, noisy).ok


def test_a_status_turning_bad_and_a_moved_critical_speed_fail(tmp_path):
    from vibench._results import ResultStore

    old, new = ResultStore(tmp_path / "old"), ResultStore(tmp_path / "new")
    old.add({"cell_id": "a", "study": "s", "status": "ok", "energy_error": 1e-6})
    new.add({"cell_id": "a", "study": "s", "status": "unstable", "energy_error": None})
    old.add({"cell_id": "b", "study": "s", "status": "ok", "case_u_critical": 5.5914})
    new.add({"cell_id": "b", "study": "s", "status": "ok", "case_u_critical": 5.5915})
    old.add({"cell_id": "c", "study": "s", "status": "ok"})
    result = compare(old.out_dir, new.out_dir)
    assert set(result.degraded["metric"]) == {"status", "case_u_critical"}
    assert result.only_old == ["c"] and result.matched == 2


def test_an_order_drop_fails(tmp_path):
    from vibench._results import ResultStore

    old, new = ResultStore(tmp_path / "old"), ResultStore(tmp_path / "new")
    for k, dt in enumerate((0.1, 0.05, 0.025)):
        base = {"cell_id": f"r{k}", "study": "convergence", "case": "c", "scheme": "x",
                "status": "ok", "dt": dt, "rtol": None}
        old.add(base | {"error_vs_reference": dt**2})
        new.add(base | {"error_vs_reference": dt**1.5 * 0.3})  # order 1.5: dropped by 0.5
    result = compare(old.out_dir, new.out_dir)
    orders = result.findings[result.findings["metric"] == "observed_order"]
    assert len(orders) == 1 and orders["verdict"].iloc[0] == "degraded"
    assert orders["old"].iloc[0] == pytest.approx(2.0)


def test_compare_without_a_store_is_bad_input(tmp_path, capsys):
    assert main(["compare", str(tmp_path / "none"), str(tmp_path)]) == 2
    assert "no stored results" in capsys.readouterr().err
