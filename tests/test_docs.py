"""The documentation against the code: the results schema, the registry, the citations.

Reads files only (no JAX, no runs).  The site itself is built by ``nox -s docs``
(``mkdocs build --strict``).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from vibench import _registry
from vibench._schema import COLUMNS, HISTORY_COLUMNS

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def _page(name: str) -> str:
    return (DOCS / name).read_text(encoding="utf-8")


def _section(text: str, heading: str) -> str:
    """The text under ``## heading`` up to the next ``## `` heading."""
    start = text.index(f"\n## {heading}\n")
    end = text.find("\n## ", start + 1)
    return text[start:] if end < 0 else text[start:end]


def _table_rows(text: str) -> dict[str, str]:
    """``| `name` | ... |`` rows of Markdown tables, keyed by their first cell."""
    rows = {}
    for line in text.splitlines():
        m = re.match(r"\| `([A-Za-z0-9_]+)` \|(.*)\|\s*$", line)
        if m:
            rows.setdefault(m.group(1), m.group(2))
    return rows


@pytest.mark.parametrize(("schema", "heading"), [(COLUMNS, "The columns"),
                                                 (HISTORY_COLUMNS, "Histories")],
                         ids=["columns", "history"])
def test_results_page_lists_every_column_with_the_schema_definition(schema, heading):
    rows = _table_rows(_section(_page("results.md"), heading))
    missing = [c for c in schema if c not in rows]
    assert not missing, f"docs/results.md ({heading}) lacks the columns {missing}"
    for column, definition in schema.items():
        cell = definition.replace("|", "\\|")
        assert cell in rows[column], (f"docs/results.md: the definition of {column!r} is not "
                                      f"vibench/_schema.py's: {definition!r}")


def test_results_page_columns_are_in_schema_order():
    text = _page("results.md")
    positions = [text.index(f"| `{c}` |") for c in COLUMNS]
    assert positions == sorted(positions)


def test_every_registered_scheme_and_case_is_documented():
    schemes, physics = _page("schemes.md"), _page("physics.md")
    assert not [s for s in _registry.names("scheme") if f"`{s}`" not in schemes]
    assert not [c for c in _registry.names("case") if f"`{c}`" not in physics]


def test_docstring_citations_name_existing_pages_and_sections():
    physics = _page("physics.md")
    sections = set(re.findall(r"^## (\d+)\. ", physics, re.M))
    assert sections == {str(n) for n in range(1, 10)}
    pages = {p.name for p in DOCS.glob("*.md")}
    for folder in ("vibench", "schemes", "cases", "tests"):
        for path in (ROOT / folder).rglob("*.py"):
            if path == Path(__file__).resolve():
                continue
            text = path.read_text(encoding="utf-8")
            assert not re.search(r"(?<!docs/)\b(physics|architecture|style)\.md", text), (
                f"{path}: cites a page outside the repository")
            for page in re.findall(r"docs/([a-z_]+\.md)", text):
                assert page in pages, f"{path}: cites docs/{page}, which does not exist"
            for cited in re.findall(r"docs/physics\.md,? secs?\. ([0-9][0-9, -]*)", text):
                for n in re.findall(r"\d+", cited):
                    assert n in sections, f"{path}: cites docs/physics.md sec. {n}"


def test_every_study_is_documented():
    from vibench._bench import studies

    page = _page("studies.md")
    for study in studies():
        assert f"| `{study.name}` | {study.title} | {study.question} |" in page, study.name
