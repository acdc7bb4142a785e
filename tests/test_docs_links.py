"""Every relative link in docs/*.md, the README, the changelog and the report resolves: the file exists, and an anchor (`#...`) is the GitHub slug of a
heading in the file it points to."""
import re
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md", ROOT / "CHANGELOG.md",
                                                 ROOT / "docs" / "report" / "report.md"]

LINK = re.compile(r"!?\[(?:[^\]\\]|\\.)*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
FENCE = re.compile(r"^\s*(```|~~~)")
CODE_SPAN = re.compile(r"(`+).*?\1")


def prose(text, spans=False):
    """The lines of a Markdown text outside fenced code blocks, (number, line), with inline code spans blanked
    unless `spans`."""
    fenced = False
    for number, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            yield number, line if spans else CODE_SPAN.sub("", line)


def slug(heading):
    """GitHub's anchor of a heading: lower case, punctuation but '-' and '_' dropped, each space a '-'."""
    text = re.sub(r"`|\*\*|__|\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip()).lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(path):
    """Every heading anchor of a Markdown file, with GitHub's -1, -2, ... for repeated headings."""
    seen, found = {}, set()
    for _, line in prose(path.read_text(encoding="utf-8"), spans=True):
        match = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if match:
            base = slug(match.group(1))
            n = seen.get(base, 0)
            seen[base] = n + 1
            found.add(base if n == 0 else f"{base}-{n}")
    return found


def broken_links(page):
    """(line, target, why) of every relative link of `page` that does not resolve."""
    broken = []
    for number, line in prose(page.read_text(encoding="utf-8")):
        for target in LINK.findall(line):
            if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I):   # http:, https:, mailto: ...
                continue
            file_part, _, anchor = target.partition("#")
            path = (page.parent / unquote(file_part)).resolve() if file_part else page
            if not path.exists():
                broken.append((number, target, "no such file"))
            elif anchor and path.suffix == ".md" and unquote(anchor) not in anchors(path):
                broken.append((number, target, f"no heading with the anchor #{anchor} in {path.name}"))
    return broken


def test_slugs_follow_github():
    assert slug("Input derivatives (`run.input_derivatives`)") == "input-derivatives-runinput_derivatives"
    assert slug("Types, arrays and clocks") == "types-arrays-and-clocks"
    assert slug("Order 3: the iterated cubic coupling") == "order-3-the-iterated-cubic-coupling"
    assert slug("SSP import (`run system.ssp`)") == "ssp-import-run-systemssp"


def test_a_broken_link_is_found(tmp_path):
    (tmp_path / "a.md").write_text("# Top\n\n[ok](#top) [bad](#nope) [file](b.md) `[code](#nope)`\n"
                                   "```\n# not a heading\n[fenced](missing.md)\n```\n"
                                   "## Signals (`inputs:`)\n[ok](#signals-inputs) [fenced](#not-a-heading)\n")
    assert broken_links(tmp_path / "a.md") == [(3, "#nope", "no heading with the anchor #nope in a.md"),
                                               (3, "b.md", "no such file"),
                                               (9, "#not-a-heading", "no heading with the anchor #not-a-heading in a.md")]


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_relative_links_resolve(page):
    assert broken_links(page) == []
