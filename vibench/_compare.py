"""``vibench compare OLD NEW``: conservation and accuracy regressions between two stores.

Cells are matched by ``cell_id`` (their configuration, not the code that made
them).  A matched cell degrades when

- its status was ok and is not;
- an exact invariant (momentum maps, volume, rotation drift) rose above both
  ``INVARIANT_FACTOR`` times its old value and ``INVARIANT_FLOOR`` (round-off
  moves a 1e-14 error by a few times; a broken conservation law by orders of
  magnitude);
- an error (energy, energy balance, energy drift, error against the
  reference) rose above both ``ERROR_FACTOR`` times its old value and
  ``ERROR_FLOOR``;
- its critical speed (``case_u_critical``) moved by more than ``U_CRITICAL_REL``;

and a (study, case, scheme) ladder of fixed steps degrades when its observed
order (least-squares slope over the rungs both stores hold) dropped by more
than ``ORDER_DROP``.  Cells in one store only are listed, not judged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from vibench._interfaces import BadInput
from vibench._metrics import windowed_order
from vibench._results import ResultStore

INVARIANTS = ("momentum_error", "angular_momentum_error", "fluid_momentum_error",
              "volume_error", "rotation_drift")
INVARIANT_FACTOR, INVARIANT_FLOOR = 10.0, 1e-12
ERRORS = ("energy_error", "energy_balance_error", "energy_drift", "error_vs_reference",
          "position_error", "rotation_error")
ERROR_FACTOR, ERROR_FLOOR = 2.0, 1e-10
U_CRITICAL_REL = 1e-6
ORDER_DROP = 0.3
COLUMNS = ["study", "case", "scheme", "cell_id", "metric", "old", "new", "verdict"]


@dataclass
class Comparison:
    findings: pd.DataFrame  # every judged value (COLUMNS)
    only_old: list[str]
    only_new: list[str]
    matched: int

    @property
    def degraded(self) -> pd.DataFrame:
        return self.findings[self.findings["verdict"] == "degraded"]

    @property
    def ok(self) -> bool:
        return self.degraded.empty


def _num(v) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return math.nan
    return x


def _rose(old: float, new: float, factor: float, floor: float) -> bool:
    """``new`` above both ``factor`` times ``old`` and ``floor`` (or no longer finite)."""
    return math.isfinite(old) and (not math.isfinite(new)
                                   or abs(new) > max(factor * abs(old), floor))


def _load(path: Path) -> pd.DataFrame:
    store = ResultStore(path)
    if not store.rows_path.is_file():
        raise BadInput(f"{path} holds no stored results (expected {store.rows_path})")
    return store.table().set_index("cell_id", drop=False)


def compare(old_dir: str | Path, new_dir: str | Path) -> Comparison:
    old, new = _load(Path(old_dir)), _load(Path(new_dir))
    common = old.index.intersection(new.index)
    out = []
    for cid in common:
        a, b = old.loc[cid], new.loc[cid]
        tag = {"study": a.get("study"), "case": a.get("case"), "scheme": a.get("scheme"),
               "cell_id": cid}
        if a.get("status") == "ok" and b.get("status") != "ok":
            out.append(tag | {"metric": "status", "old": "ok", "new": b.get("status"),
                              "verdict": "degraded"})
            continue
        for col, factor, floor in ([(c, INVARIANT_FACTOR, INVARIANT_FLOOR) for c in INVARIANTS]
                                   + [(c, ERROR_FACTOR, ERROR_FLOOR) for c in ERRORS]):
            x, y = _num(a.get(col)), _num(b.get(col))
            if math.isfinite(x) or math.isfinite(y):
                bad = _rose(x, y, factor, floor)
                out.append(tag | {"metric": col, "old": x, "new": y,
                                  "verdict": "degraded" if bad else "ok"})
        x, y = _num(a.get("case_u_critical")), _num(b.get("case_u_critical"))
        if math.isfinite(x):
            moved = not math.isfinite(y) or abs(y - x) > U_CRITICAL_REL * abs(x)
            out.append(tag | {"metric": "case_u_critical", "old": x, "new": y,
                              "verdict": "degraded" if moved else "ok"})
    out += _orders(old.loc[common], new.loc[common])
    findings = pd.DataFrame(out, columns=COLUMNS)
    return Comparison(findings, sorted(old.index.difference(new.index)),
                      sorted(new.index.difference(old.index)), len(common))


def _orders(old: pd.DataFrame, new: pd.DataFrame) -> list[dict]:
    """Observed order per fixed-step ladder, on the rungs both stores hold."""
    if old.empty or "error_vs_reference" not in old.columns:
        return []
    fixed = old["rtol"].isna() & old["error_vs_reference"].notna()
    out = []
    for (study, case, scheme), g in old[fixed].groupby(["study", "case", "scheme"], sort=True):
        if g["dt"].nunique() < 3:
            continue
        h = new.loc[g.index]
        # the observed order over the asymptotic window (the report's and the tests' rule)
        p_old = windowed_order(g["dt"].to_numpy(float),
                               g["error_vs_reference"].to_numpy(float))[0]
        p_new = windowed_order(h["dt"].to_numpy(float),
                               pd.to_numeric(h["error_vs_reference"]).to_numpy(float))[0]
        if not np.isfinite(p_old):
            continue
        bad = not np.isfinite(p_new) or p_new < p_old - ORDER_DROP
        out.append({"study": study, "case": case, "scheme": scheme, "cell_id": None,
                    "metric": "observed_order", "old": p_old, "new": p_new,
                    "verdict": "degraded" if bad else "ok"})
    return out


def summary(result: Comparison) -> str:
    """What ``vibench compare`` prints: the degradations, then one line of totals."""
    from vibench._report import markdown_table

    lines = []
    bad = result.degraded
    if len(bad):
        lines += ["Degraded:", markdown_table(bad.drop(columns=["verdict"])), ""]
    judged = len(result.findings)
    lines.append(f"{result.matched} cells matched, {judged} values judged, {len(bad)} degraded; "
                 f"{len(result.only_old)} cells only in the old store, "
                 f"{len(result.only_new)} only in the new one.")
    lines.append(f"Thresholds: invariants above x{INVARIANT_FACTOR:g} and {INVARIANT_FLOOR:g}, "
                 f"errors above x{ERROR_FACTOR:g} and {ERROR_FLOOR:g}, u_critical "
                 f"{U_CRITICAL_REL:g} relative, observed order -{ORDER_DROP:g}.")
    return "\n".join(lines)
