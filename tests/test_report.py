import math
import multiprocessing
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from vibench._report import fmt_value, markdown_table, render, write_report
from vibench._results import ResultStore, cell_id


def _add(store, history=None, **row):
    row["cell_id"] = cell_id(row)
    store.add(row, history)
    return row["cell_id"]


def _history(scale, momentum=True):
    t = np.linspace(0.0, 5.0, 30)
    return pd.DataFrame({"t": t, "energy_error": scale * np.sin(t),
                         "momentum_error": 1e-15 * t if momentum else np.nan,
                         "angular_momentum_error": np.nan})


@pytest.fixture
def store(tmp_path):
    store = ResultStore(tmp_path / "out")
    for scheme, order in (("spacetime-vi", 2), ("diffrax-tsit5", 5)):
        _add(store, _history(1e-9 if order == 2 else 1e-7), study="long", case="free-rod-2d",
             scheme=scheme, nodes=8, dt=0.01, steps=1000, status="ok", wall_time_s=0.2,
             compile_time_s=1.5, energy_error=1e-9, momentum_error=1e-15,
             temporal_order=order)
        for dt in (0.1, 0.05, 0.025):
            _add(store, study="convergence", case="free-rod-2d", scheme=scheme, nodes=8, dt=dt,
                 steps=int(1 / dt), status="ok", error_vs_reference=dt**order,
                 wall_time_s=0.001 / dt, temporal_order=order)
        for u0 in (0.5, 1.5):
            _add(store, study="stability", case="stretch3", scheme=scheme, nodes=3, dt=0.01,
                 steps=500, status="ok", case_u0=u0, case_branch="trivial", case_x_star=0.0,
                 case_growth_rate_theory=u0 - 1.0, case_growth_rate_measured=(u0 - 1.0) * 1.02)
    _add(store, study="long", case="free-rod-2d", scheme="symplectic-euler", nodes=8, dt=0.5,
         steps=1000, status="unstable", reason="state not finite", failed_step=17)
    store.write_provenance({"grid": "test"})
    return store


def test_report_files_and_embedded_figures(store):
    written = write_report(store.out_dir)
    md = (store.out_dir / "report.md").read_text(encoding="utf-8")
    page = (store.out_dir / "report.html").read_text(encoding="utf-8")
    assert written["report.md"] == store.out_dir / "report.md"
    figures = sorted(k for k in written if k.startswith("figures/"))
    assert figures == ["figures/free-rod-2d-energy.png", "figures/free-rod-2d-momentum.png",
                       "figures/free-rod-2d-order.png", "figures/free-rod-2d-work-precision.png",
                       "figures/stretch3-equilibria.png"]
    assert all(written[k].stat().st_size < 100_000 for k in figures)
    assert page.count("data:image/png;base64,") == len(figures)
    assert "<table" in page and "src=\"figures/" not in page  # self-contained
    for name in ("free-rod-2d", "stretch3", "spacetime-vi", "diffrax-tsit5"):
        assert name in md and name in page
    for fig in figures:
        assert f"]({fig})" in md


def test_report_contents(store):
    write_report(store.out_dir)
    md = (store.out_dir / "report.md").read_text(encoding="utf-8")
    assert "the minimum over `repeats` runs" in md
    assert "| grid | test |" in md and "| rows | 13 |" in md
    assert "state not finite" in md  # failed rows are listed with their reason
    assert "| symplectic-euler | 8 | 0.5 | 1000 | unstable |" in md
    # sections in the studies' reading order, each opening with its question
    assert md.index("(study `long`)") < md.index("(study `convergence`)") < md.index(
        "(study `stability`)")
    assert "which schemes keep energy, momentum and volume bounded" in md
    # observed-order table: declared 2, the slope of dt**2 is 2, over the two rungs in
    # the window [1e-10, 1e-2] (0.1**2 is just above it) of three
    assert "| spacetime-vi | 2 | 2 | 2 | 3 |" in md
    # stability: relative difference |1.02 r - r| / |r| = 0.02
    assert "| 0.5 | trivial | 0 | -0.5 | diffrax-tsit5 | -0.51 | 0.02 |" in md
    assert "| — |" in md  # missing metrics show a dash


