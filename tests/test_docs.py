"""The handbook's rules: a short README, no commit hashes or build-by-build timings in the pages (decision
records and the generated performance page hold the figures), every page in the navigation, every decision
record in its index. `make lint` builds the pages strict (broken links, missing pages)."""

import re

import pytest
import yaml
from conftest import REPO

DOCS = REPO / "docs"
PAGES = sorted(p for p in DOCS.rglob("*.md") if "decisions" not in p.parts and p.name != "performance.md")
HASH = re.compile(r"(?<![\w/#.-])(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}(?![\w/-])")
TIMING = re.compile(r"\b\d+m\d{2}s\b|\bin \d+(\.\d+)? ?(s|ms|minutes)\b")


def _nav_pages(nav) -> list[str]:
    out = []
    for entry in nav:
        value = next(iter(entry.values())) if isinstance(entry, dict) else entry
        out += _nav_pages(value) if isinstance(value, list) else [value]
    return out


def test_the_readme_is_short():
    assert len((REPO / "README.md").read_text().splitlines()) <= 150


@pytest.mark.parametrize("page", [REPO / "README.md", *PAGES], ids=lambda p: str(p.relative_to(REPO)))
def test_a_page_carries_no_commit_hash_and_no_timing_of_a_build(page):
    text = page.read_text()
    assert not HASH.findall(text), f"{page}: commit hashes {HASH.findall(text)}"
    assert not [m.group(0) for m in TIMING.finditer(text)], f"{page}: timings belong on docs/performance.md"


def test_the_navigation_holds_every_page_and_the_index_every_decision_record():
    config = yaml.load((REPO / "mkdocs.yml").read_text(), Loader=yaml.SafeLoader)
    nav = set(_nav_pages(config["nav"]))
    pages = {str(p.relative_to(DOCS)) for p in DOCS.rglob("*.md") if p.parent.name != "decisions"}
    assert pages | {"decisions/index.md"} == nav
    index = (DOCS / "decisions" / "index.md").read_text()
    records = sorted(p.name for p in (DOCS / "decisions").glob("[0-9][0-9][0-9][0-9]-*.md"))
    assert records and [r for r in records if f"({r})" not in index] == []
    numbers = [r[:4] for r in records]
    assert len(numbers) == len(set(numbers)), "two decision records share a number"
