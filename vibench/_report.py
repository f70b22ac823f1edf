"""The comparison report, rebuilt from a result store alone (nothing is re-run).

The report is a renderer over the sections the studies declare: each
registered study (``vibench.studies``) turns its own rows into blocks
(headings, paragraphs, tables, figures); this module adds the shared sections
(provenance, timing, runs that failed) and renders the blocks twice, as
Markdown and as a self-contained HTML page, so the two cannot drift apart.
matplotlib is imported only when figures are built, so importing this module
stays light; the helpers below are shared by the studies' sections.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import re
import warnings
from dataclasses import dataclass
from numbers import Integral, Real
from pathlib import Path
from typing import Any

import pandas as pd

from vibench._results import ResultStore, atomic_write_text

DASH = "—"
FAILURE_COLUMNS = ["study", "case", "scheme", "nodes", "dt", "steps", "status", "reason",
                   "failed_step"]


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
class Contents:
    """The report's table of contents: the titles of its sections, in order."""

    titles: list


@dataclass(frozen=True)
class Image:
    name: str  # file stem under figures/
    caption: str
    figure: Any  # matplotlib Figure, saved by write_report


@dataclass(frozen=True)
class Animation:
    """An animated GIF under figures/: embedded in the HTML report, linked from the Markdown."""

    name: str  # file stem under figures/
    caption: str
    write: Any  # write(path) -> bool: False when there is nothing to animate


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


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(text)).strip("_") or "case"


# --- data selection --------------------------------------------------------------------