def test_report_is_rebuilt_from_files_alone(store):
    write_report(store.out_dir)
    first = (store.out_dir / "report.md").read_text(encoding="utf-8")
    # A fresh store object sees only the files on disk.
    write_report(ResultStore(store.out_dir).out_dir)
    assert (store.out_dir / "report.md").read_text(encoding="utf-8") == first


def test_empty_store(tmp_path):
    written = write_report(tmp_path / "empty")
    md = written["report.md"].read_text(encoding="utf-8")
    assert "No results yet." in md and "not recorded" in md
    assert "No results yet." in written["report.html"].read_text(encoding="utf-8")
    assert not any(k.startswith("figures/") for k in written)


def test_partial_rows_do_not_crash(tmp_path):
    store = ResultStore(tmp_path)
    store.add({"cell_id": "x1", "case": "stretch3", "study": "long"})
    store.add({"cell_id": "x2", "study": "convergence"})
    store.add({"cell_id": "x3", "case": "stretch3", "study": "sweep-u0", "status": "failed",
               "reason": "newton did not converge"})
    md = write_report(tmp_path)["report.md"].read_text(encoding="utf-8")
    assert "Study `sweep-u0`" in md and "newton did not converge" in md


def test_fmt_value():
    assert fmt_value(None) == "—" and fmt_value(math.nan) == "—" and fmt_value(np.nan) == "—"
    assert fmt_value(0.000123456) == "0.000123" and fmt_value(1234.5678) == "1.23e+03"
    assert fmt_value(np.float64(1000.0)) == "1000" and fmt_value(np.int64(7)) == "7"
    assert fmt_value(math.inf) == "inf" and fmt_value("ok") == "ok" and fmt_value(True) == "True"


def test_markdown_table_escapes_pipes():
    text = markdown_table(pd.DataFrame({"a": [1.23456, None], "b": ["x|y", "z"]}))
    assert text.splitlines() == ["| a | b |", "|---|---|", "| 1.23 | x\\|y |", "| — | z |"]


def test_report_module_import_stays_light():
    code = "import sys, vibench._report; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_timing_section_keeps_compile_and_run_apart(store):
    md = write_report(store.out_dir)["report.md"].read_text(encoding="utf-8")
    timing = md.split("## Timing")[1].split("\n## ")[0]
    assert "| study | timing | cells | compile_time_s | wall_time_s |" in timing
    assert "| long | False | 3 | 3 | 0.4 |" in timing and "| convergence | True | 6 |" in timing


def test_figures_no_longer_drawn_are_removed(store):
    write_report(store.out_dir)
    stale = store.out_dir / "figures" / "gone.png"
    stale.write_bytes(b"x")
    write_report(store.out_dir)
    assert not stale.exists()


def test_names_in_table_cells_render_as_code_in_html(tmp_path):
    from vibench import _report as rp

    page = rp.to_html([rp.Table(pd.DataFrame({"scheme": ["`spacetime-vi` <= 0.1 s"]}))],
                      tmp_path)
    assert "<code>spacetime-vi</code> &lt;= 0.1 s" in page and "`" not in page


def test_render_draws_every_job_in_forked_processes_and_raises_a_failure(tmp_path):
    def job(k):
        def draw():
            (tmp_path / f"{k}.txt").write_text(str(os.getpid()))
            return k % 2 == 0
        return draw

    assert render([job(k) for k in range(5)], width=2) == [True, False, True, False, True]
    pids = {int((tmp_path / f"{k}.txt").read_text()) for k in range(5)}
    if "fork" in multiprocessing.get_all_start_methods():
        assert os.getpid() not in pids  # drawn by the children, not in this process
    assert render([job(7)], width=2) == [False]  # one job: drawn here
    assert int((tmp_path / "7.txt").read_text()) == os.getpid()

    def broken():
        raise ValueError("no data to draw")

    with pytest.raises(ValueError, match="no data to draw"):
        render([broken, job(0)], width=2)
