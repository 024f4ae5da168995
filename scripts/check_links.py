#!/usr/bin/env python3
"""Check the relative links of meld's Markdown pages: every `[text](path#anchor)`, `![alt](path)` and
`[label]: path#anchor` must name an existing file, and an anchor must be a heading of the target
page as GitHub names it (or an explicit `<a name=...>` / `id=...`). Web links are not checked.
With --code, the `docs/<page>.md#anchor` references in the sources (static_assert messages and
comments that send the reader to the docs) are checked too.

    scripts/check_links.py                   # README.md, examples/README.md, docs/*.md, docs/examples/*.md
    scripts/check_links.py docs/theory.md    # the given pages only
    scripts/check_links.py --anchors docs/design.md=policies,testing   # take these as design.md's anchors
    scripts/check_links.py --code            # and the docs/...md#anchor references in the sources

Prints one line per broken link (file:line: target: why) and exits 1 if there is any.
"""

import argparse
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_PAGES = ["README.md", "examples/README.md", "docs/*.md", "docs/examples/*.md"]
SOURCES = ["include/**/*.hpp", "tests/**/*.cpp", "tests/**/*.hpp", "examples/**/*.cpp", "examples/**/*.hpp",
           "benchmarks/**/*.cpp", ".ci/*", "CMakeLists.txt", "cmake/*", "tests/**/CMakeLists.txt",
           "examples/**/CMakeLists.txt", "benchmarks/**/CMakeLists.txt"]
DOCS_REFERENCE = re.compile(r"\b(docs/[\w/.-]+\.md)#([\w-]+)")

FENCE = re.compile(r"^\s*(```|~~~)")
INLINE_CODE = re.compile(r"`+[^`]*`+")
INLINE_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
REFERENCE_LINK = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+\"[^\"]*\")?\s*$")
ATX_HEADING = re.compile(r"^\s{0,3}(#{1,6})\s+(.*?)\s*#*\s*$")
SETEXT_UNDERLINE = re.compile(r"^\s{0,3}(=+|-+)\s*$")
HTML_ANCHOR = re.compile(r"<a\s[^>]*\b(?:name|id)\s*=\s*\"([^\"]+)\"", re.IGNORECASE)


def prose_lines(text):
    """(line number, line) of the lines outside fenced code blocks."""
    fence = None
    for number, line in enumerate(text.splitlines(), 1):
        m = FENCE.match(line)
        if m:
            if fence is None:
                fence = m.group(1)
            elif m.group(1) == fence:
                fence = None
            continue
        if fence is None:
            yield number, line


def github_anchor(heading):
    """The anchor GitHub gives a heading: markup and punctuation dropped, lower case, spaces to '-'."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link keeps its text
    text = re.sub(r"<[^>]+>", "", text)  # inline HTML
    text = text.replace("`", "").lower()
    text = "".join(c for c in text if c.isalnum() or c in " -_")
    return text.replace(" ", "-")


def anchors_of(path):
    """Every anchor of a Markdown page, duplicates numbered as GitHub does (x, x-1, x-2, ...)."""
    anchors, seen = set(), {}
    previous = ""
    for _, line in prose_lines(path.read_text(encoding="utf-8")):
        anchors.update(HTML_ANCHOR.findall(line))
        m = ATX_HEADING.match(line)
        heading = m.group(2) if m else None
        if heading is None and previous.strip() and SETEXT_UNDERLINE.match(line) and not previous.startswith(" " * 4):
            heading = previous.strip()
        previous = line
        if heading is None:
            continue
        slug = github_anchor(heading)
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        anchors.add(slug if count == 0 else f"{slug}-{count}")
    return anchors


def links_of(path):
    """(line number, target) of every link on a page, code spans and blocks left out."""
    for number, line in prose_lines(path.read_text(encoding="utf-8")):
        line = INLINE_CODE.sub("", line)
        for m in INLINE_LINK.finditer(line):
            yield number, m.group(1)
        m = REFERENCE_LINK.match(line)
        if m:
            yield number, m.group(1)


def shown(path):
    """A path as printed: from the project root when it is inside it."""
    path = path.resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def is_external(target):
    return re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target) is not None


def code_references(path):
    """(line number, target) of every docs/<page>.md#anchor named in a source file, from the root."""
    try:
        text = path.read_text(encoding="utf-8")
    except (UnicodeDecodeError, IsADirectoryError):
        return
    for number, line in enumerate(text.splitlines(), 1):
        for m in DOCS_REFERENCE.finditer(line):
            yield number, f"{m.group(1)}#{m.group(2)}"


def check(pages, sources, given_anchors):
    cache = {}

    def anchors(path):
        key = path.resolve()
        if key not in cache:
            cache[key] = given_anchors.get(key) or anchors_of(path)
        return cache[key]

    def check_target(where, here, base, target):
        """`target` relative to the directory `base`; a bare '#anchor' is in the page `here`."""
        file_part, _, anchor = target.partition("#")
        dest = (base / file_part) if file_part else here
        if not dest.exists():
            return f"{where}: no such file"
        if anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            return f"{where}: no heading '#{anchor}' in {shown(dest)}"
        return None

    broken = []
    for page in pages:
        for number, target in links_of(page):
            if not is_external(target):
                broken.append(check_target(f"{shown(page)}:{number}: {target}", page, page.parent, target))
    for source in sources:
        for number, target in code_references(source):
            broken.append(check_target(f"{shown(source)}:{number}: {target}", source, ROOT, target))
    return [b for b in broken if b]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("pages", nargs="*", help="Markdown pages (default: the project's documentation)")
    parser.add_argument("--code", action="store_true", help="check docs/...md#anchor in the sources too")
    parser.add_argument("--anchors", action="append", default=[], metavar="PAGE=a,b,...",
                        help="take these as the anchors of PAGE instead of reading its headings")
    args = parser.parse_args()
    given = {}
    for spec in args.anchors:
        page, _, names = spec.partition("=")
        given[(ROOT / page).resolve()] = set(filter(None, names.split(",")))
    if args.pages:
        pages = [Path(p).resolve() for p in args.pages]
    else:
        pages = sorted(p for pattern in DEFAULT_PAGES for p in ROOT.glob(pattern))
    sources = sorted({p for pattern in SOURCES for p in ROOT.glob(pattern) if p.is_file()} if args.code else set())
    broken = check(pages, sources, given)
    for line in broken:
        print(line)
    print(f"{len(pages)} pages, {len(sources)} sources, {len(broken)} broken links", file=sys.stderr)
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
