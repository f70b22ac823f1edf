"""Speed benchmarks of the compiled step loops (pytest-benchmark).

Run by ``nox -s speed`` (``-m speed``; the test session leaves them out), which
saves each run under ``reports/benchmarks/`` and, with ``nox -s speed --
--compare``, compares with the previous stored run and fails on a regression
beyond the threshold stated in ``noxfile.py``.  Each benchmark times
``steps`` steps of one scheme on one case after a warm-up call, so compilation
is excluded; the ratios between schemes are read from one run's table, never
asserted against wall-clock numbers.
"""

from __future__ import annotations

import pytest

from vibench import _registry
from vibench._runner import make_case

pytestmark = pytest.mark.speed

#: the bench's ``scaling`` study times every scheme; these guard the hot loops of the
#: explicit variational step, the implicit one and the baseline against regressions
ROD = [("spacetime-vi", 32), ("spacetime-vi", 512), ("spacetime-vi-midpoint", 128),
       ("diffrax-tsit5", 32), ("diffrax-tsit5", 512)]
TUBE = ["spacetime-vi", "diffrax-tsit5"]
STEPS = 1000


def _rod_steps(nodes):
    """At least STEPS and ~0.1 s per round: a round of a few ms swings by tens of percent."""
    return max(STEPS, 200_000 // nodes)



def _bench(benchmark, scheme_name, case, dt, steps):
    scheme = _registry.scheme(scheme_name)
    traj = scheme.solve(case, dt, steps, frames=2)  # compile (cached for the timed calls)
    assert traj.status == "ok", traj.reason
    benchmark.extra_info.update(nodes=case.nodes, steps=steps, dt=dt,
                                newton_iterations=traj.stats.get("newton_iterations"))
    benchmark.pedantic(scheme.solve, args=(case, dt, steps), kwargs={"frames": 2},
                       rounds=5, warmup_rounds=1)


@pytest.mark.parametrize("scheme, nodes", ROD, ids=[f"{s}-N{n}" for s, n in ROD])
def test_free_rod_steps(benchmark, scheme, nodes):
    """free-rod-2d at dt = 1e-5 (below every explicit scheme's limit up to N = 512)."""
    _bench(benchmark, scheme, make_case("free-rod-2d", nodes, {}), 1e-5, _rod_steps(nodes))


@pytest.mark.parametrize("scheme", TUBE)
def test_cantilever_steps(benchmark, scheme):
    """The bench's cantilever setup (12 nodes, constrained labels) at dt = 1e-4."""
    case = make_case("cantilever-flutter", 12,
                     {"EA": 3e3, "GA": 3e3, "rhoI": 1e-4, "amplitude": 0.05})
    _bench(benchmark, scheme, case, 1e-4, STEPS)


def test_store_add_at_ten_thousand_cells(benchmark, tmp_path):
    """One ``ResultStore.add`` (row appended and synced) into a store of 10^4 cells."""
    import itertools
    import json

    from vibench import COLUMNS
    from vibench._provenance import environment
    from vibench._results import ResultStore, _dumps

    row = {c: 1.0 for c in COLUMNS} | {"status": "ok", "reason": None,
                                        "provenance": environment(), "params": "{}"}
    lines = [_dumps(row | {"cell_id": f"{k:016x}"}) for k in range(10_000)]
    (tmp_path / "results.jsonl").write_text("\n".join(lines) + "\n")
    store = ResultStore(tmp_path)
    assert len(store) == 10_000
    ids = itertools.count(10_000)
    benchmark.pedantic(lambda: store.add(row | {"cell_id": f"{next(ids):016x}"}), rounds=200,
                       warmup_rounds=5)
    assert len(ResultStore(tmp_path)) == 10_000 + 205
    assert json.loads((tmp_path / "results.jsonl").read_text().splitlines()[-1])["status"] == "ok"
