"""The comparison report, rebuilt from a result store alone (nothing is re-run).

The report is first assembled as a list of blocks (headings, paragraphs, tables,
figures); the Markdown and the HTML page are two renderings of the same blocks,
so they cannot drift apart.  matplotlib is imported only when figures are built,
so importing this module stays light.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
import warnings
from dataclasses import dataclass
from numbers import Integral, Real
from pathlib import Path
from typing import Any

import pandas as pd

from vibench._results import ResultStore, atomic_write_text

DASH = "—"
TIMING_NOTE = (
    "Wall time: minimum over `repeats` runs after compilation; compile time "
    "(tracing + compilation of the first call) is reported separately as `compile_time_s`."
)
LONG_COLUMNS = [
    "scheme", "dt", "steps", "status", "wall_time_s", "compile_time_s", "energy_error",
    "energy_drift", "momentum_error", "angular_momentum_error", "volume_error",
    "newton_iterations",
]
CONVERGENCE_COLUMNS = [
    "scheme", "nodes", "dt", "rtol", "status", "error_vs_reference", "wall_time_s", "num_steps",
]
STUDY_ORDER = {"long": 0, "spatial": 0, "convergence": 1, "stability": 2, "flutter": 3,
               "whirl": 3, "section": 4, "dt-limit": 4, "scaling": 5, "long-time": 6}
FAILURE_COLUMNS = ["study", "scheme", "nodes", "dt", "steps", "status", "reason", "failed_step"]
TUBE_CASES = ("cantilever-flutter", "supported-pipe", "collapsible-tube")
APPARENT_COLUMNS = ["scheme", "dt", "u_app", "u_critical", "rel_shift", "sign_ok", "note"]
#: u_cf(beta) of the clamped-free pipe from the literature (columns beta,u_cf,omega_cf,source)
REFERENCE_PATH = (Path(__file__).resolve().parents[2] / "shared" / "reference"
                  / "cantilever_flutter.csv")
BETA_MATCH = 1e-9  # a computed beta stands for a reference beta within this distance
#: the scaling table's cost ratios are to this scheme's time per step at this node count
SCALING_REF_SCHEME, SCALING_REF_NODES = "diffrax-tsit5", 128
SCALING_NOTE = (
    "Compile time is excluded from the per-step times (its mean is the last column), and "
    "all times come from one run of the bench on one machine (see Provenance), so they "
    "compare schemes with one another, not with other machines."
)
#: the long-time study's accuracy target on the energy measure
ENERGY_TARGET = 1e-4
VARIATIONAL_PREFIXES = ("spacetime-vi", "symplectic-euler")
DIFFRAX_PREFIX = "diffrax-"
#: peer codes (as in ``vibench._bench.PEERS``, not imported: that module pulls in JAX)
PEERS = ("pyelastica-verlet",)
#: cases that exchange energy with the flow: their energy measure is the balance
OPEN_CASES = ("cantilever-flutter",)
PEER_ENERGY_NOTE = (
    "The energy of `{peer}` is that of its own discretization (PyElastica's rod energy, "
    "not the model's; see the docstring of `schemes/pyelastica_verlet.py`), so its energy "
    "error measures its semi-discrete model as much as its time stepper."
)


@dataclass(frozen=True)
class Heading:
    text: str
    level: int = 2


@dataclass(frozen=True)
class Para:
    text: str


@dataclass(frozen=True)
class Table:
    frame: pd.DataFrame  # raw values; formatted when rendered


@dataclass(frozen=True)
class Image:
    name: str  # file stem under figures/
    caption: str
    figure: Any  # matplotlib Figure, saved by write_report


# --- formatting ---------------------------------------------------------------------


def fmt_value(value: Any) -> str:
    """Three significant digits for floats, a dash for None/NaN, integers in full."""
    if value is None or value is pd.NA or value is pd.NaT:
        return DASH
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, Integral):
        return str(int(value))
    if isinstance(value, Real):
        v = float(value)
        if math.isnan(v):
            return DASH
        # Counts stored as floats (NaN forces float columns) read better in full.
        if v.is_integer() and abs(v) < 1e15:
            return str(int(v))
        return f"{v:.3g}"
    return str(value)


def format_frame(df: pd.DataFrame) -> pd.DataFrame:
    return df.astype(object).map(fmt_value) if len(df.columns) else df


def markdown_table(df: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table (no dependency on 'tabulate')."""
    def cell(text: Any) -> str:
        return str(text).replace("|", "\\|").replace("\n", " ")

    cells = format_frame(df)
    lines = ["| " + " | ".join(cell(c) for c in df.columns) + " |",
             "|" + "|".join("---" for _ in df.columns) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in cells.itertuples(False)]
    return "\n".join(lines)


def _inline_code_html(text: str) -> str:
    return re.sub(r"`([^`]+)`", r"<code>\1</code>", html.escape(text))


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(text)).strip("_") or "case"


# --- data selection --------------------------------------------------------------------


def _present(df: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
    return df[[c for c in columns if c in df.columns]]


def _labels(rows: pd.DataFrame) -> pd.Series:
    """Legend label per row: the scheme, plus dt and nodes where a scheme has several rows."""
    repeated = rows["scheme"].duplicated(keep=False)
    extra = rows.apply(lambda r: f" (dt={fmt_value(r['dt'])}, N={fmt_value(r['nodes'])})", axis=1)
    return rows["scheme"].astype(str) + extra.where(repeated, "")


def history_frame(store: ResultStore, rows: pd.DataFrame) -> pd.DataFrame:
    """Long frame of the rows' histories, each tagged with its row's scheme label."""
    if rows.empty:
        return pd.DataFrame(columns=["scheme", "t"])
    labels = _labels(rows)
    found = store.histories(rows["cell_id"].dropna())
    frames = [found[cid].assign(scheme=label)
              for cid, label in zip(rows["cell_id"], labels, strict=True) if cid in found]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=["scheme", "t"])


def _has_values(df: pd.DataFrame, col: str) -> bool:
    return col in df.columns and pd.to_numeric(df[col], errors="coerce").notna().any()


