"""Which code and which environment made a row.

``code_version(modules)`` hashes the sources of the modules a cell runs: the
engine (the runner and everything it imports), the scheme, the case, the model
and, for a run checked against a reference, the reference scheme.  The module
set is the closure of their imports within the packages involved, read from
the sources (``ast``, so imports inside functions count), with ``from X import
name`` resolved to the module that defines ``name``.  Editing one scheme thus
changes the version of that scheme's cells only; editing the runner, every
cell's; editing the report, none.

``environment()`` is what every row carries besides: the git commit and
whether the sources (not the result stores) differ from it, the versions of
vibench and the libraries the numbers depend on, the JAX backend and device,
whether float64 is on, and the XLA options every executable was compiled with.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib
import importlib.metadata
import inspect
import platform
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

#: libraries whose version every row records
PACKAGES = ("vibench", "jax", "jaxlib", "diffrax", "equinox", "optimistix", "lineax", "numpy",
            "scipy", "pyelastica")
#: what ``git status`` looks at for the dirty flag: the sources, not the stored results
SOURCE_PATHS = ("vibench", "schemes", "cases", "pyproject.toml")
#: the module that runs a cell; its import closure is part of every cell's version
ENGINE = "vibench._runner"


def package_version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


# --- code version --------------------------------------------------------------------


def _root(name: str) -> str:
    return name.partition(".")[0]


def _imported(module: ModuleType) -> set[str]:
    """Modules of the same top-level package (or vibench) that ``module`` imports."""
    try:
        tree = ast.parse(inspect.getsource(module))
    except (OSError, TypeError, SyntaxError):
        return set()
    roots = {"vibench", _root(module.__name__)}
    package = module.__name__ if hasattr(module, "__path__") else module.__name__.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if _root(a.name) in roots)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{parent}.{base}" if base else parent
            if _root(base) not in roots:
                continue
            for alias in node.names:
                out.add(_defining_module(base, alias.name))
    return out


def _defining_module(base: str, name: str) -> str:
    """The module behind ``from base import name``: a submodule, or where ``name`` is defined."""
    try:
        mod = importlib.import_module(base)
    except ImportError:
        return base
    obj = getattr(mod, name, None)
    if isinstance(obj, ModuleType):
        return obj.__name__
    if obj is None:
        try:
            return importlib.import_module(f"{base}.{name}").__name__
        except ImportError:
            return base
    defined = getattr(obj, "__module__", None)
    return defined if isinstance(defined, str) and _root(defined) == _root(base) else base


@functools.cache
def _closure(name: str) -> frozenset[str]:
    seen, todo = set(), [name]
    while todo:
        mod_name = todo.pop()
        if mod_name in seen:
            continue
        seen.add(mod_name)
        try:
            mod = importlib.import_module(mod_name)
        except ImportError:
            continue
        todo.extend(_imported(mod) - seen)
    return frozenset(seen)


@functools.cache
def _source_hash(name: str) -> str:
    try:
        source = inspect.getsource(importlib.import_module(name))
    except (ImportError, OSError, TypeError):
        source = ""
    return hashlib.sha256(source.encode("utf-8")).hexdigest()


def modules_of(*objects: Any) -> frozenset[str]:
    """The engine's modules plus those of the classes' MROs, with their import closures."""
    names = set(_closure(ENGINE))
    for obj in objects:
        cls = obj if isinstance(obj, type) else type(obj)
        for base in cls.__mro__:
            mod = base.__module__
            if mod not in ("builtins", "abc", "typing") and mod in sys.modules:
                names |= _closure(mod)
    return frozenset(names)


def code_version(*objects: Any) -> str:
    """16 hex digits: vibench's version and the sources of every module the objects run."""
    mods = sorted(modules_of(*objects))
    digest = hashlib.sha256(package_version("vibench").encode())
    for name in mods:
        digest.update(f"\0{name}\0{_source_hash(name)}".encode())
    return digest.hexdigest()[:16]


def clear_caches() -> None:
    """Forget the hashed sources (after an edit within one process, e.g. in a test)."""
    _closure.cache_clear()
    _source_hash.cache_clear()


# --- environment -------------------------------------------------------------------


def _git(*args: str) -> str | None:
    try:
        done = subprocess.run(["git", *args], cwd=Path(__file__).resolve().parent,
                              capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout if done.returncode == 0 else None


def git_state() -> dict[str, Any]:
    """Commit of the checkout holding vibench, and whether its sources differ from it.

    Only the sources count (``SOURCE_PATHS``): a bench writing its results into
    the repository does not make its own later rows "dirty".
    """
    head = _git("rev-parse", "HEAD")
    top = _git("rev-parse", "--show-toplevel")
    status = None
    if top is not None:
        status = _git("-C", top.strip(), "status", "--porcelain", "--", *SOURCE_PATHS)
    return {"commit": "unknown" if head is None else head.strip(),
            "dirty": "unknown" if status is None else bool(status.strip())}


@functools.cache
def environment() -> dict[str, Any]:
    """What made a row besides its code (cached per process)."""
    import jax

    from vibench._jax import compiler_options  # float64 on, as every compiled path assumes

    device = jax.devices()[0]
    return {
        "git": git_state(),
        "packages": {name: package_version(name) for name in PACKAGES},
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "jax_backend": jax.default_backend(),
        "jax_device": getattr(device, "device_kind", str(device)),
        "x64": bool(jax.config.jax_enable_x64),
        "xla_options": compiler_options(),
    }
