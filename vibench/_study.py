"""The study interface: what a bench study declares, in one module per study.

A study (entry-point group ``vibench.studies``) is data declared once, as an
asv benchmark is: its name, the question it answers, the cells it runs, any
adaptive search, and the report section it owns.  It takes schemes from the
registry by what they declare (family, order, ``adaptive``, ``peer``,
``supports(case)``, a declared step budget), never by name, so a scheme
registered by its own distribution enters every study whose requirements it
meets.

An adaptive search (a bisection of the stable step, of a critical speed) is a
generator: it yields a list of cells, receives their rows (in the same
order), and yields again until it returns.  The driver runs the searches of
every study side by side, one round at a time, so they run in parallel too.
"""

from __future__ import annotations

import abc
import dataclasses
import functools
from collections.abc import Generator, Iterable
from typing import TYPE_CHECKING, Any, ClassVar

from vibench._interfaces import AbstractCase, AbstractScheme, BadInput

if TYPE_CHECKING:
    import pandas as pd

    from vibench._results import ResultStore
    from vibench._runner import Cell

#: a search: yields cells, is sent their rows, returns when done
Search = Generator[list["Cell"], list[dict], None]


@dataclasses.dataclass
class Plan:
    """What a study plans its cells for: the grid and the schemes and cases on offer.

    ``schemes``: the registered schemes that load (or the ``--scheme`` subset),
    as instances; ``cases``: the ``--case`` subset (None: every case); ``full``:
    the full grid (``vibench bench --full``), where a study may run longer
    horizons and schemes the default grid leaves out for its time budget.
    """

    quick: bool
    schemes: dict[str, AbstractScheme]
    cases: frozenset[str] | None = None
    full: bool = False

    def case(self, name: str, nodes: int | None = None, params: Iterable = ()) -> AbstractCase:
        return _case(name, nodes, tuple(sorted(dict(params).items())))

    def has_case(self, name: str) -> bool:
        from vibench import _registry

        return (self.cases is None or name in self.cases) and name in _registry.names("case")

    def supporting(self, case: str, nodes: int | None = None, params: Iterable = (),
                   where=None) -> list[AbstractScheme]:
        """The schemes on offer that run ``case`` (and satisfy ``where(scheme)``), by name."""
        if not self.has_case(case):
            return []
        inst = self.case(case, nodes, params)
        return [s for _, s in sorted(self.schemes.items())
                if s.supports(inst) and (where is None or where(s))]


    def take(self, case: str, nodes: int | None = None, params: Iterable = (),
             where=None) -> list[AbstractScheme]:
        """The schemes a study runs on a costly case: every supporting scheme, or on the
        quick grid (a smoke test and CI's regression gate) each family's representatives."""
        if self.quick:
            keep = {s.name for s in self.representatives(case, nodes, params)}
            return [s for s in self.supporting(case, nodes, params, where) if s.name in keep]
        return self.supporting(case, nodes, params, where)

    def representatives(self, case: str, nodes: int | None = None,
                        params: Iterable = ()) -> list[AbstractScheme]:
        """Per family, its declared representatives among the supporting schemes, or all
        of that family's supporting schemes when it declares none."""
        found = self.supporting(case, nodes, params)
        out = []
        for family in sorted({s.family for s in found}):
            members = [s for s in found if s.family == family]
            out += [s for s in members if s.representative] or members
        return sorted(out, key=lambda s: s.name)


@functools.cache
def _case(name: str, nodes: int | None, params: tuple) -> AbstractCase:
    from vibench._runner import make_case

    return make_case(name, nodes, dict(params))


class AbstractStudy(abc.ABC):
    """One study of the bench: its cells, its searches and its report section.

    Subclasses are final.  ``order`` places the section in the report's reading
    order; ``timing``: its cells measure cost and run with the machine to
    themselves (never beside other cells); ``histories``: its rows' histories
    are kept (its figures draw them).
    """

    name: ClassVar[str]
    title: ClassVar[str]
    #: the one sentence the report section opens with
    question: ClassVar[str]
    description: ClassVar[str]
    order: ClassVar[int] = 100
    timing: ClassVar[bool] = False
    histories: ClassVar[bool] = False

    def cells(self, plan: Plan) -> list[Cell]:
        """The cells known before anything runs."""
        return []

    def searches(self, plan: Plan) -> list[Search]:
        """Adaptive searches (generators; see the module docstring)."""
        return []

    @abc.abstractmethod
    def blocks(self, rows: pd.DataFrame, store: ResultStore) -> list:
        """The report section's blocks from this study's rows (no heading, no question)."""

    def summary(self, rows: pd.DataFrame, store: ResultStore) -> list:
        """Blocks for the report's opening summary (default: none): the verdicts the
        study's rows support, written from them."""
        return []


def check_names(kind: str, requested: Iterable[str] | None) -> list[str] | None:
    """``requested`` names of a kind, all registered; BadInput names the allowed ones."""
    if requested is None:
        return None
    from vibench import _registry

    known = _registry.names(kind)
    out = []
    for name in requested:
        if name not in known:
            raise BadInput(f"unknown {kind} {name!r}; allowed: {', '.join(known)}")
        out.append(name)
    return out


def run_to_end(search: Search, run) -> list[dict]:
    """Drive one search serially with ``run(cells) -> rows``; returns every row it saw."""
    seen: list[dict] = []
    try:
        cells = next(search)
        while True:
            rows = run(cells)
            seen += rows
            cells = search.send(rows)
    except StopIteration:
        return seen


def value(row: dict, key: str, default: Any = None) -> Any:
    v = row.get(key)
    return default if v is None else v