def _floats(df: pd.DataFrame, col: str) -> pd.Series:
    """Column as floats; a missing column reads as all-NaN."""
    if col not in df.columns:
        return pd.Series(math.nan, index=df.index, dtype=float)
    return pd.to_numeric(df[col], errors="coerce").astype(float)


def _param(params: Any, key: str) -> float:
    """One number from a row's ``params`` (a JSON string or a dict); NaN when absent."""
    if isinstance(params, str):
        try:
            params = json.loads(params)
        except ValueError:
            return math.nan
    try:
        return float(params[key]) if isinstance(params, dict) else math.nan
    except (KeyError, TypeError, ValueError):
        return math.nan


def flow_speed(rows: pd.DataFrame) -> pd.Series:
    """The flow speed u of each row: from ``params``, else from the ``case_u`` column."""
    u = pd.Series([_param(p, "u") for p in rows.get("params", [None] * len(rows))],
                  index=rows.index, dtype=float)
    return u.fillna(_floats(rows, "case_u"))


def _status(value: Any) -> str:
    return value if isinstance(value, str) else "no status"


def _crossing(scheme: str, dt: float, g: pd.DataFrame) -> dict:
    """The apparent critical speed of one (scheme, dt) from its lowest and highest u."""
    crit = g["u_critical"].dropna()
    row = {"scheme": scheme, "dt": dt, "u_app": math.nan,
           "u_critical": crit.iloc[0] if len(crit) else math.nan, "rel_shift": math.nan,
           "sign_ok": None, "note": ""}
    g = g.sort_values("u", kind="stable")
    bad = [f"u={fmt_value(u)}: {_status(st)}" for u, st in zip(g["u"], g["status"], strict=True)
           if st != "ok"]
    if bad:
        return row | {"note": "; ".join(bad)}
    g = g[g["u"].notna()]
    if g["u"].nunique() < 2:
        return row | {"note": "needs runs at two flow speeds"}
    lo, hi = g.iloc[0], g.iloc[-1]
    (u1, s1), (u2, s2) = (lo["u"], lo["s"]), (hi["u"], hi["s"])
    if not (math.isfinite(s1) and math.isfinite(s2)):
        return row | {"note": "growth rate not measured"}
    row["sign_ok"] = bool(s1 < 0 < s2)
    if s1 == s2:
        return row | {"note": "equal growth rates"}
    th1, th2, u_c = lo.get("th", math.nan), hi.get("th", math.nan), row["u_critical"]
    if all(math.isfinite(x) for x in (th1, th2, u_c)) and th1 != th2:
        # the scheme's growth-rate error at u_c moves the crossing by -error / slope
        # (first order; the theory's own curvature in u cancels)
        error = (s1 - th1) + ((s2 - th2) - (s1 - th1)) * (u_c - u1) / (u2 - u1)
        row["u_app"] = u_c - error * (u2 - u1) / (th2 - th1)
    else:
        row["u_app"] = u1 - s1 * (u2 - u1) / (s2 - s1)
    if math.isfinite(row["u_critical"]) and row["u_critical"] != 0:
        row["rel_shift"] = row["u_app"] / row["u_critical"] - 1
    return row


def apparent_critical_speed(rows: pd.DataFrame) -> pd.DataFrame:
    """Apparent critical speed per (scheme, dt): the zero in u of the measured growth rate.

    With the theory's growth rates at both speeds (``case_growth_rate_theory``): the
    crossing ``u_critical`` moved by the scheme's growth-rate error, interpolated to
    ``u_critical``, over the theory's slope in u.  Without them: linear interpolation
    between the lowest (u1) and highest (u2) flow speed run with that scheme and dt,
    ``u_app = u1 - s1 (u2 - u1) / (s2 - s1)`` (which also carries the curvature of
    the growth rate in u).  ``rel_shift`` is
    ``u_app / u_critical - 1`` against the linear theory, ``sign_ok`` whether the
    measured growth is negative at u1 and positive at u2.  A pair with a run that is
    not ok keeps its row, with u_app NaN and the status in ``note``.
    """
    if rows.empty or "scheme" not in rows.columns:
        return pd.DataFrame(columns=APPARENT_COLUMNS)
    pts = pd.DataFrame({
        "scheme": rows["scheme"].astype(str), "dt": _floats(rows, "dt"), "u": flow_speed(rows),
        "s": _floats(rows, "case_growth_rate_measured"),
        "th": _floats(rows, "case_growth_rate_theory"),
        "u_critical": _floats(rows, "case_u_critical"),
        "status": rows["status"] if "status" in rows.columns else None,
    }, index=rows.index)
    out = [_crossing(scheme, dt, g)
           for (scheme, dt), g in pts.groupby(["scheme", "dt"], sort=True, dropna=False)]
    return pd.DataFrame(out, columns=APPARENT_COLUMNS)


