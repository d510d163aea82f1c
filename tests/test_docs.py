"""The README stays short and every relative link of the README and the docs pages resolves."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
README_MAX_LINES = 250
_LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _headings(path: Path) -> set[str]:
    """GitHub's anchors of the headings of a Markdown page."""
    slugs = set()
    for line in re.sub(r"```.*?```", "", path.read_text(), flags=re.S).splitlines():
        match = re.match(r"#+\s+(.*)", line)
        if match:
            slugs.add(re.sub(r"[^\w\- ]", "", match.group(1).strip().lower()).replace(" ", "-"))
    return slugs


def test_readme_is_short_and_starts_with_the_two_commands():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= README_MAX_LINES, "move studies and tables to docs/ pages"
    install = text.index("usv-formation reproduce")
    tests = text.index("<!-- test-command -->")
    assert install < tests < text.index("## "), "the two commands come before the first section"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(page: Path):
    broken = []
    for target in _LINK.findall(re.sub(r"```.*?```", "", page.read_text(), flags=re.S)):
        if re.match(r"[a-z]+://|mailto:", target):
            continue
        file, _, anchor = target.partition("#")
        dest = (page.parent / file).resolve() if file else page
        if not dest.exists():
            broken.append(f"{target}: no such file")
        elif anchor and dest.suffix == ".md" and anchor not in _headings(dest):
            broken.append(f"{target}: no such heading in {dest.relative_to(ROOT)}")
    assert not broken, f"{page.relative_to(ROOT)}: " + "; ".join(broken)