def present(df: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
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


def has_values(df: pd.DataFrame, col: str) -> bool:
    return col in df.columns and pd.to_numeric(df[col], errors="coerce").notna().any()


def floats(df: pd.DataFrame, col: str) -> pd.Series:
    """Column as floats; a missing column reads as all-NaN."""
    if col not in df.columns:
        return pd.Series(math.nan, index=df.index, dtype=float)
    return pd.to_numeric(df[col], errors="coerce").astype(float)


def param(params: Any, key: str) -> float:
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
    u = pd.Series([param(p, "u") for p in rows.get("params", [None] * len(rows))],
                  index=rows.index, dtype=float)
    return u.fillna(floats(rows, "case_u"))


def read_csv(path: Path) -> pd.DataFrame | None:
    """A CSV table, or None when it is absent or unreadable (with a warning)."""
    if not path.is_file():
        return None
    try:
        return pd.read_csv(path)
    except (OSError, ValueError, pd.errors.ParserError) as err:
        warnings.warn(f"ignoring unreadable table {path}: {err}", stacklevel=2)
        return None


def rel_error(computed: float, reference: float) -> float:
    if not math.isfinite(reference) or reference == 0:
        return math.nan
    return (computed - reference) / reference


def unique_text(rows: pd.DataFrame, col: str) -> str | None:
    vals = sorted(floats(rows, col).dropna().unique())
    if not vals:
        return None
    lo, hi = fmt_value(vals[0]), fmt_value(vals[-1])
    return lo if lo == hi else f"{lo} to {hi}"



def rows_of(table: pd.DataFrame, study: str) -> pd.DataFrame:
    """The table's rows of one study."""
    if table.empty or "study" not in table.columns:
        return table.iloc[0:0]
    return table[table["study"].astype(object).eq(study)].reset_index(drop=True)


# --- shared sections -----------------------------------------------------------------


TIMING_NOTE = (
    "Wall time (`wall_time_s`): the run without compilation, the minimum over `repeats` "
    "runs; compile time (`compile_time_s`: tracing and XLA compilation of the first call, "
    "or its load from the persistent cache) is kept apart. Studies marked *timing* ran with "
    "the machine to themselves, one cell at a time, their executables compiled ahead into "
    "the persistent cache beside the other cells (so their compile time is mostly a cache "
    "load; the compiling ahead is the provenance's `warm_compile_s`); the others may have "
    "run beside one another on the bench's workers, so compare their times within a study "
    "only.")


def provenance_blocks(prov: dict) -> list:
    """Which commits and environments made the rows, from the rows themselves."""
    blocks: list = [Heading("Provenance")]
    if not prov:
        return blocks + [Para("Provenance: not recorded.")]
    commits = prov.get("commits") or {}
    items = [("rows", prov.get("rows")), ("grid", prov.get("grid"))]
    items += [(f"commit {c}", f"{n} rows") for c, n in commits.items()]
    envs = prov.get("environments") or []
    for k, env in enumerate(envs):
        tag = "" if len(envs) == 1 else f" ({k + 1})"
        items += [(f"python{tag}", env.get("python")), (f"platform{tag}", env.get("platform")),
                  (f"JAX backend{tag}", f"{env.get('jax_backend')} ({env.get('jax_device')}), "
                                        f"x64 {env.get('x64')}"),
                  (f"XLA options{tag}", json.dumps(env.get("xla_options") or {}))]
        items += [(f"{name}{tag}", ver) for name, ver in (env.get("packages") or {}).items()]
    known = {"rows", "grid", "commits", "environments", "timing", "subset_runs"}
    items += [(k, v if isinstance(v, str | Real) else json.dumps(v))
              for k, v in sorted(prov.items()) if k not in known]
    blocks.append(Table(pd.DataFrame([i for i in items if i[1] is not None],
                                     columns=["item", "value"])))
    runs = prov.get("subset_runs") or []
    if runs:
        cols = ["studies", "schemes", "cases", "cells_run", "parallel_s", "timing_s",
                "warm_compile_s", "worker_peak_mb"]
        frame = pd.DataFrame([{c: ", ".join(r[c]) if isinstance(r.get(c), list) else r.get(c)
                               for c in cols} for r in runs], columns=cols)
        blocks += [Para("Rows added since by later runs (of a subset, or of the cells whose "
                        "code changed; `bench` above is the last run of the whole grid into "
                        "an empty store):"), Table(frame.dropna(axis=1, how="all"))]
    return blocks


def timing_blocks(table: pd.DataFrame, studies: dict) -> list:
    """Compile time and run time of the stored rows, per study, apart."""
    blocks: list = [Heading("Timing"), Para(TIMING_NOTE)]
    if table.empty or "study" not in table.columns:
        return blocks
    out = []
    for name, g in table.groupby(table["study"].astype(str), sort=True):
        study = studies.get(name)
        out.append({"study": name, "timing": bool(study is not None and study.timing),
                    "cells": len(g), "compile_time_s": floats(g, "compile_time_s").sum(),
                    "wall_time_s": floats(g, "wall_time_s").sum()})
    frame = pd.DataFrame(out)
    total = {"study": "all", "timing": None, "cells": int(frame["cells"].sum()),
             "compile_time_s": frame["compile_time_s"].sum(),
             "wall_time_s": frame["wall_time_s"].sum()}
    return blocks + [Table(pd.concat([frame, pd.DataFrame([total])], ignore_index=True))]


def plain_blocks(rows: pd.DataFrame) -> list:
    skip = {"cell_id", "study", "params", "provenance", "code_version"}
    cols = [c for c in rows.columns if c not in skip and rows[c].notna().any()]
    return [Table(rows[cols])]


def failure_blocks(rows: pd.DataFrame, expected: str = "") -> list:
    """The rows whose status is not ok (``expected``: why some are, e.g. a bisection)."""
    bad = rows[~rows["status"].astype(object).eq("ok")] if "status" in rows else rows.iloc[0:0]
    if bad.empty:
        return []
    return [Para("Runs that did not succeed" + (f" ({expected})" if expected else "") + ":"),
            Table(present(bad, FAILURE_COLUMNS))]


def report_blocks(store: ResultStore) -> list:
    from vibench import _registry

    studies = {name: cls() for name, cls in _registry.available("study").items()}
    table = store.table()
    prov = store.read_provenance()
    quick = prov.get("grid") == "quick"
    blocks: list = [Heading("vibench report", 1)]
    if table.empty:
        return blocks + provenance_blocks(prov) + [Heading("Results"), Para("No results yet.")]
    ordered = sorted(studies.values(), key=lambda s: (s.order, s.name))
    summary = [b for study in ordered if not rows_of(table, study.name).empty
               for b in study.summary(rows_of(table, study.name), store)]
    grid = prov.get("grid")
    if grid:
        command = {"quick": "vibench bench --quick", "full": "vibench bench --full"}.get(
            grid, "vibench bench")
        summary.insert(0, Para(f"Made by the {grid} grid (`{command}`); see the provenance."))
    if summary:
        blocks += [Heading("Summary"), *summary]
    sections = [(study, f"{study.title} (study `{study.name}`)") for study in ordered
                if not rows_of(table, study.name).empty]
    others = sorted(set(table["study"].astype(str)) - set(studies))
    tail = ["Glossary", "Provenance", "Timing"]
    blocks += [Heading("Contents"), Contents([title for _, title in sections]
                                             + [f"Study `{n}`" for n in others] + tail)]
    for study, title in sections:
        rows = rows_of(table, study.name)
        blocks += [Heading(title), Para(study.question)]
        if study.timing and quick:
            blocks.append(Para("A timing study, run on the quick grid beside the other cells: "
                               "its times are a smoke test, not a measurement."))
        elif study.timing:
            blocks.append(Para("A timing study: its cells ran one at a time, with the machine "
                               "to themselves."))
        blocks += study.blocks(rows, store)
    for name in others:
        blocks += [Heading(f"Study `{name}`"), *plain_blocks(rows_of(table, name))]
    blocks += glossary_blocks(table)
    blocks += provenance_blocks(prov)
    blocks += timing_blocks(table, studies)
    return blocks


def glossary_blocks(table: pd.DataFrame) -> list:
    """Every column the report's rows carry, with its definition and unit
    (``vibench._schema.COLUMNS``); a case's own ``case_`` columns by their case."""
    from vibench._schema import COLUMNS

    out = [{"column": c, "meaning": COLUMNS[c]} for c in COLUMNS if c in table.columns]
    case_cols = sorted(c for c in table.columns if c.startswith("case_"))
    if case_cols:
        out.append({"column": "case_*", "meaning": "a case's own values (its linear theory, "
                    "references, extrapolated limits: `case_<q>_error` is the error estimate "
                    "of `case_<q>`); the study that shows one says what it is: "
                    + ", ".join(f"`{c}`" for c in case_cols)})
    return [Heading("Glossary"),
            Para("Times in seconds; energies relative to the case's energy scale E_s; "
                 "positions in units of the tube's length L (dimensionless cases); flow "
                 "speeds in the dimensionless u = U L sqrt(M / EI)."),
            Table(pd.DataFrame(out, columns=["column", "meaning"]))]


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
        elif isinstance(b, Animation):
            parts.append(f"Animation: [{b.caption}](figures/{b.name}.gif) (GIF).")
        elif isinstance(b, Contents):
            parts.append("\n".join(f"- [{t}](#{anchor(t)})" for t in b.titles))
    return "\n\n".join(parts) + "\n"


def anchor(title: str) -> str:
    """The anchor GitHub's Markdown gives a heading (and the HTML report's ids)."""
    text = re.sub(r"[^\w\- ]", "", title.lower())
    return text.replace(" ", "-")


CSS = """
body { font-family: system-ui, sans-serif; max-width: 70em; margin: 2em auto; padding: 0 1em;
       color: #222; }
div.table { max-width: 100%; overflow-x: auto; margin: 0.5em 0 1.5em; }
table { border-collapse: collapse; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right;
         white-space: nowrap; }
td { max-width: 40em; white-space: normal; overflow-wrap: normal; word-break: normal;
     hyphens: none; }
td:not(:last-child) { white-space: nowrap; }
ul.contents { columns: 2; }
p, li { overflow-wrap: anywhere; }
th { background: #f2f2f2; }
td:first-child, th:first-child { text-align: left; }
img { max-width: 100%; }
figcaption { color: #555; font-size: 0.9em; }
code { background: #f4f4f4; padding: 0 0.2em; }
"""


def _html_block(b: Any, fig_dir: Path) -> str:
    if isinstance(b, Heading):
        return (f'<h{b.level} id="{anchor(b.text)}">{_inline_code_html(b.text)}'
                f"</h{b.level}>")
    if isinstance(b, Contents):
        items = "".join(f'<li><a href="#{anchor(t)}">{_inline_code_html(t)}'
                        "</a></li>" for t in b.titles)
        return f'<nav><ul class="contents">{items}</ul></nav>'
    if isinstance(b, Para):
        return f"<p>{_inline_code_html(b.text)}</p>"
    if isinstance(b, Table):
        if not len(b.frame):
            return "<p><em>(no rows)</em></p>"
        # wide tables scroll inside their box instead of widening the page
        table = format_frame(b.frame).to_html(index=False, border=0, escape=True)
        # `names` in cells, as in the text: code (the cells are escaped, so no tag is split)
        return '<div class="table">' + re.sub(r"`([^`<>]+)`", r"<code>\1</code>", table) + "</div>"
    if isinstance(b, Image):
        data = base64.b64encode((fig_dir / f"{b.name}.png").read_bytes()).decode("ascii")
        alt = html.escape(b.caption)
        return (f'<figure><img src="data:image/png;base64,{data}" alt="{alt}">'
                f"<figcaption>{alt}</figcaption></figure>")
    if isinstance(b, Animation):
        data = base64.b64encode((fig_dir / f"{b.name}.gif").read_bytes()).decode("ascii")
        alt = html.escape(b.caption)
        return (f'<figure><img src="data:image/gif;base64,{data}" alt="{alt}">'
                f"<figcaption>{alt} (animation)</figcaption></figure>")
    return ""


def to_html(blocks: list, fig_dir: Path) -> str:
    body = "\n".join(_html_block(b, fig_dir) for b in blocks)
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>vibench report</title>\n<style>{CSS}</style>\n</head>\n"
            f"<body>\n{body}\n</body>\n</html>\n")