def growth_rate_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Theory against measured growth rate per run; sign ok: both have the same sign."""
    out = pd.DataFrame({
        "scheme": rows["scheme"] if "scheme" in rows.columns else None,
        "dt": _floats(rows, "dt"), "u": flow_speed(rows),
        "theory": _floats(rows, "case_growth_rate_theory"),
        "measured": _floats(rows, "case_growth_rate_measured"),
        "status": rows["status"] if "status" in rows.columns else None,
    }, index=rows.index)
    both = out["theory"].notna() & out["measured"].notna()
    same = pd.Series(out["theory"].to_numpy() * out["measured"].to_numpy() > 0, index=out.index)
    out["sign ok"] = same.astype(object).where(both, None)
    return out.sort_values(["scheme", "dt", "u"], kind="stable").reset_index(drop=True)


def largest_stable_table(rows: pd.DataFrame) -> pd.DataFrame:
    """Largest stable dt per scheme (rows) and node count (columns ``N=<nodes>``)."""
    from vibench._plotting import largest_stable_dt

    best = largest_stable_dt(rows)
    if best.empty:
        return pd.DataFrame(columns=["scheme"])
    wide = best.pivot(index="scheme", columns="nodes", values="dt")
    wide.columns = [f"N={fmt_value(n)}" for n in wide.columns]
    return wide.reset_index()


def _read_csv(path: Path) -> pd.DataFrame | None:
    """A CSV table, or None when it is absent or unreadable (with a warning)."""
    if not path.is_file():
        return None
    try:
        return pd.read_csv(path)
    except (OSError, ValueError, pd.errors.ParserError) as err:
        warnings.warn(f"ignoring unreadable table {path}: {err}", stacklevel=2)
        return None


def _at_beta(curve: pd.DataFrame, beta: float) -> pd.Series | None:
    """The computed row at ``beta`` (nearest, within BETA_MATCH), else None."""
    if curve.empty or not math.isfinite(beta):
        return None
    dist = (curve["beta"] - beta).abs()
    return curve.loc[dist.idxmin()] if dist.min() <= BETA_MATCH else None


def _rel(computed: float, reference: float) -> float:
    if not math.isfinite(reference) or reference == 0:
        return math.nan
    return (computed - reference) / reference


def critical_speed_table(computed: pd.DataFrame, reference: pd.DataFrame) -> pd.DataFrame:
    """Reference u_cf and omega_cf against the computed values, per reference beta and nodes.

    Computed values are taken at the nearest beta of ``stability.csv`` when it matches
    within BETA_MATCH, else left blank; rel. error = (computed - reference) / reference.
    """
    curve = pd.DataFrame({"beta": _floats(computed, "beta"), "nodes": _floats(computed, "nodes"),
                          "u": _floats(computed, "u_critical"),
                          "w": _floats(computed, "omega_critical"),
                          "kind": computed.get("kind", pd.Series(None, index=computed.index))})
    curve = curve[curve["beta"].notna()]
    groups = list(curve.groupby("nodes", sort=True, dropna=False)) or [(math.nan, curve)]
    out = []
    for _, ref in reference.iterrows():
        beta, u_ref, w_ref = (_param(ref.to_dict(), k) for k in ("beta", "u_cf", "omega_cf"))
        for nodes, g in groups:
            hit = _at_beta(g, beta)
            u, w = (math.nan, math.nan) if hit is None else (hit["u"], hit["w"])
            out.append({"beta": beta, "nodes": nodes,
                        "kind": None if hit is None else hit["kind"],
                        "u_cf reference": u_ref, "u_cf computed": u,
                        "u_cf rel. error": _rel(u, u_ref), "omega_cf reference": w_ref,
                        "omega_cf computed": w, "omega_cf rel. error": _rel(w, w_ref),
                        "source": ref.get("source")})
    return pd.DataFrame(out)


def order_table(df: pd.DataFrame) -> pd.DataFrame:
    """Declared order and least-squares observed order per scheme (ok, fixed-step rows)."""
    from vibench._plotting import convergence_points, ls_slope

    pts = convergence_points(df)
    out = [{"scheme": s, "declared order": g["temporal_order"].iloc[0],
            "observed LS slope": ls_slope(g["dt"], g["error_vs_reference"]), "points": len(g)}
           for s, g in pts.groupby("scheme", sort=True)]
    return pd.DataFrame(out, columns=["scheme", "declared order", "observed LS slope", "points"])


def stability_table(df: pd.DataFrame) -> pd.DataFrame:
    """Theory against measured growth rate per equilibrium and scheme."""
    cols = {"case_u0": "u0", "case_branch": "branch", "case_x_star": "x_star",
            "case_growth_rate_theory": "growth_rate_theory", "scheme": "scheme",
            "case_growth_rate_measured": "growth_rate_measured"}
    out = df.reindex(columns=list(cols)).rename(columns=cols)
    theory = pd.to_numeric(out["growth_rate_theory"], errors="coerce")
    measured = pd.to_numeric(out["growth_rate_measured"], errors="coerce")
    # Relative to |theory|; where theory is 0 (a neutral mode) the ratio is undefined.
    out["relative difference"] = ((measured - theory).abs() / theory.abs()).where(theory != 0)
    out["branch"] = out["branch"].astype(object).where(out["branch"].notna(), None)
    return out.sort_values(["branch", "u0", "scheme"], kind="stable").reset_index(drop=True)


def scaling_table(rows: pd.DataFrame, ref_scheme: str = SCALING_REF_SCHEME,
                  ref_nodes: int = SCALING_REF_NODES) -> pd.DataFrame:
    """Cost per step against nodes, one row per scheme (study ``scaling``).

    Columns ``N=<nodes>``: wall time per step in microseconds (``wall_time_s`` over
    ``num_steps``, else ``steps``; ok rows, the fastest of repeated rows); ``slope``:
    least-squares slope of log time against log N over the node counts the scheme
    ran; the ratio of its time at ``ref_nodes`` to ``ref_scheme``'s; ns per
    node-step at its largest N; mean Newton iterations and Jacobian updates per step
    (implicit schemes) and mean compile time.
    """
    from vibench._plotting import ls_slope, scaling_points

    pts = scaling_points(rows)
    best = pts.groupby(["scheme", "nodes"], sort=True)["per_step"].min()
    nodes = sorted(pts["nodes"].unique())
    ref = best.get((ref_scheme, float(ref_nodes)), math.nan)
    ratio_col = f"vs {ref_scheme} at N={ref_nodes}"
    ok = rows["status"].astype(object).eq("ok") if "status" in rows.columns else \
        pd.Series(False, index=rows.index)
    schemes = sorted(str(x) for x in rows["scheme"].dropna().unique()) \
        if "scheme" in rows.columns else []
    out = []
    for scheme in schemes:
        mine = rows["scheme"].astype(object).eq(scheme)
        b = best[scheme] if scheme in best.index.get_level_values(0) else pd.Series(dtype=float)
        row: dict[str, Any] = {"scheme": scheme}
        row |= {f"N={fmt_value(n)}": b.get(n, math.nan) * 1e6 for n in nodes}
        row["slope"] = ls_slope(b.index, b.to_numpy()) if len(b) else math.nan
        row[ratio_col] = b.get(float(ref_nodes), math.nan) / ref if ref > 0 else math.nan
        n_max = b.index.max() if len(b) else math.nan
        row["largest N"] = n_max
        row["ns/node-step at largest N"] = b[n_max] / n_max * 1e9 if len(b) else math.nan
        row["Newton its/step"] = _floats(rows[mine & ok], "newton_iterations").mean()
        row["Jacobian updates/step"] = _floats(rows[mine & ok], "jacobian_updates").mean()
        row["compile (mean) [s]"] = _floats(rows[mine], "compile_time_s").mean()
        out.append(row)
    cols = (["scheme"] + [f"N={fmt_value(n)}" for n in nodes]
            + ["slope", ratio_col, "largest N", "ns/node-step at largest N", "Newton its/step",
               "Jacobian updates/step", "compile (mean) [s]"])
    return pd.DataFrame(out, columns=cols)


def energy_measure(case: str, rows: pd.DataFrame) -> str:
    """The column that measures energy conservation for ``case``: the balance for open cases."""
    if case in OPEN_CASES:
        return "energy_balance_error"
    if not _has_values(rows, "energy_error") and _has_values(rows, "energy_balance_error"):
        return "energy_balance_error"
    return "energy_error"


def _setting(dt: float, rtol: float) -> str:
    return f"rtol={fmt_value(rtol)}" if math.isfinite(rtol) else f"dt={fmt_value(dt)}"


def _family(scheme: str) -> str:
    if scheme.startswith(VARIATIONAL_PREFIXES):
        return "variational"
    if scheme.startswith(DIFFRAX_PREFIX):
        return "diffrax"
    return "peer" if scheme in PEERS else "other"


def _long_time_points(rows: pd.DataFrame, energy_col: str) -> pd.DataFrame:
    steps = _floats(rows, "num_steps")
    pts = pd.DataFrame({
        "scheme": rows["scheme"].astype(str) if "scheme" in rows.columns else "?",
        "dt": _floats(rows, "dt"), "rtol": _floats(rows, "rtol"),
        "num_steps": steps.where(steps.notna(), _floats(rows, "steps")),
        "wall_time_s": _floats(rows, "wall_time_s"), "energy": _floats(rows, energy_col),
        "error_vs_reference": _floats(rows, "error_vs_reference"),
        "ok": rows["status"].astype(object).eq("ok") if "status" in rows.columns else False,
    }, index=rows.index)
    return pts[pts["scheme"] != "nan"]


def equal_accuracy_table(rows: pd.DataFrame, energy_col: str = "energy_error",
                         target: float = ENERGY_TARGET) -> pd.DataFrame:
    """Per scheme, the cheapest ok run whose energy measure is at most ``target``.

    A scheme none of whose ok runs reaches the target shows its run with the
    smallest energy measure instead, marked "not reached" in the ``target`` column;
    one without an ok run that has an energy measure says so.
    """
    cols = ["scheme", "dt or rtol", "num_steps", "wall_time_s", energy_col,
            "error_vs_reference", "target"]
    pts = _long_time_points(rows, energy_col)
    out = []
    for scheme, g in pts.groupby("scheme", sort=True):
        ok = g[g["ok"] & g["energy"].notna()]
        hit = ok[(ok["energy"] <= target) & ok["wall_time_s"].notna()]
        if len(hit):
            r, note = hit.loc[hit["wall_time_s"].idxmin()], f"reached ({energy_col} <= {target:g})"
        elif len(ok):
            r, note = ok.loc[ok["energy"].idxmin()], "not reached: best energy error shown"
        else:
            out.append({"scheme": scheme, "target": "not reached: no ok run with an energy error"})
            continue
        out.append({"scheme": scheme, "dt or rtol": _setting(r["dt"], r["rtol"]),
                    "num_steps": r["num_steps"], "wall_time_s": r["wall_time_s"],
                    energy_col: r["energy"], "error_vs_reference": r["error_vs_reference"],
                    "target": note})
    return pd.DataFrame(out, columns=cols)


def _run_text(r: pd.Series, energy_col: str, name: bool = True) -> str:
    """One row of the equal-accuracy table in words: scheme (setting, wall time, energy)."""
    what = (f"{r['dt or rtol']}, {fmt_value(r['wall_time_s'])} s, "
            f"{energy_col} {fmt_value(r[energy_col])}")
    return f"`{r['scheme']}` ({what})" if name else what


def _best_of(table: pd.DataFrame, family: str, reached: bool,
             energy_col: str) -> pd.Series | None:
    """The cheapest reached row (or the best-energy unreached row) of a family, else None."""
    fam = table[table["scheme"].map(_family).eq(family)]
    hit = fam["target"].astype(str).str.startswith("reached")
    fam = fam[hit] if reached else fam[~hit & fam["dt or rtol"].notna()]
    vals = pd.to_numeric(fam["wall_time_s" if reached else energy_col], errors="coerce")
    return None if vals.notna().sum() == 0 else fam.loc[vals.idxmin()]


def _equal_dt_text(rows: pd.DataFrame, energy_col: str, peer: str) -> str:
    """The peer's and the variational schemes' energy measures at the fixed dt they share."""
    pts = _long_time_points(rows, energy_col)
    pts = pts[pts["ok"] & pts["rtol"].isna() & pts["energy"].notna() & (pts["dt"] > 0)]
    mine = pts[pts["scheme"] == peer]
    var = pts[pts["scheme"].map(_family).eq("variational")]
    parts = []
    for dt in sorted(mine["dt"].unique(), reverse=True):
        same = var[(var["dt"] - dt).abs() <= 1e-9 * dt]
        if same.empty:
            continue
        items = [(peer, mine.loc[mine["dt"] == dt, "energy"].min())]
        items += [(s, g["energy"].min()) for s, g in same.groupby("scheme", sort=True)]
        parts.append(f"at dt = {fmt_value(dt)}: "
                     + ", ".join(f"`{s}` {fmt_value(e)}" for s, e in items))
    if not parts:
        return "No variational run shares a time step with it."
    return f"{energy_col} at equal dt, " + "; ".join(parts) + "."


def equal_accuracy_summary(rows: pd.DataFrame, energy_col: str = "energy_error",
                           target: float = ENERGY_TARGET) -> str:
    """Wall-time ratios at equal accuracy: best variational run over best diffrax run and peer.

    "Best" is the cheapest ok run whose energy measure is at most ``target``
    (schemes named ``spacetime-vi*`` or ``symplectic-euler*`` are variational,
    ``diffrax-*`` the baselines).  When the peer never reaches the target, its best
    energy error is given and, instead of a ratio, its energy measure and the
    variational schemes' at the fixed steps both ran.
    """
    table = equal_accuracy_table(rows, energy_col, target)
    aim = f"{energy_col} <= {target:g}"
    var = _best_of(table, "variational", True, energy_col)
    dfx = _best_of(table, "diffrax", True, energy_col)
    out = []
    for name, best, family in (("variational", var, "variational"),
                               ("diffrax", dfx, "diffrax")):
        if best is None:
            near = _best_of(table, family, False, energy_col)
            if near is not None:
                out.append(f"No {name} scheme reaches {aim} (best: {_run_text(near, energy_col)}).")
            elif (table["scheme"].map(_family) == family).any():
                out.append(f"No {name} scheme has an ok run with an energy error.")
            elif len(table):
                out.append(f"No {name} scheme ran here: no ratio.")
    if var is not None and dfx is not None:
        ratio = var["wall_time_s"] / dfx["wall_time_s"] if dfx["wall_time_s"] > 0 else math.nan
        out.append(f"At {aim}, the cheapest variational run {_run_text(var, energy_col)} "
                   f"takes {fmt_value(ratio)} times the wall time of the cheapest diffrax run "
                   f"{_run_text(dfx, energy_col)}.")
    for peer in (p for p in PEERS if (table["scheme"] == p).any()):
        row = table[table["scheme"] == peer].iloc[0]
        if str(row["target"]).startswith("reached"):
            if var is None:
                out.append(f"The peer `{peer}` reaches {aim} "
                           f"({_run_text(row, energy_col, name=False)}), no variational "
                           "scheme does.")
            else:
                ratio = (var["wall_time_s"] / row["wall_time_s"] if row["wall_time_s"] > 0
                         else math.nan)
                out.append(f"Against the peer `{peer}` {_run_text(row, energy_col)}: "
                           f"ratio {fmt_value(ratio)} (best variational over peer).")
        elif pd.isna(row["dt or rtol"]):
            out.append(f"The peer `{peer}` has no ok run with an energy error.")
        else:
            out.append(f"The peer `{peer}` never reaches {aim} (best: "
                       f"{_run_text(row, energy_col, name=False)}); "
                       + _equal_dt_text(rows, energy_col, peer))
    return " ".join(out) if out else "No runs to compare."


# --- blocks ------------------------------------------------------------------------------


def provenance_blocks(prov: dict) -> list:
    blocks: list = [Heading("Provenance")]
    if not prov:
        return blocks + [Para("Provenance: not recorded.")]
    git = prov.get("git", {}) or {}
    dirty = " (uncommitted changes)" if git.get("dirty") is True else ""
    items = [("time (UTC)", prov.get("time")), ("commit", f"{git.get('commit', 'unknown')}{dirty}"),
             ("python", prov.get("python")), ("platform", prov.get("platform")),
             ("machine", prov.get("machine")), ("processor", prov.get("processor")),
             ("cpu count", prov.get("cpu_count"))]
    items += [(name, ver) for name, ver in (prov.get("packages") or {}).items()]
    known = {"time", "git", "python", "platform", "machine", "processor", "cpu_count", "packages"}
    items += [(k, v if isinstance(v, str | Real) else json.dumps(v))
              for k, v in sorted(prov.items()) if k not in known]
    return blocks + [Table(pd.DataFrame(items, columns=["item", "value"]))]


def long_blocks(store: ResultStore, case: str, rows: pd.DataFrame,
                study: str = "long") -> list:
    extra = [c for c in ("energy_balance_error", "fluid_momentum_error", "rotation_drift")
             if _has_values(rows, c)]
    title = "Long-time runs" if study == "long" else "Long-time runs on SE(3)"
    blocks: list = [Heading(f"{title} (study `{study}`)", 3),
                    Table(_present(rows, LONG_COLUMNS + extra))]
    hist = history_frame(store, rows)
    if hist.empty:
        return blocks + [Para("No histories stored for these runs.")]
    from vibench import _plotting as plots

    energy_col = "energy_error"
    if not _has_values(hist, energy_col) and _has_values(hist, "energy_balance_error"):
        energy_col = "energy_balance_error"  # open systems: the balance is what is conserved
    blocks.append(Image(f"{_slug(case)}-energy", f"{case}: energy error over time",
                        plots.energy_history(hist, f"{case}: energy", column=energy_col)))
    if energy_col != "energy_balance_error" and _has_values(hist, "energy_balance_error"):
        blocks.append(Image(f"{_slug(case)}-energy-balance", f"{case}: energy balance over time",
                            plots.energy_history(hist, f"{case}: energy balance",
                                                 column="energy_balance_error")))
    if case in TUBE_CASES or _has_values(hist, "volume_error"):
        blocks.append(Image(f"{_slug(case)}-volume", f"{case}: volume error over time",
                            plots.volume_history(hist, f"{case}: volume")))
    if _has_values(hist, "momentum_error") or _has_values(hist, "angular_momentum_error"):
        blocks.append(Image(f"{_slug(case)}-momentum", f"{case}: momentum errors over time",
                            plots.momentum_history(hist, f"{case}: momenta")))
    else:
        blocks.append(Para("Momentum errors: not applicable to this case."))
    if _has_values(hist, "rotation_drift"):
        blocks.append(Image(f"{_slug(case)}-rotation", f"{case}: quaternion norm drift over time",
                            plots.rotation_history(hist, f"{case}: rotation drift")))
        blocks.append(Para(ROTATION_NOTE))
    return blocks


ROTATION_NOTE = (
    "Rotation drift: `max_i | |quaternion_i| - 1 |`. The variational schemes move each "
    "node's rotation by a Cayley step (a unit quaternion times a unit quaternion), so "
    "their drift is round-off; the Runge-Kutta baselines integrate `q' = q (0, omega) / 2` "
    "and nothing projects it back.")
WHIRL_COLUMNS = ["scheme", "nodes", "dt", "steps", "status", "wall_time_s", "compile_time_s",
                 "newton_iterations", "energy_balance_error", "volume_error", "rotation_drift",
                 "case_u", "case_u_critical", "case_tip_amplitude"]
SECTION_COLUMNS = ["scheme", "nodes", "dt", "steps", "status", "wall_time_s", "compile_time_s",
                   "volume_error", "energy_balance_error", "rotation_drift"]
IN_PLANE_COLUMNS = ["case", "scheme", "nodes", "status", "case_u_critical", "case_kind",
                    "case_out_of_plane", "case_tip_amplitude"]


def whirl_blocks(store: ResultStore, case: str, rows: pd.DataFrame) -> list:
    """Study `whirl`: the hanging hose above its critical speed, to its limit cycle."""
    from vibench import _plotting as plots

    blocks: list = [Heading("Flutter in space to a limit cycle (study `whirl`)", 3),
                    Table(_present(rows, WHIRL_COLUMNS))]
    u, u_c = _floats(rows, "case_u").dropna(), _floats(rows, "case_u_critical").dropna()
    if len(u) and len(u_c):
        blocks.append(Para(
            f"Flow speed u = {fmt_value(u.iloc[0])}, {fmt_value(u.iloc[0] / u_c.iloc[0])} times "
            f"the critical speed u_cf = {fmt_value(u_c.iloc[0])} of the model's own "
            "linearization about its hanging equilibrium. `case_tip_amplitude`: the largest "
            "distance of the tip from the hanging axis; the cost is `wall_time_s` (compile "
            "excluded) for the whole run."))
    hist = history_frame(store, rows)
    blocks.append(Image(f"{_slug(case)}-whirl", f"{case}: the motion in space",
                        plots.whirl_chart(hist, f"{case}: growth to the limit cycle")))
    if _has_values(hist, "energy_balance_error"):
        blocks.append(Image(f"{_slug(case)}-whirl-energy-balance",
                            f"{case}: energy balance over time",
                            plots.energy_history(hist, f"{case}: energy balance",
                                                 column="energy_balance_error")))
    return blocks


def section_blocks(store: ResultStore, case: str, rows: pd.DataFrame) -> list:
    """Study `section`: the strain-dependent cross-section and the volume constraint."""
    from vibench import _plotting as plots

    blocks: list = [
        Heading("Strain-dependent section (study `section`)", 3),
        Para("The section narrows as the tube stretches and flattens as it bends, "
             "`A = A0 |Gamma|^(-2 nu) / (1 + chi (Omega_2^2 + Omega_3^2))`. The variational "
             "schemes solve the volume constraint `Q = A |Gamma|` in every step; the "
             "baselines hold it at acceleration level only, so their residual drifts."),
        Table(_present(rows, SECTION_COLUMNS))]
    hist = history_frame(store, rows)
    if _has_values(hist, "volume_error"):
        blocks.append(Image(f"{_slug(case)}-section-volume", f"{case}: volume error over time",
                            plots.volume_history(hist, f"{case}: volume (changing section)")))
    return blocks


def in_plane_blocks(table: pd.DataFrame) -> list:
    """Study `in-plane`: the planar cantilever on the planar and on the 3-D model."""
    if "study" not in table.columns:
        return []
    rows = table[table["study"].astype(object).eq("in-plane")]
    if rows.empty:
        return []
    blocks: list = [
        Heading("In-plane cross-check: the 3-D model restricted to a plane"),
        Para("The clamped-free cantilever at the same nodes and parameters on the planar "
             "model (`cantilever-flutter`) and on the SE(3) model (`garden-hose-3d` with "
             "`gravity = 0`, `motion = planar`): critical speeds of each model's own "
             "linearization, and the largest out-of-plane coordinate (z and the quaternions' "
             "out-of-plane parts) the 3-D run reached from in-plane data."),
        Table(_present(rows, IN_PLANE_COLUMNS))]
    u_c = {str(c): _floats(g, "case_u_critical").dropna()
           for c, g in rows.groupby(rows["case"].astype(str))}
    planar, spatial = u_c.get("cantilever-flutter"), u_c.get("garden-hose-3d")
    if planar is not None and spatial is not None and len(planar) and len(spatial):
        rel = spatial.iloc[0] / planar.iloc[0] - 1.0
        blocks.append(Para(f"u_cf(3-D) / u_cf(planar) - 1 = {rel:.1e}."))
    return blocks


def convergence_blocks(case: str, rows: pd.DataFrame) -> list:
    from vibench import _plotting as plots

    return [
        Heading("Convergence and cost (study `convergence`)", 3),
        Table(_present(rows, CONVERGENCE_COLUMNS)),
        Image(f"{_slug(case)}-work-precision", f"{case}: work-precision",
              plots.work_precision(rows, f"{case}: work-precision")),
        Image(f"{_slug(case)}-order", f"{case}: error against time step",
              plots.order_chart(rows, f"{case}: observed order")),
        Para("Observed order: least-squares slope of log error against log dt "
             "(successful fixed-step runs only)."),
        Table(order_table(rows)),
    ]


def stability_blocks(case: str, rows: pd.DataFrame) -> list:
    from vibench import _plotting as plots

    return [
        Heading("Stability of equilibria (study `stability`)", 3),
        Image(f"{_slug(case)}-equilibria", f"{case}: equilibria and growth rates",
              plots.equilibria_chart(rows, f"{case}: equilibria")),
        Table(stability_table(rows)),
    ]


def flutter_blocks(case: str, rows: pd.DataFrame) -> list:
    """Study `flutter`: growth rates either side of u_critical and the apparent u_cf per dt."""
    from vibench import _plotting as plots

    app = apparent_critical_speed(rows)
    return [
        Heading("Flutter onset (study `flutter`)", 3),
        Image(f"{_slug(case)}-flutter-speed", f"{case}: apparent u_cf against dt",
              plots.apparent_speed_chart(app, f"{case}: apparent u_cf vs dt")),
        Para("Apparent critical speed: the linear theory's u_critical moved by the "
             "scheme's growth-rate error (measured minus theory, interpolated to "
             "u_critical between the runs at 0.9 and 1.1 u_critical) over the theory's "
             "slope d(growth)/du; rel_shift = u_app / u_critical - 1 (charted as its "
             "magnitude); sign_ok: decay below and growth above."),
        Table(app),
        Table(growth_rate_table(rows)),
    ]


def dt_limit_blocks(case: str, rows: pd.DataFrame) -> list:
    """Study `dt-limit`: every bisection try on dt, and the largest stable dt per node count."""
    from vibench import _plotting as plots

    return [
        Heading("Largest stable time step (study `dt-limit`)", 3),
        Image(f"{_slug(case)}-dt-limit", f"{case}: dt-stability map",
              plots.dt_limit_chart(rows, f"{case}: dt-stability map")),
        Para("Largest stable dt found by bisection, per scheme and number of nodes "
             "(unstable and failed tries are part of the bisection, shown hollow above)."),
        Table(largest_stable_table(rows)),
    ]


def _unique_text(rows: pd.DataFrame, col: str) -> str | None:
    vals = sorted(_floats(rows, col).dropna().unique())
    if not vals:
        return None
    lo, hi = fmt_value(vals[0]), fmt_value(vals[-1])
    return lo if lo == hi else f"{lo} to {hi}"


def scaling_blocks(case: str, rows: pd.DataFrame) -> list:
    """Study `scaling`: wall time per step against the number of nodes, per scheme."""
    from vibench import _plotting as plots

    blocks: list = [Heading("Cost per step against nodes (study `scaling`)", 3)]
    if plots.scaling_points(rows).empty:
        return blocks + [Para("No successful runs with a wall time.")]
    dt, steps = _unique_text(rows, "dt"), _unique_text(rows, "steps")
    setup = ", ".join(x for x in (dt and f"dt = {dt}", steps and f"{steps} steps") if x)
    table = scaling_table(rows)
    ratio_col = f"vs {SCALING_REF_SCHEME} at N={SCALING_REF_NODES}"
    return blocks + [
        Image(f"{_slug(case)}-scaling", f"{case}: wall time per step against nodes",
              plots.scaling_chart(rows, f"{case}: cost per step")),
        Para("Wall time per step (`wall_time_s / num_steps`) in microseconds"
             + (f" ({setup})" if setup else "") + "; `slope`: least-squares slope of log time "
             "against log N between the smallest and largest N the scheme ran (1: linear in "
             f"N); `{ratio_col}`: ratio of per-step times in the same run; ns/node-step: the "
             "time per step over N at the scheme's largest N; Newton iterations and Jacobian "
             "updates (evaluations + factorizations): means per step, implicit schemes only."),
        Table(table),
        Para(SCALING_NOTE),
    ]


def long_time_blocks(case: str, rows: pd.DataFrame) -> list:
    """Study `long-time`: energy and trajectory error against wall time, at equal accuracy."""
    from vibench import _plotting as plots

    energy_col = energy_measure(case, rows)
    horizon = _unique_text(rows, "t_final")
    what = ("energy-balance error (`energy_balance_error`; an open system, whose "
            "`energy_error` does not apply)" if energy_col == "energy_balance_error"
            else "energy error (`energy_error`)")
    # per scheme: fixed steps (largest dt first), then adaptive runs (loosest first)
    runs = rows.assign(_a=_floats(rows, "rtol").notna(),
                       _k=-_floats(rows, "rtol").fillna(_floats(rows, "dt")))
    runs = runs.sort_values([c for c in ("scheme", "_a", "_k") if c in runs.columns],
                            kind="stable")
    cols = ["scheme", "nodes", "dt", "rtol", "status", "num_steps", "wall_time_s", energy_col,
            "error_vs_reference"]
    blocks: list = [
        Heading("Long-time work-precision (study `long-time`)", 3),
        Image(f"{_slug(case)}-long-time", f"{case}: long-time work-precision",
              plots.long_time_chart(rows, f"{case}: long-time work-precision", energy_col,
                                    ENERGY_TARGET)),
        Para("Every scheme" + (f" to t = {horizon}" if horizon else "") + ": the " + what
             + " and the error of the configuration at t_final against a Dopri8 reference, "
             "against wall time (compile excluded); fixed steps solid, adaptive tolerances "
             f"dashed, the target {ENERGY_TARGET:g} dotted; runs not ok are not drawn."),
        Para(f"Equal accuracy: per scheme, the cheapest ok run with `{energy_col}` <= "
             f"{ENERGY_TARGET:g} or, when none reaches it, its run with the smallest "
             f"`{energy_col}`."),
        Table(equal_accuracy_table(rows, energy_col, ENERGY_TARGET)),
        Para(equal_accuracy_summary(rows, energy_col, ENERGY_TARGET)),
    ]
    schemes = set(rows["scheme"].astype(str)) if "scheme" in rows.columns else set()
    blocks += [Para(PEER_ENERGY_NOTE.format(peer=p)) for p in PEERS if p in schemes]
    return blocks + [Table(_present(runs, cols))]


def critical_speed_blocks(out_dir: Path, reference_path: Path | None = None) -> list:
    """u_cf(beta) from ``stability.csv`` against the reference values; [] without the file."""
    computed = _read_csv(Path(out_dir) / "stability.csv")
    if computed is None:
        return []
    from vibench import _plotting as plots
    from vibench._references import cantilever_flutter

    # the shared reference file, else the numbers copied from it
    reference = cantilever_flutter(REFERENCE_PATH if reference_path is None else reference_path)
    blocks: list = [
        Heading("Critical flow speed against mass ratio (`stability.csv`)"),
        Image("critical-speed-beta", "critical flow speed u_cf(beta)",
              plots.critical_speed_chart(computed, reference, "cantilever-flutter: u_cf(beta)")),
    ]
    return blocks + [Table(critical_speed_table(computed, reference))]


def plain_blocks(study: str, rows: pd.DataFrame) -> list:
    skip = {"cell_id", "case", "study", "params"}
    cols = [c for c in rows.columns if c not in skip and rows[c].notna().any()]
    return [Heading(f"Study `{study}`", 3), Table(rows[cols])]


def failure_blocks(rows: pd.DataFrame) -> list:
    bad = rows[~rows["status"].astype(object).eq("ok")]
    if bad.empty:
        return []
    return [Heading("Runs that did not succeed", 3), Table(_present(bad, FAILURE_COLUMNS))]


def _study_key(study: Any) -> tuple[int, str]:
    return STUDY_ORDER.get(study, len(STUDY_ORDER)), str(study)


def case_blocks(store: ResultStore, case: str, rows: pd.DataFrame) -> list:
    blocks: list = [Heading(f"Case `{case}`")]
    studies = rows["study"].astype(object).fillna("(none)")
    for study in sorted(studies.unique(), key=_study_key):
        mine = rows[studies == study]
        if study in ("long", "spatial"):
            blocks += long_blocks(store, case, mine, str(study))
        elif study == "whirl":
            blocks += whirl_blocks(store, case, mine)
        elif study == "section":
            blocks += section_blocks(store, case, mine)
        elif study == "in-plane":
            continue  # with the other model's run, below the cases
        elif study == "convergence":
            blocks += convergence_blocks(case, mine)
        elif study == "stability" and case == "stretch3":
            blocks += stability_blocks(case, mine)
        elif study == "flutter":
            blocks += flutter_blocks(case, mine)
        elif study == "dt-limit":
            blocks += dt_limit_blocks(case, mine)
        elif study == "scaling":
            blocks += scaling_blocks(case, mine)
        elif study == "long-time":
            blocks += long_time_blocks(case, mine)
        else:
            blocks += plain_blocks(str(study), mine)
    # Unstable dt-limit tries are bisection outcomes, not failed runs.
    return blocks + failure_blocks(rows[studies != "dt-limit"])


def report_blocks(store: ResultStore) -> list:
    blocks: list = [Heading("vibench report", 1)]
    blocks += provenance_blocks(store.read_provenance())
    blocks += [Heading("Timing"), Para(TIMING_NOTE)]
    table = store.table()
    if table.empty:
        blocks += [Heading("Results"), Para("No results yet.")]
    else:
        cases = table["case"].astype(object).fillna("(no case)")
        for case in sorted(cases.unique(), key=str):
            blocks += case_blocks(store, str(case), table[cases == case].reset_index(drop=True))
        blocks += in_plane_blocks(table)
    return blocks + critical_speed_blocks(store.out_dir)


# --- rendering ------------------------------------------------------------------------------


def to_markdown(blocks: list) -> str:
    parts = []
    for b in blocks:
        if isinstance(b, Heading):
            parts.append("#" * b.level + " " + b.text)
        elif isinstance(b, Para):
            parts.append(b.text)
        elif isinstance(b, Table):
            parts.append(markdown_table(b.frame) if len(b.frame) else "_(no rows)_")
        elif isinstance(b, Image):
            parts.append(f"![{b.caption}](figures/{b.name}.png)")
    return "\n\n".join(parts) + "\n"


CSS = """
body { font-family: system-ui, sans-serif; max-width: 70em; margin: 2em auto; padding: 0 1em;
       color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }
