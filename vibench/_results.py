"""Storage of benchmark results: one JSON file per cell, histories as CSV.

The per-cell files are the source of truth; ``results.csv`` is a derived view
rewritten after every addition, so an interrupted sweep loses at most the cell
being written and resumes from the others (keyed by :func:`cell_id`).

JSON encoding of non-finite floats: files are strict JSON (``allow_nan=False``),
so NaN, +inf and -inf are stored as the strings ``"NaN"``, ``"Infinity"`` and
``"-Infinity"`` (the spelling JavaScript and JSON5 use) and decoded back to
floats on reading.  ``None`` stays ``null``, so "not applicable" and "the run
produced NaN" remain distinguishable in the stored row.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import warnings
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from vibench._schema import COLUMNS

PROVENANCE_PACKAGES = (
    "numpy", "scipy", "jax", "jaxlib", "diffrax", "equinox", "pandas", "matplotlib",
)

_NONFINITE = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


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


# --- provenance ----------------------------------------------------------------


def _package_version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(
            ["git", *args], cwd=Path(__file__).resolve().parent,
            capture_output=True, text=True, timeout=10, check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout if done.returncode == 0 else None


def git_state() -> dict[str, Any]:
    """Commit of the repository holding this file, and whether its tree is dirty."""
    head = _git("rev-parse", "HEAD")
    # A fresh repository without commits still answers `git status`.
    status = _git("status", "--porcelain")
    return {
        "commit": "unknown" if head is None else head.strip(),
        "dirty": "unknown" if status is None else bool(status.strip()),
    }


def collect_provenance() -> dict[str, Any]:
    return {
        "time": datetime.now(UTC).isoformat(timespec="seconds"),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor() or "unknown",
        "cpu_count": os.cpu_count(),
        "packages": {name: _package_version(name) for name in PROVENANCE_PACKAGES},
        "git": git_state(),
    }


# --- the store ---------------------------------------------------------------------


class ResultStore:
    """Results of a sweep under ``out_dir``: ``cells/``, ``histories/``, ``results.csv``."""

    def __init__(self, out_dir: str | os.PathLike):
        self.out_dir = Path(out_dir)
        self.cells_dir = self.out_dir / "cells"
        self.histories_dir = self.out_dir / "histories"
        self.cells_dir.mkdir(parents=True, exist_ok=True)
        self.histories_dir.mkdir(parents=True, exist_ok=True)

    @property
    def csv_path(self) -> Path:
        return self.out_dir / "results.csv"

    @property
    def provenance_path(self) -> Path:
        return self.out_dir / "provenance.json"

    def _cell_path(self, cid: str) -> Path:
        return self.cells_dir / f"{cid}.json"

    def _history_path(self, cid: str) -> Path:
        return self.histories_dir / f"{cid}.csv"

    def _read_cell(self, path: Path) -> dict | None:
        """The stored row, or None (with a warning) when the file is unreadable."""
        try:
            row = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            warnings.warn(f"ignoring unreadable result cell {path}: {err}", stacklevel=3)
            return None
        if not isinstance(row, dict):
            warnings.warn(f"ignoring result cell {path}: not a JSON object", stacklevel=3)
            return None
        return _from_json(row)

    def has(self, cid: str) -> bool:
        """True when the cell is stored and readable (a corrupt file counts as absent)."""
        path = self._cell_path(cid)
        return path.is_file() and self._read_cell(path) is not None

    def add(self, row: dict, history: pd.DataFrame | None = None) -> None:
        """Store one cell; the row is written last so a stored row implies its history."""
        cid = row.get("cell_id")
        if not isinstance(cid, str) or not cid:
            raise ValueError("row must carry a non-empty string 'cell_id' (see vibench.cell_id)")
        if history is not None:
            atomic_write_text(self._history_path(cid), history.to_csv(index=False))
        atomic_write_text(self._cell_path(cid), _dumps(row, indent=1, sort_keys=True) + "\n")
        self.write_csv()

    def rows(self) -> list[dict]:
        rows = (self._read_cell(p) for p in sorted(self.cells_dir.glob("*.json")))
        return [r for r in rows if r is not None]

    def table(self) -> pd.DataFrame:
        """All stored cells, columns in schema order; absent metrics are NaN."""
        df = pd.DataFrame.from_records(self.rows())
        df = df.reindex(columns=ordered_columns(df.columns))
        if df.empty:
            return df
        # A column that is None in every row would stay object-typed; make it a NaN column.
        blank = [c for c in df.columns if df[c].isna().all()]
        df[blank] = np.nan
        keys = ["study", "case", "scheme", "nodes", "dt"]
        return df.sort_values(keys, kind="stable", na_position="last").reset_index(drop=True)

    def write_csv(self) -> Path:
        atomic_write_text(self.csv_path, self.table().to_csv(index=False))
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

    def write_provenance(self, extra: dict | None = None) -> dict:
        prov = collect_provenance()
        prov.update(extra or {})
        atomic_write_text(self.provenance_path, _dumps(prov, indent=1, sort_keys=True) + "\n")
        return prov

    def read_provenance(self) -> dict:
        """The stored provenance, or {} when none was written (or it is unreadable)."""
        if not self.provenance_path.is_file():
            return {}
        prov = self._read_cell(self.provenance_path)
        return prov if prov is not None else {}