def _image_job(img: Image, path: Path):
    def job() -> bool:
        from vibench._plotting import save_png

        save_png(img.figure, path)
        return True
    return job


def _animation_job(anim: Animation, path: Path):
    def job() -> bool:
        tmp = path.with_suffix(".tmp.gif")
        if anim.write(tmp):
            os.replace(tmp, path)
            return True
        tmp.unlink(missing_ok=True)
        return False
    return job


#: the drawing jobs of the report being written, read by the forked processes
_JOBS: list = []


def _run_job(k: int) -> bool:
    return _JOBS[k]()


def render(jobs: list, width: int | None = None) -> list[bool]:
    """Run the drawing ``jobs`` (each writes its file, returns a bool), ``width`` at a
    time (every usable core, by default) in forked processes that inherit the built
    figures; in this process where the platform cannot fork or one core is all there is.
    Drawing (layout and rasterization) is most of a report's time."""
    global _JOBS
    import multiprocessing

    if width is None:
        width = (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                 else os.cpu_count() or 1)
    width = min(width, len(jobs))
    if width < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return [job() for job in jobs]
    _JOBS = jobs
    try:
        with warnings.catch_warnings():
            # JAX warns at every fork once it has a backend (the asynchronous study's
            # section computes element frequencies): the children draw with matplotlib
            # and never call JAX
            warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called",
                                    category=RuntimeWarning)
            with multiprocessing.get_context("fork").Pool(width) as pool:
                return pool.map(_run_job, range(len(jobs)), chunksize=1)
    finally:
        _JOBS = []