th { background: #f2f2f2; }
td:first-child, th:first-child { text-align: left; }
img { max-width: 100%; }
figcaption { color: #555; font-size: 0.9em; }
code { background: #f4f4f4; padding: 0 0.2em; }
"""


def _html_block(b: Any, fig_dir: Path) -> str:
    if isinstance(b, Heading):
        return f"<h{b.level}>{_inline_code_html(b.text)}</h{b.level}>"
    if isinstance(b, Para):
        return f"<p>{_inline_code_html(b.text)}</p>"
    if isinstance(b, Table):
        if not len(b.frame):
            return "<p><em>(no rows)</em></p>"
        return format_frame(b.frame).to_html(index=False, border=0, escape=True)
    if isinstance(b, Image):
        data = base64.b64encode((fig_dir / f"{b.name}.png").read_bytes()).decode("ascii")
        alt = html.escape(b.caption)
        return (f'<figure><img src="data:image/png;base64,{data}" alt="{alt}">'
                f"<figcaption>{alt}</figcaption></figure>")
    return ""


def to_html(blocks: list, fig_dir: Path) -> str:
    body = "\n".join(_html_block(b, fig_dir) for b in blocks)
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>vibench report</title>\n<style>{CSS}</style>\n</head>\n"
            f"<body>\n{body}\n</body>\n</html>\n")


def write_report(out_dir: str | Path) -> dict[str, Path]:
    """Write figures/*.png, report.md and report.html under ``out_dir``; return their paths."""
    out_dir = Path(out_dir)
    blocks = report_blocks(ResultStore(out_dir))
    fig_dir = out_dir / "figures"
    written: dict[str, Path] = {}
    images = [b for b in blocks if isinstance(b, Image)]
    if images:
        from vibench._plotting import save_png

        fig_dir.mkdir(exist_ok=True)
        for img in images:
            save_png(img.figure, fig_dir / f"{img.name}.png")
            written[f"figures/{img.name}.png"] = fig_dir / f"{img.name}.png"
    pages = {"report.md": to_markdown(blocks), "report.html": to_html(blocks, fig_dir)}
    for name, text in pages.items():
        atomic_write_text(out_dir / name, text)
        written[name] = out_dir / name
    return written
