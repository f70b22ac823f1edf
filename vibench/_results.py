"""Storage of benchmark results: rows appended to a JSON-lines file, histories as CSV.

The rows file is the source of truth; ``results.csv`` and ``provenance.json``
are views derived once per sweep, so an interrupted sweep loses at most the
cell being written and resumes from the others (keyed by :func:`cell_id` and
checked against the ``code_version`` that made each row).

JSON encoding of non-finite floats: files are strict JSON (``allow_nan=False``),
so NaN, +inf and -inf are stored as the strings ``"NaN"``, ``"Infinity"`` and
``"-Infinity"`` (the spelling JavaScript and JSON5 use) and decoded back to
floats on reading.  ``None`` stays ``null``, so "not applicable" and "the run
produced NaN" remain distinguishable in the stored row.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from vibench._schema import COLUMNS

_NONFINITE = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}
#: histories are what figures draw: nine significant digits keep the committed ones small
HISTORY_FLOAT = "%.9g"


# --- atomic writes ---------------------------------------------------------


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old file or the new one, never half."""
    path = Path(path)
    # The temporary file must live in the target directory: os.replace is only
    # atomic within one file system.  The ".tmp" prefix is git-ignored.
    fd, tmp = tempfile.mkstemp(prefix=".tmp", suffix=path.suffix, dir=path.parent)
    try:
        # mkstemp creates the file private (0600); give it the mode open() would have.
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


# --- canonical JSON ----------------------------------------------------------