def write_report(out_dir: str | Path) -> dict[str, Path]:
    """Write figures/*.png, report.md and report.html under ``out_dir``; return their paths."""
    out_dir = Path(out_dir)
    blocks = report_blocks(ResultStore(out_dir))
    fig_dir = out_dir / "figures"
    written: dict[str, Path] = {}
    images = [b for b in blocks if isinstance(b, Image)]
    names = [b.name for b in images]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"two figures of the report share the name {dup[0]!r}")
    anims = [b for b in blocks if isinstance(b, Animation)]
    if images or anims:
        fig_dir.mkdir(exist_ok=True)
    # an animation (the longest to draw) first; then every figure
    drawn = render([_animation_job(a, fig_dir / f"{a.name}.gif") for a in anims]
                   + [_image_job(img, fig_dir / f"{img.name}.png") for img in images])
    written.update({f"figures/{img.name}.png": fig_dir / f"{img.name}.png" for img in images})
    # an animation with nothing to draw leaves the report
    moving = [a.name for a, ok in zip(anims, drawn[:len(anims)], strict=True) if ok]
    written.update({f"figures/{n}.gif": fig_dir / f"{n}.gif" for n in moving})
    blocks = [b for b in blocks if not isinstance(b, Animation) or b.name in moving]
    if fig_dir.is_dir():  # figures of an earlier report that this one no longer draws
        for old in [*fig_dir.glob("*.png"), *fig_dir.glob("*.gif")]:
            if old.stem not in names + moving:
                old.unlink()
    pages = {"report.md": to_markdown(blocks), "report.html": to_html(blocks, fig_dir)}
    for name, text in pages.items():
        atomic_write_text(out_dir / name, text)
        written[name] = out_dir / name
    return written
