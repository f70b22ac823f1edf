"""Plug-in registry by entry points (``vibench.schemes``, ``vibench.cases``, ``vibench.studies``).

Names are listed from the entry-point metadata without importing anything;
a plug-in module is imported only when it is first asked for.  A plug-in that
fails to import warns and is left out; it hides nothing else.
"""

from __future__ import annotations

import functools
import warnings
from importlib.metadata import entry_points

from vibench._interfaces import AbstractCase, AbstractScheme, BadInput, did_you_mean
from vibench._study import AbstractStudy

GROUPS = {"scheme": "vibench.schemes", "case": "vibench.cases", "study": "vibench.studies"}
_BASES = {"scheme": AbstractScheme, "case": AbstractCase, "study": AbstractStudy}


@functools.cache
def _entry_points(kind: str) -> dict:
    return {ep.name: ep for ep in entry_points(group=GROUPS[kind])}


def names(kind: str) -> list[str]:
    """Registered names of a kind ('scheme', 'case' or 'study'), without importing them."""
    return sorted(_entry_points(kind))


@functools.cache
def _load(kind: str, name: str):
    obj = _entry_points(kind)[name].load()
    base = _BASES[kind]
    if not (isinstance(obj, type) and issubclass(obj, base)):
        raise TypeError(f"{obj!r} is not a subclass of {base.__name__}")
    return obj


def get(kind: str, name: str) -> type:
    """The plug-in class for ``name``; unknown names list the known ones."""
    if name not in _entry_points(kind):
        known = ", ".join(names(kind)) or "none"
        raise BadInput(f"unknown {kind} {name!r}; known {kind}s: {known}"
                       + did_you_mean(name, names(kind)))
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


def study(name: str):
    return get("study", name)()


def clear() -> None:
    """Forget the entry points and loaded plug-ins (after installing a distribution)."""
    _entry_points.cache_clear()
    _load.cache_clear()
