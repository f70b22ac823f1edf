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
STUDY_ORDER = {"long": 0, "convergence": 1, "stability": 2, "flutter": 3, "dt-limit": 4}
FAILURE_COLUMNS = ["study", "scheme", "nodes", "dt", "steps", "status", "reason", "failed_step"]
TUBE_CASES = ("cantilever-flutter", "supported-pipe", "collapsible-tube")
APPARENT_COLUMNS = ["scheme", "dt", "u_app", "u_critical", "rel_shift", "sign_ok", "note"]
#: u_cf(beta) of the clamped-free pipe from the literature (columns beta,u_cf,omega_cf,source)
REFERENCE_PATH = (Path(__file__).resolve().parents[2] / "shared" / "reference"
                  / "cantilever_flutter.csv")
BETA_MATCH = 1e-9  # a computed beta stands for a reference beta within this distance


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


def long_blocks(store: ResultStore, case: str, rows: pd.DataFrame) -> list:
    cols = LONG_COLUMNS + (["energy_balance_error"] if _has_values(rows, "energy_balance_error")
                           else [])
    blocks: list = [Heading("Long-time runs (study `long`)", 3), Table(_present(rows, cols))]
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
        if study == "long":
            blocks += long_blocks(store, case, mine)
        elif study == "convergence":
            blocks += convergence_blocks(case, mine)
        elif study == "stability" and case == "stretch3":
            blocks += stability_blocks(case, mine)
        elif study == "flutter":
            blocks += flutter_blocks(case, mine)
        elif study == "dt-limit":
            blocks += dt_limit_blocks(case, mine)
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
