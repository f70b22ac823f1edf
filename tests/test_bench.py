"""The open bench: plug-in schemes enter it, code versions key its rows, executors run it."""

import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from vibench._bench import _Engine, batches, bench, make_plan, studies
from vibench._executors import SerialExecutor
from vibench._results import ResultStore
from vibench._runner import Cell, code_version

#: a scheme in a distribution of its own: a new family, explicit planar models only
THROWAWAY = '''
"""A throwaway scheme: the trapezoidal discrete Lagrangian under another name."""
from typing import ClassVar, final

from vibench.schemes._variational import VariationalScheme


@final
class Throwaway(VariationalScheme):
    name: ClassVar[str] = "throwaway-vi"
    description: ClassVar[str] = "a test plug-in (trapezoidal, 2nd order)"
    family: ClassVar[str] = "throwaway"
    temporal_order: ClassVar[int] = 2
    conserves: ClassVar[frozenset[str]] = frozenset(
        {"linear_momentum", "angular_momentum", "energy_bounded"})

    def supports(self, case):
        # planar models without constraints: the free rod and the seed's stretching tube
        return super().supports(case) and not case.model.lie and not case.model.constrained

    def discrete_lagrangian(self, model, q0, q1, v, dt, prm):
        return 0.5 * dt * (model.lagrangian(q0, v, prm) + model.lagrangian(q1, v, prm))

    def discrete_forces(self, model, q0, q1, v, dt, prm):
        return 0.5 * dt * model.force(q0, v, prm), 0.5 * dt * model.force(q1, v, prm)
'''


def _distribution(root: Path) -> Path:
    """``vbx_throwaway`` with a dist-info registering it under ``vibench.schemes``."""
    pkg = root / "vbx_throwaway"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text(THROWAWAY)
    info = root / "vbx_throwaway-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: vbx-throwaway\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[vibench.schemes]\nthrowaway-vi = vbx_throwaway:Throwaway\n")
    return root


