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
STUDY_ORDER = {"long": 0, "convergence": 1, "stability": 2}  # then other studies by name
FAILURE_COLUMNS = ["study", "scheme", "nodes", "dt", "steps", "status", "reason", "failed_step"]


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


def plain_blocks(study: str, rows: pd.DataFrame) -> list:
    skip = {"cell_id", "case", "study", "params"}
    cols = [c for c in rows.columns if c not in skip and rows[c].notna().any()]
    return [Heading(f"Study `{study}`", 3), Table(rows[cols])]


def failure_blocks(rows: pd.DataFrame) -> list:
    bad = rows[~rows["status"].astype(object).eq("ok")]
    if bad.empty:
        return []
    return [Heading("Runs that did not succeed", 3), Table(_present(bad, FAILURE_COLUMNS))]


def case_blocks(store: ResultStore, case: str, rows: pd.DataFrame) -> list:
    blocks: list = [Heading(f"Case `{case}`")]
    studies = rows["study"].astype(object).fillna("(none)")
    for study in sorted(studies.unique(), key=lambda s: (STUDY_ORDER.get(s, 3), str(s))):
        mine = rows[studies == study]
        if study == "long":
            blocks += long_blocks(store, case, mine)
        elif study == "convergence":
            blocks += convergence_blocks(case, mine)
        elif study == "stability" and case == "stretch3":
            blocks += stability_blocks(case, mine)
        else:
            blocks += plain_blocks(str(study), mine)
    return blocks + failure_blocks(rows)


def report_blocks(store: ResultStore) -> list:
    blocks: list = [Heading("vibench report", 1)]
    blocks += provenance_blocks(store.read_provenance())
    blocks += [Heading("Timing"), Para(TIMING_NOTE)]
    table = store.table()
    if table.empty:
        return blocks + [Heading("Results"), Para("No results yet.")]
    cases = table["case"].astype(object).fillna("(no case)")
    for case in sorted(cases.unique(), key=str):
        blocks += case_blocks(store, str(case), table[cases == case].reset_index(drop=True))
    return blocks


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
