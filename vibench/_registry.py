"""Plug-in registry by entry points (groups ``vibench.schemes``, ``vibench.cases``).

Names are listed from the entry-point metadata without importing anything;
a plug-in module is imported only when it is first asked for.  A plug-in that
fails to import warns and is left out; it hides nothing else.
"""

from __future__ import annotations

import functools
import warnings
from importlib.metadata import entry_points

from vibench._interfaces import AbstractCase, AbstractScheme, BadInput

GROUPS = {"scheme": "vibench.schemes", "case": "vibench.cases"}
_BASES = {"scheme": AbstractScheme, "case": AbstractCase}


@functools.cache
def _entry_points(kind: str) -> dict:
    return {ep.name: ep for ep in entry_points(group=GROUPS[kind])}


def names(kind: str) -> list[str]:
    """Registered names of a kind ('scheme' or 'case'), without importing them."""
    return sorted(_entry_points(kind))


@functools.cache
def _load(kind: str, name: str):
    obj = _entry_points(kind)[name].load()
    if not (isinstance(obj, type) and issubclass(obj, _BASES[kind])):
        raise TypeError(f"{obj!r} is not a subclass of {_BASES[kind].__name__}")
    return obj


def get(kind: str, name: str) -> type:
    """The plug-in class for ``name``; unknown names list the known ones."""
    if name not in _entry_points(kind):
        known = ", ".join(names(kind)) or "none"
        raise BadInput(f"unknown {kind} {name!r}; known {kind}s: {known}")
    return _load(kind, name)


def available(kind: str) -> dict[str, type]:
    """Every plug-in that loads; a broken one warns and is skipped."""
    out = {}
    for name in names(kind):
        try:
            out[name] = _load(kind, name)
        except Exception as err:  # a broken plug-in must not hide the others
            warnings.warn(f"{kind} plug-in {name!r} failed to load: {err!r}", stacklevel=2)
    return out


def scheme(name: str) -> AbstractScheme:
    return get("scheme", name)()


def case_class(name: str) -> type[AbstractCase]:
    return get("case", name)
