"""Every document the code cites is in the repository, with the section it names."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted(p for d in ("companion", "sim_bridge", "tests", "bench")
                 for p in (ROOT / d).rglob("*.py"))
# docs/NAME.md, optionally followed by the quoted section names it points to.
CITATION = re.compile(r'(docs/[a-z_]+\.md)`*((?:\s*[,(]?\s*"[^"]+")*)')


def _citations() -> list[tuple[str, str, str]]:
    out = []
    for path in SOURCES:
        text = " ".join(path.read_text().split())  # a citation may wrap across lines
        for doc, sections in CITATION.findall(text):
            for section in re.findall(r'"([^"]+)"', sections):
                out.append((str(path.relative_to(ROOT)), doc, section))
            if not sections:
                out.append((str(path.relative_to(ROOT)), doc, ""))
    return out


CITATIONS = _citations()


def test_the_code_cites_the_repository_docs() -> None:
    assert len({doc for _, doc, _ in CITATIONS}) >= 3


@pytest.mark.parametrize(("source", "doc", "section"), CITATIONS,
                         ids=[f"{s}:{d}:{sec}" for s, d, sec in CITATIONS])
def test_cited_document_and_section_exist(source: str, doc: str, section: str) -> None:
    path = ROOT / doc
    assert path.is_file(), f"{source} cites {doc}, which is not in the repository"
    if section:
        headings = [line.lstrip("#").strip() for line in path.read_text().splitlines()
                    if line.startswith("#")]
        assert section in headings, f"{source} cites {doc}, section {section!r}: not a heading"


def test_no_citation_of_documents_outside_the_repository() -> None:
    outside = re.compile(r"\b(ESTIMATION|GUIDANCE|MAVLINK|SENSORS|SIXDOF|SECURITY|ARCHITECTURE|"
                         r"STYLE)\.md\b")
    bad = [str(p.relative_to(ROOT)) for p in SOURCES if outside.search(p.read_text())]
    assert not bad, f"cite documents the repository does not have: {bad}"