def _vibench(args, env_path, cwd, check=True):
    env = dict(os.environ, PYTHONPATH=str(env_path))
    done = subprocess.run([sys.executable, "-m", "vibench", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=900)
    if check:
        assert done.returncode == 0, done.stdout + done.stderr
    return done


@pytest.mark.xdist_group("free-rod-2d")
def test_a_scheme_from_its_own_distribution_enters_list_conformance_and_bench(tmp_path):
    dist = _distribution(tmp_path / "site")
    listed = json.loads(_vibench(["list", "--json"], dist, tmp_path).stdout)
    assert "throwaway-vi" in listed["schemes"]
    # the public conformance suite runs on it (one case, to stay short)
    code = ("from vibench.conformance import check_scheme; "
            "print(check_scheme('throwaway-vi', cases=['free-rod-2d']))")
    env = dict(os.environ, PYTHONPATH=str(dist))
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0 and done.stdout.strip() == "[]", done.stdout + done.stderr
    # every quick study that runs a planar unconstrained case takes it, with no edit to
    # vibench (those cases only: the tubes' linear-theory cells run no scheme)
    out = tmp_path / "store"
    only = ["--case", "free-rod-2d", "--case", "stretch3"]
    _vibench(["bench", "--quick", "--scheme", "throwaway-vi", *only, "--out", str(out),
              "--no-report"], dist, tmp_path)
    table = ResultStore(out).table()
    assert set(table["scheme"].dropna()) == {"throwaway-vi"}
    assert set(table["study"]) >= {"long", "convergence", "stability", "scaling", "long-time"}
    assert (table["status"] == "ok").all(), table[["study", "reason"]]

    # edit the scheme's source: exactly its cells are recomputed, and the bench says how many
    before = table.set_index("cell_id")
    mine = before["scheme"] == "throwaway-vi"  # the linear theory's cells use no scheme
    mod = dist / "vbx_throwaway" / "__init__.py"
    mod.write_text(mod.read_text() + "\n# an edit\n")
    log = _vibench(["bench", "--quick", "--scheme", "throwaway-vi", *only, "--out", str(out),
                    "--no-report"], dist, tmp_path).stderr
    assert (f"{int(mine.sum())} stored cells were made by code that has changed since and "
            f"are recomputed: throwaway-vi {int(mine.sum())}") in log
    assert f"{int((~mine).sum())} stored, {int(mine.sum())} to run" in log
    after = ResultStore(out).table().set_index("cell_id")
    assert sorted(after.index) == sorted(before.index)  # same cells, nothing mixed in
    changed = after["code_version"] != before.loc[after.index, "code_version"]
    assert (changed == mine.loc[after.index]).all()


def test_editing_one_scheme_changes_only_its_cells_versions(tmp_path, monkeypatch):
    from vibench import _provenance

    cells = [Cell("free-rod-2d", s, nodes=4, steps=10) for s in
             ("spacetime-vi", "symplectic-euler", "diffrax-tsit5")]
    old = [code_version(c) for c in cells]
    source = _provenance._source_hash
    target = "vibench.schemes.symplectic_euler"
    monkeypatch.setattr(_provenance, "_source_hash",
                        lambda name: source(name) + ("edited" if name == target else ""))
    new = [code_version(c) for c in cells]
    assert [a != b for a, b in zip(old, new, strict=True)] == [False, True, False]
    # the engine is in every cell's version; the report and the studies in none
    from vibench import _registry

    mods = _provenance.modules_of(_registry.get("scheme", "spacetime-vi"),
                                  _registry.get("case", "free-rod-2d"))
    assert "vibench._runner" in mods and "vibench.schemes.spacetime_vi" in mods
    assert not any(m.startswith(("vibench._report", "vibench.studies")) for m in mods)


def test_the_plan_takes_schemes_by_capability_not_by_name():
    plan = make_plan(quick=False)
    every = {s.name for s in plan.supporting("free-rod-2d")}
    cells = [c for st in studies(["long"]) for c in st.cells(plan) if c.case == "free-rod-2d"]
    assert {c.scheme for c in cells} == every
    # a declared step budget shortens the implicit baseline's long rod run
    from vibench import _registry

    kv = [c for c in cells if c.scheme == "diffrax-kvaerno5"]
    case = plan.case("free-rod-2d", kv[0].nodes)
    budget = _registry.scheme("diffrax-kvaerno5").step_budget(case)
    assert budget < case.default_steps and kv[0].steps == budget
    # the quick grid takes each family's representatives on the costly cases
    quick = make_plan(quick=True)
    taken = {s.name for s in quick.take("cantilever-flutter", 6)}
    assert taken == {"spacetime-vi", "diffrax-tsit5"}


def test_batches_group_cells_that_share_an_executable():
    cells = [Cell("free-rod-2d", "spacetime-vi", nodes=8, dt=1 / k, steps=k, study="a")
             for k in (10, 20)] + [Cell("free-rod-2d", "spacetime-vi", nodes=16, steps=10),
                                   Cell("stretch3", "spacetime-vi", steps=5, study="b")]
    groups = batches(cells)
    assert sorted(len(b) for b in groups) == [1, 1, 2]
    assert {c.nodes for c in groups[0]} == {16} or len(groups[0]) == 2


def test_batches_start_the_linear_theory_and_references_before_the_costliest_runs():
    runs = [Cell("free-rod-2d", "spacetime-vi", nodes=64, dt=1e-5, steps=10**6, study="a")]
    scan = Cell("garden-hose-3d", None, nodes=8, task="extrapolate", study="verification")
    reference = Cell("free-rod-2d", "diffrax-dopri8", nodes=8, dt=0.5, steps=1,
                     task="reference", study="t")
    groups = batches(runs + [scan, reference])
    assert [b[0].task for b in groups] == ["extrapolate", "reference", "run"]


@pytest.mark.xdist_group("stretch3")
def test_a_warm_run_compiles_the_timed_runs_executable_and_stores_no_row(tmp_path,
                                                                         monkeypatch):
    from vibench import _bench
    from vibench._runner import run_cell

    monkeypatch.setenv("VIBENCH_JAX_CACHE", str(tmp_path))  # a cache (unless JAX's is set)
    plan = make_plan(False)
    # 37 steps: frames (38) no other test uses, so nothing has compiled this executable
    timed = [Cell("stretch3", "spacetime-vi", steps=37, dt=d, study="t") for d in (1e-4, 2e-4)]
    adaptive = Cell("stretch3", "diffrax-tsit5", steps=37, rtol=1e-6, atol=1e-6, study="t")
    warm_cells = _bench._warm_cells(timed + [adaptive], plan)
    # one per executable (the dt is traced), one step each, marked so no row is stored
    assert [(c.scheme, c.steps, c.frames, c.task) for c in warm_cells] == [
        ("spacetime-vi", 1, 38, "warm"), ("diffrax-tsit5", 1, 38, "warm")]
    warm, _ = run_cell(warm_cells[0])
    assert warm["status"] == "ok" and warm["compile_time_s"] > 0.0
    row, _ = run_cell(timed[0])
    assert row["compile_time_s"] == 0.0  # the warm run's executable
    store = ResultStore(tmp_path / "store")
    engine = _Engine(store, SerialExecutor(), set(), code_version, 1, log=lambda _: None)
    engine.run(warm_cells[:1], [], 1)
    assert len(store.table()) == 0 and engine.tally.ran == 0
    # no persistent cache to carry the executables to the timed run: no warm runs
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.setenv("VIBENCH_JAX_CACHE", "off")
    assert _bench._warm_cells(timed, plan) == []


def test_a_timing_search_warms_the_executables_of_its_first_round(tmp_path, monkeypatch):
    from vibench import _bench

    monkeypatch.setenv("VIBENCH_JAX_CACHE", str(tmp_path))  # a cache (unless JAX's is set)

    asked, closed = Cell("stretch3", "diffrax-tsit5", steps=37, rtol=1e-3, atol=1e-3), []

    class Searching:
        def searches(self, plan):
            def search():
                try:
                    rows = yield [asked]
                    raise AssertionError(f"a second round was asked for: {rows}")
                finally:
                    closed.append(True)

            def empty():
                return
                yield

            return [search(), empty()]

    plan = make_plan(False)
    assert _bench._first_rounds([Searching()], plan) == [asked] and closed == [True]
    (warm,) = _bench._warm_cells(_bench._first_rounds([Searching()], plan), plan)
    assert (warm.scheme, warm.task, warm.steps, warm.rtol) == ("diffrax-tsit5", "warm", 1, 1e-3)


@pytest.mark.xdist_group("stretch3")
def test_a_task_run_twice_stores_its_cells_once(tmp_path):
    store = ResultStore(tmp_path)
    cell = Cell("stretch3", "spacetime-vi", steps=20, study="long")
    engine = _Engine(store, SerialExecutor(), set(), code_version, 2, log=lambda _: None)
    engine.run([cell, cell], [], 1)
    assert engine.tally.ran == 1 and engine.tally.skipped_duplicates == 1
    assert len(store.table()) == 1


@pytest.mark.xdist_group("stretch3")
def test_a_failing_batch_becomes_failed_rows_and_the_search_goes_on(tmp_path):
    class Broken(SerialExecutor):
        def submit(self, payload, tag=None):
            h = super().submit(payload, tag)
            h.result, h.error = None, RuntimeError("worker lost")
            return h

    store = ResultStore(tmp_path)

    def search():
        (row,) = yield [Cell("stretch3", "spacetime-vi", steps=10, study="s")]
        assert row["status"] == "failed" and "worker lost" in row["reason"]
        yield [Cell("stretch3", "spacetime-vi", steps=20, study="s")]

    engine = _Engine(store, Broken(), set(), code_version, 2, log=lambda _: None)
    engine.run([], [search()], 1)
    assert len(store.table()) == 2 and (store.table()["status"] == "failed").all()


@pytest.mark.xdist_group("stretch3")
def test_a_pool_worker_over_its_memory_bound_is_replaced_and_a_dead_one_resubmitted(
        tmp_path, monkeypatch):
    from vibench._executors import PoolExecutor

    # three batches (a batch is the cells that share an executable)
    cells = [Cell("stretch3", s, steps=20, study="s")
             for s in ("spacetime-vi", "spacetime-vi-midpoint", "symplectic-euler")]
    serial = ResultStore(tmp_path / "serial")
    _Engine(serial, SerialExecutor(), set(), code_version, 3, log=lambda _: None).run(
        cells, [], 1)
    # every worker is over a 1 MB bound after its first batch: each batch gets a new process
    monkeypatch.setenv("VIBENCH_WORKER_MEMORY_MB", "1")
    store = ResultStore(tmp_path / "pool")
    with PoolExecutor(1) as executor:
        engine = _Engine(store, executor, set(), code_version, 3, log=lambda _: None)
        engine.run(cells, [], 1)
        assert executor._fresh == {0}  # replaced after its last batch, nothing sent since
    assert len(engine.tally.worker_peak_mb) == 3 and engine.tally.recycles == 3
    assert engine.tally.releases == 0  # a pool worker is replaced, never left to drop
    timing = ["wall_time_s", "compile_time_s", "provenance"]
    a = serial.table().set_index("cell_id").sort_index().drop(columns=timing)
    b = store.table().set_index("cell_id").sort_index().drop(columns=timing)
    pd.testing.assert_frame_equal(a, b, check_dtype=False)

    # a worker killed mid-batch: its slot gets a new process and the batch runs again
    monkeypatch.delenv("VIBENCH_WORKER_MEMORY_MB")
    with PoolExecutor(1) as executor:
        pid = executor._slots[0].submit(os.getpid).result()
        h = executor.submit(json.dumps([cells[0].config()]))
        os.kill(pid, signal.SIGKILL)
        while not executor.wait([h], timeout=60):
            pass
        assert h.error is None and h.tries == 2
    (res,) = json.loads(h.result)
    assert res["row"]["status"] == "ok" and res["worker"]["pid"] != pid


def test_bad_study_scheme_or_case_is_bad_input_naming_the_allowed(tmp_path, capsys):
    from vibench.cli import main

    for flag, value, allowed in (("--study", "nope", "long"), ("--scheme", "nope", "spacetime-vi"),
                                 ("--case", "nope", "free-rod-2d")):
        assert main(["bench", flag, value, "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err
        assert "nope" in err and allowed in err
    assert not (tmp_path / "x").exists()


@pytest.mark.xdist_group("stretch3")
def test_a_subset_run_adds_rows_and_a_report_rebuilds_byte_for_byte(tmp_path):
    out = tmp_path / "store"
    assert bench(out, study_names=["stability"], schemes=["spacetime-vi"], quick=True,
                 log=lambda _: None) == 0
    n = len(ResultStore(out).table())
    assert bench(out, study_names=["stability"], schemes=["symplectic-euler"], quick=True,
                 log=lambda _: None) == 0
    table = ResultStore(out).table()
    assert len(table) == 2 * n and set(table["scheme"]) == {"spacetime-vi", "symplectic-euler"}
    # every row says which code made it
    assert table["code_version"].notna().all() and table["provenance"].notna().all()
    first = (out / "report.md").read_bytes()
    copy = tmp_path / "copy"
    copy.mkdir()
    for name in ("results.jsonl", "provenance.json"):
        (copy / name).write_bytes((out / name).read_bytes())
    from vibench.cli import main

    assert main(["report", str(copy)]) == 0
    assert (copy / "report.md").read_bytes() == first


@pytest.mark.xdist_group("stretch3")
def test_run_with_out_appends_to_a_store_and_never_replaces_it(tmp_path, capsys):
    from vibench.cli import main

    out = tmp_path / "store"
    for u0 in ("0.1", "0.2"):
        assert main(["run", "--case", "stretch3", "--scheme", "spacetime-vi", "--steps", "50",
                     "--set", f"u0={u0}", "--out", str(out)]) == 0
    table = ResultStore(out).table()
    assert len(table) == 2 and table["code_version"].notna().all()


def test_nothing_top_level_is_installed_and_a_local_cases_py_is_harmless(tmp_path):
    (tmp_path / "cases.py").write_text("raise RuntimeError('a user module named cases')\n")
    (tmp_path / "schemes.py").write_text("raise RuntimeError('a user module named schemes')\n")
    code = ("import importlib.util, sys; sys.path.remove('') if '' in sys.path else None;"
            "print(importlib.util.find_spec('schemes'), importlib.util.find_spec('cases'))")
    done = subprocess.run([sys.executable, "-I", "-c", code], capture_output=True, text=True,
                          cwd=tmp_path)
    assert done.stdout.strip() == "None None", done.stdout + done.stderr
    done = subprocess.run([sys.executable, "-m", "vibench", "list", "--json"], cwd=tmp_path,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert len(json.loads(done.stdout)["cases"]) >= 8


def test_the_persistent_compilation_cache_stores_and_serves_executables(tmp_path):
    # the bench's workers, the gate and a second run share compiled code only if
    # JAX can write and read the cache (its bounded cache needs a file lock)
    code = ("import vibench._jax, jax, jax.numpy as jnp;"
            "print(float(jax.jit(lambda x: jnp.sin(x) * 3.0)(1.0)))")
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env["VIBENCH_JAX_CACHE"] = str(tmp_path / "cache")
    # a function this small compiles below vibench's threshold: cache it all the same
    env["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] = "0"
    for _ in range(2):
        done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              env=env)
        assert done.returncode == 0, done.stderr
        assert "compilation cache" not in done.stderr, done.stderr
    assert any((tmp_path / "cache").iterdir())


def test_dask_executor_gives_the_serial_rows_and_survives_a_killed_worker(tmp_path):
    distributed = pytest.importorskip("distributed")
    from vibench._executors import DaskExecutor

    args = dict(study_names=["stability"], schemes=["spacetime-vi", "diffrax-tsit5"],
                quick=True, report=False)
    assert bench(tmp_path / "serial", log=lambda _: None, **args) == 0
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        killed = []

        def log(line):  # once the first row is stored, kill a worker that is mid-batch
            if line.startswith("[1/") and not killed:
                busy = [w for w, tasks in client.processing().items() if tasks]
                if busy:
                    pid = client.run(os.getpid, workers=busy[:1])[busy[0]]
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)

        executor = DaskExecutor(cluster.scheduler_address)
        assert bench(tmp_path / "dask", executor=executor, log=log, **args) == 0
    assert killed, "no batch was in flight when the first row arrived"
    timing = {"wall_time_s", "compile_time_s", "provenance"}
    a = ResultStore(tmp_path / "serial").table().set_index("cell_id").sort_index()
    b = ResultStore(tmp_path / "dask").table().set_index("cell_id").sort_index()
    assert list(a.index) == list(b.index)  # every cell once: none lost, none doubled
    cols = [c for c in a.columns if c not in timing]
    pd.testing.assert_frame_equal(a[cols], b[cols], check_dtype=False)
    assert not list((tmp_path / "dask").glob("**/.tmp*"))


def test_the_full_grid_adds_the_baselines_to_the_horizons(monkeypatch):
    from vibench.studies import horizon

    monkeypatch.setattr(horizon, "ring_period", lambda nodes: 0.07)
    (study,) = studies(["horizon"])
    first = {}
    for grid in ("default", "full"):
        cells = []
        for search in study.searches(make_plan(full=grid == "full")):
            cells += next(search)
            search.close()
        first[grid] = cells
    plan = make_plan()
    symplectic = {s.name for s in plan.schemes.values() if s.symplectic}
    assert {c.scheme for c in first["default"]} <= symplectic
    assert {c.case for c in first["default"]} == {"supported-pipe"}  # the ring: full grid
    assert {c.case for c in first["full"]} == {"supported-pipe", "fluid-ring",
                                                "cantilever-flutter"}
    assert {c.scheme for c in first["full"]} - symplectic  # the baselines
    ring = [c for c in first["full"] if c.case == "fluid-ring"]
    assert ring and all(c.steps == math.ceil(100 * 0.07 / c.dt) for c in ring)
    # each search starts at the largest step of its ladder
    assert {c.dt for c in first["default"]} == {horizon.DTS[0]}


def test_quick_grid_plans_every_study():
    plan = make_plan(quick=True)
    planned = {st.name for st in studies() if st.cells(plan) or st.searches(plan)}
    assert planned >= {"critical-speed", "long", "spatial", "convergence", "stability",
                       "flutter", "dt-limit", "section", "scaling", "long-time"}


@pytest.mark.parametrize("grid", ["quick", "default", "full"])
def test_every_planned_cell_is_valid_input_for_its_case(grid, monkeypatch):
    # the cells known up front and the first of every search, on every grid
    from vibench._runner import make_case
    from vibench.studies import horizon

    # the ring's period is a linearization of its own (5 s): its value is not what is tested
    monkeypatch.setattr(horizon, "ring_period", lambda nodes: 0.07)
    plan = make_plan(quick=grid == "quick", full=grid == "full")
    for st in studies():
        cells = list(st.cells(plan))
        for search in st.searches(plan):
            cells += next(search)
            search.close()
        for c in cells:
            make_case(c.case, c.nodes, dict(c.params))  # BadInput on a foreign parameter


@pytest.mark.xdist_group("stretch3")
def test_a_failing_case_evaluation_or_reference_is_a_failed_row(monkeypatch):
    from vibench import _registry
    from vibench import _runner as runner

    cls = _registry.get("case", "stretch3")

    def broken(self, traj):
        raise ValueError("no theory here")

    monkeypatch.setattr(cls, "evaluate", broken)
    row, _ = runner.run_cell(Cell("stretch3", "spacetime-vi", steps=20))
    assert row["status"] == "failed" and "case evaluation" in row["reason"]
    assert "no theory here" in row["reason"]
    monkeypatch.undo()

    def no_reference(case, t_final):
        raise RuntimeError("reference run failed: diverged")

    monkeypatch.setattr(runner, "reference_solution", no_reference)
    row, _ = runner.run_cell(Cell("stretch3", "spacetime-vi", steps=20, reference=True))
    assert row["status"] == "failed" and row["reason"].startswith("reference:")


@pytest.mark.xdist_group("stretch3")
def test_a_long_wait_logs_what_is_still_running(tmp_path):
    class Slow(SerialExecutor):
        waited = 0

        def wait(self, handles, timeout=None):
            self.waited += 1
            return [] if self.waited == 1 else super().wait(handles, timeout)

    lines: list[str] = []
    store = ResultStore(tmp_path)
    engine = _Engine(store, Slow(), set(), code_version, 1, log=lines.append)
    engine.run([Cell("stretch3", "spacetime-vi", steps=20, study="long")], [], 1)
    assert any("still running" in line and "long/stretch3/spacetime-vi" in line
               for line in lines), lines
    assert engine.tally.statuses == {"ok": 1}


def test_a_subset_run_keeps_the_whole_runs_bench_record_and_adds_its_own():
    from vibench._bench import _run_record

    whole = {"parallel_s": 900.0, "timing_s": 300.0}
    first = _run_record({}, whole, True, "default", {})
    assert first == {"grid": "default", "bench": whole}
    part = {"parallel_s": 0.0, "timing_s": 25.0}
    second = _run_record(first, part, False, "default",
                         {"studies": ["scene-cost"], "schemes": None, "cases": None,
                          "cells_run": 9})
    assert second["bench"] == whole
    assert second["subset_runs"] == [{"studies": ["scene-cost"], "cells_run": 9, **part}]
    third = _run_record(second, part, False, "default",
                        {"studies": None, "schemes": ["spacetime-vi"], "cases": None,
                         "cells_run": 3})
    assert len(third["subset_runs"]) == 2 and third["bench"] == whole
    # a run that ran nothing (a fresh clone of a current store) changes nothing
    assert _run_record(third, part, False, "default", {"cells_run": 0}) == third
    # a complete run (the whole grid, nothing stored) starts the record again; so does a
    # run of another grid
    assert _run_record(third, part, True, "default", {}) == {"grid": "default", "bench": part}
    assert _run_record(third, part, False, "quick", {"cells_run": 1}) == {
        "grid": "quick", "bench": part}