def _jsonable(obj: Any) -> Any:
    """Plain-Python, strict-JSON form of ``obj`` (numpy scalars, tuples, non-finite floats)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "item") and not isinstance(obj, str | bytes):
        obj = obj.item()  # numpy scalar or 0-d array -> Python scalar
    if isinstance(obj, bool) or obj is None or isinstance(obj, int | str):
        return obj
    if isinstance(obj, float):
        if math.isnan(obj):
            return "NaN"
        if math.isinf(obj):
            return "Infinity" if obj > 0 else "-Infinity"
        # float() drops subclasses (np.float64) whose repr is not the plain number.
        return float(obj)
    raise TypeError(f"cannot store value of type {type(obj).__name__}: {obj!r}")


def _from_json(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _from_json(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_from_json(v) for v in obj]
    if isinstance(obj, str) and obj in _NONFINITE:
        return _NONFINITE[obj]
    return obj


def _dumps(obj: Any, **kwargs: Any) -> str:
    return json.dumps(_jsonable(obj), allow_nan=False, **kwargs)


def cell_id(config: dict) -> str:
    """Stable 16-hex-digit key of a cell configuration (sorted keys, floats by repr)."""
    canonical = _dumps(config, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()[:16]


def ordered_columns(columns) -> list[str]:
    """Core schema columns first (schema order), then any others sorted."""
    extra = sorted(c for c in columns if c not in COLUMNS)
    return list(COLUMNS) + extra


# --- the store ---------------------------------------------------------------------


class ResultStore:
    """Results under ``out_dir``: the rows, their histories and the derived views.

    - ``results.jsonl``: one row per line, strict JSON, appended as cells finish
      (one ``write`` of the whole line, flushed and synced); a later line for
      the same ``cell_id`` supersedes an earlier one.  It is the source of
      truth; ``compact()`` rewrites it with the latest row per cell, sorted.
    - ``histories/<cell_id>.csv``: a cell's diagnostics over time, written
      (atomically) before its row, so a stored row implies its history.
    - ``results.csv`` and ``provenance.json``: views derived from the rows by
      ``write_views()``, once per sweep, never per row.

    A line that does not parse as a row (a writer killed mid-line, an edited
    file) is reported, left out of every view and of ``has`` (so the cell is
    recomputed), and set aside into ``rejected.jsonl`` by the next ``compact``.
    Temporary files (``.tmp*``) are never read.
    """

    ROWS = "results.jsonl"
    REJECTED = "rejected.jsonl"
    RETIRED = "retired.jsonl"

    def __init__(self, out_dir: str | os.PathLike):
        self.out_dir = Path(out_dir)
        self.histories_dir = self.out_dir / "histories"
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._index: dict[str, dict] | None = None
        self._rejected: list[str] = []

    @property
    def rows_path(self) -> Path:
        return self.out_dir / self.ROWS

    @property
    def csv_path(self) -> Path:
        return self.out_dir / "results.csv"

    @property
    def provenance_path(self) -> Path:
        return self.out_dir / "provenance.json"

    def _history_path(self, cid: str) -> Path:
        return self.histories_dir / f"{cid}.csv"

    # --- reading ------------------------------------------------------------------------

    def _load(self, fresh: bool = False) -> dict[str, dict]:
        """The latest row per cell (read once; ``fresh``: read the file again, without
        warning a second time about the lines it set aside)."""
        if self._index is not None and not fresh:
            return self._index
        warned = set(self._rejected) if fresh else set()
        index: dict[str, dict] = {}
        self._rejected = []
        if self.rows_path.is_file():
            with open(self.rows_path, "rb") as fh:
                for number, raw in enumerate(fh, 1):
                    if not raw.strip():
                        continue
                    row = self._parse(raw)
                    if row is None:
                        text = raw.decode("utf-8", errors="replace").rstrip("\n")
                        self._rejected.append(text)
                        if text in warned:
                            continue
                        warnings.warn(f"{self.rows_path}:{number}: not a result row, set aside "
                                      f"(the cell is recomputed): {text[:60]!r}", stacklevel=3)
                        continue
                    index[row["cell_id"]] = row
        self._index = index
        return index

    @staticmethod
    def _parse(raw: bytes) -> dict | None:
        try:
            row = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            return None
        if not isinstance(row, dict) or not isinstance(row.get("cell_id"), str):
            return None
        return _from_json(row)

    def get(self, cid: str) -> dict | None:
        return self._load().get(cid)

    def has(self, cid: str, code_version: str | None = None) -> bool:
        """True when the cell is stored (and, given ``code_version``, made by that code)."""
        row = self.get(cid)
        return row is not None and (code_version is None or row.get("code_version") == code_version)

    def __len__(self) -> int:
        return len(self._load())

    @property
    def rejected(self) -> list[str]:
        """Lines of ``results.jsonl`` that are not rows (found by the last read)."""
        self._load()
        return list(self._rejected)

    def rows(self) -> list[dict]:
        return list(self._load().values())

    # --- writing ------------------------------------------------------------------------

    def add(self, row: dict, history: pd.DataFrame | None = None) -> None:
        """Store one cell: its history first (if any), then its row, appended."""
        cid = row.get("cell_id")
        if not isinstance(cid, str) or not cid:
            raise ValueError("row must carry a non-empty string 'cell_id' (see vibench.cell_id)")
        index = self._load()
        line = (_dumps(row, sort_keys=True, separators=(",", ":")) + "\n").encode("utf-8")
        if history is not None:
            self.histories_dir.mkdir(exist_ok=True)
            atomic_write_text(self._history_path(cid),
                              history.to_csv(index=False, float_format=HISTORY_FLOAT))
        fd = os.open(self.rows_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        try:
            if os.fstat(fd).st_size and not self._ends_with_newline():
                line = b"\n" + line  # a torn last line stays a line of its own
            os.write(fd, line)
            os.fsync(fd)
        finally:
            os.close(fd)
        index[cid] = _from_json(json.loads(line))

    def _ends_with_newline(self) -> bool:
        with open(self.rows_path, "rb") as fh:
            fh.seek(-1, os.SEEK_END)
            return fh.read(1) == b"\n"

    def compact(self, keep=None) -> int:
        """Rewrite ``results.jsonl`` with the latest row per cell, sorted by cell id.

        Rejected lines go to ``rejected.jsonl``; with ``keep`` (a set of cell
        ids), rows outside it are moved to ``retired.jsonl``, never dropped.
        Returns the number of rows retired.  The file is read again first: it is the
        source of truth, and a row appended by ``add`` whose index entry never came (a
        Ctrl-C between the two) or by another writer is kept.
        """
        index = self._load(fresh=True)
        retired = [] if keep is None else sorted(c for c in index if c not in keep)
        for name, lines in ((self.REJECTED, self._rejected),
                            (self.RETIRED, [_dumps(index[c], sort_keys=True,
                                                   separators=(",", ":")) for c in retired])):
            if lines:
                with open(self.out_dir / name, "a", encoding="utf-8") as fh:
                    fh.write("".join(x + "\n" for x in lines))
        for cid in retired:
            del index[cid]
        text = "".join(_dumps(index[c], sort_keys=True, separators=(",", ":")) + "\n"
                       for c in sorted(index))
        atomic_write_text(self.rows_path, text)
        self._rejected = []
        return len(retired)

    # --- views --------------------------------------------------------------------------

    def table(self) -> pd.DataFrame:
        """All stored cells, columns in schema order; absent metrics are NaN."""
        df = pd.DataFrame.from_records(self.rows())
        df = df.reindex(columns=ordered_columns(df.columns))
        if df.empty:
            return df
        # A column that is None in every row would stay object-typed; make it a NaN column.
        blank = [c for c in df.columns if df[c].isna().all()]
        df[blank] = np.nan
        keys = ["study", "case", "scheme", "nodes", "dt", "cell_id"]
        return df.sort_values(keys, kind="stable", na_position="last").reset_index(drop=True)

    def write_csv(self) -> Path:
        table = self.table().drop(columns=["provenance"], errors="ignore")
        atomic_write_text(self.csv_path, table.to_csv(index=False))
        return self.csv_path

    def history(self, cid: str) -> pd.DataFrame | None:
        path = self._history_path(cid)
        if not path.is_file():
            return None
        try:
            return pd.read_csv(path)
        except (OSError, ValueError, pd.errors.ParserError) as err:
            # EmptyDataError is a ValueError; an unreadable history is dropped, not fatal.
            warnings.warn(f"ignoring unreadable history {path}: {err}", stacklevel=2)
            return None

    def histories(self, cell_ids) -> dict[str, pd.DataFrame]:
        """Histories of the given cells that exist, keyed by cell id."""
        found = {cid: self.history(cid) for cid in cell_ids}
        return {cid: h for cid, h in found.items() if h is not None}

    def summary(self) -> dict[str, Any]:
        """Which code and environments made the stored rows (from the rows themselves)."""
        commits: dict[str, int] = {}
        envs: dict[str, dict] = {}
        for row in self.rows():
            prov = row.get("provenance") or {}
            git = prov.get("git") or {}
            key = f"{git.get('commit', 'unknown')}{' (dirty)' if git.get('dirty') else ''}"
            commits[key] = commits.get(key, 0) + 1
            env = {k: prov.get(k) for k in ("packages", "jax_backend", "jax_device", "x64",
                                             "xla_options", "python", "platform")}
            envs.setdefault(_dumps(env, sort_keys=True), env)
        return {"rows": len(self), "commits": dict(sorted(commits.items())),
                "environments": list(envs.values())}

    def write_provenance(self, extra: dict | None = None) -> dict:
        """``provenance.json``: the rows' commits and environments, plus ``extra``."""
        prov = self.summary() | dict(extra or {})
        atomic_write_text(self.provenance_path, _dumps(prov, indent=1, sort_keys=True) + "\n")
        return prov

    def write_views(self, extra: dict | None = None) -> None:
        self.write_csv()
        self.write_provenance(extra)

    def read_provenance(self) -> dict:
        """The stored provenance, or {} when none was written (or it is unreadable)."""
        try:
            prov = json.loads(self.provenance_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            return {}
        return _from_json(prov) if isinstance(prov, dict) else {}
